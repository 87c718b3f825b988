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
Event-triggering study.

Can the paper's switching trigger save >= 90 % of the transmissions at a steady-state error no
worse than 1.2x the time-triggered controller's?

Runs the paper scenario in process over a grid of the values the paper leaves open (epsilon of
eq. (40), rho) with the paper's n1, n2, D (Table 1), then over a wider grid that also changes n1,
n2 and D. Each configuration is compared with the time-triggered controller *with the same
epsilon* (epsilon changes omega itself). Prints the best configurations of each grid, writes every
run to benchmarks/results/trigger_study.json.

With ``--dynamic``, only the dynamic trigger (``trigger.type: dynamic``, core/triggers.py) against
the periodic rates, on the paper scenario and on config/practical.yaml: the target is >= 90 % saved
at <= 1.2x the time-triggered error, with fewer messages than every periodic rate that meets the
same error bound (benchmarks/results/trigger_study_dynamic.json). With ``--dwell``, the same for
the dwell trigger (``trigger.type: dwell``: benchmarks/results/trigger_study_dwell.json).

Usage: python benchmarks/trigger_study.py [--quick] [--dynamic | --dwell] [--jobs J]
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
import itertools
import os
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

from _common import write_result  # noqa: E402
from multiagent_ptc.core import scenario as scenario_mod  # noqa: E402
from multiagent_ptc.core.errors import SimulationDiverged  # noqa: E402
from multiagent_ptc.core.metrics import format_table  # noqa: E402
import numpy as np  # noqa: E402

PAPER = os.path.join(REPO, 'config', 'paper.yaml')


PRACTICAL = os.path.join(REPO, 'config', 'practical.yaml')


def score(changes: dict, path: str = PAPER) -> dict:
    """Team steady-state max error after T_rho and the share of transmissions saved."""
    from multiagent_ptc.core.simulator import simulate

    sc = scenario_mod.load(path).with_changes(_flat(changes))
    try:
        r = simulate(sc)
    except SimulationDiverged as exc:
        return {**_flat(changes), 'diverged': f't = {exc.time:.3f} s'}
    after = r.times >= sc.controller.T_rho
    err = float(np.linalg.norm(r.q - r.yd[:, None, :], axis=-1)[after].max())
    return {
        **_flat(changes),
        'events': int(r.events.sum()),
        'saved': 1.0 - float(r.events.mean()),
        'error': err,
        'max_tau': float(np.abs(r.applied).max()),
    }


def _flat(changes: dict) -> dict:
    return {f'{sec}.{k}': v for sec, vals in changes.items() for k, v in vals.items()}


def grid(eps_values, rho_values, n1_values, n2_values, D_values):
    for eps, rho, n1, n2, D in itertools.product(
        eps_values, rho_values, n1_values, n2_values, D_values
    ):
        yield {
            'controller': {'epsilon': eps},
            'trigger': {'type': 'switching', 'rho': rho, 'n1': n1, 'n2': n2, 'D': D},
        }


PERIODS = (10, 11, 12, 13, 14, 16, 20)  # steps: 100 down to 50 Hz at dt = 1 ms
# the variants of each trigger beyond the paper (core/triggers.py), with the columns that name them
VARIANTS = {
    'dynamic': (
        [
            {'dynamic_theta': th, 'dynamic_lambda': lam}
            for th, lam in ((0.01, 10.0), (0.002, 10.0), (0.002, 1.0))
        ],
        [('theta_d', 'trigger.dynamic_theta', 'g'), ('lambda_d', 'trigger.dynamic_lambda', 'g')],
    ),
    'dwell': (
        [{'dwell_steps': h} for h in (8, 10, 12, 13)],
        [('dwell', 'trigger.dwell_steps', 'g')],
    ),
}


def _score_in(args):
    path, changes = args
    return {'scenario': os.path.basename(path), **score(changes, path)}


def event_study(kind: str, jobs: int) -> int:
    """
    Compare one trigger beyond the paper with the baselines.

    The trigger ``kind`` (a key of VARIANTS) against time-triggered and every
    periodic rate, per scenario and epsilon.
    """
    variants, variant_cols = VARIANTS[kind]
    cases = []
    for path in (PAPER, PRACTICAL):
        for eps, thresholds in ((0.1, {}), (50.0, {'n1': 2.0, 'n2': 3.0, 'D': 30.0})):
            base = {'controller': {'epsilon': eps}}
            cases.append((path, {**base, 'trigger': {'type': 'time'}}))
            cases += [
                (path, {**base, 'trigger': {'type': 'periodic', 'period_steps': P}})
                for P in PERIODS
            ]
            cases.append((path, {**base, 'trigger': {'type': 'switching', **thresholds}}))
            cases += [
                (path, {**base, 'trigger': {'type': kind, **thresholds, **v}}) for v in variants
            ]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=max(1, jobs)) as pool:
        rows = list(pool.map(_score_in, cases))
    for row in rows:
        ref = next(
            r
            for r in rows
            if r['scenario'] == row['scenario']
            and r['trigger.type'] == 'time'
            and r['controller.epsilon'] == row['controller.epsilon']
        )
        row['error_ratio'] = row['error'] / ref['error'] if 'error' in row else None
    for row in rows:
        same = [
            r
            for r in rows
            if r['scenario'] == row['scenario']
            and r['controller.epsilon'] == row['controller.epsilon']
        ]
        meeting = [
            r['events']
            for r in same
            if r['trigger.type'] == 'periodic'
            and r.get('error_ratio') is not None
            and r['error_ratio'] <= 1.2
        ]
        row['best_periodic_events'] = min(meeting) if meeting else None
        row['meets_target'] = bool(
            row.get('error_ratio') is not None
            and row['error_ratio'] <= 1.2
            and row['saved'] >= 0.9
            and (not meeting or row['events'] < min(meeting))
        )
    cols = [
        ('scenario', 'scenario', 's'),
        ('epsilon', 'controller.epsilon', 'g'),
        ('trigger', 'trigger.type', 's'),
        ('P', 'trigger.period_steps', 'g'),
        *variant_cols,
        ('events', 'events', 'd'),
        ('saved', 'saved', '%'),
        ('ss max err', 'error', '.4f'),
        ('x time-trig.', 'error_ratio', '.3f'),
        ('max|tau|', 'max_tau', '.1f'),
        ('best periodic', 'best_periodic_events', 'd'),
        ('target', 'meets_target', 's'),
        ('diverged', 'diverged', 's'),
    ]
    print(format_table(rows, cols))
    print(f'{len(rows)} runs in {time.perf_counter() - t0:.0f} s')
    print(f'wrote {write_result("trigger_study_" + kind, {"rows": rows})}')
    return 0


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('--quick', action='store_true', help='a small grid (smoke run)')
    one = ap.add_mutually_exclusive_group()
    one.add_argument(
        '--dynamic',
        action='store_true',
        help='only the dynamic trigger against the periodic rates',
    )
    one.add_argument(
        '--dwell', action='store_true', help='only the dwell trigger against the periodic rates'
    )
    ap.add_argument('--jobs', type=int, default=os.cpu_count() or 1)
    args = ap.parse_args()
    if args.dynamic or args.dwell:
        return event_study('dynamic' if args.dynamic else 'dwell', args.jobs)
    if args.quick:
        eps, rho, wide = (0.1, 20.0), (0.2,), ((0.5,), (0.7, 3.0), (10.0, 30.0))
    else:
        eps, rho, wide = (
            (0.1, 1.0, 5.0, 20.0, 50.0),
            (0.1, 0.2, 0.5),
            ((0.5, 2.0), (0.7, 3.0, 5.0), (10.0, 30.0)),
        )
    base = [{'controller': {'epsilon': e}, 'trigger': {'type': 'time'}} for e in eps]
    paper_grid = list(grid(eps, rho, (0.5,), (0.7,), (10.0,)))
    wide_grid = [g for g in grid(eps, rho, *wide) if g not in paper_grid]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        base_rows = list(pool.map(score, base))
        paper_rows = list(pool.map(score, paper_grid, chunksize=2))
        wide_rows = list(pool.map(score, wide_grid, chunksize=2))
    reference = {row['controller.epsilon']: row['error'] for row in base_rows if 'error' in row}
    for row in paper_rows + wide_rows:
        ref = reference.get(row['controller.epsilon'])
        row['error_ratio'] = row['error'] / ref if 'error' in row and ref else None
        row['meets_target'] = bool(
            row.get('error_ratio') is not None
            and row['saved'] >= 0.9
            and row['error_ratio'] <= 1.2
        )
    cols = [
        ('epsilon', 'controller.epsilon', 'g'),
        ('rho', 'trigger.rho', 'g'),
        ('n1', 'trigger.n1', 'g'),
        ('n2', 'trigger.n2', 'g'),
        ('D', 'trigger.D', 'g'),
        ('events', 'events', 'd'),
        ('saved', 'saved', '%'),
        ('ss max err', 'error', '.4f'),
        ('x time-trig.', 'error_ratio', '.3f'),
        ('max|tau|', 'max_tau', '.1f'),
        ('target', 'meets_target', 's'),
    ]

    def best(rows, k=8):
        ok = [r for r in rows if r.get('error_ratio') is not None and r['error_ratio'] <= 1.2]
        return sorted(ok, key=lambda r: -r['saved'])[:k]

    print(
        'time-triggered reference (same epsilon): '
        + ', '.join(f'eps {e:g}: {v:.4f}' for e, v in reference.items())
    )
    print(
        "\nthe paper's n1 = 0.5, n2 = 0.7, D = 10 (Table 1); epsilon and rho tuned (the paper "
        'gives neither):'
    )
    print(format_table(best(paper_rows), cols))
    print('\nwider: n1, n2 and D changed too:')
    print(format_table(best(wide_rows), cols))
    met = [r for r in paper_rows + wide_rows if r['meets_target']]
    print(
        f'\n{len(paper_rows) + len(wide_rows)} configurations in {time.perf_counter() - t0:.0f} '
        f's; target (>= 90 % saved at <= 1.2x the time-triggered error) met by {len(met)}'
    )
    out = write_result(
        'trigger_study',
        {'time_triggered': base_rows, 'paper_thresholds': paper_rows, 'wider': wide_rows},
    )
    print(f'wrote {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
