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
The sweep.

The predefined-time claim put to the test over many initial states (``multiagent-ptc sweep``).

For every combination of T_rho, torque limit and dt given on the command line, the scenario is run
in process from ``--runs`` random initial states (each follower's q0 uniform in [-q_range,
q_range]^n and q0' uniform in [-dq_range, dq_range]^n) and ``--large`` states whose initial
tracking error is ``--large-error`` rad (q0 = y_d(0) + e u with u a random unit vector per
follower, at rest). Every run is scored on what the theorem promises: the settling time into ||y_i
- y_d|| <= nu (first t after which every follower stays inside, eq. (66)), whether it settles by
T_rho, whether it diverges (the simulator stops at a non-finite or runaway state), and the torque
it costs (max |tau| applied to the arm, and the share of agent-steps in which the torque limit
saturated a joint).

With ``--mismatch m`` every run's plant also differs from the model the controller assumes for M_i
(eq. 46): each follower's masses and lengths are scaled by factors drawn uniformly in [1 - m, 1 +
m] (``plant`` section of the scenario); ``--paper-initial`` keeps the scenario's own initial state
for every run, so that only the plant varies (the robustness study).

The runs of a configuration are stepped together as one batch of the same core as every other
command (:class:`~.core.agent.AgentBatch` with ``runs``: every run's followers are rows of one
batch, on a block-diagonal graph), which vectorises the control law and the bookkeeping across
runs; each run's numbers are those of ``simulate`` of that run alone (``--batch 1`` runs them so).
The batches are spread over the machine's cores (``--jobs``), or over the workers of a Dask
cluster (``--scheduler ADDRESS``, :mod:`multiagent_ptc.cluster`). The random states come from one
seeded generator, so a sweep is repeatable, and the same wherever its batches ran. Results: a
table per configuration on stdout, ``sweep.json`` (every run) and ``sweep_settling.png`` with
``--out``.
"""

from __future__ import annotations

from dataclasses import dataclass
import os

import numpy as np

from .cluster import cluster_threads, run_tasks
from .core.errors import SimulationDiverged

SETTLE_NU = (0.1, 0.05)  # the tolerances every sweep reports besides its own nu, so sweeps compare
SETTLE_MARGIN = 2.0  # a run lasts at least --within + this, so that a later exit from nu is seen


@dataclass
class Run:
    """One run of a sweep."""

    T_rho: float
    limit: float | None
    dt: float
    kind: str  # "random", "large" or "paper" (the scenario's own initial state)
    index: int
    diverged: bool
    diverged_at: float | None  # simulated time of the divergence
    settling_time: float | None  # team: max over followers; None if some follower never settles
    max_tau: float | None  # max |tau| applied to the arm (after the torque limit)
    saturated_share: float | None  # share of agent-steps with a saturated joint
    # per follower, the settling time into each tolerance of SETTLE_NU ("0.1", "0.05"; None: not
    # settled)
    agent_settling: dict | None = None


def initial_states(
    scen, runs: int, large: int, q_range: float, dq_range: float, large_error: float, seed: int
):
    """
    Return [(kind, index, q0 (N, n), dq0 (N, n))].

    ``runs`` random states and ``large`` large-error ones.
    """
    rng = np.random.default_rng(seed)
    N, n = scen.agents, scen.dof
    out = []
    for r in range(runs):
        out.append(
            (
                'random',
                r,
                rng.uniform(-q_range, q_range, (N, n)),
                rng.uniform(-dq_range, dq_range, (N, n)),
            )
        )
    y0 = np.asarray(scen.leader.value(0.0), dtype=float)
    for r in range(large):
        u = rng.normal(size=(N, n))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        out.append(('large', r, y0 + large_error * u, np.zeros((N, n))))
    return out


def _configured(scen, T_rho, limit, dt, horizon, nu, q0, dq0, scales):
    """Return the scenario of one run: the configuration, its initial state and plant if given."""
    changes = {
        'controller.T_rho': T_rho,
        'simulation.dt': dt,
        'simulation.horizon': horizon,
        'simulation.torque_limit': None if limit is None else float(limit),
        'metrics.nu': nu,
    }
    if q0 is not None:
        changes.update({'initial.q': q0.tolist(), 'initial.dq': dq0.tolist()})
    if scales is not None:
        changes.update(
            {'plant.mass_scale': scales[0].tolist(), 'plant.length_scale': scales[1].tolist()}
        )
    return scen.with_changes(changes)


def _scored(T_rho, limit, dt, kind, index, times, err, nu, max_tau, saturated_share) -> Run:
    """
    Score a run that did not diverge.

    From its tracking errors ``err`` (K+1, N) (metrics.tracking_error).
    """
    from .core.metrics import settling_times

    settle = settling_times(times, err, nu)
    team = None if any(s is None for s in settle) else max(settle)
    return Run(
        T_rho,
        limit,
        dt,
        kind,
        index,
        False,
        None,
        team,
        max_tau,
        saturated_share,
        {f'{v:g}': settling_times(times, err, v) for v in SETTLE_NU},
    )


def _one(args) -> Run:
    """Run one configuration from one initial state with ``simulate`` (in a worker process)."""
    scen, T_rho, limit, dt, horizon, nu, kind, index, q0, dq0, scales = args
    from .core.metrics import tracking_error
    from .core.simulator import simulate

    scen = _configured(scen, T_rho, limit, dt, horizon, nu, q0, dq0, scales)
    try:
        result = simulate(scen)
    except SimulationDiverged as exc:
        return Run(T_rho, limit, dt, kind, index, True, exc.time, None, None, None)
    limited = scen.simulation.torque_limit is not None
    err = tracking_error(result.q, result.yd)
    return _scored(
        T_rho,
        limit,
        dt,
        kind,
        index,
        result.times,
        err,
        nu,
        float(np.abs(result.applied).max()),
        float(result.saturated.mean()) if limited else 0.0,
    )


CHUNK = 12  # arms per Pinocchio model of a batch of runs (core.arm.ChunkedTeam): cheapest per arm
BATCH_BYTES = 1 << 28  # at most this many bytes of tracking errors (K+1 x rows floats) per batch


def _batch(args) -> list[Run]:
    """
    Run one configuration from several initial states as one batch.

    In a worker process: the runs' agents are the rows of one AgentBatch (``runs``), stepped
    together; each row computes what it computes in ``simulate`` of its run alone, so every run
    scores as in :func:`_one`. A run that diverges is scored at that step (the check of
    ``simulate``, per run) and its rows go on from its initial state, their results dropped, while
    the other runs continue.
    """
    scen, T_rho, limit, dt, horizon, nu, items = args
    from .core.agent import AgentBatch
    from .core.metrics import tracking_error

    runs = [
        _configured(scen, T_rho, limit, dt, horizon, nu, q0, dq0, sc)
        for _, _, q0, dq0, sc in items
    ]
    first = runs[0]
    R, N, n, K = len(runs), first.agents, first.dof, first.steps
    batch = AgentBatch(first, range(N), runs=runs, chunk=CHUNK)
    times = np.arange(K + 1) * dt
    yd, ydr = first.leader.sample(times)
    leader = np.stack((yd, ydr), axis=1)[:, None]  # as simulate() hands it to the batch
    limited = batch.limit is not None
    err = np.empty((K + 1, R * N))  # ||y_i - y_d|| of every row at t_0..t_K
    max_tau, saturated = np.zeros(R), np.zeros(R, dtype=np.int64)
    diverged_at: list[float | None] = [None] * R
    start_x, start_theta = batch.x.copy(), batch.theta.copy()
    RNn = R * N * n  # the runs' q's in batch.x
    for k in range(K):
        err[k] = tracking_error(batch.x[:RNn].reshape(1, R * N, n), yd[k:k + 1])[0]  # fmt: skip
        r = batch.step(k, batch.team_neighbour_array(), leader[k])
        np.maximum(max_tau, np.abs(r.applied).reshape(R, N * n).max(axis=1), out=max_tau)
        if limited:
            saturated += (r.tau != r.applied).any(axis=-1).reshape(R, N).sum(axis=1)
        if batch.check() is None:  # no run diverged at this step
            continue
        bad = batch.bad_rows().reshape(R, N).any(axis=1)
        for j in np.flatnonzero(bad):
            if diverged_at[j] is None:
                diverged_at[j] = (k + 1) * dt  # SimulationDiverged.time of simulate()
        rows = np.repeat(bad, N)
        x, theta = batch.x.copy(), batch.theta.copy()
        x.reshape(2, R * N, n)[:, rows] = start_x.reshape(2, R * N, n)[:, rows]
        theta[rows] = start_theta[rows]
        batch.x, batch.theta = x, theta
    err[K] = tracking_error(batch.x[:RNn].reshape(1, R * N, n), yd[K:K + 1])[0]  # fmt: skip
    out = []
    for j, (kind, index, *_) in enumerate(items):
        if diverged_at[j] is not None:
            out.append(Run(T_rho, limit, dt, kind, index, True, diverged_at[j], None, None, None))
        else:
            share = float(saturated[j] / (K * N)) if limited else 0.0
            out.append(
                _scored(
                    T_rho,
                    limit,
                    dt,
                    kind,
                    index,
                    times,
                    err[:, slice(j * N, (j + 1) * N)],
                    nu,
                    float(max_tau[j]),
                    share,
                )
            )
    return out


def settled_shares(runs: list[Run], within: float, agents: int) -> dict:
    """
    For each tolerance of SETTLE_NU.

    The share of runs whose every follower settled within ``within`` s (``within_<nu>``), of
    agent-runs (``agent_within_<nu>``) and per follower (``agent_within_<nu>_by_agent``, agent 1
    first); a diverged run's followers did not settle.
    """
    from .core.metrics import settled_within

    out = {}
    for v in SETTLE_NU:
        key = f'{v:g}'
        ok = [
            [settled_within(s, within) for s in r.agent_settling[key]]
            if r.agent_settling
            else [False] * agents
            for r in runs
        ]
        out[f'within_{key}'] = sum(all(row) for row in ok) / len(runs)
        out[f'agent_within_{key}'] = sum(map(sum, ok)) / (len(runs) * agents)
        out[f'agent_within_{key}_by_agent'] = [
            sum(row[a] for row in ok) / len(runs) for a in range(agents)
        ]
    return out


def summarize(runs: list[Run], within: float | None = 1.0, agents: int | None = None) -> dict:
    """
    Return the row of the table for the runs of one configuration (``within``.

    See :func:`settled_shares`; None: a horizon too short for them, not reported).
    """
    first = runs[0]
    if agents is None:
        agents = max(
            (len(next(iter(r.agent_settling.values()))) for r in runs if r.agent_settling),
            default=1,
        )
    ok = [r for r in runs if not r.diverged]
    settled = [r.settling_time for r in ok if r.settling_time is not None]
    taus = [r.max_tau for r in ok]

    def q(values, p):
        return float(np.percentile(values, p)) if values else None

    return {
        'T_rho': first.T_rho,
        'limit': 'none' if first.limit is None else f'{first.limit:g}',
        'dt': first.dt,
        'runs': len(runs),
        'diverged_share': sum(r.diverged for r in runs) / len(runs),
        'settled_share': len(settled) / len(runs),
        'by_T_rho_share': sum(1 for s in settled if s <= first.T_rho + 1e-12) / len(runs),
        'settle_p50': q(settled, 50),
        'settle_p90': q(settled, 90),
        'settle_max': max(settled) if settled else None,
        'max_tau_p50': q(taus, 50),
        'max_tau_max': max(taus) if taus else None,
        'saturated_share': float(np.mean([r.saturated_share for r in ok])) if ok else None,
        'within': within,
        **(settled_shares(runs, within, agents) if within is not None else {}),
    }


def sweep(
    scen,
    T_rhos,
    limits,
    dts,
    runs: int,
    large: int,
    horizon: float,
    nu: float,
    q_range: float = 1.5,
    dq_range: float = 2.0,
    large_error: float = 5.0,
    seed: int = 0,
    jobs: int | None = None,
    progress=None,
    mismatch: float = 0.0,
    paper_initial: bool = False,
    batch: int | None = None,
    scheduler: str | None = None,
) -> list[Run]:
    """
    Run every run of the sweep, as the module doc describes.

    ``batch``: runs stepped as one batch (None: a configuration's runs shared evenly by the jobs;
    1: each run on its own with ``simulate``). ``scheduler``: the address of a Dask scheduler
    whose workers run the batches (:mod:`multiagent_ptc.cluster`); the runs are the same.
    """
    if paper_initial:
        states = [('paper', r, None, None) for r in range(runs)]
    else:
        states = initial_states(scen, runs, large, q_range, dq_range, large_error, seed)
    rng = np.random.default_rng(
        seed + 1
    )  # its own stream: the same initial states with or without it
    scales = [
        (
            rng.uniform(1 - mismatch, 1 + mismatch, scen.agents),
            rng.uniform(1 - mismatch, 1 + mismatch, scen.agents),
        )
        if mismatch > 0
        else None
        for _ in states
    ]
    configs = [(T, lim, dt) for T in T_rhos for lim in limits for dt in dts]
    items = [(kind, i, q0, dq0, sc) for (kind, i, q0, dq0), sc in zip(states, scales)]
    if jobs is None and scheduler is not None:
        jobs = cluster_threads(scheduler)  # a batch at least for each of the cluster's threads
    jobs = max(1, jobs or os.cpu_count() or 1)
    if batch == 1 or scen.outages:  # run by run (the simulator's outage handling is per run)
        work, tasks = _one, [(scen, *c, horizon, nu, *it) for c in configs for it in items]
    else:  # each configuration's runs in batches, at least one per job, their errors within bounds
        fit = BATCH_BYTES // ((max(int(round(horizon / dt)) for dt in dts) + 1) * scen.agents * 8)
        size = max(1, min(batch or len(items), -(-len(items) // jobs), fit))
        work = _batch
        tasks = [
            (scen, *c, horizon, nu, items[a:][:size])
            for c in configs
            for a in range(0, len(items), size)
        ]
    total = len(configs) * len(items)
    finished = 0

    def done(result) -> None:  # as each task ends, wherever it ran (in any order on a cluster)
        nonlocal finished
        finished += len(result) if isinstance(result, list) else 1
        if progress:
            progress(finished, total)

    out = []
    for r in run_tasks(work, tasks, jobs, scheduler, done):
        out.extend(r if isinstance(r, list) else [r])
    return out


def settling_figure(out_dir: str, table: list[dict], runs: list[Run]) -> str:
    """Settling times per configuration (box plots), with T_rho marked: sweep_settling.png."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    keys = [(row['T_rho'], row['limit'], row['dt']) for row in table]
    data, labels = [], []
    for T, lim, dt in keys:
        lim_v = None if lim == 'none' else float(lim)
        vals = [
            r.settling_time
            for r in runs
            if r.T_rho == T and r.limit == lim_v and r.dt == dt and r.settling_time is not None
        ]
        data.append(vals if vals else [float('nan')])
        labels.append(f'T={T:g}\nlim={lim}\ndt={dt:g}')
    fig, ax = plt.subplots(figsize=(max(6, 1.1 * len(keys)), 4.5))
    ax.boxplot(data, showfliers=True)
    ax.set_xticks(range(1, len(keys) + 1), labels, fontsize=7)
    for i, (T, _, _) in enumerate(keys, start=1):
        ax.plot(
            [i - 0.4, i + 0.4], [T, T], color='tab:red', lw=1.5, label='T_rho' if i == 1 else None
        )
    ax.set_ylabel('settling time into nu [s]')
    ax.set_title('Settling times over the initial states (runs that settled)')
    ax.legend(loc='upper left')
    fig.tight_layout()
    path = os.path.join(out_dir, 'sweep_settling.png')
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
