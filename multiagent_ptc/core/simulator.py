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

"""The centralized simulator: all followers in one process, stepped by the shared agent code."""

from __future__ import annotations

from dataclasses import dataclass
import time
from typing import Callable

import numpy as np

from .agent import AgentBatch
from .errors import SimulationDiverged
from .outage import HeldInputs
from .scenario import Scenario


@dataclass
class Result:
    """
    A run's samples.

    q, dq (K+1, N, n) at t_0..t_K; tau (held, before saturation) and applied (K, N, n) over [t_k,
    t_k+1); events (K, N); theta (K+1, N); yd, yd_rate (K+1, n).
    """

    scenario: Scenario
    times: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    yd: np.ndarray
    yd_rate: np.ndarray
    tau: np.ndarray
    applied: np.ndarray
    events: np.ndarray
    theta: np.ndarray
    wall_time: float = 0.0
    trigger_name: str = ''

    @property
    def saturated(self) -> np.ndarray:
        """(K, N): some joint's held input exceeded the torque limit."""
        return (self.tau != self.applied).any(axis=-1)


def simulate(
    scenario: Scenario,
    progress: Callable[[int, int], None] | None = None,
    progress_every: int = 1000,
) -> Result:
    """Run the scenario in process; raise SimulationDiverged at the first bad step."""
    batch = AgentBatch(scenario, range(scenario.agents))
    K, N, n, dt = scenario.steps, scenario.agents, scenario.dof, scenario.simulation.dt
    times = np.arange(K + 1) * dt
    yd, ydr = scenario.leader.sample(times)
    # per step: x = [q; q'] (see Integrator), theta_hat, held and applied input, events. Every
    # array the batch hands out is fresh or never modified afterwards, so the loop keeps references
    # and stacks once.
    xs, theta, tau, applied, events = [], [], [], [], []
    leader = np.stack((yd, ydr), axis=1)[:, None]  # (K+1, 1, 2, n): one sample shared by the batch
    step, check, nbrs = batch.step, batch.check, batch.team_neighbour_array
    if (
        scenario.outages
    ):  # cut links hold their last received sample (core/outage.py); else the plain loop
        step = _held_step(batch, scenario, leader[0])
    limited = batch.limit is not None
    start = time.perf_counter()
    for k in range(K):
        xs.append(batch.x)
        r = step(k, nbrs(), leader[k])
        theta.append(r.theta)
        tau.append(r.tau)
        events.append(r.events)
        if limited:
            applied.append(r.applied)
        bad = check()
        if bad is not None:
            raise SimulationDiverged(
                k + 1, (k + 1) * dt, batch.ids[bad[0]], bad[1], batch.divergence_hint(bad[1])
            )
        if progress is not None and (k + 1) % progress_every == 0:
            progress(k + 1, K)
    xs.append(batch.x)
    theta.append(batch.theta)
    XV = np.array(xs).reshape(K + 1, 2, N, n)
    q, dq = XV[:, 0].copy(), XV[:, 1].copy()
    theta = np.array(theta, dtype=float).reshape(K + 1, N)
    tau = np.array(tau, dtype=float).reshape(K, N, n)
    applied = np.array(applied, dtype=float).reshape(K, N, n) if limited else tau
    events = np.array(events, dtype=bool).reshape(K, N)
    wall = time.perf_counter() - start
    return Result(
        scenario, times, q, dq, yd, ydr, tau, applied, events, theta, wall, batch.trigger.name
    )


def _held_step(batch: AgentBatch, scenario: Scenario, leader0: np.ndarray):
    """
    Run ``batch.step`` with the inputs of cut links replaced by their held samples.

    See core/outage.py.
    """
    slot_masks = batch.graph_rows[:, batch.slots:2 * batch.slots]  # fmt: skip
    hold = HeldInputs(
        scenario.outages,
        batch.ids,
        batch.slot_sources,
        slot_masks,
        scenario.steps,
        batch.team_neighbour_array(),
        leader0,
    )
    step = batch.step

    def held_step(k, nbr, leader):
        return step(k, *hold(k, nbr, leader))

    held_step.hold = hold
    return held_step


# bytes a small NumPy array object takes beyond its data (object header, shape and strides;
# measured with tracemalloc on NumPy 1.26-2.x): simulate() keeps several such arrays per step until
# it stacks them
ARRAY_OVERHEAD = 160
# a view's object without its data, and a list's without its slots (sys.getsizeof, CPython 3.11)
VIEW_OVERHEAD = 112
LIST_OVERHEAD = 56


def memory_estimate(scenario: Scenario) -> int:
    """
    Bytes :func:`simulate` holds at its peak for ``scenario`` (some 5-15 % above what it measures).

    Per step what the loop keeps (x, theta, tau, events, applied with a torque limit, a list
    slot each), the stacked result (q, dq, theta, tau, applied, events), the leader's samples and
    times, and with outages the cut masks of core/outage.py (K x N x slots, bool). Lets a caller
    refuse a run that cannot fit before it starts.
    """
    K, N, n = scenario.steps, scenario.agents, scenario.dof
    f, o = 8, ARRAY_OVERHEAD
    limited = scenario.simulation.torque_limit is not None
    inputs = 2 if limited else 1  # tau, and applied when it differs from tau
    # x and the inputs are arrays of their own; theta a view of the step's output; events a list
    kept = (
        (2 * N * n * f + o)
        + (N * f + VIEW_OVERHEAD)
        + inputs * (N * n * f + o)
        + (LIST_OVERHEAD + 8 * N)
        + (3 + inputs) * 8
    )
    stacked = (
        2 * (2 * N * n * f) + N * f + inputs * N * n * f + N
    )  # XV, then q and dq copied out of it
    leader = (1 + 4 * n) * f  # times, y_d, y_d', and both stacked for the batch
    masks = (N * N + N) if scenario.outages else 0
    return int((K + 1) * (kept + stacked + leader + masks))
