"""The ``multiagent-ptc`` command line.

Exit codes: 0 success, 2 bad input (scenario file, arguments; one line on stderr),
3 the simulation diverged (one line naming the step and agent).
"""

from __future__ import annotations

import argparse
import sys
import time

EXIT_OK, EXIT_INPUT, EXIT_DIVERGED = 0, 2, 3


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, like every other input error
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message}\n")


def _progress(label: str):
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


def _load(path: str, overrides: list[str]):
    """Load a scenario, apply ``section.key=value`` overrides, validate."""
    from .core import scenario as sc_mod
    from .core.errors import ScenarioError

    scen = sc_mod.load(path)
    changes: dict = {}
    for item in overrides:
        if item.startswith("outages="):  # a list, replaced as a whole: --set 'outages=[{start: 3, end: 4, links: all}]'
            changes["outages"] = _parse_value(item.split("=", 1)[1])
            continue
        if "=" not in item or "." not in item.split("=", 1)[0]:
            raise ScenarioError("--set", "must look like section.key=value (or outages=[...])", item)
        key, value = item.split("=", 1)
        section, name = key.split(".", 1)
        changes.setdefault(section, {})[name] = _parse_value(value)
    return scen.with_changes(changes) if changes else scen


def cmd_validate(args) -> int:
    scen = _load(args.scenario, args.set)
    if args.agents:  # for scripts: just the number of followers
        print(scen.agents)
        return EXIT_OK
    g = scen.graph
    print(f"{args.scenario}: ok ({scen.agents} followers, {scen.dof} joints, {scen.steps} steps of {scen.dt:g} s, "
          f"trigger {scen.trigger['type']}, gamma {scen.controller.gamma:.4f}, sigma(L+B) {g.min_singular_value():.4f}"
          + (f"; outages: {'; '.join(e.label() for e in scen.outages)}" if scen.outages else "") + ")")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="multiagent-ptc", description="Adaptive predefined-time event-triggered consensus of robot arms.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def scenario_args(sp):
        sp.add_argument("scenario", help="scenario YAML file (e.g. config/paper.yaml)")
        sp.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="override one scenario value (repeatable), e.g. --set simulation.horizon=2; "
                             "the outages list as a whole: --set 'outages=[{start: 3, end: 4, links: all}]'")

    sp = sub.add_parser("validate", help="check a scenario file and print a summary")
    scenario_args(sp)
    sp.add_argument("--agents", action="store_true", help="print only the number of followers")
    sp.set_defaults(func=cmd_validate)

    from . import commands  # the heavier commands (simulate, compare, ...) live there

    commands.register(sub, scenario_args)
    return p


def main(argv: list[str] | None = None) -> int:
    from .core.errors import ScenarioError, SimulationDiverged

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except SimulationDiverged as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_DIVERGED
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
