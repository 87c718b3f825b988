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
Pinocchio's dynamics of the packaged two-link arm against the paper's closed form (eq. 74).

The closed forms here are oracles only; the project computes M, C q', G with Pinocchio.
Two misprints of eq. (74) are corrected in the oracle (docs/paper.md, "Misprints and ambiguities"):
  * C21 = +m2 d1 d2 q1' sin q2 (the printed minus sign breaks the skew symmetry of M' - 2C);
  * G11 = (m1 + m2) d1 g cos q1 + m2 d2 g cos(q1 + q2), the gravity of point masses at the tips
    (the printed (m1 d2 + m2 d1) is not).
"""

import math

from multiagent_ptc.core.arm import Integrator, load_arm, resolve_urdf, Team
from multiagent_ptc.core.signals import Sinusoid
import numpy as np
import pinocchio as pin
import pytest

m1 = m2 = 1.0
d1, d2, g = 0.8, 0.7, 9.8


def M_eq74(q):
    c2 = math.cos(q[1])
    M11 = m1 * d1**2 + m2 * (d1**2 + d2**2 + 2 * d1 * d2 * c2)
    M12 = m2 * (d2**2 + d1 * d2 * c2)
    return np.array([[M11, M12], [M12, m2 * d2**2]])


def C_christoffel(q, dq):
    s2 = math.sin(q[1])
    h = m2 * d1 * d2 * s2
    return np.array([[-h * dq[1], -h * (dq[0] + dq[1])], [h * dq[0], 0.0]])


def C_eq74_printed(q, dq):
    C = C_christoffel(q, dq)
    C[1, 0] = -C[1, 0]
    return C


def G_point_masses(q):
    return np.array(
        [
            (m1 + m2) * d1 * g * math.cos(q[0]) + m2 * d2 * g * math.cos(q[0] + q[1]),
            m2 * d2 * g * math.cos(q[0] + q[1]),
        ]
    )


@pytest.fixture(scope='module')
def arm():
    return load_arm(resolve_urdf('two_link.urdf'), gravity=g)


def random_states(n=200, seed=1):
    rng = np.random.default_rng(seed)
    return rng.uniform(-math.pi, math.pi, (n, 2)), rng.uniform(-5, 5, (n, 2))


def test_mass_matrix_equals_eq74(arm):
    data = arm.createData()
    for q, _ in zip(*random_states()):
        M = pin.crba(arm, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(M, M_eq74(q), rtol=0, atol=1e-12)


def test_coriolis_is_the_christoffel_form_not_the_printed_sign(arm):
    data = arm.createData()
    for q, dq in zip(*random_states()):
        Cdq = pin.nonLinearEffects(arm, data, q, dq) - pin.computeGeneralizedGravity(arm, data, q)
        np.testing.assert_allclose(Cdq, C_christoffel(q, dq) @ dq, rtol=0, atol=1e-12)
    # the printed C21 differs in the second row whenever q1' sin q2 != 0 (the misprint)
    q, dq = np.array([0.3, 0.9]), np.array([1.2, -0.4])
    Cdq = pin.nonLinearEffects(arm, data, q, dq) - pin.computeGeneralizedGravity(arm, data, q)
    assert abs(Cdq[1] - (C_eq74_printed(q, dq) @ dq)[1]) > 0.1
    # M' - 2C is skew for the Christoffel form (numerical derivative of M along dq)
    h = 1e-6
    Mdot = (M_eq74(q + h * dq) - M_eq74(q - h * dq)) / (2 * h)
    S = Mdot - 2 * C_christoffel(q, dq)
    np.testing.assert_allclose(S + S.T, 0, atol=1e-7)


def test_gravity_is_point_masses_not_the_printed_G11(arm):
    data = arm.createData()
    for q, _ in zip(*random_states()):
        np.testing.assert_allclose(
            pin.computeGeneralizedGravity(arm, data, q), G_point_masses(q), rtol=0, atol=1e-12
        )
    q = np.array([0.2, 0.5])
    printed = (m1 * d2 + m2 * d1) * g * math.cos(q[0]) + m2 * d2 * g * math.cos(q[0] + q[1])
    assert abs(pin.computeGeneralizedGravity(arm, data, q)[0] - printed) > 0.5


def test_forward_dynamics_inverts_eq1(arm):
    data = arm.createData()
    rng = np.random.default_rng(3)
    for q, dq in zip(*random_states(50)):
        tau = rng.uniform(-50, 50, 2)
        ddq = pin.aba(arm, data, q, dq, tau)
        lhs = M_eq74(q) @ ddq + C_christoffel(q, dq) @ dq + G_point_masses(q)
        np.testing.assert_allclose(lhs, tau, atol=1e-9)


def test_team_model_is_bit_identical_to_single_arms(arm):
    team = Team([arm, arm, arm])
    single = Team([arm])
    q, dq = random_states(30, seed=5)
    rng = np.random.default_rng(6)
    for k in range(0, 30, 3):
        Q = q[k:k + 3].reshape(-1)  # fmt: skip
        V = dq[k:k + 3].reshape(-1)  # fmt: skip
        U = rng.uniform(-20, 20, 6)
        a = team.forward_dynamics(Q, V, U).copy()
        M, Minv = team.mass_and_inverse_blocks(Q)
        for i in range(3):
            s = slice(2 * i, 2 * i + 2)
            assert np.array_equal(a[s], single.forward_dynamics(Q[s], V[s], U[s]))
            Mi, Minvi = single.mass_and_inverse_blocks(Q[s])
            assert np.array_equal(M[i], Mi[0]) and np.array_equal(Minv[i], Minvi[0])
        np.testing.assert_allclose(M @ Minv, np.broadcast_to(np.eye(2), (3, 2, 2)), atol=1e-12)


def test_integrator_batch_equals_single_and_converges(arm):
    dist = Sinusoid((0.5, 0.5), (1.0, 1.0), (0.0, math.pi / 2), (0.0, 0.0))
    team, single = Team([arm, arm]), Team([arm])
    it_team, it_single = Integrator(team, dist, 1e-3), Integrator(single, dist, 1e-3)
    x = np.array(
        [0.1, -0.2, 0.3, 0.4, 0.5, 0.0, -0.5, 1.0]
    )  # q of both arms, then q' of both arms
    u = np.array([3.0, 1.0, -2.0, 0.5])
    xt = x.copy()
    xs = [np.array([0.1, -0.2, 0.5, 0.0]), np.array([0.3, 0.4, -0.5, 1.0])]
    for k in range(50):
        xt = it_team.step(xt, u, k)
        xs = [it_single.step(xs[0], u[:2], k), it_single.step(xs[1], u[2:], k)]
    assert np.array_equal(xt[[0, 1, 4, 5]], xs[0]) and np.array_equal(xt[[2, 3, 6, 7]], xs[1])

    # RK4 is 4th order: halving dt shrinks the error against a fine reference by ~16x
    def run(dt, steps):
        it = Integrator(single, dist, dt)
        y = np.array([0.1, -0.2, 0.5, 0.0])
        for k in range(steps):
            y = it.step(y, u[:2], k)
        return y

    ref = run(1e-4, 2000)
    e1 = np.abs(run(2e-3, 100) - ref).max()
    e2 = np.abs(run(1e-3, 200) - ref).max()
    assert 10 < e1 / e2 < 22


def test_urdf_errors(tmp_path):
    from multiagent_ptc.core.errors import ConfigError

    with pytest.raises(ConfigError, match='arm.urdf'):
        resolve_urdf('no_such_arm.urdf', str(tmp_path))
    bad = tmp_path / 'bad.urdf'
    bad.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(ConfigError, match='arm.urdf') as exc:
        load_arm(str(bad))
    assert '\n' not in str(exc.value)


def test_chunked_team_gives_the_numbers_of_one_team(arm):
    """
    Check ChunkedTeam against one Team of all the arms.

    A ChunkedTeam (the sweep's batch of runs) computes each arm's q'', M_i, M_i^-1 and G_i as
    one Team of all the arms does, bit for bit, with chunks shared between equal keys and a shorter
    last chunk; its M and M^-1 are the rows of the diagonal blocks (columns from (a n) mod w).
    """
    from multiagent_ptc.core.arm import ChunkedTeam, scaled_arm

    scales = [1.0, 1.2, 1.0, 1.2, 1.0, 1.2, 0.9]
    arms = [scaled_arm(arm, s, s) for s in scales]
    one, chunked = Team(arms), ChunkedTeam(arms, 2, [(s,) for s in scales])
    rng = np.random.default_rng(4)
    q, v, u = rng.normal(size=(3, 14))
    assert np.array_equal(chunked.forward(q, v, u), one.forward(q, v, u))
    assert np.array_equal(chunked.gravity(q), one.gravity(q))
    M, Minv = one.mass_and_inverse(q)
    Mc, Minvc = chunked.mass_and_inverse(q)
    assert Mc.shape == (14, 4)
    for a in range(7):
        rows, cols = slice(2 * a, 2 * a + 2), slice(2 * a % 4, 2 * a % 4 + 2)
        assert np.array_equal(Mc[rows, cols], M[rows, rows])
        assert np.array_equal(Minvc[rows, cols], Minv[rows, rows])
