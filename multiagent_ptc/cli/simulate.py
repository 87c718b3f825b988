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
``multiagent-ptc simulate``.

Run a scenario in process; print metrics, write metrics.json and figures.
"""

from __future__ import annotations

from .common import (
    check_memory,
    EXIT_OK,
    load_scenario,
    out_folder,
    report,
    scenario_args,
    simulate_with_progress,
)


def register(sub) -> None:
    sp = sub.add_parser(
        'simulate', help='run a scenario in process; print metrics, write metrics.json and figures'
    )
    scenario_args(sp)
    sp.add_argument('--out', help='output folder for metrics.json and the figures')
    sp.add_argument('--no-figures', action='store_true', help='write metrics.json only')
    sp.set_defaults(func=run)


def run(args) -> int:
    scen = load_scenario(args.scenario, args.set)
    check_memory(scen)
    with out_folder(args.out) as out:
        return _run(args, scen, out)


def _run(args, scen, out) -> int:
    from ..core import metrics as metrics_mod
    from ..core.metrics import result_metrics

    result = simulate_with_progress(scen, f'simulate {scen.name}')
    rows = result_metrics(result)
    dt, horizon = scen.simulation.dt, scen.simulation.horizon
    rtf = horizon / result.wall_time if result.wall_time > 0 else float('inf')
    print(
        f'{scen.name}: {scen.agents} followers, {scen.steps} steps of {dt:g} s, trigger '
        f'{result.trigger_name}; {result.wall_time:.2f} s wall, {rtf:.1f}x real time, '
        f'{1e6 * result.wall_time / (scen.steps * scen.agents):.1f} us per agent-step'
    )
    report(
        args,
        out,
        rows,
        {'scenario': scen.summary(), 'wall_time_s': result.wall_time, 'real_time_factor': rtf},
        (
            result.times,
            result.q,
            result.yd,
            result.applied,
            result.events,
            result.theta,
            scen.controller.T_rho,
            scen.metrics.nu,
            list(scen.joint_names),
        ),
        scen.name,
        outages=scen.outages,
        outage_rows=metrics_mod.result_outage_metrics(result),
    )
    return EXIT_OK
