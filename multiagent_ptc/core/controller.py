"""The adaptive predefined-time controller of Section III, for a batch of agents.

Vector quantities (z_{i,1}, z_{i,2}, alpha_{i,1}, alpha_{i,2}, omega_i) are NumPy arrays with
a leading agent axis and use only elementwise operations and reductions over the joint axis
(eq. 16 also sums over the S + 1 neighbour/leader slots, the same count in every process);
per-agent scalars (z^T z, the predefined-time gains, tanh arguments, theta_hat_i) are
Python floats. A batch of one (a follower node) and a batch of N (the simulator) therefore
give bit-identical numbers per agent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .predefined_time import VarpiTerm, gamma_algorithm1, gamma_lemma7, sigs


def consensus_error(q, weights, others):
    """z_{i,1} = sum_j a_ij (y_i - y_j) + b_i (y_i - y_d)   (eq. 16), as (N, 1, n).

    ``q`` (N, 1, n) own positions; ``others`` (N, S + 1, n): the S in-neighbour slots of each agent,
    then the leader y_d; ``weights`` (N, S + 1, 1): a_ij per slot (0 on padding slots), then b_i.
    The leader is the last term of the sum, weighted by b_i (0 for an agent that is not pinned).
    """
    return np.add.reduce(weights * (q - others), axis=1, keepdims=True)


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

    z2: np.ndarray  # (N, 1, n)
    alpha1: np.ndarray  # (N, 1, n)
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
        self._work: dict = {}

    def predefined_time_gain(self, s: float, varpi: VarpiTerm) -> float:
        """-gamma/(sqrt2 T_rho) (2^(-alpha/2) varpi(s)/s + 2^(-beta/2) s^((beta-1)/2)), s = z^T z:
        the scalar that multiplies z in eqs. (27) and (46)."""
        return self.predefined_time_gains([s], varpi)[0]

    def predefined_time_gains(self, s_list, varpi: VarpiTerm) -> list:
        """:meth:`predefined_time_gain` for a list of s."""
        ca, cb, pb = self._ca, self._cb, self._pb
        return [-(ca * r + cb * s**pb) for s, r in zip(s_list, varpi.ratios(s_list))]

    def adaptive_rate(self, theta: float, s1: float, S1_sq: float, s2: float, S2_sq: float) -> float:
        """d theta_hat_i / dt of eq. (51)."""
        return self.adaptive_rates([theta], [s1], [(S1_sq, S2_sq)], [s2])[0]

    def adaptive_rates(self, theta, s1, S_sq, s2) -> list:
        """d theta_hat_i / dt of eq. (51) per agent: ``theta``, ``s1`` = z1^T z1, ``s2`` = z2^T z2 as floats,
        ``S_sq`` = (||S_{i,1}||^2, ||S_{i,2}||^2) pairs."""
        h1, h2, la, lb = self._h1, self._h2, self._leak_a, self._leak_b
        return [x * S1 * h1 + y * S2 * h2 - th - la * sa - lb * sb
                for th, x, (S1, S2), y, sa, sb in zip(theta, s1, S_sq, s2, sigs(theta, self.p.alpha), sigs(theta, self.p.beta))]

    def _scratch(self, N: int, n: int):
        """Work buffers of one batch shape: the stacked factors of the products of eqs. (40), (46)
        and two (N, 1, 1) columns for per-agent gains (see :meth:`compute`)."""
        w = self._work.get((N, n))
        if w is None:
            left = np.zeros((N, n + 2, n))
            right = np.zeros((N, n + 2, n))
            k1, k2, coef = np.zeros((N, 1, 1)), np.zeros((N, 1, 1)), np.zeros((N, 2))
            w = self._work[(N, n)] = (left, right, left[:, :n], left[:, n:], right[:, :n + 1], right[:, n + 1],
                                      k1, k1.reshape(N), k2, k2.reshape(N), coef.reshape(2 * N), coef[:, :1], coef[:, 1:])
        return w

    def compute(self, v, z1, db, db_col, theta, S_sq, M, Minv) -> ControlOutput:
        """One evaluation of the control law for a batch.

        ``v`` = x_{i,2} (N, 1, n); ``z1`` (N, 1, n) from :func:`consensus_error`; ``db`` = d_i + b_i as floats
        and ``db_col`` the same as an (N, 1, 1) array; ``theta``: theta_hat_i as floats; ``S_sq``: the pairs
        (||S_{i,1}||^2, ||S_{i,2}||^2) as floats; ``M``, ``Minv`` (N, n, n) from the controller's arm model.

        The three products of z_{i,2} and a_i that follow (M_i a_i, z2^T a_i, z2^T M_i^-1 1) are one
        elementwise product of stacked factors and one reduction over the joints:
        [M_i; z2; z2] * [a_i; a_i; M_i^-1 1] summed over the last axis.
        """
        N, n = M.shape[0], M.shape[-1]
        left, right, left_M, left_z2, right_a, right_m, k1c, k1f, k2c, k2f, cf, c1, c2 = self._scratch(N, n)
        k0, h1, h2 = self._k0, self._h1, self._h2
        s1 = np.add.reduce(z1 * z1, axis=(1, 2)).tolist()  # z1^T z1 per agent
        g1 = self.predefined_time_gains(s1, self.varpi1)
        # eq. (27): alpha_{i,1} = k1 z_{i,1}
        k1f[:] = [(k0 + g - th * S * h1) / d for g, th, (S, _), d in zip(g1, theta, S_sq, db)]
        alpha1 = k1c * z1
        # eq. (16): z_{i,2} = x_{i,2} - alpha_{i,1}
        z2 = np.subtract(v, alpha1)
        s2 = np.add.reduce(z2 * z2, axis=(1, 2)).tolist()
        g2 = self.predefined_time_gains(s2, self.varpi2)
        # eq. (46): alpha_{i,2} = M_i a_i with a_i = (-(1+sigma)/2 + gain - theta r2) z_{i,2} - (d_i + b_i) z_{i,1}
        k2f[:] = [k0 + g - th * S * h2 for g, th, (_, S) in zip(g2, theta, S_sq)]
        np.subtract(k2c * z2, db_col * z1, out=right_a)
        left_M[...] = M
        left_z2[...] = z2
        np.add.reduce(Minv, axis=-1, out=right_m)
        # rows [alpha_{i,2}, z2^T a_i, z2^T M^-1 1]; eq. (40): z2^T M^-1 alpha2 = z2^T a_i
        prod = np.add.reduce(left * right, axis=-1)
        # eq. (40): omega_i = -(1+rho) (tanh(z2^T M^-1 alpha2 / eps) alpha2 + n_bar tanh(n_bar z2^T M^-1 1 / eps) 1)
        nb, ie, om = self.p.n_bar, self._inv_eps, self._om
        omb, tanh = om * nb, math.tanh
        cf[:] = [c for x, y in prod[:, n:].tolist() for c in (om * tanh(x * ie), omb * tanh(nb * y * ie))]
        alpha2 = prod[:, :n]
        omega = alpha2 * c1 + c2
        rate = self.adaptive_rates(theta, s1, S_sq, s2)
        return ControlOutput(z2, alpha1, alpha2, omega, rate)
