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
  * us per agent-step (controller + trigger + adaptive law + RK4 of the arm), and the share of it
    that the Pinocchio calls of a step (M, M^-1, 4 ABA) take, measured alone at the run's states,
  * the in-process paper scenario (3 followers, 10 s, dt 1 ms, RK4): wall and CPU time, real-time
    factor,
  * an agent-step in a batch of one, as a node (and each follower of a follower_host) steps it,
    against the same agents in one batch,
  * per agent-step cost for larger teams on a chain (the batch vectorises across agents),
  * the sweep (3 s runs, torque limit 200): seconds per run run by run and batched in one process,
    the Pinocchio calls alone per run of the batch, and the command
    ``multiagent-ptc sweep config/paper.yaml --runs 1000 --horizon 3 --torque-limit 200`` itself.
Medians of repeated runs; the ratios within one run are what to compare on a shared machine.
Targets: paper scenario >= 50x real time; the sweep command <= 30 s.

Usage: python benchmarks/core_speed.py [--quick] [--sweep-runs R]
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import resource
import statistics
import subprocess
import sys
import time
import timeit

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

from _common import write_result  # noqa: E402
from multiagent_ptc import sweep as sweep_mod  # noqa: E402
from multiagent_ptc.core import scenario as scenario_mod  # noqa: E402
from multiagent_ptc.core.agent import AgentBatch  # noqa: E402
from multiagent_ptc.core.metrics import format_table  # noqa: E402
from multiagent_ptc.core.simulator import simulate  # noqa: E402
import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

SWEEP = [
    'sweep',
    os.path.join(REPO, 'config', 'paper.yaml'),
    '--horizon',
    '3',
    '--torque-limit',
    '200',
]


def per_call_us(fn, number: int, repeat: int = 7) -> float:
    return statistics.median(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def chain_scenario(paper, N: int):
    A = np.zeros((N, N))
    for i in range(1, N):
        A[i, i - 1] = 1.0
    raw = dict(paper.raw)
    raw['graph'] = {'adjacency': A.tolist(), 'pinning': [1.0] + [0.0] * (N - 1)}
    return scenario_mod.from_dict(raw, source=paper.source)


def pinocchio_step_us(batch, q, dq, steps: int | None = None) -> float:
    """
    Time the Pinocchio calls of one step alone.

    Microseconds per step of the Pinocchio calls of AgentBatch.step alone (M and M^-1 of the model,
    4 ABA of the plant), at the states q, dq (K+1, N, n) of a run, under a zero input.
    """
    model, forward = batch.model, batch.plant.forward
    states = [(a.reshape(-1).copy(), b.reshape(-1).copy()) for a, b in zip(q[:steps], dq[:steps])]
    u = np.zeros_like(states[0][0])
    t0 = time.perf_counter()
    for x, v in states:
        model.mass_and_inverse(x)
        for _ in range(4):
            forward(x, v, u)
    return (time.perf_counter() - t0) / len(states) * 1e6


def node_batch_us(paper, steps: int = 1000, repeat: int = 5) -> tuple[float, float]:
    """
    Return µs per agent-step, each follower in a batch of its own (a node's) and in one batch.

    The same agents and inputs (every neighbour slot and the leader held at a fixed state), in
    turn: ``repeat`` times ``steps`` steps of three 1-agent batches, then of one 3-agent batch.
    """
    N = paper.agents
    leader = np.array([[0.1, 0.1], [0.0, 0.0]])
    fixed = np.array([[0.1, 0.1], [0.0, 0.0]])
    ones, teams = [], []
    for _ in range(repeat):
        singles = [AgentBatch(paper, [i]) for i in range(N)]
        team = AgentBatch(paper, range(N))
        nbr1 = np.broadcast_to(fixed, (1, singles[0].slots, 2, paper.dof)).copy()
        nbrN = np.broadcast_to(fixed, (N, team.slots, 2, paper.dof)).copy()
        t0 = time.perf_counter()
        for k in range(steps):
            for b in singles:
                b.step(k, nbr1, leader)
        ones.append((time.perf_counter() - t0) / (steps * N) * 1e6)
        t0 = time.perf_counter()
        for k in range(steps):
            team.step(k, nbrN, leader)
        teams.append((time.perf_counter() - t0) / (steps * N) * 1e6)
    return statistics.median(ones), statistics.median(teams)


def sweep_speed(paper, runs: int, quick: bool = False):
    """
    Measure the sweep's rows.

    Seconds per run run by run (``batch=1``) and batched (one process), the
    Pinocchio calls of the batch alone, and the command of the target (its own process, all
    cores).
    """
    horizon, limit, T = 3.0, 200.0, paper.controller.T_rho
    one_runs, batch_runs = (2, 20) if quick else (6, 100)
    kw = {'horizon': horizon, 'nu': paper.metrics.nu, 'large': 0, 'jobs': 1}
    dt, nu = paper.simulation.dt, paper.metrics.nu
    # Pinocchio alone on the chunked teams of a batch of the same runs, at their initial states
    states = sweep_mod.initial_states(paper, batch_runs, 0, 1.5, 2.0, 5.0, 0)
    scens = [
        sweep_mod._configured(paper, T, limit, dt, horizon, nu, q0, dq0, None)
        for _, _, q0, dq0 in states
    ]
    batch = AgentBatch(scens[0], range(paper.agents), runs=scens, chunk=sweep_mod.CHUNK)
    x = batch.x.reshape(2, 1, -1)
    per_run = horizon / dt / batch_runs * 1e-6  # s per run from us per step of the batch
    ones, batches, pins = [], [], []
    for _ in range(1 if quick else 3):  # in turn, as for the paper scenario
        t0 = time.perf_counter()
        sweep_mod.sweep(paper, [T], [limit], [dt], runs=one_runs, batch=1, **kw)
        ones.append((time.perf_counter() - t0) / one_runs)
        t0 = time.perf_counter()
        sweep_mod.sweep(paper, [T], [limit], [dt], runs=batch_runs, **kw)
        batches.append((time.perf_counter() - t0) / batch_runs)
        pins.append(
            pinocchio_step_us(batch, np.repeat(x[0:1], 300, 0), np.repeat(x[1:2], 300, 0))
            * per_run
        )
    one, batched, pin_run = (statistics.median(v) for v in (ones, batches, pins))
    # the command, as a user runs it
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    res = subprocess.run(
        [sys.executable, '-m', 'multiagent_ptc.cli', *SWEEP, '--runs', str(runs)],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=True,
    )
    command_wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    total = int(re.search(r'(\d+) runs in ([\d.]+) s', res.stdout).group(1))
    rows = [
        ('sweep run of 3 s (limit 200), run by run [s]', one, ''),
        (f'sweep run of 3 s, batch of {batch_runs} runs [s]', batched, ''),
        ('  run by run / batched', one / batched, ''),
        ('  Pinocchio calls alone, per run of the batch [s]', pin_run, ''),
        ('  Pinocchio share of the batched run [%]', 100 * pin_run / batched, ''),
        (f'  {total} runs batched, one core (estimate) [s]', total * batched, ''),
        (f'  {total} runs, Pinocchio alone, one core (estimate) [s]', total * pin_run, ''),
        (f'sweep command, --runs {runs}: wall time [s]', command_wall, '<= 30'),
        ('  its CPU time, all processes [s]', cpu, ''),
    ]
    command = SWEEP[:1] + ['config/paper.yaml', '--runs', str(runs)] + SWEEP[2:]
    info = {
        'command': 'multiagent-ptc ' + ' '.join(command),
        'runs': total,
        'command_wall': command_wall,
        'command_cpu': cpu,
        'run_by_run_s_per_run': one,
        'batched_s_per_run': batched,
        'pinocchio_s_per_run': pin_run,
    }
    return [{'what': w, 'us': v, 'target': t} for w, v, t in rows], info


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('--quick', action='store_true', help='fewer repeats (for a smoke run)')
    ap.add_argument(
        '--sweep-runs', type=int, default=1000, help='--runs of the sweep command (default 1000)'
    )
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

    # the paper scenario end to end (wall time, and the CPU time the process got)
    # and the Pinocchio calls of its steps (crba, computeMinverse, 4 ABA) alone at the run's
    # states,
    # measured in turn with it, so that the share is one of the same moments of a shared machine
    walls, cpus, pins = [], [], []
    team = AgentBatch(paper, range(paper.agents))
    for _ in range(reps):
        c0 = time.process_time()
        r = simulate(paper)
        cpus.append(time.process_time() - c0)
        walls.append(r.wall_time)
        pins.append(pinocchio_step_us(team, r.q, r.dq) / paper.agents)
    wall, cpu, pin_us = statistics.median(walls), statistics.median(cpus), statistics.median(pins)
    K = paper.steps
    step_us = wall / (K * paper.agents) * 1e6
    rows.append({'what': 'agent-step (paper scenario, in situ)', 'us': step_us, 'target': ''})
    rows.append(
        {'what': 'paper scenario 10 s: wall time [s]', 'us': wall, 'target': '<= 0.2 (50x)'}
    )
    rtf = paper.simulation.horizon / wall
    rows.append({'what': 'paper scenario: real-time factor', 'us': rtf, 'target': '>= 50'})
    rows.append(
        {
            'what': 'paper scenario: real-time factor, CPU time',
            'us': paper.simulation.horizon / cpu,
            'target': '>= 50',
        }
    )
    rows.append({'what': 'Pinocchio calls of an agent-step, alone', 'us': pin_us, 'target': ''})
    rows.append(
        {'what': '  share of the agent-step [%]', 'us': 100 * pin_us / step_us, 'target': ''}
    )

    # a node steps its follower in a batch of one; a follower_host steps each of its own so
    one, together = node_batch_us(paper, repeat=reps)
    rows.append({'what': "agent-step in a batch of one (a node's)", 'us': one, 'target': ''})
    rows.append(
        {'what': 'agent-step, the same 3 agents in one batch', 'us': together, 'target': ''}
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

    sweep_rows, sweep_info = sweep_speed(paper, args.sweep_runs, quick=args.quick)
    rows += sweep_rows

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
    met = 'met' if rtf >= 50 else 'NOT met'
    print(f'paper scenario: {rtf:.1f}x real time -> target 50x {met}')
    wall_s = sweep_info['command_wall']
    print(
        f'{sweep_info["command"]}: {wall_s:.1f} s -> target 30 s (1000 runs) '
        f'{"met" if wall_s <= 30 and args.sweep_runs >= 1000 else "NOT met"}'
    )
    out = write_result(
        'core_speed',
        {
            'python': platform.python_version(),
            'numpy': np.__version__,
            'pinocchio': pin.__version__,
            'rows': rows,
            'paper_real_time_factor': rtf,
            'sweep': sweep_info,
        },
    )
    print(f'wrote {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
