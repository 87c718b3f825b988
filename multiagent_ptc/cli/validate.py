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

"""``multiagent-ptc validate``: check a scenario file and print a summary."""

from __future__ import annotations

from .common import EXIT_OK, load_scenario, scenario_args


def register(sub) -> None:
    sp = sub.add_parser('validate', help='check a scenario file and print a summary')
    scenario_args(sp)
    sp.add_argument('--agents', action='store_true', help='print only the number of followers')
    sp.set_defaults(func=run)


def run(args) -> int:
    scen = load_scenario(args.scenario, args.set)
    if args.agents:  # for scripts: just the number of followers
        print(scen.agents)
        return EXIT_OK
    g, dt = scen.graph, scen.simulation.dt
    print(
        f'{args.scenario}: ok ({scen.agents} followers, {scen.dof} joints, {scen.steps} steps of '
        f'{dt:g} s, trigger {scen.trigger.type}, gamma {scen.controller.gamma:.4f}, sigma(L+B) '
        f'{g.min_singular_value():.4f}'
        + (f'; outages: {"; ".join(e.label() for e in scen.outages)}' if scen.outages else '')
        + ')'
    )
    return EXIT_OK
