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
The ``multiagent-ptc`` command line.

One module per command, each with ``register(sub)`` and ``run(args)``; what they share is in
:mod:`.common`.

Exit codes: 0 success, 2 bad input (scenario file, arguments; one line on stderr),
3 the simulation diverged (one line naming the step and agent).
"""

from __future__ import annotations

import argparse
import sys

from .common import EXIT_DIVERGED, EXIT_INPUT, Parser

# in the order of ``multiagent-ptc --help``
COMMANDS = (
    'validate',
    'bag',
    'replay',
    'sweep',
    'outage_study',
    'analyze',
    'rerun',
    'simulate',
    'compare',
)


def build_parser() -> argparse.ArgumentParser:
    import importlib

    p = Parser(
        prog='multiagent-ptc',
        description='Adaptive predefined-time event-triggered consensus of robot arms.',
    )
    sub = p.add_subparsers(dest='command', required=True, parser_class=Parser)
    for name in (
        COMMANDS
    ):  # imported here: each command's own imports stay out of `import multiagent_ptc.cli`
        importlib.import_module(f'.{name}', __name__).register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    from ..core.errors import ConfigError, SimulationDiverged

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except (
        SystemExit
    ) as exc:  # --help, or a bad flag (one line on stderr): its exit code, returned
        return exc.code if isinstance(exc.code, int) else EXIT_INPUT
    try:
        return int(args.func(args) or 0)
    except ConfigError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return EXIT_INPUT
    except SimulationDiverged as exc:
        print(f'error: {exc}', file=sys.stderr)
        return EXIT_DIVERGED
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr)
        return 130
