"""The Gaussian RBF basis of eq. (10); the controller needs only ||S(v)||^2 (eqs. 25, 38).

Centres are placed on the diagonal of the input space, u_k = c_k * (1, ..., 1), with the
c_k evenly spaced over a range (the choice documented in the README): then
||v - u_k||^2 = ||v||^2 - 2 c_k sum(v) + m c_k^2, so ||S||^2 needs only ||v||^2, sum(v)
and the input dimension m, whatever the number of neighbours that make up v.
"""

from __future__ import annotations

import numpy as np


class RBFBasis:
    """q Gaussian nodes of width zeta, centres c_k * 1 (eq. 10)."""

    def __init__(self, centres, width: float):
        self.centres = np.asarray(centres, dtype=float)
        self.width = float(width)
        self._c = self.centres
        self._c2 = self.centres**2
        self._inv_w2 = 1.0 / self.width**2
        self._lin = self._c * (4.0 * self._inv_w2)

    @classmethod
    def evenly_spaced(cls, nodes: int, low: float, high: float, width: float) -> "RBFBasis":
        return cls(np.linspace(low, high, nodes), width)

    def basis(self, v) -> np.ndarray:
        """S(v) itself for one input vector v (eq. 10), for tests and plots."""
        v = np.asarray(v, dtype=float)
        d2 = ((v[None, :] - self.centres[:, None]) ** 2).sum(axis=1)
        return np.exp(-d2 * self._inv_w2)

    def offsets(self, dim) -> np.ndarray:
        """The part of the exponent that depends only on the input dimension m: -2 m c_k^2 / zeta^2.

        ``dim`` may be any array of dimensions; the result has one more axis (the nodes).
        """
        return np.asarray(dim, dtype=float)[..., None] * self._c2 * (-2.0 * self._inv_w2)

    def exponent_weights(self, dims, parts) -> np.ndarray:
        """Weights w with -2 ||v - u_k||^2 / zeta^2 = sum_j w[..., k, j] s_j for the statistics
        s = (sum(v_1), ..., sum(v_P), ||v_1||^2, ..., ||v_P||^2, 1) of P parts that make up v.

        ``parts`` (..., P): 1 where part p belongs to v, 0 where not; ``dims`` (...): m = dim v.
        From ||v - u_k||^2 = ||v||^2 - 2 c_k sum(v) + m c_k^2, ||v||^2 and sum(v) summed over the parts.
        Result shape (..., q, 2P + 1).
        """
        parts = np.asarray(parts, dtype=float)[..., None, :]  # (..., 1, P)
        lin = parts * self._lin[:, None]  # 4 c_k / zeta^2 per unit of sum(v)
        quad = np.broadcast_to(parts * (-2.0 * self._inv_w2), lin.shape)  # -2 / zeta^2 per unit of ||v||^2
        return np.concatenate((lin, quad, self.offsets(dims)[..., None]), axis=-1)

    def squared_norm_of_stats(self, stats, weights) -> np.ndarray:
        """||S(v)||^2 = sum_k exp(-2 ||v - u_k||^2 / zeta^2) from the statistics of :meth:`exponent_weights`.

        ``stats`` (..., 1, 2P + 1) broadcasts against ``weights`` (..., q, 2P + 1); reductions run over
        the last axis only (the same length for every batch size).
        """
        return np.add.reduce(np.exp(np.add.reduce(stats * weights, axis=-1)), axis=-1)

    def squared_norm(self, norm2, total, offsets) -> np.ndarray:
        """||S(v)||^2 from ``norm2`` = ||v||^2 and ``total`` = sum(v) (arrays of one shape) and ``offsets``
        from :meth:`offsets` for the matching input dimensions (v as a single part)."""
        norm2 = np.asarray(norm2, dtype=float)
        stats = np.stack((np.asarray(total, dtype=float), norm2, np.ones_like(norm2)), axis=-1)[..., None, :]
        offsets = np.asarray(offsets, dtype=float)
        lin = np.broadcast_to(self._lin, offsets.shape)
        quad = np.full(offsets.shape, -2.0 * self._inv_w2)
        return self.squared_norm_of_stats(stats, np.stack((lin, quad, offsets), axis=-1))
