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

"""``multiagent-ptc rerun``: re-run one follower in process against a bag's inputs and compare."""

from __future__ import annotations

from .common import check_file, EXIT_OK, load_recorded, NONNEG, POSITIVE_INT, write_json
from ..core.modes import LOCKSTEP


def register(sub) -> None:
    sp = sub.add_parser(
        'rerun', help="re-run one follower in process against a bag's inputs and compare"
    )
    sp.add_argument('bag', help='bag folder recorded by scripts/launch_team.sh')
    sp.add_argument(
        '--agent', type=POSITIVE_INT, required=True, help='the follower to re-run, 1..N'
    )
    sp.add_argument('--scenario', help='scenario file (default: the copy stored in the bag)')
    sp.add_argument(
        '--tolerance',
        type=NONNEG,
        help='agreement tolerance (default 1e-9 lockstep, 1e-3 realtime)',
    )
    sp.add_argument('--json', help='write the report to this JSON file')
    sp.set_defaults(func=run)


def check_match(scen, constants: dict, source: str) -> None:
    """Check that the scenario a bag is re-run with has the bag's followers and joints (and dt)."""
    from ..core.errors import ConfigError

    got = {'agents': scen.agents, 'joints': scen.dof, 'dt': scen.simulation.dt}
    want = {
        'agents': constants.get('agents'),
        'joints': constants.get('dof'),
        'dt': constants.get('dt'),
    }
    bad = [k for k in got if want[k] is not None and got[k] != want[k]]
    if bad:
        raise ConfigError(
            '--scenario',
            'the scenario does not match the bag: '
            + ', '.join(f'{k} {got[k]:g} in the scenario, {want[k]:g} in the bag' for k in bad),
            source,
        )


def run(args) -> int:
    """Re-run one follower against the bag's inputs; exit 0 if it agrees, 1 where it diverges."""
    from ..rerun import rerun, scenario_of_bag

    if args.json:
        check_file(args.json, '--json')
    recorded = load_recorded(args.bag)
    scen = scenario_of_bag(args.bag, args.scenario)
    check_match(scen, recorded.constants, args.scenario or args.bag)
    lockstep = recorded.constants.get('mode') == LOCKSTEP
    tol = args.tolerance if args.tolerance is not None else (1e-9 if lockstep else 1e-3)
    rep = rerun(recorded, scen, args.agent, tol)
    print(rep.summary())
    for note in rep.notes:
        print(f'note: {note}')
    if args.json:
        from dataclasses import asdict

        write_json(args.json, asdict(rep))
    return EXIT_OK if rep.agrees else 1
