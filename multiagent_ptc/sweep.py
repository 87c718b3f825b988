"""``multiagent-ptc sweep``: the predefined-time claim put to the test over many initial states.

For every combination of T_rho, torque limit and dt given on the command line, the scenario is run
in process from ``--runs`` random initial states (each follower's q0 uniform in [-q_range, q_range]^n
and q0' uniform in [-dq_range, dq_range]^n) and ``--large`` states whose initial tracking error is
``--large-error`` rad (q0 = y_d(0) + e u with u a random unit vector per follower, at rest). Every run
is scored on what the theorem promises: the settling time into ||y_i - y_d|| <= nu (first t after which
every follower stays inside, eq. (66)), whether it settles by T_rho, whether it diverges (the simulator
stops at a non-finite or runaway state), and the torque it costs (max |tau| applied to the arm, and
the share of agent-steps in which the torque limit saturated a joint).

With ``--mismatch m`` every run's plant also differs from the model the controller assumes for M_i
(eq. 46): each follower's masses and lengths are scaled by factors drawn uniformly in [1 - m, 1 + m]
(``plant`` section of the scenario); ``--paper-initial`` keeps the scenario's own initial state for
every run, so that only the plant varies (the robustness study).

Each run is one ``simulate`` of the same core as every other command; runs are spread over the
machine's cores (``--jobs``). The random states come from one seeded generator, so a sweep is
repeatable. Results: a table per configuration on stdout, ``sweep.json`` (every run) and
``sweep_settling.png`` with ``--out``.
"""

from __future__ import annotations

import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass

import numpy as np

from .core.errors import ScenarioError, SimulationDiverged

SWEEP_COLUMNS = [
    ("T_rho", "T_rho", "g"), ("limit", "limit", "s"), ("dt", "dt", "g"), ("runs", "runs", "d"),
    ("diverged", "diverged_share", "%"), ("settled", "settled_share", "%"), ("by T_rho", "by_T_rho_share", "%"),
    ("settle p50 [s]", "settle_p50", "t"), ("p90 [s]", "settle_p90", "t"), ("max [s]", "settle_max", "t"),
    ("max|tau| p50", "max_tau_p50", ".0f"), ("max|tau| max", "max_tau_max", ".0f"), ("sat steps", "saturated_share", "%"),
]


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


def _parse_list(text: str, what: str, allow_none: bool = False) -> list:
    out = []
    for part in text.split(","):
        part = part.strip()
        if allow_none and part.lower() in ("none", "off", "no"):
            out.append(None)
            continue
        try:
            value = float(part)
        except ValueError:
            raise ScenarioError(what, "must be a comma-separated list of numbers" + (" or none" if allow_none else ""),
                                text) from None
        if not math.isfinite(value) or value <= 0:
            raise ScenarioError(what, "values must be finite and > 0", text)
        out.append(value)
    return out


def initial_states(scen, runs: int, large: int, q_range: float, dq_range: float, large_error: float, seed: int):
    """[(kind, index, q0 (N, n), dq0 (N, n))]: ``runs`` random states and ``large`` large-error ones."""
    rng = np.random.default_rng(seed)
    N, n = scen.agents, scen.dof
    out = []
    for r in range(runs):
        out.append(("random", r, rng.uniform(-q_range, q_range, (N, n)), rng.uniform(-dq_range, dq_range, (N, n))))
    y0 = np.asarray(scen.leader.value(0.0), dtype=float)
    for r in range(large):
        u = rng.normal(size=(N, n))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        out.append(("large", r, y0 + large_error * u, np.zeros((N, n))))
    return out


def _one(args) -> Run:
    """Run one configuration from one initial state (in a worker process)."""
    raw, source, T_rho, limit, dt, horizon, nu, kind, index, q0, dq0, scales = args
    from .core.metrics import result_metrics
    from .core.scenario import from_dict
    from .core.simulator import simulate

    raw = dict(raw)
    raw["controller"] = {**raw["controller"], "T_rho": T_rho}
    raw["simulation"] = {**raw["simulation"], "dt": dt, "horizon": horizon,
                         "torque_limit": None if limit is None else float(limit)}
    raw["metrics"] = {**(raw.get("metrics") or {}), "nu": nu}
    if q0 is not None:
        raw["initial"] = {"q": q0.tolist(), "dq": dq0.tolist()}
    if scales is not None:
        raw["plant"] = {"mass_scale": scales[0].tolist(), "length_scale": scales[1].tolist()}
    scen = from_dict(raw, source=source)
    try:
        result = simulate(scen)
    except SimulationDiverged as exc:
        return Run(T_rho, limit, dt, kind, index, True, exc.time, None, None, None)
    rows = result_metrics(result)
    settle = [r.settling_time for r in rows]
    return Run(T_rho, limit, dt, kind, index, False, None, None if any(s is None for s in settle) else max(settle),
               float(np.abs(result.applied).max()),
               float(result.saturated.mean()) if scen.torque_limit is not None else 0.0)


def summarize(runs: list[Run]) -> dict:
    """The row of the table for the runs of one configuration."""
    first = runs[0]
    ok = [r for r in runs if not r.diverged]
    settled = [r.settling_time for r in ok if r.settling_time is not None]
    taus = [r.max_tau for r in ok]

    def q(values, p):
        return float(np.percentile(values, p)) if values else None

    return {
        "T_rho": first.T_rho, "limit": "none" if first.limit is None else f"{first.limit:g}", "dt": first.dt,
        "runs": len(runs), "diverged_share": sum(r.diverged for r in runs) / len(runs),
        "settled_share": len(settled) / len(runs),
        "by_T_rho_share": sum(1 for s in settled if s <= first.T_rho + 1e-12) / len(runs),
        "settle_p50": q(settled, 50), "settle_p90": q(settled, 90), "settle_max": max(settled) if settled else None,
        "max_tau_p50": q(taus, 50), "max_tau_max": max(taus) if taus else None,
        "saturated_share": float(np.mean([r.saturated_share for r in ok])) if ok else None,
    }


def sweep(scen, T_rhos, limits, dts, runs: int, large: int, horizon: float, nu: float, q_range: float = 1.5,
          dq_range: float = 2.0, large_error: float = 5.0, seed: int = 0, jobs: int | None = None,
          progress=None, mismatch: float = 0.0, paper_initial: bool = False) -> list[Run]:
    """Every run of the sweep (see the module doc)."""
    if paper_initial:
        states = [("paper", r, None, None) for r in range(runs)]
    else:
        states = initial_states(scen, runs, large, q_range, dq_range, large_error, seed)
    rng = np.random.default_rng(seed + 1)  # its own stream: the same initial states with or without it
    scales = [(rng.uniform(1 - mismatch, 1 + mismatch, scen.agents), rng.uniform(1 - mismatch, 1 + mismatch, scen.agents))
              if mismatch > 0 else None for _ in states]
    tasks = [(scen.raw, scen.source, T, lim, dt, horizon, nu, kind, i, q0, dq0, sc)
             for T in T_rhos for lim in limits for dt in dts for (kind, i, q0, dq0), sc in zip(states, scales)]
    jobs = max(1, jobs or os.cpu_count() or 1)
    out = []
    if jobs == 1:
        for t in tasks:
            out.append(_one(t))
            if progress:
                progress(len(out), len(tasks))
        return out
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        for r in pool.map(_one, tasks, chunksize=4):
            out.append(r)
            if progress:
                progress(len(out), len(tasks))
    return out


def settling_figure(out_dir: str, table: list[dict], runs: list[Run]) -> str:
    """Settling times per configuration (box plots), with T_rho marked: sweep_settling.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = [(row["T_rho"], row["limit"], row["dt"]) for row in table]
    data, labels = [], []
    for T, lim, dt in keys:
        lim_v = None if lim == "none" else float(lim)
        vals = [r.settling_time for r in runs if r.T_rho == T and r.limit == lim_v and r.dt == dt
                and r.settling_time is not None]
        data.append(vals if vals else [float("nan")])
        labels.append(f"T={T:g}\nlim={lim}\ndt={dt:g}")
    fig, ax = plt.subplots(figsize=(max(6, 1.1 * len(keys)), 4.5))
    ax.boxplot(data, showfliers=True)
    ax.set_xticks(range(1, len(keys) + 1), labels, fontsize=7)
    for i, (T, _, _) in enumerate(keys, start=1):
        ax.plot([i - 0.4, i + 0.4], [T, T], color="tab:red", lw=1.5, label="T_rho" if i == 1 else None)
    ax.set_ylabel("settling time into nu [s]")
    ax.set_title("Settling times over the initial states (runs that settled)")
    ax.legend(loc="upper left")
    fig.tight_layout()
    path = os.path.join(out_dir, "sweep_settling.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def cmd_sweep(args) -> int:
    from .cli import _load, _progress
    from .commands import _write_json, scenario_summary
    from .core.metrics import format_table

    scen = _load(args.scenario, args.set)
    T_rhos = _parse_list(args.T_rho, "--T-rho") if args.T_rho else [scen.controller.T_rho]
    limits = _parse_list(args.torque_limit, "--torque-limit", allow_none=True) if args.torque_limit else [None]
    dts = _parse_list(args.dt, "--dt") if args.dt else [scen.dt]
    horizon = args.horizon if args.horizon is not None else scen.horizon
    nu = args.nu if args.nu is not None else scen.nu
    for name, value in (("--runs", args.runs), ("--large", args.large)):
        if value < 0:
            raise ScenarioError(name, "must be >= 0", value)
    if not (math.isfinite(args.mismatch) and 0 <= args.mismatch < 1):
        raise ScenarioError("--mismatch", "must be in [0, 1) (a relative change of masses and lengths)", args.mismatch)
    if args.paper_initial:
        args.large = 0
    if args.runs + args.large == 0:
        raise ScenarioError("--runs", "at least one run is needed (--runs or --large)", 0)
    for name, value in (("--horizon", horizon), ("--nu", nu), ("--q-range", args.q_range), ("--dq-range", args.dq_range),
                        ("--large-error", args.large_error)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ScenarioError(name, "must be a finite number > 0", value)
    if any(horizon < T for T in T_rhos):
        raise ScenarioError("--horizon", "must be at least the largest T_rho (the claim is about t >= T_rho)", horizon)
    total = len(T_rhos) * len(limits) * len(dts) * (args.runs + args.large)
    states = (f"the scenario's initial state x {args.runs}" if args.paper_initial
              else f"{args.runs} random + {args.large} large initial states")
    plant = f", plant masses and lengths x U[{1 - args.mismatch:g}, {1 + args.mismatch:g}]" if args.mismatch else ""
    print(f"sweep {scen.name}: {len(T_rhos)} T_rho x {len(limits)} torque limits x {len(dts)} dt, "
          f"{states}{plant} = {total} runs of {horizon:g} s, nu = {nu:g}", flush=True)
    t0 = time.perf_counter()
    runs = sweep(scen, T_rhos, limits, dts, args.runs, args.large, horizon, nu, args.q_range, args.dq_range,
                 args.large_error, args.seed, args.jobs, progress=_progress("sweep"), mismatch=args.mismatch,
                 paper_initial=args.paper_initial)
    wall = time.perf_counter() - t0
    table = []
    for T in T_rhos:
        for lim in limits:
            for dt in dts:
                group = [r for r in runs if r.T_rho == T and r.limit == lim and r.dt == dt]
                table.append(summarize(group))
    print(format_table(table, SWEEP_COLUMNS))
    large = [r for r in runs if r.kind == "large"]
    if large:
        print(f"large initial errors ({args.large_error:g} rad): {sum(r.diverged for r in large)} of {len(large)} diverged, "
              f"{sum(r.settling_time is not None and r.settling_time <= r.T_rho for r in large)} settled by T_rho")
    print(f"{len(runs)} runs in {wall:.1f} s")
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        path = os.path.join(args.out, "sweep.json")
        _write_json(path, {"scenario": scenario_summary(scen), "horizon": horizon, "nu": nu, "seed": args.seed,
                           "q_range": args.q_range, "dq_range": args.dq_range, "large_error": args.large_error,
                           "mismatch": args.mismatch, "paper_initial": args.paper_initial,
                           "table": table, "runs": [asdict(r) for r in runs]})
        fig = settling_figure(args.out, table, runs)
        print(f"wrote {path} and {fig}")
    return 0


def register(sub, scenario_args) -> None:
    sp = sub.add_parser("sweep", help="the predefined-time claim over many random initial states, "
                                      "for several T_rho, torque limits and dt")
    scenario_args(sp)
    sp.add_argument("--runs", type=int, default=100, help="random initial states per configuration (default 100)")
    sp.add_argument("--large", type=int, default=5, help="large-error initial states per configuration (default 5)")
    sp.add_argument("--large-error", type=float, default=5.0, help="initial tracking error of those [rad] (default 5)")
    sp.add_argument("--q-range", type=float, default=1.5, help="q0 uniform in [-R, R]^n (default 1.5)")
    sp.add_argument("--dq-range", type=float, default=2.0, help="q0' uniform in [-R, R]^n (default 2)")
    sp.add_argument("--T-rho", dest="T_rho", help="comma-separated T_rho values (default: the scenario's)")
    sp.add_argument("--torque-limit", help="comma-separated per-joint limits in N m, 'none' for no limit "
                                           "(default: none)")
    sp.add_argument("--dt", help="comma-separated control periods in s (default: the scenario's)")
    sp.add_argument("--horizon", type=float, help="simulated seconds per run (default: the scenario's)")
    sp.add_argument("--nu", type=float, help="settling tolerance [rad] (default: the scenario's metrics.nu)")
    sp.add_argument("--mismatch", type=float, default=0.0,
                    help="plant masses and lengths x U[1-m, 1+m] per follower and run (default 0: the model's)")
    sp.add_argument("--paper-initial", action="store_true",
                    help="every run from the scenario's own initial state (only the plant varies; no large runs)")
    sp.add_argument("--seed", type=int, default=0, help="seed of the initial states (default 0)")
    sp.add_argument("--jobs", type=int, help="worker processes (default: all cores)")
    sp.add_argument("--out", help="output folder for sweep.json and sweep_settling.png")
    sp.set_defaults(func=cmd_sweep)


if __name__ == "__main__":  # pragma: no cover
    sys.exit("use: multiagent-ptc sweep ...")
