"""The centralized simulator: all followers in one process, stepped by the shared agent code."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .agent import AgentBatch
from .errors import SimulationDiverged
from .scenario import Scenario


@dataclass
class Result:
    """A run's samples: q, dq (K+1, N, n) at t_0..t_K; tau (held, before saturation) and applied
    (K, N, n) over [t_k, t_k+1); events (K, N); theta (K+1, N); yd, yd_rate (K+1, n)."""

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
    trigger_name: str = ""

    @property
    def saturated(self) -> np.ndarray:
        """(K, N): some joint's held input exceeded the torque limit."""
        return (self.tau != self.applied).any(axis=-1)


def simulate(scenario: Scenario, progress: Callable[[int, int], None] | None = None,
             progress_every: int = 1000) -> Result:
    """Run the scenario in process; raise SimulationDiverged at the first bad step."""
    batch = AgentBatch(scenario, range(scenario.agents))
    K, N, n, dt = scenario.steps, scenario.agents, scenario.dof, scenario.dt
    times = np.arange(K + 1) * dt
    yd, ydr = scenario.leader.sample(times)
    q = np.empty((K + 1, N, n))
    dq = np.empty((K + 1, N, n))
    tau = np.empty((K, N, n))
    applied = np.empty((K, N, n))
    events = np.zeros((K, N), dtype=bool)
    theta = np.empty((K + 1, N))
    src = batch.slot_sources
    leader = np.stack((yd, ydr), axis=1)  # (K+1, 2, n)
    start = time.perf_counter()
    for k in range(K):
        r = batch.step(k, batch.state().take(src, axis=0), leader[k])
        q[k], dq[k], theta[k], tau[k], events[k] = r.q, r.v, r.theta, r.tau, r.events
        if batch.limit is not None:
            applied[k] = r.applied
        bad = batch.check()
        if bad is not None:
            raise SimulationDiverged(k + 1, (k + 1) * dt, batch.ids[bad[0]], bad[1])
        if progress is not None and (k + 1) % progress_every == 0:
            progress(k + 1, K)
    q[K], dq[K], theta[K] = batch.q.reshape(N, n), batch.v.reshape(N, n), batch.theta
    if batch.limit is None:
        applied = tau
    wall = time.perf_counter() - start
    return Result(scenario, times, q, dq, yd, ydr, tau, applied, events, theta, wall, batch.trigger.name)
