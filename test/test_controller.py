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
The controller against a plain NumPy transcription of the paper (the oracle is written here only).

Eqs. (16), (27)-(29) (corrected, docs/paper.md), (46)-(47), (40) and (51), with M from the closed
form of eq. (74) and M^-1 by numpy.linalg.inv, the RBF basis of eq. (10) evaluated node by node,
and gamma of Lemma 7. Random states, several agents of the paper graph (pinned and not), and a
second graph where an agent has two in-neighbours.
"""

import math

from multiagent_ptc.core.agent import AgentBatch
from multiagent_ptc.core.scenario import from_dict
import numpy as np
import pytest


def M_eq74(q, m1=1.0, m2=1.0, d1=0.8, d2=0.7):
    c2 = math.cos(q[1])
    M11 = m1 * d1**2 + m2 * (d1**2 + d2**2 + 2 * d1 * d2 * c2)
    M12 = m2 * (d2**2 + d1 * d2 * c2)
    return np.array([[M11, M12], [M12, m2 * d2**2]])


def oracle(sc, i, q, v, nbr_q, nbr_v, yd, ydr, theta):
    """
    omega_i and d theta_i/dt, transcribed from the paper for follower i (0-based).

    With the options of the scenario's controller section that change them (nbar_term,
    velocity_feedforward).
    """
    p = sc.controller
    g = sc.graph
    A, b = g.adjacency, g.pinning
    d = A[i].sum()
    al, be, T, sig_, eps, rho, nb = p.alpha, p.beta, p.T_rho, p.sigma, p.epsilon, p.rho, p.n_bar
    m1 = (1 - al) / (be - al)
    m2 = (be - 1) / (be - al)
    gamma = math.gamma(m1) * math.gamma(m2) / ((be - al) / 2) * 3 ** ((be - 1) * m1 / 2)
    a2c = (1 + al) / 2 - 1
    a1c = 1 - a2c

    def varpi(s, lam):  # eq. (28) with the corrected power of lambda (eq. 29 for a1, a2)
        if s >= lam:
            return s ** ((1 + al) / 2)
        return a1c * s * lam ** (-1 + (1 + al) / 2) + a2c * s**2 * lam ** (-2 + (1 + al) / 2)

    centres = np.linspace(sc.rbf.low, sc.rbf.high, sc.rbf.nodes)

    def S_sq(vec):  # eq. (10), node by node
        S = np.array([math.exp(-float((vec - c) @ (vec - c)) / sc.rbf.width**2) for c in centres])
        return float(S @ S)

    js = g.in_neighbours[i]
    z1 = b[i] * (q - yd) + sum(A[i, j] * (q - nbr_q[j]) for j in js)  # eq. (16)
    v1 = np.concatenate([q] + [nbr_q[j] for j in js] + ([yd] if b[i] > 0 else []))
    v2 = np.concatenate([v1, v] + [nbr_v[j] for j in js] + ([ydr] if b[i] > 0 else []))
    S1, S2 = S_sq(v1), S_sq(v2)
    s1 = float(z1 @ z1)
    c = gamma / (math.sqrt(2) * T)
    alpha1 = (1 / (d + b[i])) * (
        -(1 + sig_) / 2 * z1
        - c
        * (
            2 ** (-al / 2) * z1 / s1 * varpi(s1, p.lambda10)
            + 2 ** (-be / 2) * z1 / s1 * s1 ** ((1 + be) / 2)
        )
        - theta * z1 * S1 / (2 * p.l1**2)
    )  # eq. (27)
    if (
        p.velocity_feedforward
    ):  # not in the paper: the heard velocities, (sum_j a_ij q_j' + b_i y_d')/(d_i + b_i)
        alpha1 = alpha1 + (b[i] * ydr + sum(A[i, j] * nbr_v[j] for j in js)) / (d + b[i])
    z2 = v - alpha1  # eq. (16)
    s2 = float(z2 @ z2)
    M = M_eq74(q)
    Minv = np.linalg.inv(M)
    alpha2 = (
        -0.5 * M @ z2
        - (d + b[i]) * M @ z1
        - sig_ / 2 * M @ z2
        - c
        * M
        @ (
            2 ** (-al / 2) * z2 / s2 * varpi(s2, p.lambda20)
            + 2 ** (-be / 2) * z2 / s2 * s2 ** ((1 + be) / 2)
        )
        - theta * M @ z2 * S2 / (2 * p.l2**2)
    )  # eq. (46)
    nvec = nb * np.ones(2)
    if p.nbar_term == 'per_joint':  # eq. (40) as printed with scalar n_bar: one tanh per joint
        nterm = nb * np.tanh(nb * (Minv @ z2) / eps)
    else:
        nterm = nvec * math.tanh(z2 @ Minv @ nvec / eps)
    omega = -(1 + rho) * (alpha2 * math.tanh(z2 @ Minv @ alpha2 / eps) + nterm)  # (40)

    def sg(x, a):
        return abs(x) ** a * np.sign(x)

    rate = (
        s1 * S1 / (2 * p.l1**2)
        + s2 * S2 / (2 * p.l2**2)
        - theta
        - 2 ** ((1 + al) / 2) * gamma / T * sg(theta, al)
        - 2 ** ((1 + be) / 2) * gamma / T * sg(theta, be)
    )  # (51)
    return omega, rate


GRAPHS = {
    'paper': {'adjacency': [[0, 0, 0], [1, 0, 0], [2, 0, 0]], 'pinning': [1, 0, 0]},
    'two in-neighbours': {
        'adjacency': [[0, 0, 0], [1.5, 0, 0], [0.5, 2.0, 0]],
        'pinning': [1, 0, 0.7],
    },
}


OPTIONS = {
    'paper': {},
    'per-joint n_bar term': {'nbar_term': 'per_joint'},
    'velocity feed-forward': {'velocity_feedforward': True},
}


@pytest.mark.parametrize('graph', list(GRAPHS))
@pytest.mark.parametrize('option', list(OPTIONS))
def test_controller_matches_the_paper_transcription(paper, graph, option):
    raw = dict(paper.raw)
    raw['graph'] = GRAPHS[graph]
    raw['controller'] = {**raw['controller'], **OPTIONS[option]}
    sc = from_dict(raw, source=paper.source)
    rng = np.random.default_rng(7)
    for trial in range(20):
        Q = rng.uniform(-1.2, 1.2, (3, 2))
        V = rng.uniform(-2, 2, (3, 2))
        yd, ydr = rng.uniform(-1, 1, 2), rng.uniform(-1.5, 1.5, 2)
        theta = float(rng.choice([0.1, -3e-4, 0.02]))
        if trial == 0:
            Q[1] = Q[
                0
            ]  # z1 = 0 for agent 2 of the paper graph: the singularity-free branch at s = 0
        for i in range(3):
            batch = AgentBatch(sc, [i])
            batch.x[:] = np.concatenate((Q[i], V[i]))
            batch.theta = [theta]
            states = {j: (Q[j], V[j]) for j in range(3)}
            leader = np.stack((yd, ydr)) if sc.graph.pinning[i] > 0 else np.zeros((2, 2))
            out = batch.control(batch.neighbour_array(states), leader)
            with np.errstate(invalid='ignore', divide='ignore'):
                omega, rate = oracle(sc, i, Q[i], V[i], Q, V, yd, ydr, theta)
            if not np.all(
                np.isfinite(omega)
            ):  # 0/0 of the literal z/s at z = 0: the limit is finite
                assert np.all(np.isfinite(out.omega))
                continue
            np.testing.assert_allclose(out.omega[0], omega, rtol=1e-9, atol=1e-9)
            assert out.theta_rate[0] == pytest.approx(rate, rel=1e-9, abs=1e-9)


def test_beta_region_keeps_the_law_inside_and_freezes_the_beta_term_outside(paper):
    from dataclasses import replace

    from multiagent_ptc.core.controller import Controller

    plain = Controller(paper.controller)
    bounded = Controller(replace(paper.controller, beta_region=0.5))
    p = paper.controller
    c = plain.gamma / (math.sqrt(2) * p.T_rho)
    for s in (0.0, 1e-6, 0.1, 0.5):  # inside: exactly the paper's gain
        assert bounded.predefined_time_gain(s, bounded.varpi1) == plain.predefined_time_gain(
            s, plain.varpi1
        )
    for s in (0.8, 4.0, 100.0):  # outside: the alpha-term as before, the beta-term at s = R
        alpha_term = c * 2 ** (-p.alpha / 2) * plain.varpi1.ratio(s)
        beta_at_R = c * 2 ** (-p.beta / 2) * 0.5 ** ((p.beta - 1) / 2)
        assert bounded.predefined_time_gain(s, bounded.varpi1) == pytest.approx(
            -(alpha_term + beta_at_R), rel=1e-12
        )
        assert abs(plain.predefined_time_gain(s, plain.varpi1)) > abs(
            bounded.predefined_time_gain(s, bounded.varpi1)
        )


def test_beta_region_is_validated(paper):
    from multiagent_ptc.core.errors import ConfigError

    assert paper.with_changes({'controller.beta_region': 2.0}).controller.beta_region == 2.0
    with pytest.raises(ConfigError, match='controller.beta_region'):
        paper.with_changes({'controller.beta_region': -1.0})


def test_nbar_term_readings_differ_and_the_default_is_the_scalar_one(paper):
    assert paper.controller.nbar_term == 'scalar'
    joint = paper.with_changes({'controller.nbar_term': 'per_joint'})
    b1, b2 = AgentBatch(paper, [0]), AgentBatch(joint, [0])
    for b in (b1, b2):
        b.x[:] = [0.3, -0.2, 0.5, 0.1]
    lead = np.array([[0.0, 0.0], [1.0, 1.0]])
    nbr = np.zeros((1, b1.slots, 2, 2))
    w1, w2 = b1.control(nbr, lead).omega[0], b2.control(nbr, lead).omega[0]
    assert np.all(np.isfinite(w2)) and not np.array_equal(w1, w2)
    from multiagent_ptc.core.errors import ConfigError

    with pytest.raises(ConfigError, match='controller.nbar_term'):
        paper.with_changes({'controller.nbar_term': 'vector'})


def _implicit_residual(ctl, theta, drive, x):
    """
    Return x - theta - dt (drive - x - leak_a sig^alpha(x) - leak_b sig^beta(x)).

    Zero at the implicit step.
    """
    from multiagent_ptc.core.controller import C
    from multiagent_ptc.core.predefined_time import sig

    c = ctl.constants
    dt, la, lb, al, be = c[C.dt], c[C.leak_a], c[C.leak_b], c[C.alpha], c[C.beta]
    return x - theta - dt * (drive - x - la * sig(x, al) - lb * sig(x, be))


@pytest.mark.parametrize('dt', [1e-4, 1e-3, 4e-3, 0.05])
def test_implicit_theta_step_solves_eq51_and_keeps_theta_nonnegative(paper, dt):
    from multiagent_ptc.core.controller import Controller

    ctl = Controller(paper.controller, dt)
    rng = np.random.default_rng(3)
    for theta in [0.0, 1e-12, 5e-4, 0.1, 5.9, 379.0, 1e6] + list(rng.uniform(0, 50, 20)):
        for drive in (0.0, 1e-6, 0.3, 40.0, 1e4):
            x = ctl.theta_step(theta, drive)
            assert x >= 0.0 and math.isfinite(x)
            assert (
                x <= (theta + dt * drive) / (1 + dt) + 1e-300
            )  # the leakage only pulls towards 0
            assert abs(_implicit_residual(ctl, theta, drive, x)) <= 1e-12 * max(
                1.0, theta + dt * drive
            )
    assert ctl.theta_step(0.0, 0.0) == 0.0
    assert (
        ctl.theta_step(-0.2, 0.0) < 0.0
    )  # odd: a negative start decays from below, it does not flip


def _root_to_60_digits(ctl, theta, drive):
    """Return the implicit step's root by bisection in 60-digit decimals: the plain reference."""
    from decimal import Decimal, localcontext

    from multiagent_ptc.core.controller import C

    c = ctl.constants
    with localcontext() as ctx:
        ctx.prec = 60
        dt, la, lb, al, be = (Decimal(c[k]) for k in (C.dt, C.leak_a, C.leak_b, C.alpha, C.beta))
        u = Decimal(theta) + dt * Decimal(drive)
        lo, hi = Decimal(0), u
        for _ in range(400):  # halvings: resolves roots down to |c| 1e-120
            x = (lo + hi) / 2
            if x * (1 + dt) + dt * (la * x**al + lb * x**be) > u:
                hi = x
            else:
                lo = x
        return float((lo + hi) / 2)


@pytest.mark.parametrize('dt', [1e-3, 0.05])
def test_implicit_theta_step_is_the_root_to_rounding(paper, dt):
    """
    Within a few ulps of the root of a 60-digit bisection, from theta_hat ~ 0 to 1e6.

    Near 0, where x^alpha has an infinite slope, too (the leakage drives theta_hat there).
    """
    from multiagent_ptc.core.controller import Controller

    ctl = Controller(paper.controller, dt)
    rng = np.random.default_rng(4)
    cases = [(1e-39, 0.0), (1e-12, 1e-9), (5e-4, 0.0), (0.1, 3.0), (379.0, 0.0), (1e6, 1e4)]
    cases += [(10 ** rng.uniform(-30, 3), 10 ** rng.uniform(-6, 4)) for _ in range(8)]
    for theta, drive in cases:
        x, root = ctl.theta_step(theta, drive), _root_to_60_digits(ctl, theta, drive)
        assert abs(x - root) <= 8 * math.ulp(root), (theta, drive, x, root)


@pytest.mark.parametrize('alpha', [0.1, 0.02])
def test_implicit_theta_step_is_the_root_to_its_condition_for_a_small_alpha(paper, alpha):
    """
    For a small alpha the root inherits the rounding of theta + dt drive, times 1/alpha.

    Where leak_a x^alpha dominates, x ~ (|c| / (dt leak_a))^(1/alpha): no solver in doubles does
    better than 1/alpha ulps; this one stays within 4/alpha.
    """
    from dataclasses import replace

    from multiagent_ptc.core.controller import Controller

    ctl = Controller(replace(paper.controller, alpha=alpha), 1e-3)
    rng = np.random.default_rng(5)
    for _ in range(12):
        theta, drive = 10 ** rng.uniform(-4, 3), 10 ** rng.uniform(-6, 3)
        x, root = ctl.theta_step(theta, drive), _root_to_60_digits(ctl, theta, drive)
        assert abs(x - root) <= 4 / alpha * math.ulp(root), (theta, drive, x, root)


def test_euler_theta_step_is_what_the_implicit_one_fixes(paper):
    """
    Forward Euler of eq. (51) flips the sign of a small theta_hat and blows up a large one.

    The implicit step does neither (the same rate, the same dt).
    """
    from dataclasses import replace

    from multiagent_ptc.core.controller import Controller

    euler = Controller(replace(paper.controller, theta_update='euler'), 1e-3)
    implicit = Controller(replace(paper.controller, theta_update='implicit'), 1e-3)
    th_e = th_i = 5.9
    for _ in range(5):
        th_e = th_e + 1e-3 * euler.adaptive_rate(th_e, 0.0, 0.0, 0.0, 0.0)
        th_i = implicit.theta_step(th_i, 0.0)
    assert abs(th_e) > 1e3 and 0.0 < th_i < 5.9
    small = 1e-4
    assert (
        small + 1e-3 * euler.adaptive_rate(small, 0.0, 0.0, 0.0, 0.0)
        < 0.0
        < implicit.theta_step(small, 0.0)
    )


def test_theta_update_is_validated_and_implicit_by_default(paper):
    from multiagent_ptc.core.errors import ConfigError

    assert paper.controller.theta_update == 'implicit'  # config/paper.yaml
    raw = {k: (dict(v) if isinstance(v, dict) else v) for k, v in paper.raw.items()}
    del raw['controller']['theta_update']
    assert (
        from_dict(raw, source=paper.source).controller.theta_update == 'implicit'
    )  # the fix is the default
    raw['controller']['theta_update'] = 'euler'  # kept to re-run runs recorded with it
    assert from_dict(raw, source=paper.source).controller.theta_update == 'euler'
    with pytest.raises(ConfigError, match='controller.theta_update'):
        paper.with_changes({'controller.theta_update': 'rk4'})
