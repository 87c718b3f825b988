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
The predefined-time pieces: gamma (Lemma 7, eq. 14), varpi (eqs. 28-29, 47), sig^a.

See docs/paper.md ("Misprints and ambiguities") for the two misprints corrected here: eq. (28) uses
``lambda10^(-j+(1+alpha)/2)`` (not ``(lambda10^2)^...``), and gamma follows Lemma 7
(Algorithm 1 prints half of it; offered as ``gamma: algorithm1``).
"""

from __future__ import annotations

import math

from .jit import kernel


def gamma_lemma7(alpha: float, beta: float) -> float:
    """
    Return gamma of Lemma 7 (eq. 14) for the bound of eq. (63).

    With V' <= -(gamma/T)(V^p + b V^q), p = (1+alpha)/2, q = (1+beta)/2, k = a = 1,
    b = 3^((1-beta)/2):  gamma = Gamma(m1) Gamma(m2) / (q - p) * (1/b)^m1 with
    m1 = (1-alpha)/(beta-alpha), m2 = (beta-1)/(beta-alpha). Then the settling-time
    bound integral_0^inf dV / ((gamma/T)(V^p + b V^q)) equals T exactly.
    """
    m1 = (1.0 - alpha) / (beta - alpha)
    m2 = (beta - 1.0) / (beta - alpha)
    return (
        math.gamma(m1) * math.gamma(m2) / ((beta - alpha) / 2.0) * 3.0 ** ((beta - 1.0) * m1 / 2.0)
    )


def gamma_algorithm1(alpha: float, beta: float) -> float:
    """
    Return gamma as printed in Algorithm 1.

    (beta - alpha) instead of (beta - alpha)/2, half of Lemma 7's.
    """
    return gamma_lemma7(alpha, beta) / 2.0


def settling_time_bound_integrand(V, alpha: float, beta: float):
    """
    Return 1 / (V^p + 3^((1-beta)/2) V^q).

    Integrating it over V in (0, inf) gives gamma (eq. 63-64).
    """
    p = (1.0 + alpha) / 2.0
    q = (1.0 + beta) / 2.0
    return 1.0 / (V**p + 3.0 ** ((1.0 - beta) / 2.0) * V**q)


def varpi_coefficients(alpha: float) -> tuple[float, float]:
    """a1, a2 solving [[1, 1], [1, 2]] [a1, a2] = [1, (1+alpha)/2] (eq. 29)."""
    a2 = (1.0 + alpha) / 2.0 - 1.0
    return 1.0 - a2, a2


class VarpiTerm:
    """
    The singularity-free power term of eqs. (28)/(47), used as the ratio varpi(s)/s.

    varpi(s) = s^((1+alpha)/2) for s >= lam, and a1 s lam^((alpha-1)/2) + a2 s^2 lam^((alpha-3)/2)
    below (s = z^T z, corrected eq. 28), which matches value and slope at s = lam.
    The controller needs only ``z / s * varpi(s) = z * ratio(s)``, which is finite at s = 0.
    The same form serves z_{i,2} (eq. 47 corrected to the eq. 28 form, see docs/paper.md).
    """

    def __init__(self, alpha: float, lam: float):
        self.alpha = alpha
        self.lam = lam
        self.power = (alpha - 1.0) / 2.0
        a1, a2 = varpi_coefficients(alpha)
        self.c0 = a1 * lam ** ((alpha - 1.0) / 2.0)
        self.c1 = a2 * lam ** ((alpha - 3.0) / 2.0)

    def ratio(self, s: float) -> float:
        """varpi(s) / s for s >= 0."""
        return varpi_ratio(s, self.lam, self.power, self.c0, self.c1)

    def ratios(self, s_list) -> list:
        """varpi(s) / s for each s >= 0 of a list."""
        return [varpi_ratio(s, self.lam, self.power, self.c0, self.c1) for s in s_list]

    def constants(self) -> tuple[float, float, float, float]:
        """(lam, power, c0, c1): the arguments of :func:`varpi_ratio` after s."""
        return self.lam, self.power, self.c0, self.c1

    def __call__(self, s: float) -> float:
        """varpi(s) itself (eq. 28)."""
        return s * self.ratio(s)


@kernel
def varpi_ratio(s, lam, power, c0, c1):
    """
    varpi(s) / s of eq. (28) (corrected, see :class:`VarpiTerm`).

    s^((alpha-1)/2) for s >= lam, c0 + c1 s below. Compiled: the control law
    (:func:`~.controller.control_batch`) calls it.
    """
    if s >= lam:
        return s**power
    return c0 + c1 * s


@kernel
def sig(x, a):
    """sig^a(x) = |x|^a sgn(x) (Section III, with sgn of eq. 15)."""
    if x == 0.0:
        return 0.0
    return math.copysign(abs(x) ** a, x)


def sigs(xs, a: float) -> list:
    """:func:`sig` for each float of a list."""
    return [sig(float(x), a) for x in xs]
