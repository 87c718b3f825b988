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
n-link arms from URDF.

Pinocchio against a plain NumPy point-mass oracle, and a team of three-link arms.

The oracle: for planar arms with point masses m_k at the link tips (the packaged URDFs), the tip of
link k is p_k(q) = sum_{j<=k} l_j (cos phi_j, sin phi_j) with phi_j = q_1 + ... + q_j, so
M(q) = sum_k m_k J_k^T J_k and G(q) = sum_k m_k g J_k^T e_z, J_k = dp_k/dq (here in closed form).
"""

import math
import os

from conftest import REPO
from multiagent_ptc.core import scenario as scenario_mod
from multiagent_ptc.core.agent import AgentBatch
from multiagent_ptc.core.arm import load_arm, resolve_urdf
from multiagent_ptc.core.simulator import simulate
import numpy as np
import pinocchio as pin
import pytest

ARMS = {
    'two_link.urdf': ([1.0, 1.0], [0.8, 0.7]),
    'three_link.urdf': ([1.0, 0.8, 0.5], [0.5, 0.4, 0.3]),
}
TEAM = os.path.join(REPO, 'config', 'three_link_team.yaml')


def jacobians(q, lengths):
    phi = np.cumsum(q)
    n = len(q)
    J = []
    for k in range(n):
        Jk = np.zeros((2, n))  # rows: x, z of tip k
        for j in range(n):  # d p_k / d q_j: links j..k turn with q_j
            for i in range(j, k + 1):
                Jk[0, j] += -lengths[i] * math.sin(phi[i])
                Jk[1, j] += lengths[i] * math.cos(phi[i])
        J.append(Jk)
    return J


@pytest.mark.parametrize('urdf', list(ARMS))
def test_pinocchio_equals_the_point_mass_oracle(urdf):
    masses, lengths = ARMS[urdf]
    g = 9.8
    model = load_arm(resolve_urdf(urdf), g)
    data = model.createData()
    rng = np.random.default_rng(11)
    for _ in range(100):
        q = rng.uniform(-math.pi, math.pi, model.nq)
        J = jacobians(q, lengths)
        M = sum(m * Jk.T @ Jk for m, Jk in zip(masses, J))
        G = sum(m * g * Jk[1] for m, Jk in zip(masses, J))
        Mp = pin.crba(model, data, q)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        np.testing.assert_allclose(Mp, M, atol=1e-12)
        np.testing.assert_allclose(pin.computeGeneralizedGravity(model, data, q), G, atol=1e-12)


def test_three_link_team_tracks_the_leader():
    sc = scenario_mod.load(TEAM).with_changes({'simulation.horizon': 2.0})
    assert sc.dof == 3 and sc.agents == 5 and sc.graph.in_neighbours[4] == (1, 2)
    r = simulate(sc)
    err = np.linalg.norm(r.q - r.yd[:, None, :], axis=-1)
    after = r.times >= sc.controller.T_rho
    assert np.all(np.isfinite(err)) and err[after].max() < 0.15
    assert r.events.sum() < r.events.size  # fewer transmissions than steps


def test_three_link_batches_of_one_equal_the_team_bit_for_bit():
    sc = scenario_mod.load(TEAM).with_changes({'simulation.horizon': 0.2})
    team = AgentBatch(sc, range(sc.agents))
    singles = [AgentBatch(sc, [i]) for i in range(sc.agents)]
    yd, ydr = sc.leader.sample(np.arange(sc.steps + 1) * sc.simulation.dt)
    for k in range(sc.steps):
        leader = np.stack((yd[k], ydr[k]))
        states = {i: (b.q.copy(), b.v.copy()) for i, b in enumerate(singles)}
        rt = team.step(k, team.state().take(team.slot_sources, axis=0), leader)
        for i, b in enumerate(singles):
            rs = b.step(
                k,
                b.neighbour_array(states),
                leader if sc.graph.pinning[i] > 0 else np.zeros_like(leader),
            )
            assert np.array_equal(rs.tau[0], rt.tau[i]) and rs.events[0] == rt.events[i]
    for i, b in enumerate(singles):
        assert np.array_equal(b.state()[0], team.state()[i])
