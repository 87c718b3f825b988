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

"""The paper scenario in process, the shared agent step, and divergence detection."""

from multiagent_ptc.core.agent import AgentBatch
from multiagent_ptc.core.errors import SimulationDiverged
from multiagent_ptc.core.metrics import result_metrics, tracking_error
from multiagent_ptc.core.simulator import simulate
import numpy as np
import pytest


def test_paper_run_tracks_the_leader(paper, paper_run):
    r = paper_run
    T = paper.controller.T_rho
    err = tracking_error(r.q, r.yd)
    after = r.times >= T
    # every follower inside a small neighbourhood of the leader after T_rho, and it stays there
    assert err[after].max() < 0.1
    # the band grows along the chain of the graph (agents 2 and 3 follow agent 1): 0.02 / 0.04 /
    # 0.06 rad
    band = err[after].max(axis=0)
    assert band[0] < 0.03 and band[1] < 0.05 and band[2] < 0.07
    assert np.all(np.isfinite(r.q)) and np.all(np.isfinite(r.tau))


def test_paper_run_theta_bounded(paper, paper_run):
    th = paper_run.theta
    assert np.all(np.isfinite(th))
    assert (
        np.abs(th).max() <= abs(paper.controller.theta0) + 1e-12
    )  # the leakage of eq. (51) pulls it to ~0
    assert np.abs(th[paper_run.times > 0.1]).max() < 1e-2


def test_paper_run_events_sparse_and_no_zeno(paper, paper_run):
    r = paper_run
    K = paper.steps
    rows = result_metrics(r)
    for i, row in enumerate(rows):
        assert row.events < 0.5 * K  # well below the number of steps
        steps = np.flatnonzero(r.events[:, i])  # at most one event per step (no Zeno)
        assert row.events == steps.size
        assert row.min_inter_event == pytest.approx(np.diff(steps).min() * paper.simulation.dt)
    # tau changes only at events: between events the held input is constant
    for i in range(paper.agents):
        changes = np.flatnonzero(np.any(np.diff(r.tau[:, i, :], axis=0) != 0, axis=1)) + 1
        assert set(changes.tolist()) <= set(np.flatnonzero(r.events[:, i]).tolist())


def assert_batches_of_one_equal_the_team(sc) -> None:
    """
    Assert that the in-process team and N separate single-agent batches agree exactly.

    The batches are what the nodes run.
    """
    team = AgentBatch(sc, range(3))
    singles = [AgentBatch(sc, [i]) for i in range(3)]
    times = np.arange(sc.steps + 1) * sc.simulation.dt
    yd, ydr = sc.leader.sample(times)
    for k in range(sc.steps):
        leader = np.stack((yd[k], ydr[k]))
        states = {i: (b.q.copy(), b.v.copy()) for i, b in enumerate(singles)}
        rt = team.step(k, team.state().take(team.slot_sources, axis=0), leader)
        for i, b in enumerate(singles):
            lead = leader if sc.graph.pinning[i] > 0 else np.zeros_like(leader)
            rs = b.step(k, b.neighbour_array(states), lead)
            assert np.array_equal(rs.tau[0], rt.tau[i]) and rs.events[0] == rt.events[i]
            assert rs.theta[0] == rt.theta[i]
    assert np.all(np.isfinite(team.x)) and team.check() is None
    for i, b in enumerate(singles):
        assert np.array_equal(b.state()[0], team.state()[i])


def test_batches_of_one_equal_the_team_batch_bit_for_bit(paper):
    assert_batches_of_one_equal_the_team(
        paper.with_changes(
            {
                'simulation.horizon': 0.3,
                'initial.q': [[0.05, -0.05], [0.02, 0.03], [-0.04, 0.01]],
                'initial.dq': [[0.1, 0.0], [0.0, -0.1], [0.05, 0.05]],
            }
        )
    )


def test_divergence_is_detected_with_step_and_agent(paper):
    # random-like initial state at a coarse step: the beta = 3 cubic term makes the sampled loop
    # blow up
    sc = paper.with_changes(
        {
            'simulation.dt': 0.01,
            'simulation.horizon': 2.0,
            'initial.q': [[1.5, -1.5], [0, 0], [0, 0]],
        }
    )
    with pytest.raises(SimulationDiverged) as exc:
        simulate(sc)
    e = exc.value
    assert 0 < e.step <= sc.steps and e.agent in (0, 1, 2)
    msg = str(e)
    assert (
        'step' in msg and f'agent {e.agent + 1}' in msg and 'dt' in msg and 'torque_limit' in msg
    )
    assert '\n' not in msg


def test_torque_limit_saturates_and_is_counted(paper):
    sc = paper.with_changes({'simulation.horizon': 0.5, 'simulation.torque_limit': 50.0})
    r = simulate(sc)
    assert np.abs(r.applied).max() <= 50.0 + 1e-12
    assert np.abs(r.tau).max() > 50.0
    rows = result_metrics(r)
    assert sum(row.saturated_steps for row in rows) > 0
    assert all(row.max_tau <= 50.0 + 1e-12 for row in rows)


def test_warm_up_changes_nothing(paper):
    from multiagent_ptc.core.agent import AgentBatch

    a, b = AgentBatch(paper, [1]), AgentBatch(paper, [1])
    b.warm_up()
    nbr = a.neighbour_array({0: (np.array([0.1, -0.2]), np.array([0.3, 0.0]))})
    for k in range(5):
        ra, rb = a.step(k, nbr, np.zeros((2, 2))), b.step(k, nbr, np.zeros((2, 2)))
        assert np.array_equal(ra.tau, rb.tau) and ra.events == rb.events
    assert np.array_equal(a.x, b.x) and np.array_equal(a.theta, b.theta)
