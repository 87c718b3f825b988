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
A follower killed with SIGKILL mid-run and started again.

What the team does, measured from the bag.

The paper team as real processes (leader, 3 followers, recorder) with checkpoints (follower
parameters checkpoint_dir, resume:=true); follower_1, upstream of the other two, is killed with
SIGKILL and started again ``--down`` seconds later with the same command line.

lockstep (the paper scenario, dt 1 ms): the stall (longest gap between two of follower_2's states
in the recorder's receive times), the time from the restart to follower_1's first state, the steps
it recomputed (kill step - checkpoint step, from its duplicates in the bag), and whether the run
still equals the in-process simulation (to 1e-9).

realtime (dt 4 ms, torque limit 300, as the tests run it): the time follower_1's neighbours went
without its samples (their own "back after" log line), the simulated time at which it resumed, the
peak tracking error after that, the recovery time (from the resume until every follower's error is
within metrics.nu and stays there), the median error of the last second, and the exit codes. Two
leaders: the paper's y_d = sin(pi t / 2) and a slow one (0.5 sin(0.1 t)): the restarted arm stood
still while its process was down, so it rejoins with an error of the size the leader moved
meanwhile.

Usage: python benchmarks/restart.py [--repeat 3] [--down 1.0] [--modes lockstep,realtime]
Prints a table, writes benchmarks/results/restart.json.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

from _common import write_result  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402


def scenario_file(work: str, horizon: float, **sections) -> str:
    with open(os.path.join(REPO, 'config', 'paper.yaml'), encoding='utf-8') as f:
        data = yaml.safe_load(f)
    data['simulation']['horizon'] = horizon
    for sec, values in sections.items():
        data[sec].update(values)
    path = os.path.join(work, 'scenario.yaml')
    with open(path, 'w', encoding='utf-8') as f:
        yaml.safe_dump(data, f)
    return path


def receive_times(bag: str, topic: str) -> np.ndarray:
    from multiagent_ptc.bag import read_bag

    return (
        np.array(sorted(t for name, _, t, _ in read_bag(bag) if name == topic), dtype=float) * 1e-9
    )


def run_lockstep(down: float) -> dict:
    from multiagent_ptc.team import Team
    from multiagent_ptc.team.checks import assert_equals_simulation

    work = tempfile.mkdtemp(prefix='restart_lockstep_')
    os.mkdir(os.path.join(work, 'ckpt'))
    team = Team(
        scenario_file(work, 8.0),
        work,
        params={'timeout': 60.0, 'checkpoint_dir': os.path.join(work, 'ckpt'), 'resume': 'true'},
    )
    team.start_stepping(sim_time=1.0)
    team.procs['follower_1'].kill()
    team.procs['follower_1'].wait()
    time.sleep(down)
    t_restart = time.time()
    team.start_node('follower_1_restarted', 'follower', {'agent_id': 1})
    codes = team.wait(timeout=300)
    ok = all(c == 0 for n, c in codes.items() if n != 'follower_1')
    out = {'mode': 'lockstep', 'leader': 'paper', 'exit_0': ok}
    if not ok:
        return out
    t2 = receive_times(team.bag, '/follower_2/joint_states')
    t1 = receive_times(team.bag, '/follower_1/joint_states')
    log = team.log('follower_1_restarted')
    resumed = int(re.search(r'resumed from \S+: step (\d+)', log).group(1))
    out['stall_s'] = float(np.diff(t2).max())
    out['restart_to_first_state_s'] = float(t1[t1 > t_restart].min() - t_restart)
    out['recomputed_steps'] = int(len(t1) - (team.sc.steps + 1))  # states sent twice
    out['resumed_step'] = resumed
    try:
        assert_equals_simulation(team)
        out['equals_simulation'] = True
    except AssertionError:
        out['equals_simulation'] = False
    return out


def run_realtime(down: float, leader: str) -> dict:
    from multiagent_ptc.recorded_run import load_run
    from multiagent_ptc.team import Team

    work = tempfile.mkdtemp(prefix='restart_realtime_')
    os.mkdir(os.path.join(work, 'ckpt'))
    sections = {'simulation': {'dt': 0.004, 'torque_limit': 300.0}}
    if leader == 'slow':
        sections['leader'] = {'amplitude': [0.5, 0.5], 'frequency': [0.1, 0.1]}
    team = Team(
        scenario_file(work, 14.0, **sections),
        work,
        mode='realtime',
        params={
            'checkpoint_dir': os.path.join(work, 'ckpt'),
            'resume': 'true',
            'stale_after': 0.3,
        },
    )
    team.start_stepping(sim_time=3.0)  # the leader's start barrier, then 3 s into the run
    team.procs['follower_1'].kill()
    time.sleep(down)
    team.start_node('follower_1_restarted', 'follower', {'agent_id': 1})
    codes = team.wait(timeout=300)
    out = {
        'mode': 'realtime',
        'leader': leader,
        'exit_0': all(c == 0 for n, c in codes.items() if n != 'follower_1'),
    }
    failed = [n for n, c in codes.items() if c and n != 'follower_1']
    if failed:
        out['failed'] = ', '.join(
            f'{n}: ' + team.log(n).strip().splitlines()[-1][-120:] for n in failed
        )
        return out
    backs = [
        float(m)
        for i in (2, 3)
        for m in re.findall(r'follower_1 is back after ([0-9.]+) s', team.log(f'follower_{i}'))
    ]
    run = load_run(team.bag)
    sc = team.sc
    resumed = int(run.diagnostics[0]['resumed_from'])
    err = np.linalg.norm(run.q - run.yd[:, None, :], axis=-1)  # (K+1, N)
    after = np.arange(len(run.times)) >= resumed
    e_after = np.nan_to_num(err[after], nan=np.inf).max(axis=1)
    outside = np.flatnonzero(e_after > sc.metrics.nu)
    out['without_samples_s'] = max(backs) if backs else None
    out['resumed_at_s'] = resumed * sc.simulation.dt
    out['peak_error_after_rad'] = float(np.nanmax(err[after]))
    out['recovery_s'] = (
        None
        if len(outside) and outside[-1] == len(e_after) - 1
        else float((outside[-1] + 1) * sc.simulation.dt if len(outside) else 0.0)
    )
    last = run.times >= run.times[-1] - 1.0
    out['last_second_median_rad'] = [float(x) for x in np.nanmedian(err[last], axis=0)]
    return out


def fmt(v) -> str:
    if v is None:
        return '-'
    if isinstance(v, bool):
        return 'yes' if v else 'no'
    if isinstance(v, float):
        return f'{v:.3f}'
    if isinstance(v, list):
        return '/'.join(f'{x:.3f}' for x in v)
    return str(v)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    ap.add_argument('--repeat', type=int, default=3)
    ap.add_argument(
        '--down', type=float, default=1.0, help='seconds between the kill and the restart'
    )
    ap.add_argument('--modes', default='lockstep,realtime')
    args = ap.parse_args()
    cases = []
    if 'lockstep' in args.modes:
        cases.append(('lockstep', 'paper'))
    if 'realtime' in args.modes:
        cases += [('realtime', 'slow'), ('realtime', 'paper')]
    rows = []
    for mode, leader in cases:
        for r in range(args.repeat):
            print(
                f'restart: {mode}, {leader} leader, run {r + 1}/{args.repeat} ...',
                file=sys.stderr,
                flush=True,
            )
            rows.append(
                run_lockstep(args.down) if mode == 'lockstep' else run_realtime(args.down, leader)
            )
            print(
                '  ' + ', '.join(f'{k} {fmt(v)}' for k, v in rows[-1].items()),
                file=sys.stderr,
                flush=True,
            )
    lock = [r for r in rows if r['mode'] == 'lockstep']
    if lock:
        print(
            '\nlockstep (paper team, dt 1 ms, follower_1 down for %.1f s + its start-up)'
            % args.down
        )
        cols = [
            'exit_0',
            'equals_simulation',
            'stall_s',
            'restart_to_first_state_s',
            'recomputed_steps',
            'resumed_step',
        ]
        print('  '.join(f'{c:>24}' for c in cols))
        for r in lock:
            print('  '.join(f'{fmt(r.get(c)):>24}' for c in cols))
    rt = [r for r in rows if r['mode'] == 'realtime']
    if rt:
        print(
            '\nrealtime (dt 4 ms, torque limit 300; follower_1 killed at t = 3 s, restarted %.1f '
            's later)' % args.down
        )
        cols = [
            'leader',
            'exit_0',
            'without_samples_s',
            'resumed_at_s',
            'peak_error_after_rad',
            'recovery_s',
            'last_second_median_rad',
        ]
        print('  '.join(f'{c:>22}' for c in cols))
        for r in rt:
            print(
                '  '.join(f'{fmt(r.get(c)):>22}' for c in cols)
                + (f'  ({r["failed"]})' if 'failed' in r else '')
            )
    summary = {}
    for mode, leader in cases:
        sel = [r for r in rows if r['mode'] == mode and r['leader'] == leader]
        key = f'{mode}_{leader}'
        summary[key] = {'runs': len(sel), 'exit_0': sum(bool(r['exit_0']) for r in sel)}
        for c in ('stall_s', 'recovery_s', 'without_samples_s'):
            vals = [r[c] for r in sel if r.get(c) is not None]
            if vals:
                summary[key][c + '_median'] = statistics.median(vals)
    path = write_result('restart', {'down_s': args.down, 'runs': rows, 'summary': summary})
    print(f'\nwrote {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
