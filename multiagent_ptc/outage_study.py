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
The outage study.

How tracking degrades under a communication outage and how fast it recovers (``multiagent-ptc
outage-study``).

For every outage start time (``--start``), set of cut links (``--links``) and outage length
(``--lengths``), the scenario is simulated in process with one outage entry (core/outage.py: the
receivers hold the last sample they got on a cut link) in place of the scenario's own ``outages``,
and scored with :func:`~.core.metrics.outage_metrics`: per follower the peak tracking error
||y_i - y_d|| during the outage and after it, and the recovery time into ``metrics.nu``; plus the
team's transmissions (events) during the outage and in the whole run, and max |tau|. One run
without any outage is the baseline. Runs that diverge are reported with the time they diverged at.

Results: one table on stdout; with ``--out``, ``outage_study.json`` (every run, every follower),
``outage_peak.png`` (peak error during the outage against its length) and ``outage_error.png``
(||y_i - y_d|| against time for the run ``--figure START:LINKS:LENGTH``, default the first start,
the first link set, the longest length that did not diverge).
"""

from __future__ import annotations

import os

import numpy as np

from .core.errors import SimulationDiverged


def per_agent(values, spec: str) -> str:
    """One value per follower, joined by "/" (1/2/.../N; "-" for none)."""
    return '/'.join('-' if v is None else format(v, spec) for v in values)


def _simulated(variant):
    """
    Simulate one run of the study.

    Its Result, or where it diverged: the arguments of its SimulationDiverged, as a tuple (an
    exception of its own does not come back whole from another process).
    """
    from .core.simulator import simulate

    try:
        return simulate(variant)
    except SimulationDiverged as exc:
        return (exc.step, exc.time, exc.agent, exc.what, exc.hint)


def study(scen, starts, link_sets, lengths, progress=None, jobs=1, scheduler=None):
    """
    (baseline, rows).

    The run without outages, and one row per (start, links, length) with the scores (``agents``:
    :class:`~.core.metrics.OutageMetrics` as dicts) and the Result (``result``, None if it
    diverged). The runs go to ``jobs`` processes, or to the Dask cluster of ``scheduler``
    (:mod:`multiagent_ptc.cluster`); the rows are the same, in the same order.
    """
    from .cluster import run_tasks
    from .core.metrics import outage_metrics, result_metrics, team_summary

    cases = [
        (start, text, links, length)
        for start in starts
        for text, links in link_sets
        for length in lengths
    ]
    variants = [scen.with_changes({'outages': []})] + [
        scen.with_changes({'outages': [{'start': t, 'end': t + n, 'links': links}]})
        for t, _, links, n in cases
    ]
    results = run_tasks(_simulated, variants, jobs, scheduler)
    base = next(results)
    if isinstance(base, tuple):  # the run without outages diverged: nothing to compare with
        raise SimulationDiverged(*base)
    rows = []
    for (start, text, links, length), variant, r in zip(cases, variants[1:], results):
        entry = {'start': start, 'end': start + length, 'links': links}
        row = {'start': start, 'links': text, 'length': length, 'outage': entry}
        if isinstance(r, tuple):
            _, time, agent = r[:3]
            row.update(
                note=f'diverged at t = {time:.3f} s (agent {agent + 1})',
                diverged_at=time,
                result=None,
                agents=[],
            )
            rows.append(row)
            continue
        m = outage_metrics(r.times, r.q, r.yd, r.events, variant.outages, variant.metrics.nu)
        # the baseline's scores in the same windows: what the outage changed
        nom = outage_metrics(
            base.times, base.q, base.yd, base.events, variant.outages, variant.metrics.nu
        )
        team = team_summary(result_metrics(r))
        row.update(
            note='',
            diverged_at=None,
            result=r,
            agents=[x.as_dict() for x in m],
            nominal=[x.as_dict() for x in nom],
            events=team['events'],
            max_tau=team['max_tau'],
            events_during=sum(x.events_during for x in m),
            nominal_events_during=sum(x.events_during for x in nom),
            peak_during=per_agent([x.peak_error_during for x in m], '.3f'),
            peak_after=per_agent([x.peak_error_after for x in m], '.3f'),
            recovery='/'.join(
                'never' if x.recovery_time is None else f'{x.recovery_time:.3f}' for x in m
            ),
        )
        if progress:
            progress(row)
        rows.append(row)
    return base, rows


def leader_motion(scen, start: float, length: float) -> float:
    """
    Return max ||y_d(t) - y_d(start)|| over the outage.

    How far the leader moves from the sample the followers hold (the tracking error a follower that
    held y_d(start) perfectly would have).
    """
    ts = np.linspace(start, start + length, 2001)
    yd, _ = scen.leader.sample(ts)
    return float(np.linalg.norm(yd - yd[0], axis=1).max())


def peak_figure(out_dir: str, rows: list[dict], nu: float, scen) -> str:
    """
    Peak error during the outage (worst follower) against the outage length.

    One panel per start time, one line per link set, diverged runs marked x at the top; dashed: how
    far the leader moved.
    """
    from . import plots

    plt = plots.plt
    starts = sorted({r['start'] for r in rows})
    fig, axes = plt.subplots(
        1, len(starts), figsize=(6 * len(starts), 5), squeeze=False, sharey=True
    )
    for ax, start in zip(axes[0], starts):
        mine = [r for r in rows if r['start'] == start]
        lengths = sorted({r['length'] for r in mine})
        fine = np.geomspace(min(lengths), max(lengths), 60)
        ax.plot(
            fine,
            [leader_motion(scen, start, x) for x in fine],
            'k--',
            lw=1,
            label="leader's motion from y_d(start): max ||y_d(t) - y_d(start)||",
        )
        links = []
        for r in mine:
            if r['links'] not in links:
                links.append(r['links'])
        for c, name in enumerate(links):
            runs = sorted((r for r in mine if r['links'] == name), key=lambda r: r['length'])
            ys = [
                max(a['peak_error_during'] for a in r['agents']) if r['agents'] else np.nan
                for r in runs
            ]
            ax.plot(
                [r['length'] for r in runs],
                ys,
                f'C{c}o-',
                ms=5 + 2 * (len(links) - c),
                alpha=0.8,
                label=f'links {name}',
            )
            bad = [r['length'] for r in runs if not r['agents']]
            if bad:
                ax.plot(
                    bad,
                    [0.96 - 0.04 * c] * len(bad),
                    f'C{c}x',
                    ms=10,
                    mew=2,
                    transform=ax.get_xaxis_transform(),
                    label=f'links {name}: diverged',
                )
        ax.axhline(nu, color='g', ls=':', lw=1.2, label=f'nu = {nu:g} rad')
        ax.set_xscale('log')
        ax.set_yscale('log')
        ax.set_xlabel('outage length (s)')
        ax.set_title(f'outage from t = {start:g} s', fontsize=10)
        ax.legend(loc='lower right', fontsize=7)
    axes[0, 0].set_ylabel('peak ||y_i - y_d|| during the outage, worst follower (rad)')
    fig.suptitle(
        'Tracking error under a communication outage (x: the run diverged after the outage)'
    )
    fig.tight_layout()
    path = os.path.join(out_dir, 'outage_peak.png')
    fig.savefig(path, dpi=plots.DPI)
    plt.close(fig)
    return path
