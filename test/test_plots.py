"""Figures of Figs. 3-13 and the trigger comparison are written as valid PNGs, never from NaN data."""

import numpy as np
import pytest

from multiagent_ptc.plots import compare_figure, run_figures

PNG = b"\x89PNG\r\n\x1a\n"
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
    last = np.maximum.accumulate(np.where(events, np.arange(K)[:, None], 0), axis=0)  # hold at events
    tau = np.take_along_axis(raw, last[:, :, None].repeat(n, axis=2), axis=0)
    theta = 1e-4 + np.exp(-t / 0.1)[:, None] * np.arange(1, N + 1)
    return t, q, yd, tau, events, theta


def is_png(path):
    with open(path, "rb") as f:
        return f.read(8) == PNG


def test_run_figures_writes_all_pngs(tmp_path):
    N = 3
    paths = run_figures(str(tmp_path / "figs"), *synthetic(N=N), T_rho=T_RHO, nu=NU, title="test")
    names = ["tracking_error.png", "theta.png"] + [
        f"{p}_agent{i}.png" for p in ("trajectory", "tau", "inter_event") for i in range(1, N + 1)]
    assert sorted(p.split("/")[-1] for p in paths) == sorted(names)
    for name in names:
        path = tmp_path / "figs" / name
        assert path.stat().st_size > 1000 and is_png(path)


def test_run_figures_two_agents_long_run(tmp_path):
    paths = run_figures(str(tmp_path), *synthetic(N=2, n=2, K=60000, dt=1e-4), T_rho=T_RHO, nu=NU,
                        joint_names=["shoulder", "elbow"])
    assert len(paths) == 2 + 3 * 2 and all(is_png(p) for p in paths)


def test_nan_refused_and_nothing_written(tmp_path):
    t, q, yd, tau, events, theta = synthetic()
    q[10, 1, 0] = np.nan
    out = tmp_path / "empty"
    out.mkdir()
    with pytest.raises(ValueError, match="non-finite data: q"):
        run_figures(str(out), t, q, yd, tau, events, theta, T_rho=T_RHO, nu=NU)
    assert list(out.iterdir()) == []


def test_compare_figure(tmp_path):
    rows = [dict(trigger=name, events=ev, transmissions_saved=1 - ev / 1500, steady_max_error=e,
                 steady_rms_error=e / 3, max_tau=m, tau_total_variation=10 * m)
            for name, ev, e, m in (("time", 1500, 0.01, 30.0), ("fixed", 400, 0.02, 32.0),
                                   ("switching", 250, 0.025, 35.0))]
    path = compare_figure(str(tmp_path / "cmp"), rows)
    assert path.endswith("compare_triggers.png") and is_png(path)
