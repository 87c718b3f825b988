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

"""``multiagent-ptc analyze``: metrics and figures of a recorded run, from its bag alone."""

from __future__ import annotations

import sys

from .common import EXIT_OK, load_recorded, out_folder, report


def register(sub) -> None:
    sp = sub.add_parser(
        'analyze', help='metrics and figures of a recorded run, from its bag alone'
    )
    sp.add_argument('bag', help='bag folder (rosbag2 layout) recorded by scripts/launch_team.sh')
    sp.add_argument('--out', help='output folder for metrics.json and the figures')
    sp.add_argument('--no-figures', action='store_true', help='write metrics.json only')
    sp.set_defaults(func=run)


def _bag_outages(bag: str):
    """
    Return the communication outages of the scenario stored in the bag (core/outage.py).

    None when it has none or the stored scenario does not load here (the scores and figures then go
    without them).
    """
    from ..rerun import scenario_of_bag

    try:
        outages = scenario_of_bag(bag).outages
    except Exception:  # best effort: a foreign, truncated or old bag is scored all the same
        return None
    return outages or None


def run(args) -> int:
    """Metrics and figures of a recorded run, from the bag alone."""
    rec = load_recorded(args.bag)
    with out_folder(args.out) as out:
        return _run(args, rec, out)


def _run(args, rec, out) -> int:
    import numpy as np

    from ..core import metrics as metrics_mod
    from ..core import timekeeping
    from ..core.errors import ConfigError
    from ..core.metrics import agent_metrics

    c = rec.constants
    K = len(rec.times) - 1
    # score the longest prefix where every sample is present (a recovered bag may end early)
    present = np.isfinite(rec.q).all(axis=(1, 2)) & np.isfinite(rec.yd).all(axis=1)
    last = K if present.all() else int(np.argmin(present)) - 1
    if last < 1:
        raise ConfigError('bag', 'holds no complete step of the run', args.bag)
    if last < K:
        print(
            f'warning: samples missing after step {last} of {K}; scoring t <= '
            f'{last * c["dt"]:.3f} s',
            file=sys.stderr,
        )
    tau = np.where(np.isnan(rec.tau), rec.applied, rec.tau)[:last]
    applied = rec.applied[:last]
    # the scored steps, in the order of agent_metrics and plots.build_run_figures
    times, q, yd = rec.times[: last + 1], rec.q[: last + 1], rec.yd[: last + 1]
    scored = (times, q, yd, applied, rec.events[:last], rec.theta[: last + 1], c['T_rho'], c['nu'])
    rows = agent_metrics(*scored, saturated=(tau != applied).any(axis=-1))
    total = sum(rec.counts.values())
    span = rec.wall_span_s
    speed = (
        f'{last * c["dt"] / span:.2f}x real time over {span:.2f} s of wall time'
        if span > 0
        else 'no wall span'
    )
    print(
        f'{args.bag}: {c["name"]}, {c["mode"]}, {c["agents"]} followers, {last} steps of '
        f'{c["dt"]:g} s ({speed}); {total} messages; tau messages {sum(r.events for r in rows)} '
        f'for {last * c["agents"]} agent-steps '
        f'({100 * (1 - sum(r.events for r in rows) / (last * c["agents"])):.1f}% saved)'
    )
    # realtime: how each follower kept its clock (its last diagnostics)
    kept = [timekeeping.from_diagnostics(d) for d in rec.diagnostics]
    kept = [{'agent': i + 1, **t} for i, t in enumerate(kept) if t is not None]
    tables = []
    if kept:
        heading = 'timekeeping (realtime; lateness and input age in steps):'
        tables.append((heading, kept, timekeeping.COLUMNS))
    outages = _bag_outages(args.bag)
    outage_rows = (
        metrics_mod.outage_metrics(times, q, yd, rec.events[:last], outages, c['nu'])
        if outages
        else []
    )
    report(
        args,
        out,
        rows,
        {
            'bag': args.bag,
            'run': c,
            'steps_scored': last,
            'wall_span_s': span,
            'messages': rec.counts,
            **({'timekeeping': kept} if kept else {}),
        },
        (*scored, c['joint_names']),
        c['name'] + ' (bag)',
        outages=outages,
        outage_rows=outage_rows,
        tables=tables,
    )
    return EXIT_OK
