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
Lossy links: 20 % of the messages lost on every link.

* realtime, loss injected in the followers' receive path (``drop_rate``): the team still tracks
  within 2x the nominal steady-state error;
* lockstep with reliable QoS, 20 % of all UDP packets dropped by nftables in a network namespace of
  our own (multiagent_ptc/team/lossy_net.py): DDS repairs every loss, the bag holds every message
  and the run equals the in-process simulation bit for bit.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

from conftest import child_env, NOT_TIMED, PAPER, REPO
from launching import Team
from multiagent_ptc.core.errors import ConfigError
from multiagent_ptc.core.loss import check_drop_parameters, Dropper
from multiagent_ptc.core.simulator import simulate
import numpy as np
import pytest
import yaml

PROFILE = os.path.join(REPO, 'config', 'fastdds_fast_recovery.xml')


def _scenario(tmp_path, **simulation) -> str:
    with open(PAPER, encoding='utf-8') as f:
        data = yaml.safe_load(f)
    data['simulation'].update(simulation)
    path = tmp_path / 'scenario.yaml'
    path.write_text(yaml.safe_dump(data))
    return str(path)


# -- the dropper (pure)


def test_dropper_drops_the_given_share_reproducibly_per_seed_and_link():
    n = 20000
    d1, d2 = Dropper(0.2, 7, 'follower_2<-follower_1'), Dropper(0.2, 7, 'follower_2<-follower_1')
    s1 = [d1.drop() for _ in range(n)]
    assert s1 == [d2.drop() for _ in range(n)]  # same seed and link: the same pattern
    assert d1.seen == n and d1.dropped == sum(s1)
    assert abs(d1.dropped / n - 0.2) < 0.015  # binomial sd 0.0028
    other_link = Dropper(0.2, 7, 'follower_2<-leader')
    other_seed = Dropper(0.2, 8, 'follower_2<-follower_1')
    assert [other_link.drop() for _ in range(n)] != s1
    assert [other_seed.drop() for _ in range(n)] != s1
    # independent draws: a drop does not make the next one likelier (no bursts by construction)
    pairs = sum(1 for x, y in zip(s1, s1[1:]) if x and y) / (n - 1)
    assert abs(pairs - 0.04) < 0.01


def test_dropper_with_rate_0_never_drops():
    d = Dropper(0.0, 3, 'x')
    assert not any(d.drop() for _ in range(1000)) and d.seen == 1000 and d.dropped == 0


@pytest.mark.parametrize(
    'rate,seed,field',
    [
        (1.0, 0, 'drop_rate'),
        (-0.1, 0, 'drop_rate'),
        (float('nan'), 0, 'drop_rate'),
        ('0.2', 0, 'drop_rate'),
        (True, 0, 'drop_rate'),
        (0.2, -1, 'drop_seed'),
        (0.2, 1.5, 'drop_seed'),
    ],
)
def test_bad_drop_parameters_are_one_line_errors(rate, seed, field):
    with pytest.raises(ConfigError) as exc:
        check_drop_parameters(rate, seed)
    assert exc.value.field == field and '\n' not in str(exc.value)


@pytest.mark.slow
@pytest.mark.parametrize(
    'params,needle',
    [
        ({'mode': 'realtime', 'drop_rate': 1.5}, 'drop_rate: must be'),
        ({'mode': 'realtime', 'drop_rate': 0.2, 'drop_seed': -3}, 'drop_seed'),
        ({'drop_rate': 0.2}, 'realtime mode only'),
    ],
)
def test_follower_with_a_bad_drop_parameter_fails_at_once_with_one_line(params, needle):
    args = [
        sys.executable,
        '-m',
        'multiagent_ptc.nodes.follower',
        '--ros-args',
        '-p',
        f'scenario:={PAPER}',
        '-p',
        'agent_id:=1',
    ]
    for k, v in params.items():
        args += ['-p', f'{k}:={v}']
    res = subprocess.run(
        args,
        cwd=REPO,
        env=child_env(ROS_DOMAIN_ID=231),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 2, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0] and 'Traceback' not in res.stderr, res.stderr


# -- realtime: loss injected in the receive path

RT_SIM = {
    'dt': 0.004,
    'torque_limit': 300.0,
}  # as test_launch's realtime test: 1 kHz overruns this 2-core box
RT_HORIZON = 3.0
SS_FROM = 1.0  # steady state: t >= 1 s, the last two thirds of the run (well after T_rho = 0.2 s)


def _ss_error(q, yd, times, t0):
    """
    Per agent.

    The median over t >= t0 of the tracking error ||q_i - y_d|| (at least 95 % of the samples must
    be there; the recorder hears every message of a run).
    """
    err = np.linalg.norm(q - yd[:, None, :], axis=-1)[times >= t0]
    assert np.isfinite(err).mean() > 0.95
    return np.nanmedian(err, axis=0)


def _realtime_run(tmp_path, path, params):
    from multiagent_ptc.recorded_run import load_run

    tmp_path.mkdir(parents=True, exist_ok=True)
    team = Team(
        path,
        str(tmp_path),
        mode='realtime',
        params={**params, **NOT_TIMED},
    )
    team.start()
    codes = team.wait(timeout=150)
    assert all(c == 0 for c in codes.values()), team.failures(codes)
    return team, load_run(team.bag)


@pytest.mark.realtime
@pytest.mark.slow
def test_realtime_team_with_20_percent_loss_on_every_link_tracks_within_2x_nominal(tmp_path):
    """
    Nominal: a lossless realtime run of the same scenario, measured here just before.

    Both runs are realtime on a loaded 2-core machine, where overrun bursts perturb the loop for a
    while (the RMS error of lossless runs varied 3x between runs here), so the steady-state error
    is the median over the last two thirds of the run, per agent: a burst moves it little (lossless
    medians varied by ~40 %). Measured here, against a lossless run just before: 20 % loss 0.8-1.5x
    (10 pairs); 50 % loss 1.6x, 80 % loss 2.2-3.2x, which this test would reject, as it would a
    team that diverges or lags.
    """
    path = _scenario(tmp_path, horizon=RT_HORIZON, **RT_SIM)
    _, nominal = _realtime_run(tmp_path / 'lossless', path, {})
    team, lossy = _realtime_run(tmp_path / 'lossy', path, {'drop_rate': 0.2, 'drop_seed': 5})
    sc = team.sc
    sim = simulate(sc)
    e_sim = _ss_error(sim.q, sim.yd, np.arange(sc.steps + 1) * sc.simulation.dt, SS_FROM)
    e_nominal = _ss_error(nominal.q, nominal.yd, nominal.times, SS_FROM)
    e_lossy = _ss_error(lossy.q, lossy.yd, lossy.times, SS_FROM)
    diag = {
        i + 1: {k: d.get(k) for k in ('dropped_inputs', 'late_inputs', 'overruns')}
        for i, d in enumerate(lossy.diagnostics)
    }
    report = (
        f'median error for t >= {SS_FROM:g} s: simulation {np.round(e_sim, 4)}, lossless '
        f'{np.round(e_nominal, 4)}, 20 % loss {np.round(e_lossy, 4)}; lossy run diagnostics {diag}'
    )
    print(report)
    # the loss really happened, on every link: each follower dropped ~20 % of what it received
    for i in range(sc.agents):
        links = len(sc.graph.in_neighbours[i]) + (1 if sc.graph.pinning[i] > 0 else 0)
        received = links * (sc.steps + 1)
        assert 0.15 * received < int(diag[i + 1]['dropped_inputs']) < 0.25 * received, report
    assert np.all(e_lossy <= 2 * e_nominal), report


# -- lockstep: packets dropped on the wire, reliable QoS repairs them


def _read_rosbags(bag):
    from pathlib import Path

    from rosbags.highlevel import AnyReader

    out = {}
    with AnyReader([Path(bag)]) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return out


LOCKSTEP_HORIZON = 1.0  # 1000 steps at dt = 1 ms


@pytest.mark.slow
def test_lockstep_with_20_percent_packet_loss_loses_nothing(tmp_path):
    from multiagent_ptc.recorded_run import load_run
    from multiagent_ptc.team import lossy_net

    why = lossy_net.unavailable()
    if why:
        pytest.skip(f'lossy links need a network namespace with nftables: {why}')
    path = _scenario(tmp_path, horizon=LOCKSTEP_HORIZON)
    with lossy_net.LossyNamespace(20) as ns:
        team = lossy_net.NamespacedTeam(
            path, str(tmp_path), ns=ns, profile=PROFILE, params={'timeout': 30.0}
        )
        t0 = time.monotonic()
        team.start()
        codes = team.wait(timeout=240)
        wall = time.monotonic() - t0
        counters = ns.counters()
    print(
        f'lockstep under 20 % UDP loss: {wall:.1f} s wall for {LOCKSTEP_HORIZON:g} s simulated; '
        f'{counters}'
    )
    assert all(c == 0 for c in codes.values()), team.failures(codes)
    sc = team.sc
    K = sc.steps
    # the loss was real and on the data path: UDP carried at least every state and reference sample
    # (shared memory is off in the namespace), and about a fifth of all packets was dropped
    samples = (sc.agents + 2) * (K + 1)
    assert counters['udp_packets'] > samples
    assert 0.15 < counters['dropped'] / counters['udp_packets'] < 0.25, counters
    # reliable QoS lost nothing: every sample of every topic is in the bag (read with rosbags) ...
    run = load_run(team.bag)
    assert run.complete
    bag = _read_rosbags(team.bag)
    assert len(bag['/leader/reference']) == K + 1 and len(bag['/clock']) == K + 1
    for i in range(1, sc.agents + 1):
        assert len(bag[f'/follower_{i}/joint_states']) == K + 1
        final = {kv.key: kv.value for kv in bag[f'/follower_{i}/diagnostics'][-1].status[0].values}
        assert int(final['step']) == K and final['dropped_inputs'] == '0'
        assert len(bag[f'/follower_{i}/tau']) == int(final['events'])
    # ... and the run is the in-process simulation, bit for bit
    ref = simulate(sc)
    for name in ('q', 'dq', 'yd', 'events', 'tau', 'applied'):
        assert np.array_equal(
            getattr(run, name), getattr(ref, name), equal_nan=name != 'events'
        ), name
