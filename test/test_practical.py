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
The options beyond the paper (config/practical.yaml) and the theta_hat update.

Each does what its docstring says, the paper's law is unchanged without them, and a batch of one
still equals the team.
"""

import os

from conftest import REPO
from multiagent_ptc.core import scenario as scenario_mod
from multiagent_ptc.core.agent import AgentBatch
from multiagent_ptc.core.errors import ConfigError, SimulationDiverged
from multiagent_ptc.core.simulator import simulate
import numpy as np
import pytest

PRACTICAL = os.path.join(REPO, 'config', 'practical.yaml')
OPTIONS = {
    'controller.velocity_feedforward': True,
    'controller.gravity_compensation': True,
    'controller.beta_region': 'torque_limit',
    'controller.torque_scaling': True,
    'simulation.torque_limit': 200.0,
}


@pytest.fixture(scope='module')
def practical():
    return scenario_mod.load(PRACTICAL)


def test_practical_yaml_is_the_paper_with_the_options(paper, practical):
    p, q = paper.controller, practical.controller
    assert (
        q.velocity_feedforward
        and q.gravity_compensation
        and q.torque_scaling
        and q.theta_update == 'implicit'
    )
    assert (q.T_rho, q.sigma, q.alpha, q.beta, q.epsilon, q.n_bar) == (
        p.T_rho,
        p.sigma,
        p.alpha,
        p.beta,
        p.epsilon,
        p.n_bar,
    )
    assert np.array_equal(practical.graph.adjacency, paper.graph.adjacency)
    assert practical.simulation.torque_limit.tolist() == [200.0, 200.0]


def test_options_off_by_default(paper):
    p = paper.controller
    assert not (p.velocity_feedforward or p.gravity_compensation or p.torque_scaling)
    assert p.beta_region is None and p.nbar_term == 'scalar'


def test_beta_region_from_the_torque_limit(paper):
    """
    R solves (1 + rho) lambda_max(M(0)) |k(R)| sqrt(R) = limit, k the gain of eq. (46).

    It grows with the limit.
    """
    from multiagent_ptc.core.controller import Controller

    regions = []
    for limit in (50.0, 200.0, 800.0):
        sc = paper.with_changes(
            {'simulation.torque_limit': limit, 'controller.beta_region': 'torque_limit'}
        )
        R = sc.controller.beta_region
        regions.append(R)
        ctl = Controller(sc.controller)
        M0 = np.array([[2.89, 1.05], [1.05, 0.49]])  # eq. (74) at q = 0 (Table 1's arm)
        k = (1 + paper.controller.sigma) / 2 - ctl.predefined_time_gain(R, ctl.varpi2)
        assert (1 + paper.controller.rho) * np.linalg.eigvalsh(M0).max() * k * np.sqrt(
            R
        ) == pytest.approx(limit, rel=1e-9)
    assert regions == sorted(regions)
    for key in ('beta_region', 'torque_scaling'):
        value = 'torque_limit' if key == 'beta_region' else True
        with pytest.raises(ConfigError, match=f'controller.{key}: needs simulation.torque_limit'):
            paper.with_changes({f'controller.{key}': value})
    with pytest.raises(
        ConfigError, match='controller.velocity_feedforward: must be true or false'
    ):
        paper.with_changes({'controller.velocity_feedforward': 'yes'})


def _one_control(sc, x, nbr_state=(np.array([0.2, -0.1]), np.array([0.5, 0.4]))):
    b = AgentBatch(sc, [1])  # agent 2: hears agent 1, not pinned
    b.x[:] = x
    return b, b.control(b.neighbour_array({0: nbr_state}), np.zeros((2, 2))).omega[0].copy()


def test_gravity_compensation_adds_the_models_gravity(paper):
    x = np.array([0.4, -0.3, 0.1, 0.2])
    b, plain = _one_control(paper, x)
    _, comp = _one_control(paper.with_changes({'controller.gravity_compensation': True}), x)
    np.testing.assert_array_equal(comp, plain + b.model.gravity(x[:2]))


def test_torque_scaling_keeps_the_direction_within_the_limit(paper):
    x = np.array([1.2, -1.0, 2.0, -1.5])  # far from the neighbour: omega well beyond 50 N m
    _, plain = _one_control(paper.with_changes({'simulation.torque_limit': 50.0}), x)
    _, scaled = _one_control(
        paper.with_changes({'simulation.torque_limit': 50.0, 'controller.torque_scaling': True}), x
    )
    assert np.abs(plain).max() > 50.0
    assert np.abs(scaled).max() == pytest.approx(50.0, rel=1e-12)
    np.testing.assert_allclose(
        scaled / np.linalg.norm(scaled), plain / np.linalg.norm(plain), rtol=1e-12
    )
    x = np.array([0.2, -0.1, 0.5, 0.4])  # at the neighbour: within the limit, unchanged
    _, small = _one_control(paper.with_changes({'simulation.torque_limit': 100.0}), x)
    _, same = _one_control(
        paper.with_changes({'simulation.torque_limit': 100.0, 'controller.torque_scaling': True}),
        x,
    )
    assert np.abs(small).max() < 100.0 and np.array_equal(small, same)


def test_torque_scaling_never_passes_the_limit_by_rounding(paper):
    """Scaled into the limit, omega never exceeds it by an ulp: the arm clips nothing."""
    rng = np.random.default_rng(7)
    limit = 200.0
    sc = paper.with_changes({'simulation.torque_limit': limit, 'controller.torque_scaling': True})
    reached = 0
    for _ in range(300):
        x = rng.uniform(-3.0, 3.0, 4)
        _, scaled = _one_control(sc, x)
        assert np.abs(scaled).max() <= limit, scaled
        reached += np.abs(scaled).max() == limit
    assert reached > 100  # most of these states ask for more than the limit


@pytest.mark.slow
def test_the_practical_scenario_never_saturates_the_arm(practical):
    """With torque_scaling the held tau is what the arm applies, at every step."""
    from multiagent_ptc.core.simulator import simulate

    run = simulate(practical)
    assert not run.saturated.any()
    assert (np.abs(run.tau) <= np.asarray(practical.simulation.torque_limit)).all()


def test_batches_of_one_equal_the_team_with_every_option(paper):
    from test_simulator import assert_batches_of_one_equal_the_team

    assert_batches_of_one_equal_the_team(
        paper.with_changes(
            {
                **OPTIONS,
                'controller.nbar_term': 'per_joint',
                'trigger.type': 'dynamic',
                'simulation.horizon': 0.2,
                'initial.q': [[0.9, -0.5], [0.2, 0.3], [-1.0, 0.1]],
                'initial.dq': [[1.0, 0.0], [0.0, -1.0], [0.5, 0.5]],
            }
        )
    )


@pytest.mark.slow
def test_practical_scenario_meets_its_targets(practical):
    """
    The issue's targets for the paper's initial state.

    Steady max error <= 0.01 rad after T_rho, max |tau| <= 250 N m (the table:
    docs/studies/practical/).
    """
    from multiagent_ptc.core.metrics import result_metrics

    rows = result_metrics(simulate(practical.with_changes({'simulation.horizon': 4.0})))
    assert max(r.steady_max_error for r in rows) <= 0.01
    assert max(r.max_tau for r in rows) <= 250.0
    assert min(r.theta_min for r in rows) >= 0.0


def test_theta_hat_nonnegative_in_the_paper_scenario(paper_run):
    assert paper_run.theta.min() >= 0.0  # forward Euler went to -5e-4 and flipped sign every step


@pytest.mark.slow
def test_theta_hat_nonnegative_on_the_sweeps_random_states(paper):
    """
    The sweep's first random states (seed 0) at 200 N m: theta_hat stays >= 0.

    Forward Euler sent theta_hat to -15 and then 1e6: with the implicit update it stays >= 0 and no
    run diverges.
    """
    from multiagent_ptc.sweep import initial_states

    for kind, index, q0, dq0 in initial_states(paper, 8, 0, 1.5, 2.0, 5.0, 0):
        sc = paper.with_changes(
            {
                'initial.q': q0.tolist(),
                'initial.dq': dq0.tolist(),
                'simulation.horizon': 1.0,
                'simulation.torque_limit': 200.0,
            }
        )
        r = simulate(sc)
        assert r.theta.min() >= 0.0 and np.all(np.isfinite(r.theta)), index


def test_divergence_message_names_the_quantity_and_fits_the_hint(paper):
    sc = paper.with_changes(
        {
            'simulation.dt': 0.01,
            'simulation.horizon': 2.0,
            'initial.q': [[1.5, -1.5], [0, 0], [0, 0]],
        }
    )
    with pytest.raises(SimulationDiverged) as exc:
        simulate(sc)
    msg = str(exc.value)
    assert any(f'{name} of joint' in msg for name in ('q', "q'")) or 'theta_hat =' in msg, msg
    assert 'last max |omega| =' in msg and 'max |tau| =' in msg
    assert 'set simulation.torque_limit' in msg  # none is set
    limited = sc.with_changes({'simulation.torque_limit': 1e9})
    with pytest.raises(SimulationDiverged) as exc:
        simulate(limited)
    msg = str(exc.value)
    assert 'set simulation.torque_limit' not in msg and 'controller.beta_region' in msg, msg


def test_divergence_of_theta_hat_under_euler_says_so(paper):
    b = AgentBatch(paper.with_changes({'controller.theta_update': 'euler'}), [0])
    b.theta = [5e3]
    i, what = b.check()
    assert i == 0 and what.startswith('theta_hat = 5e+03 exceeds simulation.max_state = 1000')
    assert 'controller.theta_update: implicit' in b.divergence_hint(what)
    b.x[1] = float('nan')
    assert b.check()[1].startswith('q of joint 2 = nan is not finite')
