"""``multiagent-ptc outage-study``: how tracking degrades under a communication outage and how fast it recovers.

For every outage start time (``--start``), set of cut links (``--links``) and outage length
(``--lengths``), the scenario is simulated in process with one outage entry (core/outage.py: the
receivers hold the last sample they got on a cut link) in place of the scenario's own ``outages``,
and scored with :func:`~.core.metrics.outage_metrics`: per follower the peak tracking error
||y_i - y_d|| during the outage and after it, and the recovery time into ``metrics.nu``; plus the
team's transmissions (events) during the outage and in the whole run, and max |tau|. One run without
any outage is the baseline. Runs that diverge are reported with the time they diverged at.

``--links`` takes comma-separated link sets: ``all`` (every edge), or ``+``-joined
``SENDER-RECEIVER`` pairs, 1-based as in the scenario file: ``leader-1``, ``1-2+1-3``.

Results: one table on stdout; with ``--out``, ``outage_study.json`` (every run, every follower),
``outage_peak.png`` (peak error during the outage against its length) and ``outage_error.png``
(||y_i - y_d|| against time for the run ``--figure START:LINKS:LENGTH``, default the first start, the
first link set, the longest length that did not diverge).
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

from .core.errors import ScenarioError, SimulationDiverged

STUDY_COLUMNS = [
    ("start [s]", "start", "g"), ("links", "links", "s"), ("length [s]", "length", "g"),
    ("peak during [rad]", "peak_during", "s"), ("peak after [rad]", "peak_after", "s"),
    ("recovery [s]", "recovery", "s"), ("events during", "events_during", "d"),
    ("(no outage)", "nominal_events_during", "d"), ("events", "events", "d"),
    ("max|tau|", "max_tau", ".0f"), ("note", "note", "s"),
]


def parse_links(text: str) -> list:
    """``all`` or ``S-R+S-R...`` -> the ``links`` value of an outage entry (1-based, as in a scenario file)."""
    text = text.strip()
    if text == "all":
        return "all"
    pairs = []
    for item in text.split("+"):
        s, sep, r = item.strip().partition("-")
        try:
            pair = [s if s == "leader" else int(s), int(r)]
        except ValueError:
            pair = None
        if not sep or pair is None:
            raise ScenarioError("--links", "link sets are 'all' or SENDER-RECEIVER pairs joined by '+', "
                                           "e.g. leader-1 or 1-2+1-3", text)
        pairs.append(pair)
    return pairs


def _floats(text: str, what: str) -> list[float]:
    try:
        out = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ScenarioError(what, "must be comma-separated numbers (seconds)", text) from None
    if not out or not all(np.isfinite(out)) or min(out) < 0:
        raise ScenarioError(what, "must be comma-separated numbers >= 0 (seconds)", text)
    return out


def _per_agent(values, spec: str) -> str:
    return "/".join("-" if v is None else format(v, spec) for v in values)


def study(scen, starts, link_sets, lengths, progress=None):
    """(baseline, rows): the run without outages, and one row per (start, links, length) with the scores
    (``agents``: :class:`~.core.metrics.OutageMetrics` as dicts) and the Result (``result``, None if it
    diverged)."""
    from .core.metrics import outage_metrics, result_metrics, team_summary
    from .core.simulator import simulate

    nominal = scen.with_changes({"outages": []})
    base = simulate(nominal)
    rows = []
    for start in starts:
        for text, links in link_sets:
            for length in lengths:
                entry = {"start": start, "end": start + length, "links": links}
                variant = scen.with_changes({"outages": [entry]})
                row = {"start": start, "links": text, "length": length, "outage": entry}
                try:
                    r = simulate(variant)
                except SimulationDiverged as exc:
                    row.update(note=f"diverged at t = {exc.time:.3f} s (agent {exc.agent + 1})", diverged_at=exc.time,
                               result=None, agents=[])
                    rows.append(row)
                    continue
                m = outage_metrics(r.times, r.q, r.yd, r.events, variant.outages, variant.nu)
                # the baseline's scores in the same windows: what the outage changed
                nom = outage_metrics(base.times, base.q, base.yd, base.events, variant.outages, variant.nu)
                team = team_summary(result_metrics(r))
                row.update(note="", diverged_at=None, result=r, agents=[x.as_dict() for x in m],
                           nominal=[x.as_dict() for x in nom], events=team["events"], max_tau=team["max_tau"],
                           events_during=sum(x.events_during for x in m),
                           nominal_events_during=sum(x.events_during for x in nom),
                           peak_during=_per_agent([x.peak_error_during for x in m], ".3f"),
                           peak_after=_per_agent([x.peak_error_after for x in m], ".3f"),
                           recovery="/".join("never" if x.recovery_time is None else f"{x.recovery_time:.3f}"
                                             for x in m))
                if progress:
                    progress(row)
                rows.append(row)
    return base, rows


def leader_motion(scen, start: float, length: float) -> float:
    """max ||y_d(t) - y_d(start)|| over the outage: how far the leader moves from the sample the followers
    hold (the tracking error a follower that held y_d(start) perfectly would have)."""
    ts = np.linspace(start, start + length, 2001)
    yd, _ = scen.leader.sample(ts)
    return float(np.linalg.norm(yd - yd[0], axis=1).max())


def peak_figure(out_dir: str, rows: list[dict], nu: float, scen) -> str:
    """Peak error during the outage (worst follower) against the outage length: one panel per start time,
    one line per link set, diverged runs marked x at the top; dashed: how far the leader moved."""
    from . import plots

    plt = plots.plt
    starts = sorted({r["start"] for r in rows})
    fig, axes = plt.subplots(1, len(starts), figsize=(6 * len(starts), 5), squeeze=False, sharey=True)
    for ax, start in zip(axes[0], starts):
        mine = [r for r in rows if r["start"] == start]
        lengths = sorted({r["length"] for r in mine})
        fine = np.geomspace(min(lengths), max(lengths), 60)
        ax.plot(fine, [leader_motion(scen, start, x) for x in fine], "k--", lw=1,
                label="leader's motion from y_d(start): max ||y_d(t) - y_d(start)||")
        links = []
        for r in mine:
            if r["links"] not in links:
                links.append(r["links"])
        for c, name in enumerate(links):
            runs = sorted((r for r in mine if r["links"] == name), key=lambda r: r["length"])
            ys = [max(a["peak_error_during"] for a in r["agents"]) if r["agents"] else np.nan for r in runs]
            ax.plot([r["length"] for r in runs], ys, f"C{c}o-", ms=5 + 2 * (len(links) - c), alpha=0.8,
                    label=f"links {name}")
            bad = [r["length"] for r in runs if not r["agents"]]
            if bad:
                ax.plot(bad, [0.96 - 0.04 * c] * len(bad), f"C{c}x", ms=10, mew=2, transform=ax.get_xaxis_transform(),
                        label=f"links {name}: diverged")
        ax.axhline(nu, color="g", ls=":", lw=1.2, label=f"nu = {nu:g} rad")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("outage length (s)")
        ax.set_title(f"outage from t = {start:g} s", fontsize=10)
        ax.legend(loc="lower right", fontsize=7)
    axes[0, 0].set_ylabel("peak ||y_i - y_d|| during the outage, worst follower (rad)")
    fig.suptitle("Tracking error under a communication outage (x: the run diverged after the outage)")
    fig.tight_layout()
    path = os.path.join(out_dir, "outage_peak.png")
    fig.savefig(path, dpi=plots.DPI)
    plt.close(fig)
    return path


def cmd_outage_study(args) -> int:
    from . import plots
    from .cli import _load
    from .commands import _write_json, scenario_summary
    from .core.metrics import format_table

    scen = _load(args.scenario, args.set)
    starts = _floats(args.start, "--start")
    lengths = _floats(args.lengths, "--lengths")
    link_sets = [(t.strip(), parse_links(t)) for t in args.links.split(",") if t.strip()]
    # every entry checked by the loader before anything runs
    for start in starts:
        for _, links in link_sets:
            for length in lengths:
                scen.with_changes({"outages": [{"start": start, "end": start + length, "links": links}]})
    t0 = time.perf_counter()
    base, rows = study(scen, starts, link_sets, lengths)
    wall = time.perf_counter() - t0
    print(f"{scen.name}: {scen.agents} followers, {scen.steps} steps of {scen.dt:g} s per run, {len(rows) + 1} runs "
          f"in {wall:.1f} s; nu = {scen.nu:g} rad; per follower 1/2/.../N; 'never': not back within nu for good")
    bm = base.q - base.yd[:, None, :]
    print(f"no outage: {int(base.events.sum())} events, peak ||y_i - y_d|| after T_rho "
          f"{_per_agent(np.linalg.norm(bm, axis=-1)[base.times >= scen.controller.T_rho].max(axis=0), '.3f')} rad")
    print(format_table(rows, STUDY_COLUMNS))
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        data = {"scenario": scenario_summary(scen), "command": " ".join(sys.argv[1:]) if sys.argv else "",
                "baseline": {"events": int(base.events.sum())},
                "runs": [{k: v for k, v in r.items() if k != "result"} for r in rows]}
        _write_json(os.path.join(args.out, "outage_study.json"), data)
        paths = [peak_figure(args.out, rows, scen.nu, scen)]
        pick = _pick(rows, args.figure)
        if pick is not None:
            r = pick["result"]
            paths.append(plots.outage_figure(args.out, r.times, r.q, r.yd, [(e.start, e.end) for e in r.scenario.outages],
                                             scen.nu, f"{scen.name}, outage of {pick['links']} at "
                                             f"[{pick['start']:g}, {pick['start'] + pick['length']:g}) s"))
        print(f"wrote {os.path.join(args.out, 'outage_study.json')} and {', '.join(os.path.basename(p) for p in paths)}")
    return 0


def _pick(rows, spec):
    """The run the figure shows: ``START:LINKS:LENGTH`` or the default (see the module docstring)."""
    ok = [r for r in rows if r["result"] is not None]
    if spec:
        parts = spec.split(":")
        if len(parts) != 3:
            raise ScenarioError("--figure", "must look like START:LINKS:LENGTH, e.g. 3:all:0.5", spec)
        try:
            start, links, length = float(parts[0]), parts[1], float(parts[2])
        except ValueError:
            raise ScenarioError("--figure", "must look like START:LINKS:LENGTH, e.g. 3:all:0.5", spec) from None
        match = [r for r in ok if r["start"] == start and r["links"] == links and r["length"] == length]
        if not match:
            raise ScenarioError("--figure", "names no run of the study that finished", spec)
        return match[0]
    if not ok:
        return None
    first = [r for r in ok if r["start"] == ok[0]["start"] and r["links"] == ok[0]["links"]]
    return max(first, key=lambda r: r["length"])


def register(sub, scenario_args) -> None:
    sp = sub.add_parser("outage-study", help="tracking under communication outages of several lengths and links: "
                                             "peak error, recovery time, events")
    scenario_args(sp)
    sp.add_argument("--start", default="3.0", help="comma-separated outage start times [s] (default 3.0)")
    sp.add_argument("--lengths", default="0.1,0.25,0.5,1,2", help="comma-separated outage lengths [s] "
                                                                   "(default 0.1,0.25,0.5,1,2)")
    sp.add_argument("--links", default="all", help="comma-separated link sets: all, or SENDER-RECEIVER pairs joined "
                                                   "by '+' (1-based), e.g. all,leader-1,1-2+1-3 (default all)")
    sp.add_argument("--figure", help="the run shown in outage_error.png: START:LINKS:LENGTH (e.g. 3:all:0.5)")
    sp.add_argument("--out", help="output folder for outage_study.json, outage_peak.png, outage_error.png")
    sp.set_defaults(func=cmd_outage_study)
