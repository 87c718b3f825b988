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
What every ``multiagent-ptc`` command shares.

The parser and the checks of flag values, loading a scenario with ``--set`` overrides, the output
folder and file checked before anything runs, the memory a run needs, the progress line, JSON
output, and the report of a run (table, metrics.json, figures).

Every command checks all its flags, its output destinations and the memory its runs need before it
computes anything, so that a bad value costs no run and never leaves half an output behind.

Exit codes: 0 success, 2 bad input (scenario file, arguments; one line on stderr),
3 the simulation diverged (one line naming the step and agent).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import sys
import tempfile
import time

EXIT_OK, EXIT_INPUT, EXIT_DIVERGED = 0, 2, 3


class Parser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line and exit 2, like every other input error."""

    def error(self, message):
        self.exit(EXIT_INPUT, f'{self.prog}: error: {message}\n')


def flag_value(kind, rule: str, ok):
    """
    Return an argparse ``type``.

    ``kind(text)`` when it satisfies ``ok``, else the one-line error ``argument --flag: RULE (got
    'text')`` and exit 2, before the command computes anything.
    """

    def parse(text: str):
        try:
            value = kind(text)
        except (TypeError, ValueError, OverflowError):
            value = None
        if value is None or not ok(value):
            raise argparse.ArgumentTypeError(f'{rule} (got {text!r})')
        return value

    parse.__name__ = rule
    return parse


# the rules of numeric flags, each in one place
POSITIVE_INT = flag_value(int, 'must be an integer >= 1', lambda x: x >= 1)
COUNT = flag_value(int, 'must be an integer >= 0', lambda x: x >= 0)
NONNEG = flag_value(float, 'must be a finite number >= 0', lambda x: math.isfinite(x) and x >= 0)
POSITIVE = flag_value(float, 'must be a finite number > 0', lambda x: math.isfinite(x) and x > 0)


def size_text(n: float) -> str:
    """Return a byte count for people: 512 B, 1.5 KiB, 74.5 GiB, 11.2 TiB."""
    for unit in ('B', 'KiB', 'MiB', 'GiB', 'TiB'):
        if n < 1024 or unit == 'TiB':
            return f'{n:.0f} {unit}' if unit == 'B' else f'{n:.1f} {unit}'
        n /= 1024
    return f'{n} B'  # pragma: no cover


def scenario_args(sp) -> None:
    """
    Add the scenario file and its ``--set`` overrides.

    As every command that runs a scenario takes them.
    """
    sp.add_argument('scenario', help='scenario YAML file (e.g. config/paper.yaml)')
    sp.add_argument(
        '--set',
        action='append',
        default=[],
        metavar='SECTION.KEY=VALUE',
        help='override one scenario value (repeatable), e.g. --set simulation.horizon=2; '
        "the outages list as a whole: --set 'outages=[{start: 3, end: 4, links: all}]'",
    )


def progress(label: str):
    """
    Return a callback ``(k, total) -> None``.

    It shows the share done and the time left on stderr.
    """
    start = time.perf_counter()
    tty = sys.stderr.isatty()

    def show(k: int, total: int):
        frac = k / total if total else 1.0
        el = time.perf_counter() - start
        eta = el / frac - el if frac > 0 else 0.0
        msg = (
            f'{label}: {100 * frac:5.1f}%  step {k}/{total}  {el:5.1f} s elapsed, '
            f'~{eta:4.1f} s left'
        )
        if tty:
            sys.stderr.write('\r' + msg + ('\n' if k >= total else ''))
        elif k >= total or (k * 10 // total) != ((k - 1) * 10 // total):
            sys.stderr.write(msg + '\n')
        sys.stderr.flush()

    return show


def _parse_value(key: str, text: str):
    """
    Return a ``--set`` value read as the scenario file is (core/scenario.py parse_yaml.

    1e-3 is a number).
    """
    from ..core.errors import ConfigError
    from ..core.scenario import parse_yaml

    try:
        return parse_yaml(text)
    except ConfigError as exc:  # a duplicate key inside the value
        raise ConfigError(f'--set {key}', f'{exc.field}: {exc.rule}', text) from None
    except (
        Exception
    ):  # not YAML (PyYAML raises more than YAMLError, e.g. on "!!float abc"): the text itself
        return text


def load_scenario(path: str, overrides: list[str]):
    """Load a scenario, apply ``section.key=value`` overrides (``--set``), validate."""
    from ..core import scenario as sc_mod
    from ..core.errors import ConfigError

    scen = sc_mod.load(path)
    changes: dict = {}
    for item in overrides:
        if item.startswith(
            'outages='
        ):  # a list, replaced as a whole: --set 'outages=[{start: 3, end: 4, links: all}]'
            changes['outages'] = _parse_value('outages', item.split('=', 1)[1])
            continue
        if '=' not in item or '.' not in item.split('=', 1)[0]:
            raise ConfigError('--set', 'must look like section.key=value (or outages=[...])', item)
        key, value = item.split('=', 1)
        changes[key] = _parse_value(key, value)
    return scen.with_changes(changes) if changes else scen


def write_json(path: str, data) -> None:
    """
    Write ``data`` to ``path`` as indented JSON.

    To a temporary file first, so that ``path`` is never half written.
    """
    tmp = path + '.tmp'
    with open(tmp, 'w', encoding='utf-8') as f:
        json.dump(data, f, indent=2)
        f.write('\n')
    os.replace(tmp, path)


def check_file(path: str, flag: str) -> None:
    """Before anything runs: ``path`` can be written (its folder exists and takes a new file)."""
    from ..core.errors import ConfigError

    if os.path.isdir(path):
        raise ConfigError(flag, 'names a folder, not a file', path)
    try:
        with tempfile.TemporaryFile(dir=os.path.dirname(os.path.abspath(path))):
            pass
    except OSError as exc:
        raise ConfigError(
            flag, f'cannot write a file there ({exc.strerror or type(exc).__name__})', path
        ) from None


class OutFolder:
    """
    An ``--out`` folder written whole or not at all.

    Made (and so checked) before the run computes anything: the files go to a fresh hidden folder,
    inside the target when it exists (the same file system, so the moves are renames), else beside
    it. :meth:`commit` moves them in, each by one rename (a new target: the folder itself), and
    removes the files an earlier run left that have the name of one this run wrote with other
    numbers (``tau_agent5.png`` of a larger team; nothing else is touched). An exception or Ctrl-C
    before that removes the hidden folder and leaves the target as it was. As a context manager:
    commit on success, discard on an exception.
    """

    def __init__(self, target: str, flag: str = '--out'):
        from ..core.errors import ConfigError

        self.target, self.done, self._made = target, False, None
        if os.path.exists(target) and not os.path.isdir(target):
            raise ConfigError(flag, 'names an existing file, not a folder', target)
        full = os.path.abspath(target)
        parent = full if os.path.isdir(full) else os.path.dirname(full)
        made = parent
        while not os.path.exists(os.path.dirname(made)) and os.path.dirname(made) != made:
            made = os.path.dirname(made)
        try:
            if not os.path.exists(parent):
                self._made = made  # the first folder this creates: removed again by discard()
                os.makedirs(parent)
            self.path = tempfile.mkdtemp(
                prefix=f'.{os.path.basename(full) or "out"}.', suffix='.tmp', dir=parent
            )
        except OSError as exc:
            self._remove_made()
            raise ConfigError(
                flag, f'cannot write a folder there ({exc.strerror or type(exc).__name__})', target
            ) from None

    def file(self, name: str) -> str:
        """Where to write the output file ``name`` until :meth:`commit`."""
        return os.path.join(self.path, name)

    def commit(self) -> None:
        names = sorted(os.listdir(self.path))
        if not os.path.isdir(self.target):
            os.rename(self.path, self.target)
        else:
            forms = [re.sub('[0-9]+', '[0-9]+', re.escape(n)) for n in names]
            stale = re.compile('|'.join(forms)) if forms else None
            for old in os.listdir(self.target):
                path = os.path.join(self.target, old)
                if stale and old not in names and stale.fullmatch(old) and os.path.isfile(path):
                    os.remove(path)
            for name in names:
                os.replace(os.path.join(self.path, name), os.path.join(self.target, name))
            os.rmdir(self.path)
        self.done = True

    def discard(self) -> None:
        shutil.rmtree(self.path, ignore_errors=True)
        self._remove_made()

    def _remove_made(self) -> None:
        """
        Remove the folders __init__ created for the target's parent.

        Innermost first, while they are empty.
        """
        if self._made is None:
            return
        folder = os.path.dirname(os.path.abspath(self.target))
        made, self._made = self._made, None
        while True:
            try:
                os.rmdir(folder)
            except OSError:  # not empty (someone else's files now), or gone: left as it is
                return
            if folder == made:
                return
            folder = os.path.dirname(folder)

    def __enter__(self) -> 'OutFolder':
        return self

    def __exit__(self, kind, exc, tb) -> None:
        if kind is not None:
            self.discard()
        elif not self.done:
            self.commit()


def out_folder(path: str | None, flag: str = '--out'):
    """
    Return an :class:`OutFolder` for ``path``.

    Or a context that gives None when there is no ``--out``.
    """
    import contextlib

    return OutFolder(path, flag) if path else contextlib.nullcontext(None)


def available_memory() -> int | None:
    """Bytes a new allocation can take: MemAvailable of /proc/meminfo, else the physical memory."""
    try:
        with open('/proc/meminfo', encoding='ascii') as f:
            for line in f:
                if line.startswith('MemAvailable:'):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf('SC_PHYS_PAGES') * os.sysconf('SC_PAGE_SIZE')
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(scen, copies: int = 1, what: str = 'the run') -> None:
    """
    Refuse, before it starts, a run whose arrays cannot fit (``copies`` of them held at once).

    The estimate of core/simulator.py memory_estimate against :func:`available_memory`.
    """
    from ..core.errors import ConfigError
    from ..core.simulator import memory_estimate

    need, have = memory_estimate(scen) * copies, available_memory()
    if have is not None and need > have:
        raise ConfigError(
            'simulation.horizon',
            f'{what} needs about {size_text(need)} of memory for '
            f'{scen.steps} steps of {scen.agents} followers, more than the {size_text(have)} '
            'available (a shorter simulation.horizon or a larger simulation.dt)',
            scen.simulation.horizon,
        )


def simulate_with_progress(scen, label: str):
    """Return the in-process run of ``scen``, with a progress line labelled ``label``."""
    from ..core.simulator import simulate as run

    return run(scen, progress=progress(label), progress_every=max(1, scen.steps // 50))


def report(
    args,
    out,
    rows,
    payload: dict,
    samples: tuple,
    title: str,
    outages=None,
    outage_rows=(),
    tables=(),
) -> None:
    """
    Return the per-agent table.

    With ``--out`` (``out``: its :class:`OutFolder`), metrics.json (``payload`` + the scores) and,
    unless ``--no-figures``, the paper's figures from ``samples`` (the arguments of
    plots.run_figures). With outages (core/outage.py): their table too, ``outages`` in
    metrics.json, shaded figures. ``tables``: (heading, rows, columns) printed after those.
    """
    from ..core import metrics as metrics_mod
    from ..core.metrics import AGENT_COLUMNS, format_table, team_summary

    print(format_table([r.as_dict() for r in rows], AGENT_COLUMNS))
    if outage_rows:
        print(
            'communication outages (tracking error ||y_i - y_d||, recovery into nu and staying '
            'there):'
        )
        print(format_table(metrics_mod.outage_rows(outage_rows), metrics_mod.OUTAGE_COLUMNS))
    for heading, table_rows, columns in tables:
        print(heading)
        print(format_table(table_rows, columns))
    if out is None:
        return
    extra = {}
    if outages:
        extra = {
            'outages': [e.as_dict() for e in outages],
            'outage_metrics': [r.as_dict() for r in outage_rows],
        }
    write_json(
        out.file('metrics.json'),
        {**payload, 'agents': [r.as_dict() for r in rows], 'team': team_summary(rows), **extra},
    )
    figs = []
    if not args.no_figures:
        from .. import plots

        spans = [(e.start, e.end) for e in outages] if outages else None
        figs = plots.run_figures(out.path, *samples, title=title, outages=spans)
    out.commit()
    if figs:
        print(
            f'wrote {os.path.join(out.target, "metrics.json")} and {len(figs)} figures to '
            f'{out.target}'
        )


def load_recorded(bag: str):
    """Return a bag as a RecordedRun; a missing or foreign bag is a one-line input error."""
    from ..bag.metadata import BagError
    from ..core.errors import ConfigError
    from ..recorded_run import load_run

    try:
        return load_run(bag)
    except (BagError, FileNotFoundError, OSError) as exc:
        raise ConfigError(
            'bag', str(exc).splitlines()[0] if str(exc) else type(exc).__name__, bag
        ) from None
