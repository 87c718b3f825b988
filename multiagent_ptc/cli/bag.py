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
``multiagent-ptc bag info|recover``: inspect and repair MCAP bags (:mod:`multiagent_ptc.bag`).

Exit codes: 0 success, 2 bad input (no such bag, unreadable file; one line on stderr).
"""

from __future__ import annotations

import json
import sys

from .common import EXIT_INPUT, EXIT_OK, size_text
from ..core.stamps import NS_PER_S


def _error(exc: BaseException) -> int:
    text = ' '.join(str(exc).split()) or type(exc).__name__
    print(f'error: {text}', file=sys.stderr)
    return EXIT_INPUT


def _seconds(ns: int | None) -> str:
    return '-' if ns is None else f'{ns / NS_PER_S:.9f}'


def _table(rows: list[tuple[str, ...]], indent: str = '  ') -> list[str]:
    if not rows:
        return []
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return [
        indent
        + '  '.join(
            c.ljust(w) if i < len(r) - 1 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))
        ).rstrip()
        for r in rows
    ]


def format_info(info: dict) -> str:
    state = 'complete' if info['complete'] else "INCOMPLETE (no summary; run 'bag recover')"
    meta = f'metadata.yaml v{info["version"]}' if info['metadata'] else 'no metadata.yaml'
    lines = [
        f'bag:      {info["path"]} ({state}; {meta})',
        f'files:    {", ".join(info["files"])} ({size_text(info["size_bytes"])}, {info["chunks"]} '
        'chunks)',
        f'messages: {info["message_count"]}',
        f'duration: {info["duration_ns"] / 1e9:.3f} s (start {_seconds(info["start_ns"])}, '
        f'end {_seconds(info["end_ns"])})',
        f'topics:   {len(info["topics"])}',
    ]
    lines += _table(
        [('topic', 'type', 'count')]
        + [(t['name'], t['type'], str(t['count'])) for t in info['topics']]
    )
    if not info['complete']:
        lines.append(
            f'unreadable: {info["unreadable_bytes"]} bytes at the end ({info["stop_reason"]})'
        )
    lines += [f'warning: {w}' for w in info['warnings']]
    return '\n'.join(lines)


def format_recover(res: dict) -> str:
    if res['action'] == 'none':
        return (
            f'{res["bag_dir"]}: already complete ({res["message_count"]} messages); nothing to do'
        )
    if res['action'] == 'metadata':
        head = (
            f'{res["bag_dir"]}: {res["file"]} was complete; wrote metadata.yaml '
            f'({res["message_count"]} messages on {len(res["topics"])} topics)'
        )
    else:
        head = (
            f'recovered {res["bag_dir"]}: {res["message_count"]} messages on {len(res["topics"])} '
            f'topics into {res["file"]} (original kept as {res["original"]})'
        )
    lines = [head]
    lines += _table(
        [(name, t['type'], str(t['count'])) for name, t in sorted(res['topics'].items())]
    )
    d = res['dropped']
    if d['bytes']:
        lines.append(f'dropped: {d["bytes"]} bytes at the end of the original ({d["reason"]})')
    elif res['action'] == 'rewritten':
        lines.append('dropped: nothing')
    if d['messages_without_channel']:
        lines.append(
            f'dropped: {d["messages_without_channel"]} messages whose channel was not found'
        )
    if d['channels_without_schema']:
        lines.append(
            f'dropped: topics without a schema: {", ".join(d["channels_without_schema"])}'
        )
    return '\n'.join(lines)


def _show(args, action, formatter) -> int:
    """
    Print ``action(bag_dir)`` as JSON or with ``formatter``.

    A bad bag is one line and exit 2.
    """
    from ..bag.metadata import BagError

    try:
        result = action(args.bag_dir)
    except (BagError, OSError, ValueError) as exc:
        return _error(exc)
    print(json.dumps(result, indent=2) if getattr(args, 'json', False) else formatter(result))
    return EXIT_OK


def run(args) -> int:
    """``bag info`` or ``bag recover`` (``args.bag_command``)."""
    if args.bag_command == 'info':
        from ..bag.reader import bag_info

        return _show(args, bag_info, format_info)
    from ..bag.recover import recover

    return _show(args, recover, format_recover)


def register(sub) -> None:
    """Add ``bag info BAG_DIR`` and ``bag recover BAG_DIR`` to an argparse subparsers object."""
    bag = sub.add_parser(
        'bag',
        help='inspect and repair MCAP bags (rosbag2 layout)',
        description='Inspect and repair rosbag2 MCAP bags.',
    )
    bsub = bag.add_subparsers(dest='bag_command', required=True, metavar='{info,recover}')
    bag.set_defaults(func=run)

    sp = bsub.add_parser('info', help='topics, types, message counts and duration of a bag')
    sp.add_argument(
        'bag_dir', metavar='BAG_DIR', help='bag directory (metadata.yaml + .mcap) or an .mcap file'
    )
    sp.add_argument('--json', action='store_true', help='print the information as JSON')

    sp = bsub.add_parser(
        'recover',
        help='rebuild a bag whose writer was killed (keeps the original files in BAG.orig)',
    )
    sp.add_argument('bag_dir', metavar='BAG_DIR', help='bag directory')
    sp.add_argument('--json', action='store_true', help='print the result as JSON')
