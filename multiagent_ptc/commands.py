"""The run commands of ``multiagent-ptc``: simulate, compare (registered by :mod:`multiagent_ptc.cli`)."""

from __future__ import annotations

import json
import os
import sys

from .core import metrics as metrics_mod
from .core.errors import SimulationDiverged
from .core.metrics import AGENT_COLUMNS, format_table, result_metrics, team_summary

COMPARE_COLUMNS = [
    ("trigger", "trigger", "s"), ("events", "events", "d"), ("saved", "transmissions_saved", "%"),
    ("ss max err", "steady_max_error", ".4f"), ("ss rms err", "steady_rms_error", ".4f"),
    ("max|tau|", "max_tau", ".1f"), ("TV(tau)", "tau_total_variation", ".0f"),
    ("min gap [s]", "min_inter_event", ".4f"), ("burst", "longest_burst", "d"), ("settle [s]", "settling_time", "t"),
    ("note", "note", "s"),
]


def _write_json(path: str, data) -> None:
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(data, f, indent=2)
        f.write("\n")
    os.replace(tmp, path)


def _run(scen, label: str):
    from .cli import _progress
    from .core.simulator import simulate

    return simulate(scen, progress=_progress(label), progress_every=max(1, scen.steps // 50))


def _report(args, rows, payload: dict, samples: tuple, title: str, outages=None, outage_rows=()) -> None:
    """The per-agent table; with ``--out``, metrics.json (``payload`` + the scores) and, unless
    ``--no-figures``, the paper's figures from ``samples`` (the arguments of plots.run_figures).
    With outages (core/outage.py): their table too, ``outages`` in metrics.json, shaded figures."""
    print(format_table([r.as_dict() for r in rows], AGENT_COLUMNS))
    if outage_rows:
        print("communication outages (tracking error ||y_i - y_d||, recovery into nu and staying there):")
        print(format_table(metrics_mod.outage_rows(outage_rows), metrics_mod.OUTAGE_COLUMNS))
    if not args.out:
        return
    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, "metrics.json")
    extra = {}
    if outages:
        extra = {"outages": [e.as_dict() for e in outages], "outage_metrics": [r.as_dict() for r in outage_rows]}
    _write_json(path, {**payload, "agents": [r.as_dict() for r in rows], "team": team_summary(rows), **extra})
    if not args.no_figures:
        from . import plots

        spans = [(e.start, e.end) for e in outages] if outages else None
        figs = plots.run_figures(args.out, *samples, title=title, outages=spans)
        print(f"wrote {path} and {len(figs)} figures to {args.out}")


def scenario_summary(scen) -> dict:
    return {"name": scen.name, "source": scen.source, "agents": scen.agents, "dof": scen.dof, "dt": scen.dt,
            "horizon": scen.horizon, "steps": scen.steps, "trigger": scen.trigger, "T_rho": scen.controller.T_rho,
            "gamma": scen.controller.gamma, "nu": scen.nu, "integrator": scen.integrator,
            "torque_limit": None if scen.torque_limit is None else scen.torque_limit.tolist()}


def cmd_simulate(args) -> int:
    from .cli import _load

    scen = _load(args.scenario, args.set)
    result = _run(scen, f"simulate {scen.name}")
    rows = result_metrics(result)
    rtf = scen.horizon / result.wall_time if result.wall_time > 0 else float("inf")
    print(f"{scen.name}: {scen.agents} followers, {scen.steps} steps of {scen.dt:g} s, trigger {result.trigger_name}; "
          f"{result.wall_time:.2f} s wall, {rtf:.1f}x real time, "
          f"{1e6 * result.wall_time / (scen.steps * scen.agents):.1f} us per agent-step")
    _report(args, rows, {"scenario": scenario_summary(scen), "wall_time_s": result.wall_time,
                         "real_time_factor": rtf},
            (result.times, result.q, result.yd, result.applied, result.events, result.theta, scen.controller.T_rho,
             scen.nu, list(scen.joint_names)), scen.name,
            outages=scen.outages, outage_rows=metrics_mod.result_outage_metrics(result))
    return 0


DEFAULT_TRIGGERS = ["switching", "fixed", "relative", "time", "periodic:5", "periodic:10", "periodic:20"]


def trigger_variants(scen, names: list[str]):
    """(label, scenario) for each trigger name; ``periodic:P`` sets the period in steps."""
    from .core.errors import ScenarioError

    out = []
    for name in names:
        if name.startswith("periodic"):
            _, _, p = name.partition(":")
            try:
                period = int(p) if p else scen.trigger["period_steps"]
            except ValueError:
                raise ScenarioError("--triggers", "periodic takes a whole number of steps, e.g. periodic:10", name) from None
            out.append((f"periodic {1.0 / (period * scen.dt):g} Hz", scen.with_trigger(type="periodic", period_steps=period)))
        else:
            if name not in ("switching", "fixed", "relative", "time"):
                raise ScenarioError("--triggers", "names are switching, fixed, relative, time, periodic:P", name)
            out.append((name, scen.with_trigger(type=name)))
    return out


def cmd_compare(args) -> int:
    from . import plots
    from .cli import _load

    scen = _load(args.scenario, args.set)
    names = args.triggers.split(",") if args.triggers else DEFAULT_TRIGGERS
    table = []
    for label, variant in trigger_variants(scen, names):
        try:
            result = _run(variant, f"compare {label}")
        except SimulationDiverged as exc:  # one diverging baseline does not end the comparison
            print(f"{label}: {exc}", file=sys.stderr)
            table.append({"trigger": label, "note": f"diverged at t = {exc.time:.3f} s (step {exc.step})"})
            continue
        rows = result_metrics(result)
        summary = team_summary(rows)
        summary["trigger"] = label
        summary["note"] = ""
        summary["wall_time_s"] = result.wall_time
        summary["agents"] = [r.as_dict() for r in rows]
        table.append(summary)
    print(f"{scen.name}: {scen.agents} followers, {scen.steps} steps of {scen.dt:g} s per run "
          f"(time-triggered sends {scen.steps * scen.agents} messages)")
    print(format_table(table, COMPARE_COLUMNS))
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        _write_json(os.path.join(args.out, "compare.json"), {"scenario": scenario_summary(scen), "triggers": table})
        path = plots.compare_figure(args.out, [row for row in table if "events" in row])
        print(f"wrote {os.path.join(args.out, 'compare.json')} and {path}")
    return 0


def _load_recorded(bag: str):
    """A bag as a RecordedRun; a missing or foreign bag is a one-line input error."""
    from .bag.metadata import BagError
    from .core.errors import ScenarioError
    from .ros_io import load_run

    try:
        return load_run(bag)
    except (BagError, FileNotFoundError, OSError) as exc:
        raise ScenarioError("bag", str(exc).splitlines()[0] if str(exc) else type(exc).__name__, bag) from None


def _bag_outages(bag: str):
    """The communication outages of the scenario stored in the bag (core/outage.py); None when it has none
    or the stored scenario does not load here (the scores and figures then go without them)."""
    from .rerun import scenario_of_bag

    try:
        outages = scenario_of_bag(bag).outages
    except Exception:  # best effort: a foreign, truncated or old bag is scored all the same
        return None
    return outages or None


def cmd_analyze(args) -> int:
    """Metrics and figures of a recorded run, from the bag alone."""
    import numpy as np

    from .core.errors import ScenarioError
    from .core.metrics import agent_metrics

    run = _load_recorded(args.bag)
    c = run.constants
    K = len(run.times) - 1
    # score the longest prefix where every sample is present (a recovered bag may end early)
    present = np.isfinite(run.q).all(axis=(1, 2)) & np.isfinite(run.yd).all(axis=1)
    last = K if present.all() else int(np.argmin(present)) - 1
    if last < 1:
        raise ScenarioError("bag", "holds no complete step of the run", args.bag)
    if last < K:
        print(f"warning: samples missing after step {last} of {K}; scoring t <= {last * c['dt']:.3f} s", file=sys.stderr)
    tau = np.where(np.isnan(run.tau), run.applied, run.tau)[:last]
    applied = run.applied[:last]
    rows = agent_metrics(run.times[: last + 1], run.q[: last + 1], run.yd[: last + 1], applied, run.events[:last],
                         run.theta[: last + 1], c["T_rho"], c["nu"], saturated=(tau != applied).any(axis=-1))
    total = sum(run.counts.values())
    span = run.wall_span_s
    speed = f"{last * c['dt'] / span:.2f}x real time over {span:.2f} s of wall time" if span > 0 else "no wall span"
    print(f"{args.bag}: {c['name']}, {c['mode']}, {c['agents']} followers, {last} steps of {c['dt']:g} s "
          f"({speed}); {total} messages; tau messages {sum(r.events for r in rows)} for {last * c['agents']} "
          f"agent-steps ({100 * (1 - sum(r.events for r in rows) / (last * c['agents'])):.1f}% saved)")
    outages = _bag_outages(args.bag)
    outage_rows = metrics_mod.outage_metrics(run.times[: last + 1], run.q[: last + 1], run.yd[: last + 1],
                                             run.events[:last], outages, c["nu"]) if outages else []
    _report(args, rows, {"bag": args.bag, "run": c, "steps_scored": last, "wall_span_s": span, "messages": run.counts},
            (run.times[: last + 1], run.q[: last + 1], run.yd[: last + 1], applied, run.events[:last],
             run.theta[: last + 1], c["T_rho"], c["nu"], c["joint_names"]), c["name"] + " (bag)",
            outages=outages, outage_rows=outage_rows)
    return 0


def cmd_rerun(args) -> int:
    """Re-run one follower against the bag's inputs; exit 0 if it agrees, 1 where it diverges."""
    from .rerun import rerun, scenario_of_bag

    run = _load_recorded(args.bag)
    scen = scenario_of_bag(args.bag, args.scenario)
    tol = args.tolerance if args.tolerance is not None else (1e-9 if run.constants.get("mode") == "lockstep" else 1e-3)
    report = rerun(run, scen, args.agent, tol)
    print(report.summary())
    for note in report.notes:
        print(f"note: {note}")
    if args.json:
        from dataclasses import asdict

        _write_json(args.json, asdict(report))
    return 0 if report.agrees else 1


def register(sub, scenario_args) -> None:
    from .bag.commands import register as register_bag
    from .nodes.replay import register as register_replay
    from .outage_study import register as register_outage_study
    from .sweep import register as register_sweep

    register_bag(sub)
    register_replay(sub)
    register_sweep(sub, scenario_args)
    register_outage_study(sub, scenario_args)
    sp = sub.add_parser("analyze", help="metrics and figures of a recorded run, from its bag alone")
    sp.add_argument("bag", help="bag folder (rosbag2 layout) recorded by scripts/launch_team.sh")
    sp.add_argument("--out", help="output folder for metrics.json and the figures")
    sp.add_argument("--no-figures", action="store_true", help="write metrics.json only")
    sp.set_defaults(func=cmd_analyze)

    sp = sub.add_parser("rerun", help="re-run one follower in process against a bag's inputs and compare")
    sp.add_argument("bag", help="bag folder recorded by scripts/launch_team.sh")
    sp.add_argument("--agent", type=int, required=True, help="the follower to re-run, 1..N")
    sp.add_argument("--scenario", help="scenario file (default: the copy stored in the bag)")
    sp.add_argument("--tolerance", type=float, help="agreement tolerance (default 1e-9 lockstep, 1e-3 realtime)")
    sp.add_argument("--json", help="write the report to this JSON file")
    sp.set_defaults(func=cmd_rerun)

    sp = sub.add_parser("simulate", help="run a scenario in process; print metrics, write metrics.json and figures")
    scenario_args(sp)
    sp.add_argument("--out", help="output folder for metrics.json and the figures")
    sp.add_argument("--no-figures", action="store_true", help="write metrics.json only")
    sp.set_defaults(func=cmd_simulate)

    sp = sub.add_parser("compare", help="run the triggers side by side on one scenario and print one table")
    scenario_args(sp)
    sp.add_argument("--out", help="output folder for compare.json and compare_triggers.png")
    sp.add_argument("--triggers", help="comma-separated: switching,fixed,relative,time,periodic:P (default: all, "
                                       "periodic at 5, 10 and 20 steps)")
    sp.set_defaults(func=cmd_compare)
