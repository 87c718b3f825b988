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
``multiagent-ptc outage-study``.

Tracking under communication outages of several lengths and links (the runs and their figure:
:mod:`multiagent_ptc.outage_study`).

``--links`` takes comma-separated link sets: ``all`` (every edge), or ``+``-joined
``SENDER-RECEIVER`` pairs, 1-based as in the scenario file: ``leader-1``, ``1-2+1-3``.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

from .common import (
    check_memory,
    EXIT_OK,
    load_scenario,
    out_folder,
    POSITIVE_INT,
    scenario_args,
    write_json,
)
from ..core.errors import ConfigError

STUDY_COLUMNS = [
    ('start [s]', 'start', 'g'),
    ('links', 'links', 's'),
    ('length [s]', 'length', 'g'),
    ('peak during [rad]', 'peak_during', 's'),
    ('peak after [rad]', 'peak_after', 's'),
    ('recovery [s]', 'recovery', 's'),
    ('events during', 'events_during', 'd'),
    ('(no outage)', 'nominal_events_during', 'd'),
    ('events', 'events', 'd'),
    ('max|tau|', 'max_tau', '.0f'),
    ('note', 'note', 's'),
]


def register(sub) -> None:
    sp = sub.add_parser(
        'outage-study',
        help='tracking under communication outages of several lengths and links: '
        'peak error, recovery time, events',
    )
    scenario_args(sp)
    sp.add_argument(
        '--start', default='3.0', help='comma-separated outage start times [s] (default 3.0)'
    )
    sp.add_argument(
        '--lengths',
        default='0.1,0.25,0.5,1,2',
        help='comma-separated outage lengths [s] (default 0.1,0.25,0.5,1,2)',
    )
    sp.add_argument(
        '--links',
        default='all',
        help='comma-separated link sets: all, or SENDER-RECEIVER pairs joined '
        "by '+' (1-based), e.g. all,leader-1,1-2+1-3 (default all)",
    )
    sp.add_argument(
        '--figure', help='the run shown in outage_error.png: START:LINKS:LENGTH (e.g. 3:all:0.5)'
    )
    sp.add_argument('--jobs', type=POSITIVE_INT, help='worker processes (default: all cores)')
    sp.add_argument(
        '--scheduler',
        metavar='ADDRESS',
        help='run the simulations on the Dask cluster of this scheduler (as sweep --scheduler)',
    )
    sp.add_argument(
        '--out', help='output folder for outage_study.json, outage_peak.png, outage_error.png'
    )
    sp.set_defaults(func=run)


def parse_links(text: str) -> list:
    """
    Read ``all`` or ``S-R+S-R...`` as the ``links`` value of an outage entry.

    1-based, as in a scenario file.
    """
    text = text.strip()
    if text == 'all':
        return 'all'
    pairs = []
    for item in text.split('+'):
        s, sep, r = item.strip().partition('-')
        try:
            pair = [s if s == 'leader' else int(s), int(r)]
        except ValueError:
            pair = None
        if not sep or pair is None:
            raise ConfigError(
                '--links',
                "link sets are 'all' or SENDER-RECEIVER pairs joined by '+', "
                'e.g. leader-1 or 1-2+1-3',
                text,
            )
        pairs.append(pair)
    return pairs


def _floats(text: str, what: str) -> list[float]:
    try:
        out = [float(x) for x in text.split(',') if x.strip()]
    except ValueError:
        raise ConfigError(what, 'must be comma-separated numbers (seconds)', text) from None
    if not out or not all(np.isfinite(out)) or min(out) < 0:
        raise ConfigError(what, 'must be comma-separated numbers >= 0 (seconds)', text)
    return out


def run(args) -> int:
    scen = load_scenario(args.scenario, args.set)
    starts = _floats(args.start, '--start')
    lengths = _floats(args.lengths, '--lengths')
    link_sets = [(t.strip(), parse_links(t)) for t in args.links.split(',') if t.strip()]
    figure = _figure(args.figure, starts, [text for text, _ in link_sets], lengths)
    # every entry checked by the loader before anything runs; every run's result is kept (the
    # figure's pick)
    variants = [
        scen.with_changes({'outages': [{'start': start, 'end': start + length, 'links': links}]})
        for start in starts
        for _, links in link_sets
        for length in lengths
    ]
    check_memory(variants[0], 1 + len(variants), f'the study ({1 + len(variants)} runs kept)')
    if args.scheduler is not None:  # answers, or one line and exit 2 before any output
        from ..cluster import check_scheduler

        check_scheduler(args.scheduler)
    with out_folder(args.out) as out:
        return _run(args, scen, starts, link_sets, lengths, figure, out)


def _run(args, scen, starts, link_sets, lengths, figure, out) -> int:
    from .. import plots
    from ..core.metrics import format_table
    from ..outage_study import peak_figure, per_agent, study

    t0 = time.perf_counter()
    jobs = args.jobs or os.cpu_count() or 1
    base, rows = study(scen, starts, link_sets, lengths, jobs=jobs, scheduler=args.scheduler)
    wall = time.perf_counter() - t0
    dt, nu = scen.simulation.dt, scen.metrics.nu
    print(
        f'{scen.name}: {scen.agents} followers, {scen.steps} steps of {dt:g} s per run, '
        f'{len(rows) + 1} runs in {wall:.1f} s; nu = {nu:g} rad; per follower 1/2/.../N; '
        "'never': not back within nu for good"
    )
    bm = base.q - base.yd[:, None, :]
    peak = np.linalg.norm(bm, axis=-1)[base.times >= scen.controller.T_rho].max(axis=0)
    print(
        f'no outage: {int(base.events.sum())} events, peak ||y_i - y_d|| after T_rho '
        f'{per_agent(peak, ".3f")} rad'
    )
    print(format_table(rows, STUDY_COLUMNS))
    if out is not None:
        data = {
            'scenario': scen.summary(),
            'command': ' '.join(sys.argv[1:]) if sys.argv else '',
            'baseline': {'events': int(base.events.sum())},
            'runs': [{k: v for k, v in r.items() if k != 'result'} for r in rows],
        }
        write_json(out.file('outage_study.json'), data)
        paths = [peak_figure(out.path, rows, nu, scen)]
        pick = _pick(rows, figure, args.figure)
        if pick is not None:
            r = pick['result']
            paths.append(
                plots.outage_figure(
                    out.path,
                    r.times,
                    r.q,
                    r.yd,
                    [(e.start, e.end) for e in r.scenario.outages],
                    nu,
                    f'{scen.name}, outage of {pick["links"]} at '
                    f'[{pick["start"]:g}, {pick["start"] + pick["length"]:g}) s',
                )
            )
        out.commit()
        names = ', '.join(os.path.basename(p) for p in paths)
        print(f'wrote {os.path.join(out.target, "outage_study.json")} and {names}')
    return EXIT_OK


def _figure(spec, starts, links, lengths):
    """
    Read ``--figure START:LINKS:LENGTH`` as (start, links, length).

    Checked against the study's runs before anything runs; None without the flag.
    """
    if not spec:
        return None
    parts = spec.split(':')
    try:
        start, link, length = float(parts[0]), parts[1], float(parts[2])
        if len(parts) != 3:
            raise ValueError(spec)
    except (ValueError, IndexError):
        raise ConfigError(
            '--figure', 'must look like START:LINKS:LENGTH, e.g. 3:all:0.5', spec
        ) from None
    if start not in starts or link not in links or length not in lengths:
        raise ConfigError(
            '--figure',
            'names no run of the study (its START, LINKS and LENGTH must be among '
            '--start, --links and --lengths)',
            spec,
        )
    return start, link, length


def _pick(rows, figure, spec):
    """
    Return the run the figure shows.

    ``figure`` (from :func:`_figure`) or the default (see the module docstring); None when there is
    none that finished (the figure is then left out, with a warning for ``--figure``).
    """
    ok = [r for r in rows if r['result'] is not None]
    if figure is not None:
        match = [r for r in ok if (r['start'], r['links'], r['length']) == figure]
        if not match:
            print(
                f'warning: --figure {spec}: that run diverged; no outage_error.png',
                file=sys.stderr,
            )
            return None
        return match[0]
    if not ok:
        return None
    first = [r for r in ok if r['start'] == ok[0]['start'] and r['links'] == ok[0]['links']]
    return max(first, key=lambda r: r['length'])
