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

"""``multiagent-ptc compare``: the triggers side by side on one scenario, in one table."""

from __future__ import annotations

import os
import sys

from .common import (
    check_memory,
    EXIT_OK,
    load_scenario,
    out_folder,
    scenario_args,
    simulate_with_progress,
    write_json,
)

COMPARE_COLUMNS = [
    ('trigger', 'trigger', 's'),
    ('events', 'events', 'd'),
    ('saved', 'transmissions_saved', '%'),
    ('ss max err', 'steady_max_error', '.4f'),
    ('ss rms err', 'steady_rms_error', '.4f'),
    ('max|tau|', 'max_tau', '.1f'),
    ('TV(tau)', 'tau_total_variation', '.0f'),
    ('min gap [s]', 'min_inter_event', '.4f'),
    ('burst', 'longest_burst', 'd'),
    ('settle [s]', 'settling_time', 't'),
    ('note', 'note', 's'),
]
DEFAULT_TRIGGERS = [
    'switching',
    'dynamic',
    'dwell',
    'fixed',
    'relative',
    'time',
    'periodic:5',
    'periodic:10',
    'periodic:20',
]


def register(sub) -> None:
    sp = sub.add_parser(
        'compare', help='run the triggers side by side on one scenario and print one table'
    )
    scenario_args(sp)
    sp.add_argument('--out', help='output folder for compare.json and compare_triggers.png')
    sp.add_argument(
        '--triggers',
        help='comma-separated: switching,dynamic,dwell,fixed,relative,time,periodic:P '
        '(default: all, periodic at 5, 10 and 20 steps)',
    )
    sp.set_defaults(func=run)


def trigger_variants(scen, names: list[str]):
    """(label, scenario) for each trigger name; ``periodic:P`` sets the period in steps."""
    from ..core.errors import ConfigError
    from ..core.scenario import TRIGGER_TYPES

    plain = [t for t in TRIGGER_TYPES if t != 'periodic']  # periodic takes its period: periodic:P
    out = []
    for name in names:
        if name.startswith('periodic'):
            _, _, p = name.partition(':')
            try:
                period = int(p) if p else scen.trigger.period_steps
            except ValueError:
                period = 0
            if period < 1:
                raise ConfigError(
                    '--triggers',
                    'periodic takes a whole number of steps >= 1, e.g. periodic:10',
                    name,
                )
            out.append(
                (
                    f'periodic {1.0 / (period * scen.simulation.dt):g} Hz',
                    scen.with_changes(
                        {'trigger.type': 'periodic', 'trigger.period_steps': period}
                    ),
                )
            )
        else:
            if name not in plain:
                raise ConfigError('--triggers', f'names are {", ".join(plain)}, periodic:P', name)
            out.append((name, scen.with_changes({'trigger.type': name})))
    return out


def run(args) -> int:
    scen = load_scenario(args.scenario, args.set)
    names = args.triggers.split(',') if args.triggers else DEFAULT_TRIGGERS
    variants = trigger_variants(scen, names)
    for _, variant in variants:  # one at a time: each must fit
        check_memory(variant)
    with out_folder(args.out) as out:
        return _run(scen, variants, out)


def _run(scen, variants, out) -> int:
    from .. import plots
    from ..core.errors import SimulationDiverged
    from ..core.metrics import format_table, result_metrics, team_summary

    table = []
    for label, variant in variants:
        try:
            result = simulate_with_progress(variant, f'compare {label}')
        except SimulationDiverged as exc:  # one diverging baseline does not end the comparison
            print(f'{label}: {exc}', file=sys.stderr)
            table.append(
                {'trigger': label, 'note': f'diverged at t = {exc.time:.3f} s (step {exc.step})'}
            )
            continue
        rows = result_metrics(result)
        summary = team_summary(rows)
        summary['trigger'] = label
        summary['note'] = ''
        summary['wall_time_s'] = result.wall_time
        summary['agents'] = [r.as_dict() for r in rows]
        table.append(summary)
    print(
        f'{scen.name}: {scen.agents} followers, {scen.steps} steps of {scen.simulation.dt:g} s '
        f'per run (time-triggered sends {scen.steps * scen.agents} messages)'
    )
    print(format_table(table, COMPARE_COLUMNS))
    if out is not None:
        write_json(out.file('compare.json'), {'scenario': scen.summary(), 'triggers': table})
        path = plots.compare_figure(out.path, [row for row in table if 'events' in row])
        out.commit()
        print(
            f'wrote {os.path.join(out.target, "compare.json")} and '
            f'{os.path.join(out.target, os.path.basename(path))}'
        )
    return EXIT_OK
