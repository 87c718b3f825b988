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
Follower node: one arm (Pinocchio) and its controller, stepped by the core's AgentBatch.

  ros2 run multiagent_ptc follower --ros-args -p scenario:=paper.yaml -p agent_id:=2

Subscribes only to its in-neighbours' joint states (a_ij > 0) and, if b_i > 0, to the leader; every
received message goes through its inbox (:class:`multiagent_ptc.core.inbox.Inbox`: injected loss,
outages, input checks, the input of step k and the counters). Publishes its own joint states every
step, tau_i only at trigger instants, diagnostics every ``diagnostics_period``; keeps crash-restart
checkpoints (``checkpoint_dir``, ``resume``). The parameters, the two time modes, crash and
restart, outages, lossy links and bad input are described in docs/nodes.md.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from .common import (
    control_loop_priority,
    declare,
    declare_run_parameters,
    declare_seconds,
    DIAGNOSTICS_PERIOD,
    diagnostics_topic,
    LateRun,
    LEADER_TOPIC,
    LIVELINESS_LEASE,
    NodeFailure,
    ns_of,
    peek_int_parameter,
    ProcessNode,
    qos_profile,
    resolve_scenario,
    set_stamp,
    START_TOPIC,
    state_topic,
    StateCdr,
    tau_topic,
    wait_limit,
)
from ..core import checkpoint
from ..core.modes import LOCKSTEP, REALTIME
from ..core.outage import LEADER
from ..core.pacing import lateness, pace_realtime
from ..core.stamps import NS_PER_S, stamp_ns
from ..core.timekeeping import MISSED_BOUND, Timekeeping


class Follower(ProcessNode):
    """The rclpy side of one follower; every control computation is ``AgentBatch.step``."""

    process_name = 'follower'

    def __init__(self, stop, node=None, executor=None):
        """
        ``node``, ``executor``.

        A node made by a host for this follower and the host's executor (several followers in one
        process, nodes/host.py); by default its own.
        """
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState

        from ..core import scenario as scenario_mod
        from ..core.agent import AgentBatch
        from ..core.errors import ConfigError
        from ..core.inbox import Inbox
        from ..core.loss import check_drop_parameters
        from ..core.runahead import RunAhead

        ident = peek_int_parameter(sys.argv, 'agent_id') if node is None else None
        super().__init__(
            stop, f'follower_{ident}' if ident and ident > 0 else 'follower', node, executor
        )
        node = self.node
        path = declare_run_parameters(self, 'seconds to wait for a neighbour before failing')
        agent_id = declare(node, 'agent_id', 0, "this follower's number, 1..N")
        diag_period = declare_seconds(
            node, 'diagnostics_period', DIAGNOSTICS_PERIOD, 'simulated seconds between diagnostics'
        )
        horizon = declare_seconds(
            node,
            'stamp_horizon',
            5.0,
            "realtime: seconds an input's stamp may be behind or ahead of this follower's clock",
        )
        drop_rate = declare(
            node,
            'drop_rate',
            0.0,
            'fault injection (realtime): share of received neighbour and '
            'leader messages to drop, in [0, 1)',
        )
        drop_seed = declare(
            node, 'drop_seed', 0, 'fault injection: seed of the drops (an integer >= 0)'
        )
        check_drop_parameters(drop_rate, drop_seed)
        stale_after = declare_seconds(
            node,
            'stale_after',
            0.5,
            'simulated seconds without a new good sample '
            'before an input is stale: reported (realtime) or the run stops (lockstep)',
        )
        ckpt_dir = declare(
            node, 'checkpoint_dir', '', 'directory of the crash-restart checkpoints (empty: none)'
        )
        ckpt_every = declare(node, 'checkpoint_every', 1, 'steps between checkpoints (1..window)')
        resume = declare(
            node, 'resume', False, "start from this follower's checkpoint if there is one"
        )
        missed_bound = declare(
            node,
            'missed_steps_bound',
            MISSED_BOUND,
            'realtime: the share of its steps a follower may miss (skipped or more than a period '
            'late) and still keep time; past it the run exits 4',
        )
        if not 0.0 <= missed_bound <= 1.0:
            raise ConfigError('missed_steps_bound', 'must be a share in 0..1', missed_bound)
        if drop_rate > 0 and self.mode != REALTIME:
            raise ConfigError(
                'drop_rate',
                'is for realtime mode only (lockstep waits for every message; drop '
                'packets in a network namespace instead)',
                drop_rate,
            )
        self.scenario = sc = scenario_mod.load(resolve_scenario(path))
        if not isinstance(agent_id, int) or not 1 <= agent_id <= sc.agents:
            raise ConfigError(
                'agent_id',
                f"must be an integer in 1..{sc.agents} (the scenario's followers)",
                agent_id,
            )
        checkpoint.Checkpointer.check_every(ckpt_every, self.window)
        if resume and not ckpt_dir:
            raise ConfigError(
                'resume', 'needs checkpoint_dir (where the checkpoint to resume from is)', resume
            )
        self.number = agent_id  # 1-based, as in names and topics
        self.index = agent_id - 1  # 0-based, as in the scenario's arrays
        self.runahead = ahead = RunAhead(self.window, sc.agents)
        self.batch = AgentBatch(sc, [self.index])
        # the compiled control law is loaded now, not at the first (timed) step
        self.batch.warm_up()
        self.ckpt = (
            checkpoint.Checkpointer(
                ckpt_dir,
                agent_id,
                resolve_scenario(path),
                self.batch,
                ckpt_every,
                ahead.checkpoint_lag if self.mode == LOCKSTEP else 0,
                self.window,
            )
            if ckpt_dir
            else None
        )
        self.start_step = 0  # the first step this process computes (> 0 when resumed)
        self.effort0 = np.zeros(self.batch.dof)  # the effort of the first state it publishes
        self.resumed = None  # the step restored from a checkpoint
        self.events, self.last_event_step, self.last_gap = 0, None, 0.0
        self.ckpt_start = None  # realtime: the team's start (epoch seconds) from the checkpoint
        if resume:
            self._resume()
        self.dt, self.K = sc.simulation.dt, sc.steps
        self.diag_every = max(1, int(round(diag_period / sc.simulation.dt)))
        self.joint_names = list(sc.joint_names)
        self.JointState, self.DiagnosticArray = JointState, DiagnosticArray
        senders = list(sc.graph.in_neighbours[self.index]) + (
            [LEADER] if sc.graph.pinning[self.index] > 0 else []
        )
        # resolved against this node's namespace (the names the inbox logs)
        topics = {
            s: node.resolve_topic_name(LEADER_TOPIC if s == LEADER else state_topic(s + 1))
            for s in senders
        }
        self.inbox = Inbox(
            self.batch,
            self.mode,
            self.window,
            horizon=horizon,
            stale_after=stale_after,
            start_step=self.start_step,
            drop_rate=drop_rate,
            drop_seed=drop_seed,
            log=node.get_logger(),
            topics=topics,
        )
        if drop_rate > 0:
            node.get_logger().warning(
                f'fault injection: dropping {100 * drop_rate:g} % of the received neighbour and '
                f'leader messages (drop_rate {drop_rate:g}, drop_seed {drop_seed}; '
                'diagnostics dropped_inputs)'
            )
        self._refused_seen = 0  # trigger refusals (non-finite tau) already reported
        self.now = self.start_step  # lockstep: the step being waited for / computed
        self.rt_start = (
            self.ckpt_start
            if self.ckpt_start is not None
            else (self.start_at if self.mode == REALTIME and self.start_at > 0 else None)
        )
        qos = qos_profile(ahead.topic_depth)
        # inputs are taken as CDR: one of the sender's layout is read in place (StateCdr.read)
        self.subs = [
            node.create_subscription(JointState, topics[s], self._on_input(s), qos, raw=True)
            for s in senders
        ]
        # the state offers a liveliness lease: the leader tells a dead follower from a blocked one
        # by it
        self.state_pub = node.create_publisher(
            JointState, state_topic(self.number), qos_profile(ahead.topic_depth, LIVELINESS_LEASE)
        )
        from .common import (
            IdentityCheck,  # a second follower_<i> of the domain and namespace refuses to start
        )

        self.identity = IdentityCheck(
            node, self.state_pub, f'follower_{self.number}', LIVELINESS_LEASE
        )
        # the state goes out as CDR written in place (StateCdr), the same message as _joint_state's
        zeros = np.zeros(self.batch.dof)
        self.state_cdr = StateCdr(self._joint_state(0, zeros, zeros, zeros))
        self.tau_pub = node.create_publisher(JointState, tau_topic(self.number), qos)
        self.diag_pub = node.create_publisher(DiagnosticArray, diagnostics_topic(self.number), qos)
        out = len(sc.graph.out_neighbours(self.index))
        # realtime without start_at: the leader's start barrier hears every follower's state, and
        # a follower that has no start of its own (a checkpoint's) waits for the leader's start
        barrier = self.mode == REALTIME and self.start_at <= 0
        self.start_sub, self.start_time = None, None
        if barrier and self.rt_start is None:
            from rosgraph_msgs.msg import Clock

            self.start_sub = node.create_subscription(
                Clock, START_TOPIC, self._on_start, qos_profile(1)
            )
        self.expect_state_subs = (
            out + (1 if self.mode == LOCKSTEP or barrier else 0) + (1 if self.record else 0)
        )
        self.expect_tau_subs = 1 if self.record else 0
        self.start_executor()
        self.timekeeping = Timekeeping(missed_bound)  # realtime: lateness, misses, input ages
        self._last_rx = time.monotonic()

    # -- crash and restart
    def _resume(self) -> None:
        log = self.node.get_logger()
        snap = self.ckpt.resume()
        if snap is None:
            log.info(f'resume: no checkpoint at {self.ckpt.path} yet; starting at step 0')
            return
        self.start_step = self.resumed = int(snap['step'])
        extra = snap['extra']
        self.events = int(extra.get('events', 0))
        self.last_event_step = extra.get('last_event_step')
        self.last_gap = float(extra.get('last_gap', 0.0))
        self.effort0 = np.array(extra.get('effort', self.effort0), dtype=float)
        if extra.get('start') is not None:
            self.ckpt_start = float(extra['start'])
        log.info(
            f'resumed from {self.ckpt.path}: step {self.start_step}, {self.events} events so far'
        )

    def save_checkpoint(self, step: int, effort) -> None:
        """
        Return a snapshot of step ``step`` with this node's bookkeeping.

        For core.checkpoint.Checkpointer.
        """
        self.ckpt.save(
            step,
            {
                'events': self.events,
                'last_event_step': self.last_event_step,
                'last_gap': self.last_gap,
                'effort': [float(e) for e in effort],
                'start': self.rt_start,
            },
        )

    # -- receiving
    def _step_now(self) -> int:
        """
        Return the step this follower is at.

        Lockstep, the one it waits for; realtime, its wall-clock step.
        """
        if self.mode == LOCKSTEP:
            return self.now
        if self.rt_start is None:
            return 0
        return max(0, int((time.time() - self.rt_start) / self.dt))

    def _on_input(self, sender: int):
        from rclpy.serialization import deserialize_message

        receive = self.inbox.receive
        # the layout of a good input from this sender: its frame, the joints, the sender's state
        # shape (the inputs check, core/inputs.py, still judges every message, whichever way read)
        check = self.inbox.links[sender].check
        zeros = np.zeros(len(check.names))
        good = self.JointState(name=check.names, position=zeros, velocity=zeros, effort=zeros)
        good.header.frame_id = check.sender
        layout = StateCdr(good)

        def cb(data: bytes):
            got = layout.read(data)
            if got is None:  # another layout: as a message, for the check to say what is wrong
                msg = deserialize_message(data, self.JointState)
                fields = (msg.header.frame_id, msg.name, msg.position, msg.velocity)
                got = (ns_of(msg.header.stamp), *fields)
            else:
                got = (got[0], layout.frame_id, layout.names, got[1], got[2])
            if receive(sender, *got, self._step_now()):
                self._last_rx = time.monotonic()

        return cb

    # -- publishing
    def _joint_state(self, k: int, q=None, v=None, effort=None):
        msg = self.JointState()
        set_stamp(msg.header.stamp, stamp_ns(k, self.dt))
        msg.header.frame_id = f'follower_{self.number}'
        msg.name = self.joint_names
        if q is not None:
            msg.position = q
            msg.velocity = v
        msg.effort = effort
        return msg

    def publish_state(self, k: int, effort) -> None:
        self.state_pub.publish(
            self.state_cdr.state(stamp_ns(k, self.dt), self.batch.q, self.batch.v, effort)
        )

    def publish_diagnostics(self, k: int) -> None:
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

        inbox = self.inbox
        msg = self.DiagnosticArray()
        set_stamp(msg.header.stamp, stamp_ns(k, self.dt))
        rejected, held, stale = inbox.rejected, inbox.total('held'), inbox.stale
        n_bad = sum(rejected.values())
        refused = self.batch.trigger.refused[0]
        level = DiagnosticStatus.WARN if n_bad or held or refused or stale else DiagnosticStatus.OK
        values = {
            'step': k,
            'theta_hat': repr(float(self.batch.theta[0])),
            'events': self.events,
            'last_inter_event_s': repr(self.last_gap),
            'late_inputs': inbox.total('late'),
            'mode': self.mode,
        }
        if self.mode == REALTIME:
            values.update(self.timekeeping.summary())
        values.update({f'rejected_{reason}': n for reason, n in rejected.items()})
        values.update(
            held_inputs=held,
            refused_tau=refused,
            dropped_inputs=inbox.total('dropped'),
            cut_inputs=inbox.total('cut'),
            stale_inputs=','.join(stale),
            stale_events=inbox.total('stale'),
            repeated_inputs=inbox.total('repeated'),
            history_skipped=inbox.total('history_skipped'),
            resumed_from=-1 if self.resumed is None else self.start_step,
        )
        st = DiagnosticStatus(
            level=level,
            name=f'follower_{self.number}',
            hardware_id=f'arm_{self.number}',
            message=f'step {k}/{self.K}' + (f', {n_bad} inputs rejected' if n_bad else ''),
        )
        st.values = [KeyValue(key=key, value=str(value)) for key, value in values.items()]
        msg.status = [st]
        self.diag_pub.publish(msg)

    def after_step(self, k: int, r) -> None:
        refused = self.batch.trigger.refused[0]
        if refused != self._refused_seen:
            if self._refused_seen == 0:
                self.node.get_logger().warning(
                    f'step {k}: the control law gave a non-finite tau; not sent, the last finite '
                    'tau is held (further refusals are only counted: diagnostics refused_tau)'
                )
            self._refused_seen = refused
        if r.events[0]:
            self.events += 1
            if self.last_event_step is not None:
                self.last_gap = (k - self.last_event_step) * self.dt
            self.last_event_step = k
            self.tau_pub.publish(self._joint_state(k, effort=r.tau[0]))
        bad = self.batch.check()
        if bad is not None:
            why = (
                f'follower_{self.number}: diverged at step {k + 1} (t = {(k + 1) * self.dt:.4f} '
                f's): {bad[1]}'
            )
            late = self.timekeeping.failure() if self.mode == REALTIME else None
            if late is not None:  # the arm coasted under a held tau: the cause is the clock
                raise NodeFailure(f'{why}; before that it {late}')
            raise NodeFailure(f'{why}; hint: {self.batch.divergence_hint(bad[1])}')
        self.publish_step(k, r.applied[0])

    def publish_step(self, k: int, applied) -> None:
        """After step k, computed or coasted: the checkpoint and diagnostics if due, the state."""
        if self.ckpt is not None and self.ckpt.due(k + 1):
            # before the state goes out: a restart never skips a step
            self.save_checkpoint(k + 1, applied)
        self.publish_state(k + 1, applied)
        if (k + 1) % self.diag_every == 0:
            self.publish_diagnostics(k + 1)

    # -- the two time modes, each as begin / ready / step so that a host can run several followers
    #    cooperatively in one process (nodes/host.py); run_lockstep and run_realtime run one
    def lockstep_begin(self) -> None:
        """
        Publish the first state (and the first checkpoint).

        ``self.now`` is the step to compute.
        """
        k0 = self.now = self.start_step
        self.inbox.begin(k0)
        if self.ckpt is not None and self.resumed is None:
            self.save_checkpoint(
                k0, self.effort0
            )  # a crash before the first step resumes from here
        self.publish_state(k0, self.effort0)
        self._last_rx = time.monotonic()

    def lockstep_ready(self) -> bool:
        """
        Tell whether every input of step ``self.now`` is here.

        Or known not to come: rejected or cut.
        """
        return self.inbox.ready(self.now)

    def lockstep_check_timeout(self) -> None:
        """
        Fail (NodeFailure naming who is missing) after ``timeout`` seconds without an input.

        Up to step ``RunAhead.startup_steps`` the team's start barrier may hold the inputs (the
        leader waits for every follower's first report, so for the slowest node's discovery and
        start-up wait); the first step's inputs come once every peer has ended its own start-up
        wait, whose identity check watches the graph for as long again as discovery took. Those
        waits are bounded by ``startup_timeout`` (if longer): beyond the first step not where the
        stamps heard are far ahead (a team already running).
        """
        first = self.now == self.start_step
        running = self.inbox.rejected.get('future_stamp')
        if first and running:
            # stamps far ahead of a new node: a team runs already, maybe its twin
            self.identity.recheck(self.executor, stamp_ns(self.now, self.dt))
        # the first step waits with the start-up bound, also where a team already runs: its twin's
        # writer, if there is one, is discovered at discovery's pace (seconds on a loaded machine),
        # and refused then (exit code 2), never for want of input; later steps of a node that
        # joined a running team take the plain timeout
        starting = first or (self.now <= self.runahead.startup_steps and not running)
        limit = wait_limit(self.timeout, self.startup_timeout, starting)
        if time.monotonic() - self._last_rx <= limit:
            return
        n_bad = sum(self.inbox.rejected.values())
        raise NodeFailure(
            f'follower_{self.number}: no input for step {self.now} from '
            f'{", ".join(self.inbox.missing(self.now))} within {limit:g} s (node gone?)'
            + (f'; {n_bad} messages rejected: {self._rejected_summary()}' if n_bad else '')
            + (f'; {self.identity.listed()}' if first and running else '')
        )

    def lockstep_step(self) -> None:
        """
        Compute step ``self.now`` from its inputs, publish, go to the next.

        lockstep_ready must be true.
        """
        k = self.now
        inputs = self.inbox.inputs(k)
        starved = self.inbox.starved()
        if starved is not None:
            raise NodeFailure(f'follower_{self.number}: step {k}: {starved}')
        self.after_step(k, self.batch.step(k, *inputs))
        self.now = k + 1
        self._last_rx = time.monotonic()

    def run_lockstep(self) -> None:
        self.lockstep_begin()
        while self.now < self.K:
            while not self.lockstep_ready():
                self.spin()
                self.lockstep_check_timeout()
            self.lockstep_step()

    def _on_start(self, msg) -> None:
        self.start_time = ns_of(msg.clock) / NS_PER_S

    def realtime_ready(self) -> None:
        """
        Report ready for the leader's start barrier: the first state, before the start is known.

        Only where this follower waits for the leader's start (:attr:`start_sub`).
        """
        if self.start_sub is not None:
            self.publish_state(self.start_step, self.effort0)

    def wait_for_start(self) -> None:
        """Wait (bounded by ``startup_timeout``) for the leader's start; it fixes ``rt_start``."""
        deadline = time.monotonic() + self.startup_timeout
        while self.start_time is None:
            if time.monotonic() > deadline:
                raise NodeFailure(
                    f'follower_{self.number}: no start from the leader ({START_TOPIC}) within '
                    f'{self.startup_timeout:g} s'
                )
            self.spin(0.02)
        self.rt_start = self.start_time

    def realtime_begin(self) -> float:
        """
        Fix the team's start time and this follower's first step (later when resumed.

        The wall clock went on meanwhile); publish the first state (where the start barrier has
        not had it). Returns the wall-clock start (epoch seconds).
        """
        start = self.rt_start if self.rt_start is not None else time.time()
        self.rt_start = start
        k0 = self.start_step
        if self.resumed is not None:  # the wall clock went on while this follower was down
            late = int((time.time() - start) / self.dt) + 1
            if late > k0:
                self.node.get_logger().info(
                    f"resuming at step {late} (checkpoint of step {k0}; the arm's state is "
                    "the checkpoint's)"
                )
                k0 = self.start_step = late
        elif self.ckpt is not None:
            self.save_checkpoint(k0, self.effort0)
        # an input is stale after stale_after seconds of this process's run, not before
        self.inbox.begin(k0)
        if self.start_sub is None:  # the barrier's first state went out already
            self.publish_state(k0, self.effort0)
        return start

    def realtime_coast(self, k: int, first: bool) -> None:
        """
        Step k's time has passed before it was computed: the arm moves on under the held tau.

        Counted (:class:`~multiagent_ptc.core.timekeeping.Timekeeping`: diagnostics
        ``skipped_steps``); the arm's state still goes out, as a real arm's does while its
        controller is late.
        """
        self.timekeeping.skip(first)
        self.publish_step(k, self.batch.coast(k)[0])

    def realtime_step(self, k: int) -> None:
        """Step k in its period (:func:`pace_realtime`), with the newest inputs of step <= k."""
        for _ in range(
            len(self.batch.neighbours[0]) + 2
        ):  # take what has just arrived, without blocking
            self.executor.spin_once(timeout_sec=0)
        self.inbox.watch(k)
        self.after_step(k, self.batch.step(k, *self.inbox.inputs(k)))
        # how long after its time step k's state and tau went out
        late = lateness(self.rt_start, k, self.dt, time.time())
        self.timekeeping.step(late, self.inbox.input_age)

    def run_realtime(self) -> None:
        """Step on the wall clock at dt from the start, with the newest inputs of step <= k."""
        if self.start_sub is not None:
            self.realtime_ready()
            self.wait_for_start()
        start = self.realtime_begin()
        k0, coast, step = self.start_step, self.realtime_coast, self.realtime_step
        with control_loop_priority(self.realtime_priority, self.node.get_logger()):
            pace_realtime(start, k0, self.K, self.dt, self.spin, coast, step)

    def prepare(self) -> None:
        """Wait until every subscription and publisher of this follower has matched its peers."""
        # the recorder's diagnostics subscription too: a follower that finished before the recorder
        # had matched it would take its diagnostics with it (seen under 20 % packet loss, where
        # discovery is slow)
        self.wait_matched(
            self.subs + ([self.start_sub] if self.start_sub is not None else []),
            [
                (self.state_pub, self.expect_state_subs),
                (self.tau_pub, self.expect_tau_subs),
                (self.diag_pub, self.expect_tau_subs),
            ],
            self.startup_timeout,
            self.identity,
        )

    def finish(self) -> None:
        """Send the last diagnostics, every message acknowledged, the summary line."""
        self.publish_diagnostics(self.K)
        self.wait_acked((self.state_pub, self.tau_pub, self.diag_pub))
        n_bad = sum(self.inbox.rejected.values())
        dropped = self.inbox.total('dropped')
        self.node.get_logger().info(
            f'done: {self.K} steps, {self.events} events'
            + (
                f'; {n_bad} inputs rejected ({self._rejected_summary()}), '
                f'{self.inbox.total("held")} held'
                if n_bad
                else ''
            )
            + (f'; {dropped} inputs dropped (drop_rate)' if dropped else '')
            + (f'; {self.timekeeping.line()}' if self.mode == REALTIME else '')
        )
        late = self.timekeeping.failure() if self.mode == REALTIME else None
        if late is not None:
            raise LateRun(f'follower_{self.number}: {late}')

    def run(self) -> None:
        self.prepare()
        (self.run_lockstep if self.mode == LOCKSTEP else self.run_realtime)()
        self.finish()

    def _rejected_summary(self) -> str:
        return ', '.join(f'{reason} {n}' for reason, n in self.inbox.rejected.items() if n)


main = Follower.main


if __name__ == '__main__':
    sys.exit(main())
