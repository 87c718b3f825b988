"""What every ``multiagent-ptc`` command shares: the parser, loading a scenario with ``--set``
overrides, the progress line, JSON output, and the report of a run (table, metrics.json, figures).

Exit codes: 0 success, 2 bad input (scenario file, arguments; one line on stderr),
3 the simulation diverged (one line naming the step and agent).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

EXIT_OK, EXIT_INPUT, EXIT_DIVERGED = 0, 2, 3


class Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, like every other input error
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message}\n")


def scenario_args(sp) -> None:
    """The scenario file and its ``--set`` overrides, as every command that runs a scenario takes them."""
    sp.add_argument("scenario", help="scenario YAML file (e.g. config/paper.yaml)")
    sp.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="override one scenario value (repeatable), e.g. --set simulation.horizon=2; "
                         "the outages list as a whole: --set 'outages=[{start: 3, end: 4, links: all}]'")


def progress(label: str):
    """A ``progress(k, total)`` callback that shows the share done and the time left on stderr."""
    start = time.perf_counter()
    tty = sys.stderr.isatty()

    def show(k: int, total: int):
        frac = k / total if total else 1.0
        el = time.perf_counter() - start
        eta = el / frac - el if frac > 0 else 0.0
        msg = f"{label}: {100 * frac:5.1f}%  step {k}/{total}  {el:5.1f} s elapsed, ~{eta:4.1f} s left"
        if tty:
            sys.stderr.write("\r" + msg + ("\n" if k >= total else ""))
        elif k >= total or (k * 10 // total) != ((k - 1) * 10 // total):
            sys.stderr.write(msg + "\n")
        sys.stderr.flush()

    return show


def _parse_value(text: str):
    import yaml

    try:
        return yaml.safe_load(text)
    except Exception:  # not YAML (PyYAML raises more than YAMLError, e.g. on "!!float abc"): the text itself
        return text


def load_scenario(path: str, overrides: list[str]):
    """Load a scenario, apply ``section.key=value`` overrides (``--set``), validate."""
    from ..core import scenario as sc_mod
    from ..core.errors import ScenarioError

    scen = sc_mod.load(path)
    changes: dict = {}
    for item in overrides:
        if item.startswith("outages="):  # a list, replaced as a whole: --set 'outages=[{start: 3, end: 4, links: all}]'
            changes["outages"] = _parse_value(item.split("=", 1)[1])
            continue
        if "=" not in item or "." not in item.split("=", 1)[0]:
            raise ScenarioError("--set", "must look like section.key=value (or outages=[...])", item)
        key, value = item.split("=", 1)
        changes[key] = _parse_value(value)
    return scen.with_changes(changes) if changes else scen


def write_json(path: str, data) -> None:
    """``data`` as indented JSON, written to a temporary file first so that ``path`` is never half written."""
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(data, f, indent=2)
        f.write("\n")
    os.replace(tmp, path)


def simulate_with_progress(scen, label: str):
    """The in-process run of ``scen``, with a progress line labelled ``label``."""
    from ..core.simulator import simulate as run

    return run(scen, progress=progress(label), progress_every=max(1, scen.steps // 50))


def report(args, rows, payload: dict, samples: tuple, title: str, outages=None, outage_rows=()) -> None:
    """The per-agent table; with ``--out``, metrics.json (``payload`` + the scores) and, unless
    ``--no-figures``, the paper's figures from ``samples`` (the arguments of plots.run_figures).
    With outages (core/outage.py): their table too, ``outages`` in metrics.json, shaded figures."""
    from ..core import metrics as metrics_mod
    from ..core.metrics import AGENT_COLUMNS, format_table, team_summary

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
    write_json(path, {**payload, "agents": [r.as_dict() for r in rows], "team": team_summary(rows), **extra})
    if not args.no_figures:
        from .. import plots

        spans = [(e.start, e.end) for e in outages] if outages else None
        figs = plots.run_figures(args.out, *samples, title=title, outages=spans)
        print(f"wrote {path} and {len(figs)} figures to {args.out}")


def load_recorded(bag: str):
    """A bag as a RecordedRun; a missing or foreign bag is a one-line input error."""
    from ..bag.metadata import BagError
    from ..core.errors import ScenarioError
    from ..recorded_run import load_run

    try:
        return load_run(bag)
    except (BagError, FileNotFoundError, OSError) as exc:
        raise ScenarioError("bag", str(exc).splitlines()[0] if str(exc) else type(exc).__name__, bag) from None
