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
Distributed lockstep speed: the paper team as separate ROS 2 processes, with and without recording.

Runs scripts/launch_team.sh (leader, one process per follower, recorder) on config/paper.yaml and
reports simulated seconds per wall second over the stepping phase (from the recorder's receive
times), the whole wall time including start-up and discovery, the tau messages against the steps,
and the memory of each process. Target: the paper team at >= 2x real time including control and
recording, dt = 1 ms. Prints a table, writes benchmarks/results/lockstep_speed.json.

With ``--hosts H`` the three followers run in H follower_host processes (nodes/host.py) instead of
one process each; the result goes to benchmarks/results/lockstep_speed_hosts<H>.json.

Usage: python benchmarks/lockstep_speed.py [--repeat R] [--horizon SECONDS] [--hosts H]
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

from _common import team_env, write_result  # noqa: E402
from multiagent_ptc.core.metrics import format_table  # noqa: E402
from multiagent_ptc.team import fresh_domain  # noqa: E402
import yaml  # noqa: E402


def run_once(scenario: str, workdir: str, record: bool, domain: int, hosts: int = 0) -> dict:
    env = team_env(domain)
    name = f'bench_{domain}_{int(time.time() * 1000) % 100000}'
    args = [
        'bash',
        os.path.join(REPO, 'scripts', 'launch_team.sh'),
        scenario,
        '--name',
        name,
        '--bags',
        workdir,
        '--hosts',
        str(hosts),
    ]
    if not record:
        args.append('--no-record')
    t0 = time.perf_counter()
    res = subprocess.run(args, cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        raise RuntimeError(f'launch_team failed ({res.returncode}):\n{res.stderr[-2000:]}')
    out = {'record': record, 'wall_total_s': wall}
    m = re.search(r'nodes exited 0 in ([0-9.]+) s', res.stdout)
    out['team_s'] = float(m.group(1)) if m else None
    m = re.search(
        r'\(([0-9.]+)x real time over ([0-9.]+) s of wall time\); (\d+) messages; '
        r'tau messages (\d+) for (\d+)',
        res.stdout,
    )
    if m:
        out.update(
            speed=float(m.group(1)),
            stepping_s=float(m.group(2)),
            messages=int(m.group(3)),
            tau_messages=int(m.group(4)),
            agent_steps=int(m.group(5)),
        )
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('--repeat', type=int, default=3)
    ap.add_argument('--horizon', type=float, default=10.0)
    ap.add_argument(
        '--hosts',
        type=int,
        default=0,
        help='run the followers in H follower_host processes (0: one each)',
    )
    args = ap.parse_args()
    followers = (
        f'{args.hosts} follower_host process{"es" if args.hosts > 1 else ""}'
        if args.hosts
        else '3 followers'
    )
    n_proc = 2 + (args.hosts or 3)
    work = tempfile.mkdtemp(prefix='lockstep_bench_')
    with open(os.path.join(REPO, 'config', 'paper.yaml'), encoding='utf-8') as f:
        data = yaml.safe_load(f)
    data['simulation']['horizon'] = args.horizon
    scen = os.path.join(work, 'paper.yaml')
    with open(scen, 'w', encoding='utf-8') as f:
        yaml.safe_dump(data, f)
    rows = []
    try:
        for record in (True, False):
            runs = [
                run_once(scen, work, record, fresh_domain(), args.hosts)
                for i in range(args.repeat)
            ]
            row = {
                'what': f'paper team ({followers}), lockstep, '
                + (
                    f'with recorder ({n_proc} processes)'
                    if record
                    else f'no recorder ({n_proc - 1} processes)'
                ),
                'team_s': statistics.median(r['team_s'] for r in runs),
            }
            if record:
                row['speed'] = statistics.median(r['speed'] for r in runs)
                row['stepping_s'] = statistics.median(r['stepping_s'] for r in runs)
                row['messages'] = runs[0]['messages']
                row['tau'] = f'{runs[0]["tau_messages"]} / {runs[0]["agent_steps"]}'
            else:
                row['speed'] = None
            rows.append(row)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(
        f'distributed lockstep, {args.horizon:g} s simulated at dt = 1 ms, median of {args.repeat}'
    )
    print(
        format_table(
            rows,
            [
                ('run', 'what', 's'),
                ('sim s / wall s', 'speed', '.2f'),
                ('stepping [s]', 'stepping_s', '.2f'),
                ('whole run incl. start-up [s]', 'team_s', '.1f'),
                ('messages', 'messages', 'd'),
                ('tau msgs / agent-steps', 'tau', 's'),
            ],
        )
    )
    print('target: >= 2x real time including control and recording')
    write_result(
        'lockstep_speed' + (f'_hosts{args.hosts}' if args.hosts else ''),
        {'horizon_s': args.horizon, 'hosts': args.hosts, 'rows': rows},
    )
    return 0


if __name__ == '__main__':
    sys.exit(main())
