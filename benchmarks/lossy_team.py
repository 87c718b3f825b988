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
The lockstep paper team under packet loss.

What reliable QoS delivers, and how long it takes, with Fast DDS's default timing and with
config/fastdds_fast_recovery.xml.

Every process of the team (leader, 3 followers, recorder) runs inside one network namespace where
nftables drops a share of all UDP packets (multiagent_ptc/team/lossy_net.py; Fast DDS on UDPv4
only). Per case: the team's exit codes, the wall time from start to the last exit, the stepping
time (the recorder's first to last receive of a joint state), the messages missing from the bag
against what the run published (every step's states, references and clock; every tau event of the
in-process simulation, which a lockstep run equals; every diagnostics sample), and whether the run
equals the simulation.

Needs root, iproute2 and nftables. Prints a table, writes benchmarks/results/lossy_team.json.

Usage: python benchmarks/lossy_team.py [--loss 20] [--horizon 1.0] [--repeat 2]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

from _common import write_result  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402

PROFILE = os.path.join(REPO, 'config', 'fastdds_fast_recovery.xml')


def run_case(loss: int, profile: str | None, horizon: float, domain: int) -> dict:
    from multiagent_ptc.bag import bag_info, read_bag
    from multiagent_ptc.core.simulator import simulate
    from multiagent_ptc.nodes.common import diagnostics_topic, in_namespace, state_topic, tau_topic
    from multiagent_ptc.recorded_run import load_run
    from multiagent_ptc.team import lossy_net

    work = tempfile.mkdtemp(prefix='lossy_team_')
    with open(os.path.join(REPO, 'config', 'paper.yaml'), encoding='utf-8') as f:
        data = yaml.safe_load(f)
    data['simulation']['horizon'] = horizon
    path = os.path.join(work, 'paper.yaml')
    with open(path, 'w', encoding='utf-8') as f:
        yaml.safe_dump(data, f)
    with lossy_net.LossyNamespace(loss) as ns:
        team = lossy_net.NamespacedTeam(
            path, work, ns=ns, profile=profile, domain=domain, params={'timeout': 60.0}
        )
        t0 = time.monotonic()
        team.start()
        codes = team.wait(timeout=900)
        wall = time.monotonic() - t0
        counters = ns.counters()
    sc = team.sc
    K = sc.steps
    ref = simulate(sc)
    diag_every = max(1, int(round(0.1 / sc.simulation.dt)))
    expected = {'/leader/reference': K + 1, '/clock': K + 1}
    for i in range(1, sc.agents + 1):
        expected[in_namespace(state_topic(i))] = K + 1
        expected[in_namespace(tau_topic(i))] = int(ref.events[:, i - 1].sum())
        expected[in_namespace(diagnostics_topic(i))] = K // diag_every + 1
    counts = (
        {t['name']: t['count'] for t in bag_info(team.bag)['topics']}
        if os.path.isdir(team.bag)
        else {}
    )
    missing = {t: n - counts.get(t, 0) for t, n in expected.items() if counts.get(t, 0) != n}
    times = [
        t
        for topic, _, t, _ in read_bag(
            team.bag, [in_namespace(state_topic(i)) for i in range(1, sc.agents + 1)]
        )
    ]
    run = load_run(team.bag)
    equal = bool(
        run.complete
        and all(
            np.array_equal(getattr(run, k), getattr(ref, k), equal_nan=k != 'events')
            for k in ('q', 'dq', 'yd', 'events', 'tau', 'applied')
        )
    )
    return {
        'loss_percent': loss,
        'profile': os.path.basename(profile) if profile else 'default',
        'horizon_s': horizon,
        'codes': codes,
        'ok': all(c == 0 for c in codes.values()),
        'wall_s': wall,
        'stepping_s': (max(times) - min(times)) * 1e-9 if times else None,
        'published': sum(expected.values()),
        'missing': missing,
        'missing_total': sum(missing.values()),
        'equals_simulation': equal,
        'udp_packets': counters['udp_packets'],
        'udp_dropped': counters['dropped'],
    }


def share(r: dict) -> float:
    return r['udp_dropped'] / max(1, r['udp_packets'])


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('--loss', type=int, default=20)
    ap.add_argument('--horizon', type=float, default=1.0)
    ap.add_argument('--repeat', type=int, default=2)
    args = ap.parse_args()

    from multiagent_ptc.core.metrics import format_table
    from multiagent_ptc.team import fresh_domain
    from multiagent_ptc.team.lossy_net import unavailable

    why = unavailable()
    if why:
        print(f'lossy_team: cannot run here: {why}', file=sys.stderr)
        return 2
    rows = []
    for loss, profile in ((0, None), (args.loss, None), (args.loss, PROFILE)):
        runs = []
        for _ in range(args.repeat):
            runs.append(run_case(loss, profile, args.horizon, fresh_domain()))
            r = runs[-1]
            print(
                f'  {r["profile"]}, {loss} %: wall {r["wall_s"]:.1f} s, stepping '
                f'{r["stepping_s"]}, missing {r["missing"]}, codes {r["codes"]}',
                file=sys.stderr,
            )
        rows.append(
            {
                'loss': f'{loss} %',
                'profile': runs[0]['profile'],
                'ok': f'{sum(r["ok"] for r in runs)}/{len(runs)}',
                'wall': f'{statistics.median(r["wall_s"] for r in runs):.1f}',
                'stepping': (
                    f'{statistics.median(r["stepping_s"] or float("nan") for r in runs):.1f}'
                ),
                'missing': '/'.join(str(r['missing_total']) for r in runs),
                'equal': f'{sum(r["equals_simulation"] for r in runs)}/{len(runs)}',
                'dropped': f'{100 * statistics.median(share(r) for r in runs):.1f} %',
                'runs': runs,
            }
        )
    print(
        f'lockstep paper team, {args.horizon:g} s at dt = 1 ms ({int(round(args.horizon * 1000))} '
        f'steps), every process in one lossy namespace, {args.repeat} run(s) per case (medians)'
    )
    print(
        format_table(
            rows,
            [
                ('profile', 'profile', 's'),
                ('loss rule', 'loss', 's'),
                ('UDP dropped', 'dropped', 's'),
                ('exit 0', 'ok', 's'),
                ('wall [s]', 'wall', 's'),
                ('stepping [s]', 'stepping', 's'),
                ('msgs missing per run', 'missing', 's'),
                ('= simulation', 'equal', 's'),
            ],
        )
    )
    write_result('lossy_team', {'horizon_s': args.horizon, 'repeat': args.repeat, 'cases': rows})
    return 0


if __name__ == '__main__':
    sys.exit(main())
