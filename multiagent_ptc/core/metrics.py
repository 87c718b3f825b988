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
Metrics of a run, from its samples alone.

So a simulation and a recorded bag are scored alike.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
import math

import numpy as np


@dataclass
class AgentMetrics:
    """One follower's scores. Times in seconds, errors in rad, torques in N m."""

    agent: int  # 1-based, as in the paper
    settling_time: float | None  # first t after which ||y_i - y_d|| <= nu for good (None: never)
    steady_max_error: float  # max ||y_i - y_d|| for t >= T_rho
    steady_rms_error: float  # RMS of ||y_i - y_d|| for t >= T_rho
    max_tau: float  # max |tau_ij| applied
    tau_total_variation: float  # sum_k ||tau(t_k+1) - tau(t_k)||_1 (smoothness of the input)
    theta_min: float
    theta_max: float
    events: int  # transmissions of tau_i (the first sample included)
    steps: int  # control steps K
    transmissions_saved: float  # 1 - events / K: share saved against time-triggered at the same dt
    min_inter_event: float | None  # shortest time between two transmissions
    mean_inter_event: float | None
    longest_burst: int  # most consecutive steps that all transmitted
    saturated_steps: int  # steps with a joint's input clipped by the torque limit

    def as_dict(self) -> dict:
        return asdict(self)


def tracking_error(q: np.ndarray, yd: np.ndarray) -> np.ndarray:
    """||y_i(t_k) - y_d(t_k)|| for samples q (K+1, N, n), yd (K+1, n): shape (K+1, N)."""
    return np.linalg.norm(q - yd[:, None, :], axis=-1)


def _longest_run(flags: np.ndarray) -> int:
    best = run = 0
    for f in flags.tolist():
        run = run + 1 if f else 0
        best = max(best, run)
    return best


def settling_times(times, err, nu: float) -> list[float | None]:
    """
    Return the settling time of every follower.

    The first t after which ||y_i - y_d|| <= nu up to the last sample (None if the last sample is
    outside): ``err`` (K+1, N) from :func:`tracking_error`.
    """
    out = []
    for i in range(err.shape[1]):
        outside = np.flatnonzero(err[:, i] > nu)
        if outside.size == 0:
            out.append(float(times[0]))
        elif outside[-1] == len(times) - 1:
            out.append(None)
        else:
            out.append(float(times[outside[-1] + 1]))
    return out


def settled_within(settle: float | None, within: float) -> bool:
    """
    Tell whether a follower with settling time ``settle`` settled by ``within`` seconds.

    ``settle`` from :func:`settling_times`. Settled: inside nu from some t <= within to the end of
    the run (the sweep asks for a run of at least within + 2 s, so that a later exit is seen).
    """
    return settle is not None and settle <= within + 1e-12


def agent_metrics(
    times, q, yd, tau, events, theta, T_rho: float, nu: float, saturated=None
) -> list[AgentMetrics]:
    """
    Scores of every follower.

    ``times`` (K+1,), ``q`` (K+1, N, n), ``yd`` (K+1, n), ``tau`` (K, N, n) applied over
    [t_k, t_k+1), ``events`` (K, N) bool, ``theta`` (K+1, N), ``saturated`` (K, N) bool or None.
    """
    times = np.asarray(times)
    err = tracking_error(np.asarray(q), np.asarray(yd))
    K = len(times) - 1
    dt = (times[-1] - times[0]) / K if K else 0.0
    steady = times >= T_rho - 1e-12
    out = []
    for i, settle in enumerate(settling_times(times, err, nu)):
        e = err[:, i]
        es = e[steady] if steady.any() else e
        ev = np.flatnonzero(np.asarray(events)[:, i])
        gaps = np.diff(ev) * dt
        ti = np.asarray(tau)[:, i, :]
        out.append(
            AgentMetrics(
                agent=i + 1,
                settling_time=settle,
                steady_max_error=float(es.max()),
                steady_rms_error=float(math.sqrt(float((es * es).mean()))),
                max_tau=float(np.abs(ti).max()) if ti.size else 0.0,
                tau_total_variation=float(np.abs(np.diff(ti, axis=0)).sum())
                if len(ti) > 1
                else 0.0,
                theta_min=float(np.min(theta[:, i])),
                theta_max=float(np.max(theta[:, i])),
                events=int(ev.size),
                steps=K,
                transmissions_saved=float(1.0 - ev.size / K) if K else 0.0,
                min_inter_event=float(gaps.min()) if gaps.size else None,
                mean_inter_event=float(gaps.mean()) if gaps.size else None,
                longest_burst=_longest_run(np.asarray(events)[:, i]),
                saturated_steps=int(np.asarray(saturated)[:, i].sum())
                if saturated is not None
                else 0,
            )
        )
    return out


def result_metrics(result) -> list[AgentMetrics]:
    """:func:`agent_metrics` of a :class:`~multiagent_ptc.core.simulator.Result`."""
    sc = result.scenario
    return agent_metrics(
        result.times,
        result.q,
        result.yd,
        result.applied,
        result.events,
        result.theta,
        sc.controller.T_rho,
        sc.metrics.nu,
        result.saturated,
    )


@dataclass
class OutageMetrics:
    """
    One follower's tracking around one outage entry (core/outage.py). Times in s, errors in rad.

    *During*: the samples t_k with start <= t_k < end. *After*: end <= t_k < the start of the next
    outage entry that starts at or after ``end`` (or up to the last sample). ``recovery_time``:
    from ``end`` to the first sample after which ||y_i - y_d|| <= nu at every sample of the
    after-window (0 if it is within nu throughout); None ("not recovered") if the window's last
    sample is outside nu, or the after-window is empty (the outage lasts to the end of the run).
    """

    outage: int  # 1-based position in the scenario's outages list
    agent: int  # 1-based
    start: float
    end: float
    links: str
    peak_error_before: (
        float | None
    )  # max ||y_i - y_d|| over the window of the outage's length just before it
    peak_error_during: float | None
    peak_error_after: float | None
    recovery_time: float | None
    after_window: float  # length of the after-window (s): a recovery is only seen within it
    events_during: int  # transmissions of tau_i at steps t_k in [start, end)

    def as_dict(self) -> dict:
        return asdict(self)


def outage_metrics(times, q, yd, events, outages, nu: float) -> list[OutageMetrics]:
    """
    Return the :class:`OutageMetrics` of every follower for every entry of ``outages``.

    ``outages`` is a :class:`~.outage.Outages`. From the samples alone: ``times`` (K+1,), ``q``
    (K+1, N, n), ``yd`` (K+1, n), ``events`` (K, N).
    """
    times = np.asarray(times)
    err = tracking_error(np.asarray(q), np.asarray(yd))
    events = np.asarray(events)
    starts = [e.start for e in outages]
    out = []
    for m, e in enumerate(outages):
        later = [s for s in starts if s >= e.end]
        stop = min(later) if later else math.inf
        during = (times >= e.start) & (times < e.end)
        before = (times >= e.start - (e.end - e.start)) & (times < e.start)
        after = (times >= e.end) & (times < stop)
        if not later:
            after |= times >= e.end  # the last sample included
        idx_after = np.flatnonzero(after)
        window = float(times[idx_after[-1]] - e.end) if idx_after.size else 0.0
        ev_during = during[: events.shape[0]]  # event k is sent at t_k
        for i in range(err.shape[1]):
            ei = err[:, i]
            recovery = None
            if idx_after.size:
                outside = np.flatnonzero(ei[idx_after] > nu)
                if outside.size == 0:
                    recovery = 0.0
                elif outside[-1] < idx_after.size - 1:
                    recovery = float(times[idx_after[outside[-1] + 1]] - e.end)
            out.append(
                OutageMetrics(
                    outage=m + 1,
                    agent=i + 1,
                    start=e.start,
                    end=e.end,
                    links=e.label().split(': ', 1)[1],
                    peak_error_before=float(ei[before].max()) if before.any() else None,
                    peak_error_during=float(ei[during].max()) if during.any() else None,
                    peak_error_after=float(ei[idx_after].max()) if idx_after.size else None,
                    recovery_time=recovery,
                    after_window=window,
                    events_during=int(events[ev_during, i].sum()),
                )
            )
    return out


def result_outage_metrics(result) -> list[OutageMetrics]:
    """
    Return the :func:`outage_metrics` of a simulation.

    Of a :class:`~multiagent_ptc.core.simulator.Result`; empty without outages.
    """
    sc = result.scenario
    if not sc.outages:
        return []
    return outage_metrics(
        result.times, result.q, result.yd, result.events, sc.outages, sc.metrics.nu
    )


OUTAGE_COLUMNS = [
    ('outage', 'outage', 'd'),
    ('interval [s]', 'interval', 's'),
    ('links', 'links', 's'),
    ('agent', 'agent', 'd'),
    ('peak before', 'peak_error_before', '.4f'),
    ('peak during', 'peak_error_during', '.4f'),
    ('peak after', 'peak_error_after', '.4f'),
    ('recovery [s]', 'recovery', 's'),
    ('events during', 'events_during', 'd'),
]


def outage_rows(rows: list[OutageMetrics]) -> list[dict]:
    """Rows for :func:`format_table` with :data:`OUTAGE_COLUMNS` ("not recovered" spelled out)."""
    out = []
    for r in rows:
        d = r.as_dict()
        d['interval'] = f'[{r.start:g}, {r.end:g})'
        if r.recovery_time is not None:
            d['recovery'] = f'{r.recovery_time:.3f}'
        else:
            d['recovery'] = 'not recovered' if r.after_window > 0 else '(run ends)'
        out.append(d)
    return out


def team_summary(rows: list[AgentMetrics]) -> dict:
    """Return the team's worst case (errors, torque, settling) and totals (events)."""
    settle = [r.settling_time for r in rows]
    gaps = [r.min_inter_event for r in rows if r.min_inter_event is not None]
    steps = rows[0].steps if rows else 0
    events = sum(r.events for r in rows)
    return {
        'settling_time': None if any(s is None for s in settle) else max(settle),
        'steady_max_error': max(r.steady_max_error for r in rows),
        'steady_rms_error': max(r.steady_rms_error for r in rows),
        'max_tau': max(r.max_tau for r in rows),
        'tau_total_variation': sum(r.tau_total_variation for r in rows),
        'events': events,
        'steps': steps,
        'transmissions_saved': 1.0 - events / (steps * len(rows)) if steps else 0.0,
        'min_inter_event': min(gaps) if gaps else None,
        'longest_burst': max(r.longest_burst for r in rows),
        'saturated_steps': sum(r.saturated_steps for r in rows),
    }


def _fmt(x, spec: str) -> str:
    if x is None:
        return 'never' if spec == 't' else '-'
    if spec == 's':
        return str(x)
    if spec == 't':
        return f'{x:.3f}'
    if spec == '%':
        return f'{100 * x:.1f}%'
    if spec == 'd':
        return str(int(x))
    return format(x, spec)


AGENT_COLUMNS = [
    ('agent', 'agent', 'd'),
    ('settle [s]', 'settling_time', 't'),
    ('ss max err', 'steady_max_error', '.4f'),
    ('ss rms err', 'steady_rms_error', '.4f'),
    ('max|tau|', 'max_tau', '.1f'),
    ('theta min', 'theta_min', '.2e'),
    ('theta max', 'theta_max', '.3g'),
    ('events', 'events', 'd'),
    ('saved', 'transmissions_saved', '%'),
    ('min gap [s]', 'min_inter_event', '.4f'),
    ('mean gap [s]', 'mean_inter_event', '.4f'),
    ('burst', 'longest_burst', 'd'),
    ('sat', 'saturated_steps', 'd'),
]


def format_table(rows: list[dict], columns) -> str:
    """Return a plain text table; ``columns`` are (header, key, format) triples."""
    cells = [[h for h, _, _ in columns]] + [
        [_fmt(r.get(k), f) if k in r else '' for _, k, f in columns] for r in rows
    ]
    widths = [max(len(c[j]) for c in cells) for j in range(len(columns))]
    left = [f == 's' for _, _, f in columns]
    lines = [
        '  '.join(
            c[j].ljust(widths[j]) if left[j] else c[j].rjust(widths[j])
            for j in range(len(columns))
        ).rstrip()
        for c in cells
    ]
    lines.insert(1, '  '.join('-' * w for w in widths))
    return '\n'.join(lines)
