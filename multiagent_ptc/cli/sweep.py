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
``multiagent-ptc sweep``.

The predefined-time claim over many random initial states, for several T_rho, torque limits and dt
(the runs: :mod:`multiagent_ptc.sweep`).
"""

from __future__ import annotations

from dataclasses import asdict
import math
import os
import time

from .common import (
    check_memory,
    COUNT,
    EXIT_OK,
    flag_value,
    load_scenario,
    out_folder,
    POSITIVE,
    POSITIVE_INT,
    progress,
    scenario_args,
    write_json,
)
from ..core.errors import ConfigError
from ..sweep import SETTLE_MARGIN

SWEEP_COLUMNS = [
    ('T_rho', 'T_rho', 'g'),
    ('limit', 'limit', 's'),
    ('dt', 'dt', 'g'),
    ('runs', 'runs', 'd'),
    ('diverged', 'diverged_share', '%'),
    ('settled', 'settled_share', '%'),
    ('by T_rho', 'by_T_rho_share', '%'),
    ('settle p50 [s]', 'settle_p50', 't'),
    ('p90 [s]', 'settle_p90', 't'),
    ('max [s]', 'settle_max', 't'),
    ('max|tau| p50', 'max_tau_p50', '.0f'),
    ('max|tau| max', 'max_tau_max', '.0f'),
    ('sat steps', 'saturated_share', '%'),
    ('team<=X 0.1', 'within_0.1', '%'),
    ('agents<=X 0.1', 'agent_within_0.1', '%'),
    ('team<=X 0.05', 'within_0.05', '%'),
    ('agents<=X 0.05', 'agent_within_0.05', '%'),
]


MISMATCH = flag_value(
    float, 'must be in [0, 1) (a relative change of masses and lengths)', lambda x: 0 <= x < 1
)


def register(sub) -> None:
    sp = sub.add_parser(
        'sweep',
        help='the predefined-time claim over many random initial states, '
        'for several T_rho, torque limits and dt',
    )
    scenario_args(sp)
    sp.add_argument(
        '--runs',
        type=COUNT,
        default=100,
        help='random initial states per configuration (default 100)',
    )
    sp.add_argument(
        '--large',
        type=COUNT,
        default=5,
        help='large-error initial states per configuration (default 5)',
    )
    sp.add_argument(
        '--large-error',
        type=POSITIVE,
        default=5.0,
        help='initial tracking error of those [rad] (default 5)',
    )
    sp.add_argument(
        '--q-range', type=POSITIVE, default=1.5, help='q0 uniform in [-R, R]^n (default 1.5)'
    )
    sp.add_argument(
        '--dq-range', type=POSITIVE, default=2.0, help="q0' uniform in [-R, R]^n (default 2)"
    )
    sp.add_argument(
        '--T-rho', dest='T_rho', help="comma-separated T_rho values (default: the scenario's)"
    )
    sp.add_argument(
        '--torque-limit',
        help="comma-separated per-joint limits in N m, 'none' for no limit (default: none)",
    )
    sp.add_argument('--dt', help="comma-separated control periods in s (default: the scenario's)")
    sp.add_argument(
        '--horizon', type=POSITIVE, help="simulated seconds per run (default: the scenario's)"
    )
    sp.add_argument(
        '--nu', type=POSITIVE, help="settling tolerance [rad] (default: the scenario's metrics.nu)"
    )
    sp.add_argument(
        '--mismatch',
        type=MISMATCH,
        default=0.0,
        help='plant masses and lengths x U[1-m, 1+m] per follower and run (default 0: the '
        "model's)",
    )
    sp.add_argument(
        '--paper-initial',
        action='store_true',
        help="every run from the scenario's own initial state (only the plant varies; no "
        'large runs)',
    )
    sp.add_argument(
        '--within',
        type=POSITIVE,
        default=1.0,
        help='X of the settled-within-X shares at nu = 0.1 and 0.05 (default 1 s; the '
        'horizon must be '
        'at least X + 2 s)',
    )
    sp.add_argument('--seed', type=COUNT, default=0, help='seed of the initial states (default 0)')
    sp.add_argument('--jobs', type=POSITIVE_INT, help='worker processes (default: all cores)')
    sp.add_argument(
        '--scheduler',
        metavar='ADDRESS',
        help='run the batches on the Dask cluster of this scheduler (e.g. tcp://host:8786; its '
        'workers import this package); the runs are those of a local sweep',
    )
    sp.add_argument(
        '--batch',
        type=POSITIVE_INT,
        help="runs stepped together as one batch (default: a configuration's runs "
        'shared evenly by the jobs; 1: run by run)',
    )
    sp.add_argument('--out', help='output folder for sweep.json and sweep_settling.png')
    sp.set_defaults(func=run)


def _parse_list(text: str, what: str, allow_none: bool = False) -> list:
    out = []
    for part in text.split(','):
        part = part.strip()
        if allow_none and part.lower() in ('none', 'off', 'no'):
            out.append(None)
            continue
        try:
            value = float(part)
        except ValueError:
            raise ConfigError(
                what,
                'must be a comma-separated list of numbers' + (' or none' if allow_none else ''),
                text,
            ) from None
        if not math.isfinite(value) or value <= 0:
            raise ConfigError(what, 'values must be finite and > 0', text)
        out.append(value)
    return out


def run(args) -> int:
    scen = load_scenario(args.scenario, args.set)
    T_rhos = _parse_list(args.T_rho, '--T-rho') if args.T_rho else [scen.controller.T_rho]
    limits = (
        _parse_list(args.torque_limit, '--torque-limit', allow_none=True)
        if args.torque_limit
        else [None]
    )
    dts = _parse_list(args.dt, '--dt') if args.dt else [scen.simulation.dt]
    horizon = args.horizon if args.horizon is not None else scen.simulation.horizon
    nu = args.nu if args.nu is not None else scen.metrics.nu
    if args.paper_initial:
        args.large = 0
    if args.runs + args.large == 0:
        raise ConfigError('--runs', 'at least one run is needed (--runs or --large)', 0)
    within = (
        args.within if horizon >= args.within + SETTLE_MARGIN else None
    )  # a later exit from nu must be seen
    if any(horizon < T for T in T_rhos):
        raise ConfigError(
            '--horizon',
            'must be at least the largest T_rho (the claim is about t >= T_rho)',
            horizon,
        )
    total = len(T_rhos) * len(limits) * len(dts) * (args.runs + args.large)
    # every configuration checked by the loader, and its runs' memory, before anything runs
    if args.scheduler is not None:  # answers, or one line and exit 2 before any output
        from ..cluster import check_scheduler

        check_scheduler(args.scheduler)
    jobs = min(total, args.jobs or os.cpu_count() or 1)
    for T in T_rhos:
        for lim in limits:
            for dt in dts:
                config = scen.with_changes(
                    {
                        'controller.T_rho': T,
                        'simulation.dt': dt,
                        'simulation.horizon': horizon,
                        'simulation.torque_limit': lim,
                        'metrics.nu': nu,
                    }
                )
                here = 1 if args.scheduler else jobs  # on a cluster its workers hold the runs
                check_memory(
                    config, here, f'the sweep ({here} runs at once)' if here > 1 else 'the sweep'
                )
    with out_folder(args.out) as out:
        return _run(args, scen, T_rhos, limits, dts, horizon, nu, within, total, out)


def _run(args, scen, T_rhos, limits, dts, horizon, nu, within, total, out) -> int:
    from ..core.metrics import format_table
    from ..sweep import settling_figure, summarize, sweep

    states = (
        f"the scenario's initial state x {args.runs}"
        if args.paper_initial
        else f'{args.runs} random + {args.large} large initial states'
    )
    plant = (
        f', plant masses and lengths x U[{1 - args.mismatch:g}, {1 + args.mismatch:g}]'
        if args.mismatch
        else ''
    )
    print(
        f'sweep {scen.name}: {len(T_rhos)} T_rho x {len(limits)} torque limits x {len(dts)} dt, '
        f'{states}{plant} = {total} runs of {horizon:g} s, nu = {nu:g}',
        flush=True,
    )
    t0 = time.perf_counter()
    runs = sweep(
        scen,
        T_rhos,
        limits,
        dts,
        args.runs,
        args.large,
        horizon,
        nu,
        args.q_range,
        args.dq_range,
        args.large_error,
        args.seed,
        args.jobs,
        progress=progress('sweep'),
        mismatch=args.mismatch,
        paper_initial=args.paper_initial,
        batch=args.batch,
        scheduler=args.scheduler,
    )
    wall = time.perf_counter() - t0
    table = []
    for T in T_rhos:
        for lim in limits:
            for dt in dts:
                group = [r for r in runs if r.T_rho == T and r.limit == lim and r.dt == dt]
                table.append(summarize(group, within, scen.agents))
    print(format_table(table, SWEEP_COLUMNS))
    if within is None:
        print(
            f'settled within X = {args.within:g} s: not reported (needs --horizon >= X + '
            f'{SETTLE_MARGIN:g} s)'
        )
    else:
        print(
            f'X = {within:g} s; per follower (agent 1 first), settled within X at nu = 0.1 / 0.05:'
        )
    for row in table if within is not None else []:
        by = zip(row['agent_within_0.1_by_agent'], row['agent_within_0.05_by_agent'])
        print(
            f'  T_rho {row["T_rho"]:g}, limit {row["limit"]}, dt {row["dt"]:g}: '
            + ', '.join(f'{100 * a:.0f}% / {100 * b:.0f}%' for a, b in by)
        )
    large = [r for r in runs if r.kind == 'large']
    if large:
        print(
            f'large initial errors ({args.large_error:g} rad): {sum(r.diverged for r in large)} '
            f'of {len(large)} diverged, '
            f'{sum(r.settling_time is not None and r.settling_time <= r.T_rho for r in large)} '
            'settled by T_rho'
        )
    print(f'{len(runs)} runs in {wall:.1f} s')
    if out is not None:
        path = os.path.join(out.target, 'sweep.json')
        write_json(
            out.file('sweep.json'),
            {
                'scenario': scen.summary(),
                'horizon': horizon,
                'nu': nu,
                'seed': args.seed,
                'q_range': args.q_range,
                'dq_range': args.dq_range,
                'large_error': args.large_error,
                'mismatch': args.mismatch,
                'paper_initial': args.paper_initial,
                'within': within,
                'table': table,
                'runs': [asdict(r) for r in runs],
            },
        )
        fig = settling_figure(out.path, table, runs)
        out.commit()
        print(f'wrote {path} and {os.path.join(out.target, os.path.basename(fig))}')
    return EXIT_OK
