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
Realtime: how the paper team keeps its 1 kHz clock, one process per follower and hosted.

Runs ``team SCENARIO --mode realtime`` (recorded, analysed) once per layout and reports what the
team's own timekeeping says (each follower's lateness p99, share of steps missed, input age p99:
the analyze table of a realtime bag, docs/nodes.md "Keeping time"), the team's exit code (4: it did
not keep time), the steps the bag holds, the steady max error against the in-process simulation's,
and the transmissions saved. The issue's targets: p99 lateness <= 1 step, <= 1 % of steps missed,
steady max error <= 1.5x the simulation's, >= 60 % of transmissions saved, the bag holding every
step. Prints a table, writes benchmarks/results/realtime.json.

Usage: python benchmarks/realtime.py [--scenario config/paper.yaml] [--layouts 0,1]
[--priorities 50,0] [--repeat N]
(layouts 0: one process per follower, H > 0: H follower hosts; priorities: the nodes'
``realtime_priority``, 0: normal scheduling at nice -10; each layout runs at each, in turn,
N times: on a machine at the edge of the rate the outcome varies from run to run)
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

from _common import team_env, write_result  # noqa: E402
from multiagent_ptc.core import scenario as scenario_mod  # noqa: E402
from multiagent_ptc.core.metrics import format_table, result_metrics  # noqa: E402
from multiagent_ptc.core.simulator import simulate  # noqa: E402
from multiagent_ptc.team import fresh_domain  # noqa: E402


def simulated(path: str) -> list[float]:
    """Return each follower's steady max error in the in-process simulation of ``path``."""
    return [row.steady_max_error for row in result_metrics(simulate(scenario_mod.load(path)))]


def run_layout(path: str, hosts: int, priority: int, work: str) -> dict:
    os.makedirs(work, exist_ok=True)
    out = os.path.join(work, f'out{hosts}_{priority}')
    name = f'realtime_hosts{hosts}_priority{priority}'
    argv = [sys.executable, '-m', 'multiagent_ptc.team', path, '--mode', 'realtime']
    argv += ['--name', name, '--bags', work, '--out', out, '--realtime-priority', str(priority)]
    if hosts:
        argv += ['--hosts', str(hosts)]
    layout = f'{hosts} host(s)' if hosts else 'one process per follower'
    print(f'running {layout}, realtime_priority {priority} ...', flush=True)
    res = subprocess.run(
        argv, cwd=REPO, env=team_env(fresh_domain()), capture_output=True, text=True, timeout=600
    )
    text = res.stdout + res.stderr
    outcome = {0: 'kept time', 4: 'did not keep time'}.get(res.returncode, 'failed')
    if res.returncode == 1 and 'diverged' in text:
        outcome = 'diverged' + (' while late' if 'did not keep time' in text else '')
    metrics_file = os.path.join(out, 'metrics.json')
    if not os.path.exists(metrics_file):
        lines = [ln for ln in text.splitlines() if 'error:' in ln]
        return {
            'hosts': hosts,
            'priority': priority,
            'exit_code': res.returncode,
            'outcome': outcome,
            'failed': lines[0][-600:] if lines else text[-600:],
        }
    with open(metrics_file, encoding='utf-8') as f:
        m = json.load(f)
    kept = m.get('timekeeping', [])
    return {
        'hosts': hosts,
        'priority': priority,
        'exit_code': res.returncode,
        'outcome': outcome,
        'steps_in_bag': m['steps_scored'],
        'lateness_p99': max(t['lateness_p99'] for t in kept) if kept else None,
        'missed_share': max(t['missed_share'] for t in kept) if kept else None,
        'input_age_p99': max(t['input_age_p99'] for t in kept) if kept else None,
        'steady_max_error': [a['steady_max_error'] for a in m['agents']],
        'saved': m['team'].get('transmissions_saved'),
        'timekeeping': kept,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument('--scenario', default=os.path.join(REPO, 'config', 'paper.yaml'))
    ap.add_argument('--layouts', default='0,1', help='0: a process per follower; H: H hosts')
    ap.add_argument(
        '--priorities', default='50,0', help='realtime_priority values (0: normal scheduling)'
    )
    ap.add_argument('--repeat', type=int, default=1, help='runs of each layout and priority')
    args = ap.parse_args()
    sim = simulated(args.scenario)
    rows = []
    with tempfile.TemporaryDirectory(prefix='bench_realtime_') as work:
        runs = [
            (int(h), int(p), n)
            for n in range(args.repeat)
            for h in args.layouts.split(',')
            for p in args.priorities.split(',')
        ]
        for hosts, priority, n in runs:
            r = run_layout(args.scenario, hosts, priority, os.path.join(work, str(n)))
            if 'failed' not in r:
                r['error_ratio'] = max(e / s for e, s in zip(r['steady_max_error'], sim))
            rows.append(r)
    table = [
        {
            'layout': 'per process' if not r['hosts'] else f'{r["hosts"]} host(s)',
            'priority': r['priority'],
            **{k: r.get(k) for k in ('exit_code', 'outcome', 'steps_in_bag', 'lateness_p99')},
            'missed_share': r.get('missed_share'),
            **{k: r.get(k) for k in ('input_age_p99', 'error_ratio', 'saved')},
        }
        for r in rows
    ]
    print(
        format_table(
            table,
            [
                ('layout', 'layout', 's'),
                ('priority', 'priority', 'd'),
                ('exit', 'exit_code', 'd'),
                ('outcome', 'outcome', 's'),
                ('steps in bag', 'steps_in_bag', 'd'),
                ('late p99 [steps]', 'lateness_p99', '.2f'),
                ('missed', 'missed_share', '%'),
                ('age p99 [steps]', 'input_age_p99', 'd'),
                ('ss max err / sim', 'error_ratio', '.2f'),
                ('saved', 'saved', '%'),
            ],
        )
    )
    print(
        '(the worst follower of each run; targets: p99 <= 1 step, missed <= 1 %, error <= 1.5x, '
        'saved >= 60 %, every step in the bag)'
    )
    path = write_result(
        'realtime', {'scenario': args.scenario, 'simulation_steady_max_error': sim, 'runs': rows}
    )
    print(f'wrote {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
