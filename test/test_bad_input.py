# Copyright 2026 The multiagent_ptc Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
Bad input with a real publisher.

A follower process rejects, counts and reports every kind of bad neighbour or leader message, keeps
its last good value and goes on.

One run, shared by every test here: a two-follower scenario where follower 2 hears follower 1 and
the leader (adjacency [[0, 0], [1, 0]], pinning [1, 1]). Only follower 2 runs, as its own process,
in lockstep; the test process joins its ROS domain with one rclpy node (the "rogue") that plays
follower 1 and the leader: it publishes their messages step by step, paced by follower 2's joint
states as the leader node paces the team, and in between the bad messages below. The good inputs
are follower 1's states of the in-process simulation and the leader's reference, so the follower's
whole trajectory can be recomputed here with the same core code, holding the last good input where
the rogue sent a bad one instead of the good one.
"""

from __future__ import annotations

import contextlib
import math
import os
import time

from conftest import NOT_TIMED, PAPER
from launching import GraphProbe, Team
from multiagent_ptc.core.inputs import REASONS
import numpy as np
import pytest
import yaml

WINDOW = 20
STEPS = 600  # lockstep: 0.6 s at dt = 1 ms
STEPS_RT, DT_RT, HORIZON_RT = (
    500,
    0.002,
    0.5,
)  # realtime: 1 s at 500 Hz; stamps may be 0.5 s off the clock
DELIVERY = 0.05  # s: a message published this long before a step has reached the follower at it
MS = 1_000_000

pytestmark = pytest.mark.slow  # every test starts ROS node processes

# instead of the good message of that step (content rejections: the follower holds the last good
# input)
REPLACE = {
    ('f1', 100): 'non_finite',
    ('leader', 110): 'non_finite',
    ('f1', 150): 'joint_count',
    ('leader', 160): 'joint_count',
    ('f1', 200): 'joint_names',
    ('leader', 210): 'joint_names',
    ('f1', 250): 'out_of_range',
    ('leader', 260): 'out_of_range',
}
# after the good message of that step (the follower ignores them)
EXTRA = {
    300: [
        ('f1', 'stale_stamp', 'consumed'),
        ('f1', 'stale_stamp', 'off_grid'),
        ('leader', 'stale_stamp', 'consumed'),
        ('leader', 'stale_stamp', 'off_grid'),
    ],
    350: [('f1', 'future_stamp', 'steps'), ('leader', 'future_stamp', 'seconds')],
    400: [
        ('f1', 'sender', 'follower_2'),
        ('f1', 'sender', 'leader'),
        ('leader', 'sender', 'follower_1'),
    ],
}
EXPECTED = {
    'non_finite': 2,
    'out_of_range': 2,
    'joint_count': 2,
    'joint_names': 2,
    'stale_stamp': 4,
    'future_stamp': 2,
    'sender': 3,
}


def _scenario(tmp, dt, steps) -> str:
    with open(PAPER, encoding='utf-8') as f:
        data = yaml.safe_load(f)
    data['graph'] = {'adjacency': [[0, 0], [1, 0]], 'pinning': [1, 1]}
    if dt is not None:
        data['simulation']['dt'] = dt
    data['simulation']['horizon'] = steps * data['simulation']['dt']
    path = tmp / 'two.yaml'
    path.write_text(yaml.safe_dump(data))
    return str(path)


class Rogue:
    """Follower 1 and the leader as far as follower 2 can tell, plus the bad messages."""

    def __init__(self, domain: int, sc):
        from diagnostic_msgs.msg import DiagnosticArray
        from multiagent_ptc.core.runahead import topic_depth
        from multiagent_ptc.nodes.common import (
            diagnostics_topic,
            LEADER_TOPIC,
            qos_profile,
            state_topic,
        )
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import JointState

        self.sc = sc
        self.JointState = JointState
        self.probe = GraphProbe(domain)
        node = self.probe.node
        qos = qos_profile(topic_depth(WINDOW))
        self.pubs = {
            'f1': node.create_publisher(JointState, state_topic(1), qos),
            'leader': node.create_publisher(JointState, LEADER_TOPIC, qos),
        }
        self.states = {}  # follower 2's published states by step: (q, v, effort)
        self.diags = []
        self.subs = [
            node.create_subscription(JointState, state_topic(2), self._on_state, qos),
            node.create_subscription(
                DiagnosticArray, diagnostics_topic(2), self.diags.append, qos
            ),
        ]
        self.executor = SingleThreadedExecutor(context=self.probe.context)
        self.executor.add_node(node)

    def _on_state(self, msg):
        from multiagent_ptc.core.stamps import step_of
        from multiagent_ptc.nodes.common import ns_of

        k = step_of(ns_of(msg.header.stamp), self.sc.simulation.dt)
        self.states[k] = (list(msg.position), list(msg.velocity), list(msg.effort))

    def progress(self) -> int:
        return max(self.states, default=-1)

    def start(self, spin, deadline: float, log) -> float:
        """
        Be the leader's start barrier (realtime): once follower 2 has reported, publish the start.

        Returns the start (epoch seconds of step 0), START_LEAD ahead.
        """
        from multiagent_ptc.core.stamps import NS_PER_S
        from multiagent_ptc.nodes.common import qos_profile, set_stamp, START_LEAD, START_TOPIC
        from rosgraph_msgs.msg import Clock

        from multiagent_ptc.nodes.common import REALTIME_NICE, run_at_nice

        # this process stands in for follower 1 and the leader: at their nice value (restored by
        # close), so that other work on the machine does not delay its messages
        self.nice = os.getpriority(os.PRIO_PROCESS, 0)
        run_at_nice(REALTIME_NICE, self.probe.node.get_logger())
        pub = self.probe.node.create_publisher(Clock, START_TOPIC, qos_profile(1))
        while self.progress() < 0 or pub.get_subscription_count() < 1:
            assert time.monotonic() < deadline, f'follower_2 not ready:\n{log()[-3000:]}'
            spin(0.05)
        start = time.time() + START_LEAD
        c = Clock()
        set_stamp(c.clock, int(start * NS_PER_S))
        pub.publish(c)
        self.start_pub = pub  # alive until the run ends (transient local)
        return start

    def msg(self, ns: int, frame: str, q, v, names=None):
        from multiagent_ptc.nodes.common import set_stamp

        m = self.JointState()
        set_stamp(m.header.stamp, ns)
        m.header.frame_id = frame
        m.name = list(self.sc.joint_names if names is None else names)
        m.position = [float(x) for x in q]
        m.velocity = [float(x) for x in v]
        return m

    def close(self):
        if getattr(self, 'nice', None) is not None:  # back to this test process's own priority
            from multiagent_ptc.nodes.common import run_at_nice

            run_at_nice(self.nice, self.probe.node.get_logger())
        self.executor.shutdown()
        self.probe.close()


def loop_priority(rogue, realtime: bool):
    """In realtime, the stand-ins' publishing loop at the nodes' control-loop priority."""
    if not realtime:
        return contextlib.nullcontext()
    from multiagent_ptc.nodes.common import control_loop_priority, REALTIME_PRIORITY

    return control_loop_priority(REALTIME_PRIORITY, rogue.probe.node.get_logger())


def _bad(rogue, who, reason, how, k, good_q, good_v):
    """
    Return the bad message of a kind around step k.

    For stream ``who``: ``f1`` or ``leader``.
    """
    from multiagent_ptc.core.stamps import stamp_ns

    frame = 'follower_1' if who == 'f1' else 'leader'
    ns = stamp_ns(k, rogue.sc.simulation.dt)
    names = rogue.sc.joint_names
    if reason == 'non_finite':
        q, v = list(good_q), list(good_v)
        (q if who == 'f1' else v)[0] = math.nan if who == 'f1' else math.inf
        return rogue.msg(ns, frame, q, v)
    if reason == 'out_of_range':  # finite, but it would overflow the control law (tau non-finite)
        q, v = list(good_q), list(good_v)
        (q if who == 'f1' else v)[1] = 1e200
        return rogue.msg(ns, frame, q, v)
    if reason == 'joint_count':
        return rogue.msg(
            ns, frame, list(good_q) + [0.0], list(good_v) + [0.0], list(names) + ['joint3']
        )
    if reason == 'joint_names':
        return rogue.msg(ns, frame, good_q, good_v, list(reversed(names)))
    # plausible values far from the good ones: accepting one would show in the trajectory
    q, v = [5.0] * len(good_q), [-5.0] * len(good_v)
    if reason == 'stale_stamp':
        return rogue.msg(0 if how == 'consumed' else ns + MS // 2, frame, q, v)
    if reason == 'future_stamp':
        return rogue.msg(
            ns + 10_000 * MS if how == 'steps' else 1_000_000 * 1_000_000_000, frame, q, v
        )
    assert reason == 'sender'
    return rogue.msg(ns, how, q, v)


def _run(tmp, mode: str) -> dict:
    """Follower 2 alone against the rogue, in ``mode``; everything the tests below look at."""
    from multiagent_ptc.core import scenario as scenario_mod
    from multiagent_ptc.core.simulator import simulate
    from multiagent_ptc.core.stamps import stamp_ns

    realtime = mode == 'realtime'
    steps = STEPS_RT if realtime else STEPS
    path = _scenario(tmp, DT_RT if realtime else None, steps)
    sc = scenario_mod.load(path)
    assert sc.steps == steps
    ref = simulate(sc)  # follower 1's good states
    yd, yd_rate = sc.leader.sample([k * sc.simulation.dt for k in range(steps + 1)])
    good = {'f1': (ref.q[:, 0], ref.dq[:, 0]), 'leader': (yd, yd_rate)}

    params = {'window': WINDOW, 'timeout': 30.0}
    if realtime:  # started by this test's start barrier (Rogue.start), as the leader would
        params.update(stamp_horizon=HORIZON_RT, **NOT_TIMED)
    team = Team(path, str(tmp), mode=mode, record=False, params=params)
    proc = team.start_node('follower_2', 'follower', {'agent_id': 2})
    rogue = Rogue(team.domain, sc)
    try:

        def spin(timeout=0.0):
            rogue.executor.spin_once(timeout_sec=timeout)
            if proc.poll() is not None and rogue.progress() < steps:
                raise AssertionError(
                    f'follower_2 exited {proc.returncode}:\n{team.log("follower_2")[-3000:]}'
                )

        deadline = time.monotonic() + 120
        # matched: our publishers see follower 2's subscriptions (else the first messages could
        # reach nobody); in lockstep also follower 2 published its state 0 (it sees our publishers
        # and subscription)
        while (not realtime and rogue.progress() < 0) or any(
            p.get_subscription_count() < 1 for p in rogue.pubs.values()
        ):
            assert time.monotonic() < deadline, (
                f'follower_2 not matched:\n{team.log("follower_2")[-3000:]}'
            )
            spin(0.05)
        if realtime:
            start_at = rogue.start(spin, deadline, lambda: team.log('follower_2'))
        # this process's stand-ins step as the nodes' control loops do (realtime_priority)
        with loop_priority(rogue, realtime):
            for k in range(steps + 1):
                if realtime:  # on the wall clock, as the leader and the followers step
                    while (wait := start_at + k * sc.simulation.dt - time.time()) > 0:
                        spin(min(wait, 0.05))
                else:  # lockstep: paced by follower 2, as the leader paces the team
                    while rogue.progress() < k - WINDOW:
                        assert time.monotonic() < deadline, (
                            f'no progress at step {k}:\n{team.log("follower_2")[-3000:]}'
                        )
                        spin(0.05)
                for who, pub in rogue.pubs.items():
                    q, v = good[who][0][k], good[who][1][k]
                    reason = REPLACE.get((who, k))
                    if reason is None:
                        frame = 'follower_1' if who == 'f1' else 'leader'
                        pub.publish(rogue.msg(stamp_ns(k, sc.simulation.dt), frame, q, v))
                    else:
                        pub.publish(_bad(rogue, who, reason, None, k, q, v))
                for who, reason, how in EXTRA.get(k, []):
                    rogue.pubs[who].publish(
                        _bad(rogue, who, reason, how, k, good[who][0][k], good[who][1][k])
                    )
                spin()
        while rogue.progress() < steps or not any(
            _values(d).get('step') == str(steps) for d in rogue.diags
        ):
            assert time.monotonic() < deadline, (
                f'run not finished:\n{team.log("follower_2")[-3000:]}'
            )
            spin(0.05)
        code = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        rogue.close()
    return {
        'sc': sc,
        'steps': steps,
        'good': good,
        'states': rogue.states,
        'diags': rogue.diags,
        'code': code,
        'log': team.log('follower_2'),
    }


@pytest.fixture(scope='module')
def bad_input_run(tmp_path_factory):
    return _run(tmp_path_factory.mktemp('bad_input'), 'lockstep')


@pytest.fixture(scope='module')
def bad_input_realtime_run(tmp_path_factory):
    return _run(tmp_path_factory.mktemp('bad_input_rt'), 'realtime')


def _values(diag) -> dict:
    return {kv.key: kv.value for kv in diag.status[0].values}


def test_the_follower_went_on_to_the_end_and_exited_0(bad_input_run):
    r = bad_input_run
    assert r['code'] == 0, r['log'][-3000:]
    assert sorted(r['states']) == list(range(STEPS + 1))
    assert all(np.isfinite(q).all() and np.isfinite(v).all() for q, v, _ in r['states'].values())


def test_every_rejection_is_counted_by_reason_in_the_diagnostics(bad_input_run):
    final = [d for d in bad_input_run['diags'] if _values(d).get('step') == str(STEPS)][-1]
    values = _values(final)
    assert {reason: int(values[f'rejected_{reason}']) for reason in REASONS} == EXPECTED
    assert int(values['held_inputs']) == len(REPLACE)
    assert (
        values['refused_tau'] == '0'
    )  # every bad input was caught before it reached the control law
    status = final.status[0]
    assert (
        status.level == status.WARN
        and f'{sum(EXPECTED.values())} inputs rejected' in status.message
    )


def test_counters_grow_as_the_bad_messages_arrive(bad_input_run):
    by_step = {int(_values(d)['step']): _values(d) for d in bad_input_run['diags']}
    if (
        100 in by_step
    ):  # diagnostics every 100 steps; the first may precede our subscription's match
        assert all(by_step[100][f'rejected_{r}'] == '0' for r in REASONS)
    assert int(by_step[300]['rejected_joint_names']) == 2 and int(by_step[300]['held_inputs']) == 8
    assert int(by_step[300]['rejected_sender']) == 0
    assert int(by_step[500]['rejected_sender']) == 3


def test_one_warning_per_kind_of_rejection_not_one_per_message(bad_input_run):
    lines = [ln for ln in bad_input_run['log'].splitlines() if 'rejected a message on' in ln]
    assert len(lines) == len(REASONS), lines
    for reason in REASONS:
        assert sum(f'({reason}:' in ln for ln in lines) == 1, lines
    assert all('WARN' in ln for ln in lines)
    assert sum('using its last good value' in ln for ln in bad_input_run['log'].splitlines()) == 1


def test_the_follower_held_its_last_good_input_and_ignored_every_bad_message(bad_input_run):
    """
    The trajectory equals the core's, fed the good inputs.

    With the last good one where a bad one replaced it: no bad value was used, and no accepted
    message was dropped.
    """
    from multiagent_ptc.core.agent import AgentBatch

    sc, good, states = bad_input_run['sc'], bad_input_run['good'], bad_input_run['states']
    batch = AgentBatch(sc, [1])
    last = {
        'f1': (sc.initial.q[0], sc.initial.dq[0]),
        'leader': (sc.leader.value(0.0), sc.leader.rate(0.0)),
    }
    expected = {0: (batch.q.copy(), batch.v.copy())}
    for k in range(STEPS):
        for who in last:
            if (who, k) not in REPLACE:
                last[who] = (good[who][0][k], good[who][1][k])
        f1, lead = last['f1'], last['leader']
        nbr = batch.neighbour_array({0: (np.array(f1[0]), np.array(f1[1]))})
        batch.step(k, nbr, np.array((lead[0], lead[1]), dtype=float))
        expected[k + 1] = (batch.q.copy(), batch.v.copy())
    for k in range(STEPS + 1):
        q, v, _ = states[k]
        np.testing.assert_allclose(q, expected[k][0], rtol=0, atol=1e-9, err_msg=f'step {k}')
        np.testing.assert_allclose(v, expected[k][1], rtol=0, atol=1e-9, err_msg=f'step {k}')
    # and the holds made a difference: the simulator's follower 2 (no bad input) went elsewhere
    from multiagent_ptc.core.simulator import simulate

    sim = simulate(sc).q[:, 1]
    assert np.allclose(states[100][0], sim[100], rtol=0, atol=1e-9)
    assert not np.allclose(states[STEPS][0], sim[STEPS], rtol=0, atol=1e-9)


@pytest.mark.realtime
def test_realtime_the_same_bad_messages_are_rejected_counted_and_the_follower_goes_on(
    bad_input_realtime_run,
):
    """
    Realtime.

    Every bad message is rejected for the same reason (the stale stamp 0 is 0.6 s behind the
    follower's clock, beyond stamp_horizon = 0.5 s); the newest good input is used meanwhile, so
    nothing is held (the replaced steps count as late inputs instead).
    """
    r = bad_input_realtime_run
    steps = r['steps']
    assert r['code'] == 0, r['log'][-3000:]
    assert steps in r['states']
    assert all(np.isfinite(q).all() and np.isfinite(v).all() for q, v, _ in r['states'].values())
    final = _values([d for d in r['diags'] if _values(d).get('step') == str(steps)][-1])
    assert final['mode'] == 'realtime'
    assert {reason: int(final[f'rejected_{reason}']) for reason in REASONS} == EXPECTED, r['log'][
        -3000:
    ]
    assert int(final['held_inputs']) == 0
    assert int(final['late_inputs']) >= len(REPLACE)
    # it still tracks the leader (the paper's band after T_rho, with a wide margin)
    yd = r['good']['leader'][0]
    err = max(
        np.abs(np.array(r['states'][k][0]) - yd[k]).max()
        for k in r['states']
        if k * r['sc'].simulation.dt > 0.3
    )
    assert err < 2 * r['sc'].metrics.nu


def test_lockstep_a_neighbour_that_sends_only_bad_stamps_stops_the_run_with_a_clear_error(
    tmp_path,
):
    """
    Rejected messages are not "heard from".

    A neighbour whose every message after step 50 has a bad stamp (nothing names its step 50) makes
    the follower fail after ``timeout``, naming it and the rejections, not hang and not go on with
    invented input.
    """
    from multiagent_ptc.core import scenario as scenario_mod
    from multiagent_ptc.core.stamps import stamp_ns

    path = _scenario(tmp_path, None, STEPS)
    sc = scenario_mod.load(path)
    yd, yd_rate = sc.leader.sample([k * sc.simulation.dt for k in range(STEPS + 1)])
    team = Team(path, str(tmp_path), record=False, params={'window': WINDOW, 'timeout': 3.0})
    proc = team.start_node('follower_2', 'follower', {'agent_id': 2})
    rogue = Rogue(team.domain, sc)
    zeros = [0.0] * sc.dof
    try:
        deadline = time.monotonic() + 120
        while rogue.progress() < 0 or any(
            p.get_subscription_count() < 1 for p in rogue.pubs.values()
        ):
            assert time.monotonic() < deadline and proc.poll() is None, team.log('follower_2')[
                -3000:
            ]
            rogue.executor.spin_once(timeout_sec=0.05)
        for k in range(60):  # the leader is good up to step 59, follower 1 up to step 49
            rogue.pubs['leader'].publish(
                rogue.msg(stamp_ns(k, sc.simulation.dt), 'leader', yd[k], yd_rate[k])
            )
            if k < 50:
                rogue.pubs['f1'].publish(
                    rogue.msg(stamp_ns(k, sc.simulation.dt), 'follower_1', zeros, zeros)
                )
        n = 0
        while (
            proc.poll() is None
        ):  # then only bad stamps, every 50 ms, until the follower gives up
            assert time.monotonic() < deadline, team.log('follower_2')[-3000:]
            ns = stamp_ns(50, sc.simulation.dt) + (MS // 2 if n % 2 else 10_000 * MS)
            rogue.pubs['f1'].publish(rogue.msg(ns, 'follower_1', zeros, zeros))
            n += 1
            rogue.executor.spin_once(timeout_sec=0.05)
    finally:
        _stop(proc, rogue)
    log = team.log('follower_2')
    assert proc.returncode == 1, log[-3000:]
    assert n >= 20  # bad messages kept coming for more than the 3 s timeout
    err = [ln for ln in log.splitlines() if 'error:' in ln]
    assert len(err) == 1 and 'no input for step 50 from follower_1' in err[0], log[-3000:]
    assert 'messages rejected' in err[0] and 'stale_stamp' in err[0] and 'future_stamp' in err[0]
    assert 'Traceback' not in log


def _stop(proc, rogue) -> None:
    """Kill the follower process if it still runs and reap it; close the rogue."""
    if proc.poll() is None:
        proc.kill()
    proc.wait()
    rogue.close()


def _nan_neighbour(tmp, mode: str, stale_after: float):
    """
    Run follower 2 alone against a follower 1 whose every message is NaN.

    With good stamps and frame_id, and a good leader, in ``mode``; returns (exit code, log, the
    diagnostics received, when follower 1's messages were published, in seconds after start_at).
    """
    from multiagent_ptc.core import scenario as scenario_mod
    from multiagent_ptc.core.stamps import stamp_ns

    realtime = mode == 'realtime'
    steps = STEPS_RT if realtime else STEPS
    path = _scenario(tmp, DT_RT if realtime else None, steps)
    sc = scenario_mod.load(path)
    dt = sc.simulation.dt
    yd, yd_rate = sc.leader.sample([k * dt for k in range(steps + 1)])
    params = {'window': WINDOW, 'timeout': 30.0, 'stale_after': stale_after}
    start_at = time.time()
    if realtime:  # started by this test's start barrier (Rogue.start), as the leader would
        params.update(stamp_horizon=HORIZON_RT, **NOT_TIMED)
    team = Team(path, str(tmp), mode=mode, record=False, params=params)
    proc = team.start_node('follower_2', 'follower', {'agent_id': 2})
    rogue = Rogue(team.domain, sc)
    nan = [math.nan] * sc.dof
    sent = []
    try:
        deadline = time.monotonic() + 120
        while (not realtime and rogue.progress() < 0) or any(
            p.get_subscription_count() < 1 for p in rogue.pubs.values()
        ):
            assert time.monotonic() < deadline and proc.poll() is None, team.log('follower_2')[
                -3000:
            ]
            rogue.executor.spin_once(timeout_sec=0.05)
        if realtime:

            def spin(timeout):
                assert proc.poll() is None, team.log('follower_2')[-3000:]
                rogue.executor.spin_once(timeout_sec=timeout)

            start_at = rogue.start(spin, deadline, lambda: team.log('follower_2'))
        # this process's stand-ins step as the nodes' control loops do (realtime_priority)
        with loop_priority(rogue, realtime):
            for k in range(steps + 1):
                if proc.poll() is not None:
                    break
                if realtime:
                    while (wait := start_at + k * dt - time.time()) > 0:
                        rogue.executor.spin_once(timeout_sec=min(wait, 0.05))
                else:
                    while rogue.progress() < k - WINDOW and proc.poll() is None:
                        assert time.monotonic() < deadline, team.log('follower_2')[-3000:]
                        rogue.executor.spin_once(timeout_sec=0.05)
                ns = stamp_ns(k, dt)
                rogue.pubs['leader'].publish(rogue.msg(ns, 'leader', yd[k], yd_rate[k]))
                rogue.pubs['f1'].publish(rogue.msg(ns, 'follower_1', nan, nan))
                sent.append(time.time() - start_at)
                rogue.executor.spin_once(timeout_sec=0)
        while proc.poll() is None:
            assert time.monotonic() < deadline, team.log('follower_2')[-3000:]
            rogue.executor.spin_once(timeout_sec=0.05)
    finally:
        _stop(proc, rogue)
    return proc.returncode, team.log('follower_2'), rogue.diags, sent


def test_lockstep_a_neighbour_that_sends_only_nan_stops_the_run_after_stale_after(tmp_path):
    """
    Content rejections are held, but not for ever.

    After stale_after seconds of steps without a good message from follower 1 the follower stops
    with one line naming it and the rejections.
    """
    code, log, *_ = _nan_neighbour(tmp_path, 'lockstep', 0.1)
    assert code == 1, log[-3000:]
    err = [ln for ln in log.splitlines() if 'error:' in ln]
    assert len(err) == 1, log[-3000:]
    assert (
        'step 100: no good input from follower_1 for 101 steps (more than stale_after = 0.1 s)'
        in err[0]
    ), err
    assert 'messages rejected (non_finite' in err[0]
    assert 'Traceback' not in log


@pytest.mark.realtime
def test_realtime_a_neighbour_that_sends_only_nan_is_reported_stale(tmp_path):
    """
    Realtime goes on (it holds a silent input too), and reports follower 1 stale.

    With its rejections: its rejected messages are no new samples.
    """
    code, log, diags, sent = _nan_neighbour(tmp_path, 'realtime', 0.1)
    assert code == 0, log[-3000:]
    # follower 1 only: on a loaded machine the leader can be late by stale_after too
    stale = [ln for ln in log.splitlines() if ' follower_1 is stale ' in ln]
    assert len(stale) == 1 and 'follower_1 is stale (no new good sample for 0.1 s;' in stale[0], (
        log[-3000:]
    )
    assert 'messages rejected (non_finite' in stale[0]
    final = _values([d for d in diags if _values(d).get('step') == str(STEPS_RT)][-1])
    assert 'follower_1' in final['stale_inputs'].split(','), final
    # Every message of follower 1 that reached the follower by its last step is counted as a
    # non_finite rejection. On a loaded machine this test's own publisher runs late, so the bound
    # is the messages published at least DELIVERY before the follower's last step (by the clock
    # both pace on), not all of them.
    due = sum(t <= STEPS_RT * DT_RT - DELIVERY for t in sent)
    assert 0.9 * due <= int(final['rejected_non_finite']) <= len(sent), (final, due, len(sent))
    assert ' follower_1 is back after ' not in log
