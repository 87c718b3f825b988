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
Core speed: the hot path of every run, measured on this machine.

Prints a table and writes benchmarks/results/core_speed.json:
  * us per controller evaluation (a team batch of the paper's 3 agents),
  * us per Pinocchio forward-dynamics call (one arm, and the 3-arm team model),
  * us per agent-step (controller + trigger + adaptive law + RK4 of the arm),
  * the in-process paper scenario (3 followers, 10 s, dt 1 ms, RK4): wall time and real-time
    factor,
  * per agent-step cost for larger teams on a chain (the batch vectorises across agents).
Medians of repeated runs. Target: paper scenario >= 20x real time, aim 50x.

Usage: python benchmarks/core_speed.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import timeit

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

from _common import write_result  # noqa: E402
from multiagent_ptc.core import scenario as scenario_mod  # noqa: E402
from multiagent_ptc.core.agent import AgentBatch  # noqa: E402
from multiagent_ptc.core.metrics import format_table  # noqa: E402
from multiagent_ptc.core.simulator import simulate  # noqa: E402
import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402


def per_call_us(fn, number: int, repeat: int = 7) -> float:
    return statistics.median(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def chain_scenario(paper, N: int):
    A = np.zeros((N, N))
    for i in range(1, N):
        A[i, i - 1] = 1.0
    raw = dict(paper.raw)
    raw['graph'] = {'adjacency': A.tolist(), 'pinning': [1.0] + [0.0] * (N - 1)}
    return scenario_mod.from_dict(raw, source=paper.source)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('--quick', action='store_true', help='fewer repeats (for a smoke run)')
    args = ap.parse_args()
    reps = 3 if args.quick else 5
    paper = scenario_mod.load(os.path.join(REPO, 'config', 'paper.yaml'))
    rows = []

    # Pinocchio forward dynamics
    batch = AgentBatch(paper, range(paper.agents))
    arm = batch.plant
    q = np.full(arm.size * arm.dof, 0.3)
    v = np.full_like(q, -0.2)
    u = np.full_like(q, 1.0)
    single = AgentBatch(paper, [0]).plant
    rows.append(
        {
            'what': 'Pinocchio aba, one 2-link arm',
            'us': per_call_us(lambda: single.forward_dynamics(q[:2], v[:2], u[:2]), 20000),
            'target': '',
        }
    )
    rows.append(
        {
            'what': 'Pinocchio aba, 3-arm team model',
            'us': per_call_us(lambda: arm.forward_dynamics(q, v, u), 20000),
            'target': '',
        }
    )

    # one controller evaluation for the 3-agent batch at a typical state
    batch.x[:] = np.array([0.1, 0.2, 0.05, 0.1, 0.0, -0.1, 0.3, 0.1, 0.2, 0.1, -0.1, 0.2])
    leader = np.array([[0.1, 0.1], [1.0, 1.0]])
    nbr = batch.state().take(batch.slot_sources, axis=0)

    def controller_eval():
        # consensus error, RBF norms, M and M^-1, control law (steps 1-2 of AgentBatch.step)
        return batch.control(nbr, leader)

    c = per_call_us(controller_eval, 5000)
    rows.append({'what': 'controller evaluation, 3-agent batch', 'us': c, 'target': ''})
    rows.append({'what': 'controller evaluation, per agent', 'us': c / 3, 'target': ''})

    # the paper scenario end to end
    walls = []
    for _ in range(reps):
        r = simulate(paper)
        walls.append(r.wall_time)
    wall = statistics.median(walls)
    K = paper.steps
    rows.append(
        {
            'what': 'agent-step (paper scenario, in situ)',
            'us': wall / (K * paper.agents) * 1e6,
            'target': '',
        }
    )
    rows.append(
        {'what': 'paper scenario 10 s: wall time [s]', 'us': wall, 'target': '<= 0.5 (20x)'}
    )
    rtf = paper.simulation.horizon / wall
    rows.append(
        {'what': 'paper scenario: real-time factor', 'us': rtf, 'target': '>= 20 (aim 50)'}
    )

    # larger teams on a chain (per agent-step)
    for N in (10, 30):
        sc = chain_scenario(paper, N).with_changes({'simulation.horizon': 1.0})
        w = statistics.median(simulate(sc).wall_time for _ in range(max(1, reps - 2)))
        rows.append(
            {
                'what': f'agent-step, chain of {N} (1 s)',
                'us': w / (sc.steps * N) * 1e6,
                'target': '',
            }
        )

    print(
        f'core speed on {platform.node()} ({platform.processor() or platform.machine()}), '
        f'Python {platform.python_version()}, NumPy {np.__version__}, Pinocchio {pin.__version__}'
    )
    print(
        format_table(
            rows,
            [
                ('measurement', 'what', 's'),
                ('value (us unless stated)', 'us', '.2f'),
                ('target', 'target', 's'),
            ],
        )
    )
    met = rtf >= 20
    print(f'paper scenario: {rtf:.1f}x real time -> target 20x {"met" if met else "NOT met"}')
    out = write_result(
        'core_speed',
        {
            'python': platform.python_version(),
            'numpy': np.__version__,
            'pinocchio': pin.__version__,
            'rows': rows,
            'paper_real_time_factor': rtf,
        },
    )
    print(f'wrote {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
