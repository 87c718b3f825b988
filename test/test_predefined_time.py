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
Gamma (Lemma 7), varpi (eqs. 28-29), sig, and the RBF basis (eq. 10).

Against plain references.
"""

import math

from multiagent_ptc.core.predefined_time import (
    gamma_algorithm1,
    gamma_lemma7,
    settling_time_bound_integrand,
    sig,
    varpi_coefficients,
    VarpiTerm,
)
from multiagent_ptc.core.rbf import RBFBasis
import numpy as np
import pytest


def settling_integral(alpha, beta):
    """
    Return integral_0^inf dV / (V^p + b V^q).

    By the substitution V = e^u (trapezoid on a wide, fine grid).
    """
    u = np.linspace(-400.0, 200.0, 600001)
    V = np.exp(u)
    return np.trapezoid(settling_time_bound_integrand(V, alpha, beta) * V, u)


@pytest.mark.parametrize('alpha,beta', [(0.5, 3.0), (0.3, 1.5), (0.8, 5.0), (0.1, 2.0)])
def test_gamma_is_the_settling_time_bound(alpha, beta):
    # V' <= -(gamma/T)(V^p + b V^q) reaches 0 from any V(0) within T exactly when gamma equals the
    # integral
    assert gamma_lemma7(alpha, beta) == pytest.approx(settling_integral(alpha, beta), rel=1e-7)


def test_gamma_paper_values():
    assert gamma_lemma7(0.5, 3.0) == pytest.approx(5.327, abs=1e-3)
    assert gamma_algorithm1(0.5, 3.0) == pytest.approx(2.663, abs=1e-3)


def test_varpi_coefficients_solve_eq29():
    for alpha in (0.1, 0.5, 0.9):
        a1, a2 = varpi_coefficients(alpha)
        assert a1 + a2 == pytest.approx(1.0)
        assert a1 + 2 * a2 == pytest.approx((1 + alpha) / 2)


@pytest.mark.parametrize('alpha,lam', [(0.5, 1e-4), (0.3, 0.2), (0.9, 2.0)])
def test_varpi_is_c1_at_the_switch(alpha, lam):
    w = VarpiTerm(alpha, lam)
    p = (1 + alpha) / 2
    h = lam * 1e-7
    below, above = w(lam - h), w(lam)
    assert below == pytest.approx(above, rel=1e-6)
    assert above == pytest.approx(lam**p, rel=1e-12)
    slope_below = (w(lam - h) - w(lam - 2 * h)) / h
    slope_above = (w(lam + 2 * h) - w(lam + h)) / h
    assert slope_below == pytest.approx(p * lam ** (p - 1), rel=1e-4)
    assert slope_above == pytest.approx(p * lam ** (p - 1), rel=1e-4)
    # the printed eq. (28), (lambda10^2)^(-j + (1+alpha)/2), would jump at the switch
    a1, a2 = varpi_coefficients(alpha)
    printed = sum(a * lam**j * (lam**2) ** (-j + p) for j, a in ((1, a1), (2, a2)))
    assert abs(printed - above) > 1e-3 * above


def test_varpi_ratio_is_finite_at_zero():
    w = VarpiTerm(0.5, 1e-4)
    assert math.isfinite(w.ratio(0.0)) and w.ratio(0.0) == pytest.approx(w.c0)
    assert w(0.0) == 0.0


def test_sig():
    assert (
        sig(-4.0, 0.5) == -2.0 and sig(8.0, 1 / 3) == pytest.approx(2.0) and sig(0.0, 0.5) == 0.0
    )


def test_rbf_squared_norm_matches_eq10():
    rbf = RBFBasis.evenly_spaced(11, -2.0, 2.0, 2.0)
    rng = np.random.default_rng(0)
    for m in (2, 4, 8):
        v = rng.uniform(-3, 3, m)
        direct = sum(
            math.exp(-float((v - c * np.ones(m)) @ (v - c * np.ones(m))) / 4.0) ** 2
            for c in np.linspace(-2, 2, 11)
        )
        S = rbf.basis(v)
        assert float(S @ S) == pytest.approx(direct, rel=1e-12)
        fast = rbf.squared_norm(v @ v, v.sum(), m)
        assert fast == pytest.approx(direct, rel=1e-10)
