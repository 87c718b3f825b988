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

"""multiagent-ptc sweep: the predefined-time study over random initial states."""

import json
import subprocess
import sys

from conftest import child_env, PAPER, REPO
import numpy as np
import pytest


def test_initial_states_are_seeded_and_in_range(paper):
    from multiagent_ptc.sweep import initial_states

    a = initial_states(paper, 4, 2, 1.5, 2.0, 5.0, seed=3)
    b = initial_states(paper, 4, 2, 1.5, 2.0, 5.0, seed=3)
    assert [k for k, *_ in a] == ['random'] * 4 + ['large'] * 2
    for (_, _, q, dq), (_, _, q2, dq2) in zip(a, b):
        assert np.array_equal(q, q2) and np.array_equal(dq, dq2)
    for kind, _, q, dq in a:
        if kind == 'random':
            assert np.abs(q).max() <= 1.5 and np.abs(dq).max() <= 2.0
        else:  # the initial tracking error is exactly the large error, at rest
            err = np.linalg.norm(q - np.asarray(paper.leader.value(0.0)), axis=1)
            np.testing.assert_allclose(err, 5.0)
            assert not dq.any()


def test_sweep_scores_each_run_and_the_torque_limit_holds(paper):
    from multiagent_ptc.core.simulator import simulate
    from multiagent_ptc.sweep import initial_states, summarize, sweep

    runs = sweep(
        paper, [0.5], [None, 100.0], [0.001], runs=3, large=1, horizon=0.6, nu=0.1, seed=1, jobs=1
    )
    assert len(runs) == 2 * 4
    for r in runs:
        if r.diverged:
            assert r.diverged_at is not None and r.max_tau is None
        elif r.limit is not None:  # a saturated joint is applied at the limit exactly
            assert r.max_tau <= r.limit + 1e-12
            assert (r.saturated_share > 0) == (r.max_tau == r.limit)
    # the share of saturated agent-steps of one run, counted here from the held input |tau| > limit
    kind, index, q0, dq0 = initial_states(paper, 3, 1, 1.5, 2.0, 5.0, seed=1)[0]
    first = next(r for r in runs if (r.limit, r.kind, r.index) == (100.0, kind, index))
    res = simulate(
        paper.with_changes(
            {
                'controller.T_rho': 0.5,
                'metrics.nu': 0.1,
                'initial.q': q0.tolist(),
                'initial.dq': dq0.tolist(),
                'simulation.dt': 0.001,
                'simulation.horizon': 0.6,
                'simulation.torque_limit': 100.0,
            }
        )
    )
    share = np.mean(np.any(np.abs(res.tau) > 100.0, axis=-1))
    assert 0 < share < 1 and first.saturated_share == pytest.approx(share, rel=1e-12)
    limited = [r for r in runs if r.limit == 100.0]
    row = summarize(limited)
    assert row['runs'] == 4 and row['limit'] == '100'
    assert row['diverged_share'] == sum(r.diverged for r in limited) / 4
    shares = [r.saturated_share for r in limited if not r.diverged]
    assert row['saturated_share'] == pytest.approx(np.mean(shares))
    unlimited = [r for r in runs if r.limit is None]
    assert summarize(unlimited)['diverged_share'] == sum(r.diverged for r in unlimited) / 4
    # the same sweep again gives the same runs (seeded states, deterministic simulation)
    again = sweep(
        paper, [0.5], [None, 100.0], [0.001], runs=3, large=1, horizon=0.6, nu=0.1, seed=1, jobs=2
    )
    assert again == runs


@pytest.mark.slow
def test_sweep_command_writes_table_json_and_figure(tmp_path):
    res = subprocess.run(
        [
            sys.executable,
            '-m',
            'multiagent_ptc.cli',
            'sweep',
            PAPER,
            '--runs',
            '2',
            '--large',
            '1',
            '--horizon',
            '0.3',
            '--T-rho',
            '0.2',
            '--torque-limit',
            'none,200',
            '--nu',
            '0.1',
            '--jobs',
            '1',
            '--out',
            str(tmp_path),
        ],
        cwd=REPO,
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    assert 'diverged' in res.stdout and 'by T_rho' in res.stdout and '6 runs in' in res.stdout
    data = json.loads((tmp_path / 'sweep.json').read_text())
    assert len(data['runs']) == 6 and len(data['table']) == 2
    assert (tmp_path / 'sweep_settling.png').stat().st_size > 1000


@pytest.mark.slow
def test_sweep_rejects_bad_lists_with_one_line(tmp_path):
    res = subprocess.run(
        [sys.executable, '-m', 'multiagent_ptc.cli', 'sweep', PAPER, '--T-rho', '0.2,abc'],
        cwd=REPO,
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2 and len(lines) == 1 and '--T-rho' in lines[0]


def test_mismatched_plant_differs_from_the_model_and_sweeps(paper):
    from multiagent_ptc.core.agent import AgentBatch
    from multiagent_ptc.sweep import sweep

    sc = paper.with_changes({'plant.mass_scale': [1.2, 1.0, 0.8], 'plant.length_scale': 0.9})
    batch = AgentBatch(sc, [0, 2])
    q = np.array([0.3, -0.5, 0.1, 0.4])
    Mp = batch.plant.mass_and_inverse_blocks(q)[0]
    Mm = batch.model.mass_and_inverse_blocks(q)[0]
    m, d1, d2 = 1.2, 0.8 * 0.9, 0.7 * 0.9  # eq. (74) with agent 1's scaled masses and lengths
    c2 = np.cos(q[1])
    np.testing.assert_allclose(
        Mp[0],
        [
            [2 * m * d1**2 + m * d2**2 + 2 * m * d1 * d2 * c2, m * (d2**2 + d1 * d2 * c2)],
            [m * (d2**2 + d1 * d2 * c2), m * d2**2],
        ],
        rtol=1e-12,
    )
    assert not np.allclose(Mp, Mm)
    runs = sweep(
        paper,
        [0.2],
        [None],
        [0.001],
        runs=2,
        large=0,
        horizon=0.3,
        nu=0.1,
        jobs=1,
        mismatch=0.2,
        paper_initial=True,
    )
    assert [r.kind for r in runs] == ['paper', 'paper'] and not any(r.diverged for r in runs)


@pytest.mark.slow
def test_settled_within_x_does_not_change_when_only_the_horizon_grows(paper):
    """
    Settled within X = inside nu from some t <= X to the end of a run of >= X + 2 s.

    Per follower and per team, at nu = 0.1 and 0.05, the shares of a 3 s and a 5 s sweep of the
    same states agree (the last exit from nu before the horizon, the old "settling time", does not:
    its median moves).
    """
    from multiagent_ptc.sweep import SETTLE_NU, summarize, sweep

    args = {'runs': 4, 'large': 0, 'nu': 0.05, 'seed': 0, 'jobs': 2}
    short = sweep(paper, [0.2], [200.0], [0.001], horizon=3.0, **args)
    long = sweep(paper, [0.2], [200.0], [0.001], horizon=5.0, **args)
    a, b = summarize(short, 1.0, 3), summarize(long, 1.0, 3)
    for v in SETTLE_NU:
        for key in (f'within_{v:g}', f'agent_within_{v:g}', f'agent_within_{v:g}_by_agent'):
            assert a[key] == b[key], key
    assert 0 < a['agent_within_0.1'] <= 1 and a['agent_within_0.05'] <= a['agent_within_0.1']
    # the shares count followers: agent k of run r settled within X iff its settling time is <= X
    for r in short:
        if not r.diverged:
            for v in SETTLE_NU:
                assert len(r.agent_settling[f'{v:g}']) == 3
    assert a['agent_within_0.05_by_agent'] == [
        sum(
            1
            for r in short
            if r.agent_settling
            and r.agent_settling['0.05'][k] is not None
            and r.agent_settling['0.05'][k] <= 1.0
        )
        / 4
        for k in range(3)
    ]


def test_summarize_counts_a_diverged_run_as_not_settled():
    from multiagent_ptc.sweep import Run, summarize

    ok = Run(
        0.2,
        200.0,
        0.001,
        'random',
        0,
        False,
        None,
        0.3,
        200.0,
        0.1,
        {'0.1': [0.2, 0.4, 1.5], '0.05': [0.3, None, 2.0]},
    )
    bad = Run(0.2, 200.0, 0.001, 'random', 1, True, 0.5, None, None, None)
    row = summarize([ok, bad], 1.0, 3)
    assert row['agent_within_0.1_by_agent'] == [0.5, 0.5, 0.0] and row[
        'agent_within_0.1'
    ] == pytest.approx(2 / 6)
    assert row['within_0.1'] == 0.0 and row['agent_within_0.05'] == pytest.approx(1 / 6)
    assert 'within_0.1' not in summarize([ok, bad], None, 3)


def test_batched_runs_score_as_runs_one_by_one(paper):
    """
    Check batched runs against runs done one by one.

    The runs of a configuration stepped as one batch (the default) give every number of the runs
    done one by one with ``simulate`` (``batch=1``), bit for bit: settling times, shares, max|tau|,
    divergence; runs that diverge (the large errors, without a torque limit, at step 1 or 2) are
    scored at their step and do not disturb the others, in the batch or split over two jobs.
    """
    from multiagent_ptc.sweep import sweep

    args = {
        'runs': 4,
        'large': 2,
        'horizon': 0.3,
        'nu': 0.1,
        'seed': 1,
        'q_range': 0.3,
        'dq_range': 2.0,
        'large_error': 1.0,
    }
    configs = ([0.2], [None, 100.0], [0.001])
    one = sweep(paper, *configs, jobs=1, batch=1, **args)
    assert [r.diverged_at for r in one[4:6]] == [0.002, 0.001]
    assert not any(r.diverged for r in one[:4])
    assert any(0 < (r.saturated_share or 0) < 1 for r in one)  # the limited runs saturate at times
    assert sweep(paper, *configs, jobs=1, **args) == one
    assert sweep(paper, *configs, jobs=2, batch=2, **args) == one
    mismatch = dict(args, mismatch=0.2)
    assert sweep(paper, [0.2], [200.0], [0.001], jobs=1, **mismatch) == sweep(
        paper, [0.2], [200.0], [0.001], jobs=1, batch=1, **mismatch
    )
