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
The adaptive predefined-time controller of Section III, for a batch of agents.

The control law is one compiled function (:func:`control_batch`, numba) that loops over the agents
of a batch and, per agent, over joints and neighbour slots with scalar arithmetic: eqs. (16), (10)
with (25)/(38), (27)-(29), (46)-(47), (40) and (51) in that order. Each agent's numbers depend only
on its own inputs and are computed by the same operations in the same order whatever the batch
size, so a batch of one (a follower node) and a batch of N (the simulator) give bit-identical
results.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import NamedTuple

import numpy as np

from .jit import kernel
from .predefined_time import gamma_algorithm1, gamma_lemma7, sig, varpi_ratio, VarpiTerm
from .rbf import squared_norm_diagonal

# columns of the per-agent graph row G (see Controller.graph_rows): S slot weights a_ij, S slot
# masks, then b_i, d_i + b_i, m = dim v_{i,1}
G_B, G_DB, G_M = 0, 1, 2
# the output block W (N, 5 n + 3): z1, z2, alpha1, alpha2, omega (n each), d theta/dt, ||S_1||^2,
# ||S_2||^2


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
    gamma_rule: str = 'lemma7'  # or "algorithm1"
    # Not in the paper (the initial-state study, docs/studies): with a bound R, the beta-term of
    # eqs. (27)/(46) uses min(z^T z, R) in s^((beta-1)/2), so the law is the paper's inside z^T z
    # <= R and its gain stops growing outside (beta = 3: linear instead of cubic in z there). None:
    # the paper's law everywhere.
    beta_region: float | None = None
    theta0: float = 0.0  # theta_hat_i(0), the adaptive estimate's start (eq. 51)
    # how eq. (51) is stepped from t_k to t_k+1: "implicit" (the leakage at t_k+1, one scalar root:
    # theta_hat stays >= 0 and the step is stable for any dt) or "euler" (forward Euler, which
    # oscillates about 0 and blows up for large theta_hat; kept to re-run recorded runs)
    theta_update: str = 'implicit'
    # the n_bar term of eq. (40): "scalar" tanh(n_bar z2^T M^-1 1 / eps) 1 (fits the 0.557 eps of
    # eq. 45) or "per_joint" tanh(n_bar (M^-1 z2)_j / eps) (eq. 40 as printed, with scalar n_bar)
    nbar_term: str = 'scalar'
    # not in the paper: alpha_{i,1} of eq. (27) plus (sum_j a_ij q_j' + b_i y_d')/(d_i + b_i), the
    # velocity the consensus error needs from what follower i hears (its in-neighbours, y_d' if
    # pinned)
    velocity_feedforward: bool = False
    # not in the paper: omega_i of eq. (40) plus G_i(q_i) of the controller's model of the arm (the
    # URDF's, as M_i in eq. 46), so that the feedback terms need not hold the arm up with a
    # tracking error
    gravity_compensation: bool = False
    # not in the paper: with a torque limit, omega_i is scaled as a vector into it (its direction
    # kept) instead of each joint being clipped at the arm, which turns a coupled arm's input askew
    torque_scaling: bool = False

    @property
    def gamma(self) -> float:
        """Return gamma of eq. (14): Lemma 7 by default (docs/paper.md), Algorithm 1 on request."""
        if self.gamma_rule == 'lemma7':
            return gamma_lemma7(self.alpha, self.beta)
        return gamma_algorithm1(self.alpha, self.beta)


def beta_region_for_torque(params: ControllerParams, limit: float, mass: float) -> float:
    """
    Return the bound R of ``beta_region`` at which eq. (46) asks for the torque limit.

    Not in the paper. The R with (1 + rho) mass |k(R)| sqrt(R) = limit, where k(s) = -(1+sigma)/2 +
    the predefined-time gain (the scalar that multiplies z_{i,2} in eq. 46; eq. 40 multiplies by 1
    + rho), ``mass`` the largest eigenvalue of M_i and |z_{i,2}| = sqrt(R). Beyond it the cubic
    gain only drives the arm harder into its limit, so it stops growing there. Found by bisection
    (|k(s)| sqrt(s) grows with s).
    """
    ctl = Controller(params)
    varpi = ctl.varpi2

    def torque(s):
        return (
            (1.0 + params.rho)
            * mass
            * ((1.0 + params.sigma) / 2.0 - ctl.predefined_time_gain(s, varpi))
            * math.sqrt(s)
        )

    lo, hi = 0.0, 1.0
    while torque(hi) < limit:
        lo, hi = hi, 2.0 * hi
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if torque(mid) < limit else (lo, mid)
    return hi


class ControlOutput:
    """
    The controller's quantities at one sample, for every agent of the batch.

    Views of the block that :func:`control_batch` fills, made on access.
    """

    __slots__ = ('W', 'theta_next', 'n')

    def __init__(self, N: int, n: int):
        self.W = np.empty((N, 5 * n + 3))
        self.theta_next = np.empty(
            N
        )  # theta_hat_i(t_k+1), eq. (51) stepped (ControllerParams.theta_update)
        self.n = n

    def _cols(self, j: int) -> np.ndarray:
        return self.W[:, j * self.n:(j + 1) * self.n]  # fmt: skip

    z1 = property(lambda self: self._cols(0), doc='z_{i,1} (N, n), eq. (16)')
    z2 = property(lambda self: self._cols(1), doc='z_{i,2} (N, n), eq. (16)')
    alpha1 = property(lambda self: self._cols(2), doc='alpha_{i,1} (N, n), eq. (27)')
    alpha2 = property(lambda self: self._cols(3), doc='alpha_{i,2} (N, n), eq. (46)')
    omega = property(lambda self: self._cols(4), doc='omega_i (N, n), eq. (40)')
    theta_rate = property(
        lambda self: self.W[:, 5 * self.n], doc='d theta_hat_i / dt (N,), eq. (51)'
    )
    S1_sq = property(
        lambda self: self.W[:, 5 * self.n + 1], doc='||S_{i,1}||^2 (N,), eqs. (10), (25)'
    )
    S2_sq = property(
        lambda self: self.W[:, 5 * self.n + 2], doc='||S_{i,2}||^2 (N,), eqs. (10), (38)'
    )


class Constants(NamedTuple):
    """
    The constant vector of :func:`control_batch`, slot by slot.

    Numba reads it as a flat float array; :data:`C` names each slot's index.
    """

    ca: float  # gamma/(sqrt2 T_rho) 2^(-alpha/2): multiplies z/s varpi(s)
    cb: float  # gamma/(sqrt2 T_rho) 2^(-beta/2): multiplies z/s s^((1+beta)/2) = z s^((beta-1)/2)
    pb: float  # (beta-1)/2
    k0: float  # -(1+sigma)/2 in eq. (27); -1/2 - sigma/2 in eq. (46)
    h1: float  # 1/(2 l1^2) of eq. (51)
    h2: float  # 1/(2 l2^2) of eq. (51)
    leak_a: float  # 2^((1+alpha)/2) gamma/T_rho, a leak of eq. (51)
    leak_b: float  # 2^((1+beta)/2) gamma/T_rho, a leak of eq. (51)
    alpha: float
    beta: float
    lam1: float  # VarpiTerm.constants() of lambda10
    pw1: float
    c01: float
    c11: float
    lam2: float  # VarpiTerm.constants() of lambda20
    pw2: float
    c02: float
    c12: float
    n_bar: float
    inv_eps: float  # 1/epsilon of eq. (40)
    omf: float  # -(1+rho) of eq. (40)
    dt: float
    region: float  # ControllerParams.beta_region, inf for the paper's law
    implicit: float  # 1: theta_update "implicit", 0: "euler"
    nbar_joint: float  # 1: nbar_term "per_joint", 0: "scalar"
    ff: float  # 1: velocity_feedforward


C = Constants(
    *range(len(Constants._fields))
)  # the index of each slot, by name (numba folds them in)


class Controller:
    """
    Return alpha_{i,1} (eq. 27), alpha_{i,2} (eq. 46), omega_i (eq. 40).

    And the adaptive law (eq. 51).
    """

    def __init__(self, params: ControllerParams, dt: float = 0.0):
        self.p = p = params
        self.gamma = g = p.gamma
        c = g / (math.sqrt(2.0) * p.T_rho)
        self.varpi1 = VarpiTerm(p.alpha, p.lambda10)
        self.varpi2 = VarpiTerm(p.alpha, p.lambda20)
        lam1, pw1, c01, c11 = self.varpi1.constants()
        lam2, pw2, c02, c12 = self.varpi2.constants()
        self.constants = np.array(
            Constants(
                ca=c * 2.0 ** (-p.alpha / 2.0),
                cb=c * 2.0 ** (-p.beta / 2.0),
                pb=(p.beta - 1.0) / 2.0,
                k0=-(1.0 + p.sigma) / 2.0,
                h1=1.0 / (2.0 * p.l1 * p.l1),
                h2=1.0 / (2.0 * p.l2 * p.l2),
                leak_a=2.0 ** ((1.0 + p.alpha) / 2.0) * g / p.T_rho,
                leak_b=2.0 ** ((1.0 + p.beta) / 2.0) * g / p.T_rho,
                alpha=p.alpha,
                beta=p.beta,
                lam1=lam1,
                pw1=pw1,
                c01=c01,
                c11=c11,
                lam2=lam2,
                pw2=pw2,
                c02=c02,
                c12=c12,
                n_bar=p.n_bar,
                inv_eps=1.0 / p.epsilon,
                omf=-(1.0 + p.rho),
                dt=float(dt),
                region=math.inf if p.beta_region is None else float(p.beta_region),
                implicit=float(p.theta_update == 'implicit'),
                nbar_joint=float(p.nbar_term == 'per_joint'),
                ff=float(p.velocity_feedforward),
            )
        )

    def predefined_time_gain(self, s: float, varpi: VarpiTerm) -> float:
        """
        Return the scalar that multiplies z in eqs. (27) and (46).

        -gamma/(sqrt2 T_rho) (2^(-alpha/2) varpi(s)/s + 2^(-beta/2) s^((beta-1)/2)), s = z^T z.
        """
        c = self.constants
        return float(
            predefined_time_gain(
                s,
                float(c[C.ca]),
                float(c[C.cb]),
                float(c[C.pb]),
                *varpi.constants(),
                float(c[C.region]),
            )
        )

    def adaptive_rate(
        self, theta: float, s1: float, S1_sq: float, s2: float, S2_sq: float
    ) -> float:
        """Return d theta_hat_i / dt of eq. (51)."""
        c = self.constants
        return float(
            adaptive_rate(
                theta,
                s1,
                S1_sq,
                s2,
                S2_sq,
                c[C.h1],
                c[C.h2],
                c[C.leak_a],
                c[C.leak_b],
                c[C.alpha],
                c[C.beta],
            )
        )

    def theta_step(self, theta: float, drive: float) -> float:
        """theta_hat_i(t_k+1) by the implicit update of eq. (51) (see :func:`theta_implicit`)."""
        c = self.constants
        return float(
            theta_implicit(theta, drive, c[C.dt], c[C.leak_a], c[C.leak_b], c[C.alpha], c[C.beta])
        )

    def compute(self, x, nbr, leader, G, centres, inv_w2, theta, M, Minv) -> ControlOutput:
        """One evaluation of the control law for a batch (see :func:`control_batch`)."""
        out = ControlOutput(nbr.shape[0], nbr.shape[3])
        if leader.ndim == 2:  # one sample shared by the batch: a (1, 2, n) view
            leader = leader.reshape(1, leader.shape[0], leader.shape[1])
        control_batch(
            x,
            nbr,
            leader,
            G,
            centres,
            inv_w2,
            self.constants,
            theta,
            M,
            Minv,
            out.W,
            out.theta_next,
        )
        return out


@kernel
def predefined_time_gain(s, ca, cb, pb, lam, power, c0, c1, region):
    """
    Return the predefined-time gain of eqs. (27) and (46).

    -gamma/(sqrt2 T_rho) (2^(-alpha/2) varpi(s)/s + 2^(-beta/2) s^((beta-1)/2)) (ca, cb and pb from
    :class:`Controller`, the varpi constants from :class:`VarpiTerm`); ``region``
    (``ControllerParams.beta_region``, inf for the paper's law) bounds s in the beta-term.
    """
    return -(ca * varpi_ratio(s, lam, power, c0, c1) + cb * min(s, region) ** pb)


@kernel
def adaptive_rate(theta, s1, S1_sq, s2, S2_sq, h1, h2, leak_a, leak_b, alpha, beta):
    """
    Return d theta_hat_i / dt of eq. (51).

    z1^T z1 ||S1||^2/(2 l1^2) + z2^T z2 ||S2||^2/(2 l2^2) - theta
    - 2^((1+alpha)/2) gamma/T_rho sig^alpha(theta) - 2^((1+beta)/2) gamma/T_rho sig^beta(theta).
    """
    return (
        s1 * S1_sq * h1
        + s2 * S2_sq * h2
        - theta
        - leak_a * sig(theta, alpha)
        - leak_b * sig(theta, beta)
    )


@kernel
def theta_implicit(theta, drive, dt, leak_a, leak_b, alpha, beta):
    """
    Return theta_hat_i(t_k+1) by the implicit step of eq. (51).

    The x solving x = theta + dt (drive - x - leak_a sig^alpha(x) - leak_b sig^beta(x)): eq. (51)
    with its data term ``drive`` = z1^T z1 ||S1||^2/(2 l1^2) + z2^T z2 ||S2||^2/(2 l2^2) at t_k and
    its leakage at t_k+1. The left side minus the right is odd and strictly increasing in x, so the
    root is unique, has the sign of c = theta + dt drive and |x| <= |c|/(1 + dt): from theta >= 0
    (drive >= 0) it stays >= 0, and the step is stable for any dt.

    Solved for y = |x|^alpha: with p = 1/alpha > 1,

        h(y) = (1 + dt) y^p + dt leak_a y + dt leak_b y^(p beta) - |c| = 0

    has no infinite slope at 0 (x^alpha's, which stalls Newton steps in x near 0) and is convex and
    increasing for y >= 0, so Newton steps from any y_0 with h(y_0) >= 0 decrease monotonically to
    the root. y_0 is the least of the three y at which one term alone reaches |c|; at the root the
    largest term is at least |c|/3, so y_0 is within a factor 3 of it: five evaluations of h on
    average reach it to rounding, at most eight (40 000 random (theta, drive), docs/paper.md).
    x = y^p then holds y's rounding times p: the root's own condition where the leak_a term
    dominates (within 4/alpha ulps, tested).
    """
    c = theta + dt * drive
    u = abs(c)
    if u == 0.0 or not u < math.inf:  # 0 stays 0; NaN and inf go on as they are
        return c
    p, pb = 1.0 / alpha, beta / alpha
    a, b, d = 1.0 + dt, dt * leak_a, dt * leak_b
    hi = u / a  # the bound on |x|
    y = min(hi**alpha, u / b, (u / d) ** (1.0 / pb))
    for _ in range(100):
        yp, ypb = y**p, y**pb
        h = a * yp + b * y + d * ypb - u
        if h <= 0.0:  # at the root, or past it by rounding
            break
        slope_y = a * p * yp + b * y + d * pb * ypb  # h'(y) y, from the powers at hand
        yn = y - h * y / slope_y
        if not yn < y:  # no further progress in floating point
            break
        y = yn
    return math.copysign(min(y**p, hi), c)


@kernel
def control_batch(x, nbr, leader, G, centres, inv_w2, c, theta, M, Minv, W, theta_next):
    """
    Compute the control law for every agent of a batch.

    Written into ``W`` and ``theta_next`` (see :class:`ControlOutput`). ``x`` = [q; q'] of the
    batch, flat (N n q's, then N n q''s); ``nbr`` (N, S, 2, n): (q_j, q_j') of each agent's S
    in-neighbour slots; ``leader`` (L, 2, n): (y_d, y_d') as agent i received it, row i if L = N,
    row 0 for every agent if L = 1 (one sample shared by the batch); ``G`` (N, 2 S + 3): slot
    weights a_ij (0 on padding), slot masks, b_i, d_i + b_i, m = dim v_{i,1}; ``centres``,
    ``inv_w2``: the RBF basis (:class:`~.rbf.RBFBasis`); ``c``: :attr:`Controller.constants`
    (slots :class:`Constants`); ``theta`` (N,); ``M``, ``Minv`` (N n, N n): the controller
    model's mass matrix and its inverse (block diagonal), or (N n, w) with w a multiple of n: the
    rows of the diagonal blocks, agent i's block in columns from (i n) mod w
    (:class:`~.arm.ChunkedTeam`).
    """
    ca, cb, pb, k0, h1, h2, la, lb = (
        c[C.ca],
        c[C.cb],
        c[C.pb],
        c[C.k0],
        c[C.h1],
        c[C.h2],
        c[C.leak_a],
        c[C.leak_b],
    )
    alpha, beta = c[C.alpha], c[C.beta]
    lam1, pw1, c01, c11 = c[C.lam1], c[C.pw1], c[C.c01], c[C.c11]
    lam2, pw2, c02, c12 = c[C.lam2], c[C.pw2], c[C.c02], c[C.c12]
    nbar, inv_eps, omf, dt, region = c[C.n_bar], c[C.inv_eps], c[C.omf], c[C.dt], c[C.region]
    implicit, nbar_joint, ff = c[C.implicit] != 0.0, c[C.nbar_joint] != 0.0, c[C.ff] != 0.0
    N, S, n = nbr.shape[0], nbr.shape[1], nbr.shape[3]
    off = N * n
    per_agent = leader.shape[0] > 1
    for i in range(N):
        li = i if per_agent else 0
        b, db, m = G[i, 2 * S + G_B], G[i, 2 * S + G_DB], G[i, 2 * S + G_M]
        base = i * n
        mb = base % M.shape[1]  # the first column of agent i's diagonal block in M and Minv
        # eq. (16): z_{i,1} = sum_j a_ij (y_i - y_j) + b_i (y_i - y_d)
        for j in range(n):
            e = 0.0
            for s in range(S):
                e += G[i, s] * (x[base + j] - nbr[i, s, 0, j])
            W[i, j] = e + b * (x[base + j] - leader[li, 0, j])
        # RBF inputs (eqs. 25, 38): v_{i,1} = [q_i, q_j (j in N_i), y_d if b_i > 0]; v_{i,2} =
        # [v_{i,1}, the matching velocities]. ||S||^2 needs ||v||^2 and sum(v)
        # (rbf.squared_norm_diagonal).
        sq, tq, sv, tv = 0.0, 0.0, 0.0, 0.0
        for j in range(n):
            p, r = x[base + j], x[off + base + j]
            sq += p * p
            tq += p
            sv += r * r
            tv += r
        for s in range(S):
            if G[i, S + s] != 0.0:
                for j in range(n):
                    p, r = nbr[i, s, 0, j], nbr[i, s, 1, j]
                    sq += p * p
                    tq += p
                    sv += r * r
                    tv += r
        if b > 0.0:
            for j in range(n):
                p, r = leader[li, 0, j], leader[li, 1, j]
                sq += p * p
                tq += p
                sv += r * r
                tv += r
        S1 = squared_norm_diagonal(sq, tq, m, centres, inv_w2)
        S2 = squared_norm_diagonal(sq + sv, tq + tv, 2.0 * m, centres, inv_w2)
        th = theta[i]
        s1 = 0.0
        for j in range(n):
            s1 += W[i, j] * W[i, j]
        # eq. (27): alpha_{i,1} = ((-(1+sigma)/2 + gain(s1)) z_{i,1} - theta r1 z_{i,1}) / (d_i +
        # b_i)
        k1 = (
            k0 + predefined_time_gain(s1, ca, cb, pb, lam1, pw1, c01, c11, region) - th * S1 * h1
        ) / db
        # eq. (16): z_{i,2} = x_{i,2} - alpha_{i,1}
        s2 = 0.0
        for j in range(n):
            a1 = k1 * W[i, j]
            # not in the paper: the heard velocities the consensus error needs (ControllerParams)
            if ff:
                u = b * leader[li, 1, j]
                for s in range(S):
                    u += G[i, s] * nbr[i, s, 1, j]
                a1 += u / db
            W[i, 2 * n + j] = a1
            z2 = x[off + base + j] - a1
            W[i, n + j] = z2
            s2 += z2 * z2
        # eq. (46): alpha_{i,2} = M_i a_i, a_i = (-(1+sigma)/2 + gain(s2) - theta r2) z_{i,2} -
        # (d_i + b_i) z_{i,1}; eq. (40) needs z2^T M^-1 alpha2 = z2^T a_i and z2^T M^-1 1
        k2 = k0 + predefined_time_gain(s2, ca, cb, pb, lam2, pw2, c02, c12, region) - th * S2 * h2
        za, zm = 0.0, 0.0
        for r in range(n):
            acc, row = 0.0, 0.0
            for col in range(n):
                acc += M[base + r, mb + col] * (k2 * W[i, n + col] - db * W[i, col])
                row += Minv[base + r, mb + col]
            W[i, 3 * n + r] = acc
            za += W[i, n + r] * (k2 * W[i, n + r] - db * W[i, r])
            zm += W[i, n + r] * row
        # eq. (40): omega_i = -(1+rho) (tanh(z2^T M^-1 alpha2 / eps) alpha2 + n_bar tanh(n_bar z2^T
        # M^-1 1 / eps) 1)
        f1 = omf * math.tanh(za * inv_eps)
        if (
            nbar_joint
        ):  # the per-joint reading: tanh(n_bar (M^-1 z2)_j / eps) (ControllerParams.nbar_term)
            for r in range(n):
                mz = 0.0
                for col in range(n):
                    mz += Minv[base + r, mb + col] * W[i, n + col]
                W[i, 4 * n + r] = W[i, 3 * n + r] * f1 + omf * nbar * math.tanh(
                    nbar * mz * inv_eps
                )
        else:
            f2 = omf * nbar * math.tanh(nbar * zm * inv_eps)
            for j in range(n):
                W[i, 4 * n + j] = W[i, 3 * n + j] * f1 + f2
        rate = adaptive_rate(th, s1, S1, s2, S2, h1, h2, la, lb, alpha, beta)  # eq. (51)
        W[i, 5 * n] = rate
        W[i, 5 * n + 1] = S1
        W[i, 5 * n + 2] = S2
        if (
            implicit
        ):  # the leakage at t_k+1: theta_hat keeps the continuous law's sign (theta_implicit)
            theta_next[i] = theta_implicit(
                th, s1 * S1 * h1 + s2 * S2 * h2, dt, la, lb, alpha, beta
            )
        else:  # forward Euler (ControllerParams.theta_update "euler")
            theta_next[i] = th + dt * rate
