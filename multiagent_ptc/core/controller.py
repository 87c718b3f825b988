"""The adaptive predefined-time controller of Section III, for a batch of agents.

Vector quantities (z_{i,1}, z_{i,2}, alpha_{i,1}, alpha_{i,2}, omega_i) are NumPy arrays with
a leading agent axis (N, n) and use only elementwise operations and reductions over the last
axis; per-agent scalars (z^T z, the predefined-time gains, tanh arguments, theta_hat_i) are
Python floats. A batch of one (a follower node) and a batch of N (the simulator) therefore
give bit-identical numbers per agent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .predefined_time import VarpiTerm, gamma_algorithm1, gamma_lemma7, sig


def consensus_error(q, b, yd, nbr_weights, nbr_positions):
    """z_{i,1} = sum_j a_ij (y_i - y_j) + b_i (y_i - y_d)   (eq. 16).

    ``q`` (N, n); ``b`` (N, 1) pinning weights; ``yd`` (n,); ``nbr_weights`` (N, S, 1) and
    ``nbr_positions`` (N, S, n): the s-th in-neighbour of each agent (weight 0 on padding slots).
    """
    z1 = b * (q - yd)
    if nbr_positions.shape[1]:
        z1 = z1 + (nbr_weights * (q[:, None, :] - nbr_positions)).sum(axis=1)
    return z1


@dataclass(frozen=True)
class ControllerParams:
    """Design constants of Table 1 and those the paper leaves open (see config/paper.yaml)."""

    T_rho: float
    sigma: float
    l1: float
    l2: float
    alpha: float
    beta: float
    lambda10: float
    lambda20: float
    epsilon: float
    rho: float
    n_bar: float
    gamma_rule: str = "lemma7"  # or "algorithm1"

    @property
    def gamma(self) -> float:
        """gamma of eq. (14): Lemma 7 by default (PAPER_NOTES.md), Algorithm 1 on request."""
        if self.gamma_rule == "lemma7":
            return gamma_lemma7(self.alpha, self.beta)
        return gamma_algorithm1(self.alpha, self.beta)


@dataclass
class ControlOutput:
    """The controller's quantities at one sample, for every agent of the batch."""

    z2: np.ndarray  # (N, n)
    alpha1: np.ndarray  # (N, n)
    alpha2: np.ndarray  # (N, n)
    omega: np.ndarray  # (N, n)
    theta_rate: list  # (N,) floats


class Controller:
    """alpha_{i,1} (eq. 27), alpha_{i,2} (eq. 46), omega_i (eq. 40) and the adaptive law (eq. 51)."""

    def __init__(self, params: ControllerParams):
        self.p = p = params
        self.gamma = g = p.gamma
        c = g / (math.sqrt(2.0) * p.T_rho)
        self._ca = c * 2.0 ** (-p.alpha / 2.0)  # multiplies z/s varpi(s)
        self._cb = c * 2.0 ** (-p.beta / 2.0)  # multiplies z/s s^((1+beta)/2) = z s^((beta-1)/2)
        self._pb = (p.beta - 1.0) / 2.0
        self.varpi1 = VarpiTerm(p.alpha, p.lambda10)
        self.varpi2 = VarpiTerm(p.alpha, p.lambda20)
        self._leak_a = 2.0 ** ((1.0 + p.alpha) / 2.0) * g / p.T_rho
        self._leak_b = 2.0 ** ((1.0 + p.beta) / 2.0) * g / p.T_rho
        self._k0 = -(1.0 + p.sigma) / 2.0  # -(1+sigma)/2 in eq. (27); -1/2 - sigma/2 in eq. (46)
        self._h1 = 1.0 / (2.0 * p.l1 * p.l1)
        self._h2 = 1.0 / (2.0 * p.l2 * p.l2)
        self._om = -(1.0 + p.rho)
        self._inv_eps = 1.0 / p.epsilon

    def predefined_time_gain(self, s: float, varpi: VarpiTerm) -> float:
        """-gamma/(sqrt2 T_rho) (2^(-alpha/2) varpi(s)/s + 2^(-beta/2) s^((beta-1)/2)), s = z^T z:
        the scalar that multiplies z in eqs. (27) and (46)."""
        return -(self._ca * varpi.ratio(s) + self._cb * s**self._pb)

    def adaptive_rate(self, theta: float, s1: float, S1_sq: float, s2: float, S2_sq: float) -> float:
        """d theta_hat_i / dt of eq. (51)."""
        return (s1 * S1_sq * self._h1 + s2 * S2_sq * self._h2 - theta
                - self._leak_a * sig(theta, self.p.alpha) - self._leak_b * sig(theta, self.p.beta))

    def compute(self, v, z1, db, db_col, theta, S1_sq, S2_sq, M, Minv) -> ControlOutput:
        """One evaluation of the control law for a batch.

        ``v`` = x_{i,2} (N, n); ``z1`` from :func:`consensus_error`; ``db`` = d_i + b_i as floats and
        ``db_col`` the same as an (N, 1) array; ``theta``, ``S1_sq``, ``S2_sq``: theta_hat_i,
        ||S_{i,1}||^2, ||S_{i,2}||^2 as floats; ``M``, ``Minv`` (N, n, n) from the controller's arm model.
        """
        gain, k0, h1, h2 = self.predefined_time_gain, self._k0, self._h1, self._h2
        s1 = (z1 * z1).sum(axis=-1).tolist()
        # eq. (27): alpha_{i,1} = k1 z_{i,1}
        k1 = [(k0 + gain(s, self.varpi1) - th * S * h1) / d for s, th, S, d in zip(s1, theta, S1_sq, db)]
        alpha1 = np.array(k1)[:, None] * z1
        # eq. (16): z_{i,2} = x_{i,2} - alpha_{i,1}
        z2 = v - alpha1
        s2 = (z2 * z2).sum(axis=-1).tolist()
        # eq. (46): alpha_{i,2} = M_i a_i with a_i = (-(1+sigma)/2 + gain - theta r2) z_{i,2} - (d_i + b_i) z_{i,1}
        k2 = [k0 + gain(s, self.varpi2) - th * S * h2 for s, th, S in zip(s2, theta, S2_sq)]
        a = np.array(k2)[:, None] * z2 - db_col * z1
        alpha2 = (M * a[:, None, :]).sum(axis=-1)
        # eq. (40): z2^T M^-1 alpha2 = z2^T a;  z2^T M^-1 (n_bar 1) = n_bar z2^T (M^-1 1)
        p1 = (z2 * a).sum(axis=-1).tolist()
        p2 = (z2 * Minv.sum(axis=-1)).sum(axis=-1).tolist()
        nb, ie, om = self.p.n_bar, self._inv_eps, self._om
        coef = np.array([(om * math.tanh(x * ie), om * nb * math.tanh(nb * y * ie)) for x, y in zip(p1, p2)])
        omega = alpha2 * coef[:, :1] + coef[:, 1:]
        rate = [self.adaptive_rate(th, a_, b_, c_, d_) for th, a_, b_, c_, d_ in zip(theta, s1, S1_sq, s2, S2_sq)]
        return ControlOutput(z2, alpha1, alpha2, omega, rate)
