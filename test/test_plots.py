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
Figures of Figs.

3-13, the outages, the trigger comparison and the sweep: written as valid PNGs, never from NaN
data, and showing the data they were given (axes, labels, lines, their values).
"""

from multiagent_ptc.plots import (
    build_compare_figure,
    build_outage_figure,
    build_run_figures,
    compare_figure,
    MAX_POINTS,
    plt,
    run_figures,
)
import numpy as np
import pytest

PNG = b'\x89PNG\r\n\x1a\n'
T_RHO, NU = 0.2, 0.05


def synthetic(N=3, n=2, K=500, dt=0.002):
    """Sine leader, followers with a decaying error, events every few steps, theta decaying."""
    t = np.arange(K + 1) * dt
    yd = np.stack([np.sin(2 * t + j) for j in range(n)], axis=1)
    decay = np.exp(-t / 0.05)[:, None, None]
    q = yd[:, None, :] + 0.5 * decay * np.arange(1, N + 1)[None, :, None] * np.ones((1, 1, n))
    events = np.zeros((K, N), dtype=bool)
    for i in range(N):
        events[:: 3 + i, i] = True
    raw = -(q[:-1] - yd[:-1, None, :]) * 20.0
    last = np.maximum.accumulate(
        np.where(events, np.arange(K)[:, None], 0), axis=0
    )  # hold at events
    tau = np.take_along_axis(raw, last[:, :, None].repeat(n, axis=2), axis=0)
    theta = 1e-4 + np.exp(-t / 0.1)[:, None] * np.arange(1, N + 1)
    return t, q, yd, tau, events, theta


def is_png(path):
    with open(path, 'rb') as f:
        return f.read(8) == PNG


@pytest.mark.slow  # the PNGs of a run written; what the figures show is checked below, unsaved
def test_run_figures_writes_all_pngs(tmp_path):
    N = 3
    paths = run_figures(str(tmp_path / 'figs'), *synthetic(N=N), T_rho=T_RHO, nu=NU, title='test')
    names = ['tracking_error.png', 'theta.png'] + [
        f'{p}_agent{i}.png' for p in ('trajectory', 'tau', 'inter_event') for i in range(1, N + 1)
    ]
    assert sorted(p.split('/')[-1] for p in paths) == sorted(names)
    for name in names:
        path = tmp_path / 'figs' / name
        assert path.stat().st_size > 1000 and is_png(path)


@pytest.mark.slow
def test_run_figures_two_agents_long_run(tmp_path):
    paths = run_figures(
        str(tmp_path),
        *synthetic(N=2, n=2, K=60000, dt=1e-4),
        T_rho=T_RHO,
        nu=NU,
        joint_names=['shoulder', 'elbow'],
    )
    assert len(paths) == 2 + 3 * 2 and all(is_png(p) for p in paths)


def test_nan_refused_and_nothing_written(tmp_path):
    t, q, yd, tau, events, theta = synthetic()
    q[10, 1, 0] = np.nan
    out = tmp_path / 'empty'
    out.mkdir()
    with pytest.raises(ValueError, match='non-finite data: q'):
        run_figures(str(out), t, q, yd, tau, events, theta, T_rho=T_RHO, nu=NU)
    assert list(out.iterdir()) == []
    with pytest.raises(ValueError, match='non-finite data: q'):  # before the first figure is built
        next(build_run_figures(t, q, yd, tau, events, theta, T_rho=T_RHO, nu=NU))
    assert plt.get_fignums() == []


def test_compare_figure(tmp_path):
    rows = [
        {
            'trigger': name,
            'events': ev,
            'transmissions_saved': 1 - ev / 1500,
            'steady_max_error': e,
            'steady_rms_error': e / 3,
            'max_tau': m,
            'tau_total_variation': 10 * m,
        }
        for name, ev, e, m in (
            ('time', 1500, 0.01, 30.0),
            ('fixed', 400, 0.02, 32.0),
            ('switching', 250, 0.025, 35.0),
        )
    ]
    path = compare_figure(str(tmp_path / 'cmp'), rows)
    assert path.endswith('compare_triggers.png') and is_png(path)


# --------------------------------------------------------------------------- what the figures show


@pytest.fixture
def closing():
    """Close every figure a test built (a built figure stays open until it is saved)."""
    yield
    plt.close('all')


def lines(ax, label):
    found = [ln for ln in ax.get_lines() if ln.get_label() == label]
    assert len(found) == 1, (label, [ln.get_label() for ln in ax.get_lines()])
    return found[0]


def xy(x, y):
    return np.column_stack((x, y))


def assert_finite(fig):
    """No NaN or infinity in what any line of the figure plots."""
    for ax in fig.axes:
        for ln in ax.get_lines():
            assert np.all(np.isfinite(ln.get_xydata())), (ax.get_title(), ln.get_label())


def test_each_figure_of_a_run_plots_the_data_it_was_given(closing):
    N, n = 3, 2
    t, q, yd, tau, events, theta = synthetic(N=N, n=n)
    figs = dict(build_run_figures(t, q, yd, tau, events, theta, T_rho=T_RHO, nu=NU, title='test'))
    for fig in figs.values():
        assert_finite(fig)
    for i in range(1, N + 1):  # Figs. 3-5: every sample (fewer than MAX_POINTS), leader and agent
        fig = figs[f'trajectory_agent{i}.png']
        assert fig.get_suptitle() == f'test — Fig. {2 + i}: trajectory of agent {i} and the leader'
        assert len(fig.axes) == n and fig.axes[-1].get_xlabel() == 'time (s)'
        for j, ax in enumerate(fig.axes):
            assert ax.get_ylabel() == f'q{j + 1} (rad)' and len(ax.get_lines()) == 3
            np.testing.assert_array_equal(lines(ax, 'leader y_d').get_xydata(), xy(t, yd[:, j]))
            agent = lines(ax, f'agent {i}')
            np.testing.assert_array_equal(agent.get_xydata(), xy(t, q[:, i - 1, j]))
            assert list(lines(ax, f'T_rho = {T_RHO:g} s').get_xdata()) == [T_RHO, T_RHO]

    fig = figs['tracking_error.png']  # Fig. 6: the whole run (left), the first 3 T_rho (right)
    assert len(fig.axes) == 2 * n
    zoom = t <= 3 * T_RHO
    for j in range(n):
        left, right = fig.axes[2 * j], fig.axes[2 * j + 1]
        assert left.get_title() == 'whole run'
        assert right.get_title() == f'zoom: first 3 T_rho = {3 * T_RHO:g} s'
        for i in range(N):
            e = q[:, i, j] - yd[:, j]
            whole, first = lines(left, f'agent {i + 1}'), lines(right, f'agent {i + 1}')
            np.testing.assert_array_equal(whole.get_xydata(), xy(t, e))
            np.testing.assert_array_equal(first.get_xydata(), xy(t[zoom], e[zoom]))
        band = sorted(ln.get_ydata()[0] for ln in left.get_lines() if ln.get_linestyle() == ':')
        assert band == [-NU, NU]

    fig = figs['theta.png']  # Fig. 7
    (ax,) = fig.axes
    assert ax.get_yscale() == 'log' and ax.get_ylabel() == 'theta_hat_i (dimensionless)'
    for i in range(N):
        np.testing.assert_array_equal(lines(ax, f'agent {i + 1}').get_ydata(), theta[:, i])

    for i in range(1, N + 1):
        ev = np.flatnonzero(events[:, i - 1])
        fig = figs[f'tau_agent{i}.png']  # Figs. 8-10: the held input as steps, a rug of the events
        assert fig.get_suptitle().endswith(f'control input of agent {i} ({len(ev)} events)')
        assert len(fig.axes) == n
        for j, ax in enumerate(fig.axes):
            step = lines(ax, f'agent {i} tau_{i}')
            assert step.get_drawstyle() == 'steps-post'
            x, y = step.get_xdata(), step.get_ydata()
            assert x[0] == t[0] and x[-1] == t[-1] and np.all(np.diff(x) > 0)
            # the value of the step plot in force at each step is the input held at that step
            in_force = y[np.searchsorted(x, t[:-1], side='right') - 1]
            np.testing.assert_array_equal(in_force, tau[:, i - 1, j])
            np.testing.assert_array_equal(lines(ax, 'event (transmission)').get_xdata(), t[ev])
        fig = figs[f'inter_event_agent{i}.png']  # Figs. 11-13
        (ax,) = fig.axes
        gaps = np.diff(t[ev])
        stats = f'{len(ev)} events, min gap {gaps.min():.3g} s, mean gap {gaps.mean():.3g} s'
        assert fig.get_suptitle().endswith(f'inter-event time of agent {i}\n{stats}')
        dots = lines(ax, f'agent {i}: t_k - t_k-1')
        np.testing.assert_array_equal(dots.get_xydata(), xy(t[ev][1:], gaps))
        assert ax.get_xlim() == (t[0], t[-1])
        assert ax.get_ylim() == pytest.approx((gaps.min() / 2, gaps.max() * 2))


def test_a_long_run_is_thinned_to_max_points_keeping_the_first_and_last_sample(closing):
    t, q, yd, tau, events, theta = synthetic(N=2, n=2, K=60000, dt=1e-4)
    figs = dict(
        build_run_figures(
            t, q, yd, tau, events, theta, T_rho=T_RHO, nu=NU, joint_names=['shoulder', 'elbow']
        )
    )
    assert len(figs) == 2 + 3 * 2
    for fig in figs.values():
        assert_finite(fig)
    fig = figs['trajectory_agent2.png']
    assert [ax.get_ylabel() for ax in fig.axes] == ['shoulder (rad)', 'elbow (rad)']
    x, y = lines(fig.axes[1], 'agent 2').get_data()
    assert MAX_POINTS // 2 < len(x) <= MAX_POINTS + 1 and (x[0], x[-1]) == (t[0], t[-1])
    k = np.rint(x / 1e-4).astype(int)  # the plotted samples are samples of the run, in order
    assert np.all(np.diff(k) > 0)
    np.testing.assert_array_equal(t[k], x)
    np.testing.assert_array_equal(y, q[k, 1, 1])
    left = figs['tracking_error.png'].axes[::2]
    assert [ax.get_ylabel() for ax in left] == ['shoulder error (rad)', 'elbow error (rad)']


def test_the_outage_figure_shows_the_error_norm_and_shades_the_outages(closing):
    t, q, yd, *_ = synthetic(N=3, n=2, K=1500)  # 3 s
    fig = build_outage_figure(t, q, yd, [(1.0, 1.5), (2.5, 2.8)], NU, title='o')
    assert fig.get_suptitle() == 'o — tracking error with the communication outages shaded'
    whole, zoom = fig.axes
    assert whole.get_yscale() == 'log'
    assert zoom.get_title() == 'zoom: the outage [1, 1.5) s and 1.5 s after it'
    err = np.linalg.norm(q - yd[:, None, :], axis=-1)
    window = (t >= 0.5) & (t <= 3.0)
    for i in range(3):
        agent = lines(whole, f'agent {i + 1}')
        np.testing.assert_array_equal(agent.get_xydata(), xy(t, err[:, i]))
        np.testing.assert_array_equal(lines(zoom, f'agent {i + 1}').get_ydata(), err[window, i])
    assert list(lines(whole, f'nu = {NU:g} rad').get_ydata()) == [NU, NU]
    assert whole.get_xlim() == (t[0], t[-1]) and zoom.get_xlim() == (t[window][0], t[window][-1])
    assert [p.get_x() for p in whole.patches] == pytest.approx([1.0, 2.5])
    assert len(zoom.patches) == 2
    assert_finite(fig)


def test_the_outages_shade_the_tracking_error_figure_and_add_the_outage_figure(closing):
    figs = dict(build_run_figures(*synthetic(N=2, n=1), T_rho=T_RHO, nu=NU, outages=[(0.2, 0.3)]))
    assert 'outage_error.png' in figs
    for ax in figs['tracking_error.png'].axes:  # the outage lies inside the zoom on 0..0.6 s too
        (shaded,) = [p for p in ax.patches if p.get_label() == 'communication outage']
        assert (shaded.get_x(), shaded.get_width()) == pytest.approx((0.2, 0.1))


def test_the_comparison_bars_are_the_rows_values(closing):
    rows = [
        {
            'trigger': name,
            'events': ev,
            'transmissions_saved': 1 - ev / 1500,
            'steady_max_error': e,
            'steady_rms_error': e / 3,
            'max_tau': m,
            'tau_total_variation': 10 * m,
        }
        for name, ev, e, m in (
            ('time', 1500, 0.01, 30.0),
            ('fixed', 400, 0.02, 32.0),
            ('switching', 250, 0.025, 35.0),
        )
    ]
    fig = build_compare_figure(rows)
    assert fig.get_suptitle() == 'Trigger comparison' and len(fig.axes) == 4
    events, errors, peak, variation = fig.axes

    def heights(container):
        return [bar.get_height() for bar in container]

    assert heights(events.containers[0]) == [1500, 400, 250]
    assert [t.get_text() for t in events.texts] == [
        '1500\n(0.0% saved)',
        '400\n(73.3% saved)',
        '250\n(83.3% saved)',
    ]
    assert heights(errors.containers[0]) == [0.01, 0.02, 0.025]
    assert heights(errors.containers[1]) == pytest.approx([0.01 / 3, 0.02 / 3, 0.025 / 3])
    assert heights(peak.containers[0]) == [30.0, 32.0, 35.0]
    assert heights(variation.containers[0]) == [300.0, 320.0, 350.0]
    assert [ax.get_ylabel() for ax in fig.axes] == [
        'events (count)',
        '||y_i - y_d|| (rad)',
        'max |tau| (N·m)',
        'total variation of tau (N·m)',
    ]
    for ax in fig.axes:
        assert [t.get_text() for t in ax.get_xticklabels()] == ['time', 'fixed', 'switching']
        assert ax.get_xlabel() == 'trigger'


@pytest.fixture
def saved_figures(monkeypatch):
    """
    Return the Figure objects that the writers outside plots.py save.

    Those writers return only the path.
    """
    from matplotlib.figure import Figure

    saved, savefig = [], Figure.savefig

    def keep(fig, *args, **kwargs):
        saved.append(fig)
        return savefig(fig, *args, **kwargs)

    monkeypatch.setattr(Figure, 'savefig', keep)
    yield saved
    plt.close('all')


def test_the_sweep_settling_figure_has_a_box_per_configuration_spanning_its_times(
    tmp_path, saved_figures
):
    from multiagent_ptc.sweep import Run, settling_figure, summarize

    def run(T, limit, index, settle, diverged=False):
        return Run(
            T_rho=T,
            limit=limit,
            dt=0.001,
            kind='random',
            index=index,
            diverged=diverged,
            diverged_at=0.1 if diverged else None,
            settling_time=settle,
            max_tau=None if diverged else 50.0,
            saturated_share=None if diverged else 0.0,
        )

    settle = {(0.2, None): [0.12, 0.18, 0.15, 0.3], (0.5, 100.0): [0.41, 0.2, 0.35]}
    runs = [run(T, lim, k, s) for (T, lim), values in settle.items() for k, s in enumerate(values)]
    runs += [run(0.5, 100.0, 3, None), run(0.5, 100.0, 4, None, diverged=True)]  # not in a box
    table = [summarize([r for r in runs if (r.T_rho, r.limit) == key]) for key in settle]
    path = settling_figure(str(tmp_path), table, runs)
    assert path.endswith('sweep_settling.png') and is_png(path)
    (fig,) = saved_figures
    (ax,) = fig.axes
    assert ax.get_ylabel() == 'settling time into nu [s]'
    assert [t.get_text() for t in ax.get_xticklabels()] == [
        'T=0.2\nlim=none\ndt=0.001',
        'T=0.5\nlim=100\ndt=0.001',
    ]
    marks = [ln for ln in ax.get_lines() if ln.get_color() == 'tab:red']
    assert len(marks) == len(settle)
    for box, ((T, _), values) in enumerate(settle.items(), start=1):
        (mark,) = [ln for ln in marks if np.mean(ln.get_xdata()) == box]
        assert list(mark.get_ydata()) == [T, T]
        drawn = [
            ln
            for ln in ax.get_lines()
            if ln is not mark and np.all(np.abs(ln.get_xdata() - box) < 0.5)
        ]
        y = np.concatenate([ln.get_ydata() for ln in drawn])
        assert (y.min(), y.max()) == (min(values), max(values))  # whiskers (and fliers) reach them
        assert any(np.allclose(ln.get_ydata(), np.median(values), rtol=1e-12) for ln in drawn)


def test_the_outage_peak_figure_plots_the_worst_follower_per_length_and_marks_divergence(
    paper, tmp_path, saved_figures
):
    from multiagent_ptc.outage_study import peak_figure

    def row(start, links, length, peaks):
        agents = [{'peak_error_during': p} for p in peaks]
        return {'start': start, 'links': links, 'length': length, 'agents': agents}

    rows = [
        row(0.5, 'all', 0.1, [0.1, 0.3, 0.2]),
        row(0.5, 'all', 0.3, [0.6, 0.4, 0.5]),
        row(0.5, '1-2', 0.1, [0.0, 0.2, 0.1]),
        row(0.5, '1-2', 0.3, []),  # diverged
        row(2.0, 'all', 0.1, [0.15, 0.1, 0.05]),
        row(2.0, 'all', 0.3, [0.2, 0.7, 0.1]),
    ]
    path = peak_figure(str(tmp_path), rows, 0.05, paper)
    assert path.endswith('outage_peak.png') and is_png(path)
    (fig,) = saved_figures
    first, second = fig.axes
    assert [ax.get_title() for ax in fig.axes] == ['outage from t = 0.5 s', 'outage from t = 2 s']
    assert first.get_xscale() == second.get_xscale() == 'log'
    np.testing.assert_array_equal(lines(first, 'links all').get_xydata(), [[0.1, 0.3], [0.3, 0.6]])
    x, y = lines(first, 'links 1-2').get_data()
    assert list(x) == [0.1, 0.3] and y[0] == 0.2 and np.isnan(y[1])  # no point: the run diverged
    assert list(lines(first, 'links 1-2: diverged').get_xdata()) == [0.3]
    worst = [[0.1, 0.15], [0.3, 0.7]]
    np.testing.assert_array_equal(lines(second, 'links all').get_xydata(), worst)
    assert not [ln for ln in second.get_lines() if 'diverged' in ln.get_label()]
    (motion,) = [ln for ln in first.get_lines() if ln.get_label().startswith("leader's motion")]
    assert (motion.get_xdata()[0], motion.get_xdata()[-1]) == pytest.approx((0.1, 0.3))
