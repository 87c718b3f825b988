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
Figures of a run, reproducing Figs. 3-13 of the paper (Section V, "Simulation study").

Pure matplotlib (Agg backend, no ROS): the same arrays come from a simulation or a recorded bag.
Shapes: ``times`` (K+1,), ``q`` (K+1, N, n), ``yd`` (K+1, n), ``tau`` (K, N, n) applied over
[t_k, t_k+1), ``events`` (K, N) bool, ``theta`` (K+1, N).
"""

from __future__ import annotations

import os

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

DPI = 110
MAX_POINTS = 20000  # per plotted line


def _stride(m: int) -> np.ndarray:
    """Return indices of at most ~MAX_POINTS samples out of m, first and last included."""
    idx = np.arange(0, m, max(1, -(-m // MAX_POINTS)))
    return idx if idx[-1] == m - 1 else np.append(idx, m - 1)


def _fig(rows: int, cols: int = 1, sharex: bool = True):
    fig, axes = plt.subplots(
        rows, cols, figsize=(8 * cols, max(4.5, 3.2 * rows)), sharex=sharex, squeeze=False
    )
    return fig, axes


def _finish(fig, title: str, what: str):
    fig.suptitle(f'{title} — {what}' if title else what)
    fig.tight_layout()
    return fig


def _save(fig, out_dir: str, name: str) -> str:
    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, name)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _t_rho(ax, T_rho: float) -> None:
    ax.axvline(T_rho, color='k', ls='--', lw=1, label=f'T_rho = {T_rho:g} s')


def _check(**arrays) -> None:
    for name, a in arrays.items():
        if not np.all(np.isfinite(a)):
            raise ValueError(f'refusing to plot non-finite data: {name}')


def shade_outages(ax, outages, t0: float = -np.inf, t1: float = np.inf) -> int:
    """
    Shade the (start, end) outage intervals that overlap [t0, t1] (one legend entry).

    Return how many.
    """
    shown = 0
    for a, b in outages or ():
        if b < t0 or a > t1:
            continue
        ax.axvspan(
            max(a, t0),
            min(b, t1),
            color='r',
            alpha=0.15,
            lw=0,
            label='communication outage' if not shown else None,
        )
        shown += 1
    return shown


def outage_figure(
    out_dir: str, times, q, yd, outages, nu: float, title: str = '', name: str = 'outage_error.png'
) -> str:
    """
    Plot ||y_i - y_d|| of every follower against time, with the outages.

    The (start, end) outage intervals shaded and the band nu marked: the whole run (log scale,
    left) and a zoom on the first outage and the 1.5 s after it (linear, right). Return the PNG's
    path.
    """
    return _save(build_outage_figure(times, q, yd, outages, nu, title), out_dir, name)


def build_outage_figure(times, q, yd, outages, nu: float, title: str = ''):
    """Return the Figure that :func:`outage_figure` saves."""
    times, q, yd = (np.asarray(a, dtype=float) for a in (times, q, yd))
    _check(times=times, q=q, yd=yd, nu=nu)
    err = np.linalg.norm(q - yd[:, None, :], axis=-1)
    fig, axes = _fig(1, 2, sharex=False)
    spans = list(outages or ())
    a, b = spans[0] if spans else (times[0], times[-1])
    zoom = np.flatnonzero((times >= a - 0.5) & (times <= b + 1.5))
    for c, idx in enumerate(
        (_stride(len(times)), zoom[_stride(len(zoom))] if len(zoom) else _stride(len(times)))
    ):
        ax = axes[0, c]
        for i in range(err.shape[1]):
            ax.plot(times[idx], err[idx, i], color=f'C{i}', lw=1, label=f'agent {i + 1}')
        ax.axhline(nu, color='g', ls=':', lw=1.2, label=f'nu = {nu:g} rad')
        shade_outages(ax, spans, times[idx[0]], times[idx[-1]])
        ax.set_xlim(times[idx[0]], times[idx[-1]])
        ax.set_xlabel('time (s)')
        ax.set_ylabel('||y_i - y_d|| (rad)')
        ax.legend(loc='upper right', fontsize=8)
        if c == 0:
            ax.set_yscale('log')
            positive = err[err > 0]
            if positive.size:
                ax.set_ylim(bottom=10.0 ** np.floor(np.log10(np.percentile(positive, 1))))
            ax.set_title('whole run (log scale)', fontsize=9)
        else:
            ax.set_title(f'zoom: the outage [{a:g}, {b:g}) s and 1.5 s after it', fontsize=9)
    return _finish(fig, title, 'tracking error with the communication outages shaded')


def run_figures(out_dir: str, *data, **options) -> list[str]:
    """
    Write the PNG figures that reproduce the paper's Figs.

    3-13 for any team size N and joint count n; return their paths.

    ``data`` and ``options``: those of :func:`build_run_figures` (times, q, y_d, tau, events,
    theta_hat, T_rho, nu; joint_names, title, outages). trajectory_agent{i}.png (Figs. 3-5),
    tracking_error.png (Fig. 6), theta.png (Fig. 7), tau_agent{i}.png (Figs. 8-10),
    inter_event_agent{i}.png (Figs. 11-13); i is 1-based. ``outages``: (start, end) intervals [s]
    of communication outages (core/outage.py), shaded in the tracking error figure.
    """
    return [_save(fig, out_dir, name) for name, fig in build_run_figures(*data, **options)]


def build_run_figures(
    times,
    q,
    yd,
    tau,
    events,
    theta,
    T_rho: float,
    nu: float,
    joint_names=None,
    title: str = '',
    outages=None,
):
    """
    Return the (file name, Figure) pairs that :func:`run_figures` saves, in its order.

    Each is built when the one before has been taken (one open figure at a time); the data are
    checked first.
    """
    times, q, yd, tau = (np.asarray(a, dtype=float) for a in (times, q, yd, tau))
    events, theta = np.asarray(events, dtype=bool), np.asarray(theta, dtype=float)
    _check(times=times, q=q, yd=yd, tau=tau, theta=theta, T_rho=T_rho, nu=nu)
    K1, N, n = q.shape
    if (
        times.shape != (K1,)
        or yd.shape != (K1, n)
        or tau.shape != (K1 - 1, N, n)
        or events.shape != (K1 - 1, N)
        or theta.shape != (K1, N)
    ):
        raise ValueError('inconsistent shapes of times, q, yd, tau, events, theta')
    names = list(joint_names) if joint_names is not None else [f'q{j + 1}' for j in range(n)]
    s = _stride(K1)
    t = times[s]
    err = q - yd[:, None, :]

    for i in range(N):  # Figs. 3-5
        fig, axes = _fig(n)
        for j, ax in enumerate(axes[:, 0]):
            ax.plot(t, yd[s, j], 'k-', lw=2, alpha=0.5, label='leader y_d')
            ax.plot(t, q[s, i, j], 'C0--', lw=1.2, label=f'agent {i + 1}')
            _t_rho(ax, T_rho)
            ax.set_ylabel(f'{names[j]} (rad)')
            ax.legend(loc='upper right', fontsize=8)
        axes[-1, 0].set_xlabel('time (s)')
        what = f'Fig. {3 + i}: trajectory of agent {i + 1} and the leader'
        yield f'trajectory_agent{i + 1}.png', _finish(fig, title, what)

    # Fig. 6: full run (left) and the first 3 T_rho (right), band +-nu.
    fig, axes = _fig(n, 2, sharex=False)
    z = np.flatnonzero(times <= times[0] + 3 * T_rho)
    z = z[_stride(len(z))] if len(z) else s[:1]
    for j in range(n):
        for c, (ts, idx) in enumerate(((t, s), (times[z], z))):
            ax = axes[j, c]
            for i in range(N):
                ax.plot(ts, err[idx, i, j], color=f'C{i}', lw=1, label=f'agent {i + 1}')
            ax.axhspan(-nu, nu, color='g', alpha=0.15, label=f'±nu = ±{nu:g} rad')
            ax.axhline(nu, color='g', ls=':', lw=1)
            ax.axhline(-nu, color='g', ls=':', lw=1)
            _t_rho(ax, T_rho)
            shade_outages(ax, outages, ts[0], ts[-1])
            ax.set_ylabel(f'{names[j]} error (rad)')
            ax.set_title(
                'whole run' if c == 0 else f'zoom: first 3 T_rho = {3 * T_rho:g} s', fontsize=9
            )
            ax.legend(loc='upper right', fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel('time (s)')
    yield 'tracking_error.png', _finish(fig, title, 'Fig. 6: tracking error y_i - y_d')

    if outages:  # not in the paper: ||y_i - y_d|| (the metric's norm) with the outages shaded
        yield 'outage_error.png', build_outage_figure(times, q, yd, outages, nu, title)

    fig, axes = _fig(1)  # Fig. 7
    ax = axes[0, 0]
    for i in range(N):
        ax.plot(t, theta[s, i], color=f'C{i}', lw=1.2, label=f'agent {i + 1}')
    nz = np.abs(theta[theta != 0])
    if len(nz) and (theta > 0).all():
        ax.set_yscale('log')
    elif len(nz):
        ax.set_yscale('symlog', linthresh=max(nz.min(), 1e-12))
    _t_rho(ax, T_rho)
    ax.set_xlabel('time (s)')
    ax.set_ylabel('theta_hat_i (dimensionless)')
    ax.legend(loc='upper right', fontsize=8)
    yield 'theta.png', _finish(fig, title, 'Fig. 7: adaptive parameter theta_hat_i')

    for i in range(N):  # Figs. 8-10: exact step plot from the change points only.
        ev = np.flatnonzero(events[:, i])
        ch = np.flatnonzero(np.any(tau[1:, i] != tau[:-1, i], axis=-1)) + 1
        k = np.union1d(np.union1d(ev, ch), [0]).astype(int)
        ts = np.append(times[k], times[-1])
        fig, axes = _fig(n)
        for j, ax in enumerate(axes[:, 0]):
            ax.plot(
                ts,
                np.append(tau[k, i, j], tau[-1, i, j]),
                f'C{i}-',
                lw=1,
                drawstyle='steps-post',
                label=f'agent {i + 1} tau_{i + 1}',
            )
            ax.plot(
                times[ev],
                np.full(len(ev), 0.02),
                'k|',
                ms=8,
                mew=0.5,
                alpha=0.5,
                transform=ax.get_xaxis_transform(),
                label='event (transmission)',
            )  # rug along the bottom
            _t_rho(ax, T_rho)
            ax.set_ylabel(f'tau {names[j]} (N·m)')
            ax.legend(loc='best', fontsize=8)
        axes[-1, 0].set_xlabel('time (s)')
        what = f'Fig. {8 + i}: event-triggered control input of agent {i + 1} ({len(ev)} events)'
        yield f'tau_agent{i + 1}.png', _finish(fig, title, what)

    for i in range(N):  # Figs. 11-13
        te = times[:-1][events[:, i]]
        gaps = np.diff(te)
        fig, axes = _fig(1)
        ax = axes[0, 0]
        if len(gaps):
            if len(gaps) <= 2000:  # stems as in the paper; beyond that they merge into a block
                ax.vlines(te[1:], gaps.min() / 2, gaps, color=f'C{i}', lw=0.5, alpha=0.5)
            ax.plot(te[1:], gaps, f'C{i}.', ms=3, label=f'agent {i + 1}: t_k - t_k-1')
            ax.set_yscale('log')
            ax.set_ylim(gaps.min() / 2, gaps.max() * 2)
            stats = f'{len(te)} events, min gap {gaps.min():.3g} s, mean gap {gaps.mean():.3g} s'
        else:
            ax.plot([], [], f'C{i}.', label=f'agent {i + 1}')
            ax.text(0.5, 0.5, 'fewer than 2 events', transform=ax.transAxes, ha='center')
            stats = f'{len(te)} events'
        ax.set_xlim(times[0], times[-1])
        _t_rho(ax, T_rho)
        ax.set_xlabel('time (s)')
        ax.set_ylabel('inter-event time (s)')
        ax.legend(loc='best', fontsize=8)
        what = f'Fig. {11 + i}: inter-event time of agent {i + 1}\n{stats}'
        yield f'inter_event_agent{i + 1}.png', _finish(fig, title, what)


def compare_figure(out_dir: str, rows: list[dict]) -> str:
    """
    One PNG comparing triggers side by side; return its path.

    Each row: trigger, events, transmissions_saved, steady_max_error, steady_rms_error,
    max_tau, tau_total_variation. Writes compare_triggers.png (2x2 bar charts).
    """
    return _save(build_compare_figure(rows), out_dir, 'compare_triggers.png')


def build_compare_figure(rows: list[dict]):
    """Return the Figure that :func:`compare_figure` saves."""
    keys = (
        'events',
        'transmissions_saved',
        'steady_max_error',
        'steady_rms_error',
        'max_tau',
        'tau_total_variation',
    )
    _check(**{k: [float(r[k]) for r in rows] for k in keys})
    names = [str(r['trigger']) for r in rows]
    x = np.arange(len(rows))
    col = lambda k: np.array([float(r[k]) for r in rows])  # noqa: E731
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    b = axes[0, 0].bar(x, col('events'), color='C0', label='team transmissions')
    axes[0, 0].bar_label(
        b,
        labels=[
            f'{int(e)}\n({100 * s:.1f}% saved)'
            for e, s in zip(col('events'), col('transmissions_saved'))
        ],
        fontsize=8,
    )
    axes[0, 0].set_ylabel('events (count)')
    w = 0.38
    for off, k, lab in ((-w / 2, 'steady_max_error', 'max'), (w / 2, 'steady_rms_error', 'RMS')):
        b = axes[0, 1].bar(x + off, col(k), w, label=f'steady-state {lab} error')
        axes[0, 1].bar_label(b, fmt='%.2g', fontsize=8)
    axes[0, 1].set_ylabel('||y_i - y_d|| (rad)')
    for ax, k, lab in (
        (axes[1, 0], 'max_tau', 'max |tau| (N·m)'),
        (axes[1, 1], 'tau_total_variation', 'total variation of tau (N·m)'),
    ):
        b = ax.bar(x, col(k), color='C2' if k == 'max_tau' else 'C3', label=lab.split(' (')[0])
        ax.bar_label(b, fmt='%.3g', fontsize=8)
        ax.set_ylabel(lab)
    for ax in axes.flat:
        ax.set_xticks(x, names, rotation=15)
        ax.set_xlabel('trigger')
        ax.margins(y=0.3)
        ax.legend(loc='upper right', fontsize=8)
    return _finish(fig, '', 'Trigger comparison')
