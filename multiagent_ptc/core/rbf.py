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
The Gaussian RBF basis of eq. (10); the controller needs only ||S(v)||^2 (eqs. 25, 38).

Centres are placed on the diagonal of the input space, u_k = c_k * (1, ..., 1), with the
c_k evenly spaced over a range (the choice documented in the README): then
||v - u_k||^2 = ||v||^2 - 2 c_k sum(v) + m c_k^2, so ||S||^2 needs only ||v||^2, sum(v)
and the input dimension m, whatever the number of neighbours that make up v.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import kernel


class RBFBasis:
    """q Gaussian nodes of width zeta, centres c_k * 1 (eq. 10)."""

    def __init__(self, centres, width: float):
        self.centres = np.ascontiguousarray(centres, dtype=float)
        self.width = float(width)
        self.inv_w2 = 1.0 / self.width**2

    @classmethod
    def evenly_spaced(cls, nodes: int, low: float, high: float, width: float) -> 'RBFBasis':
        return cls(np.linspace(low, high, nodes), width)

    def basis(self, v) -> np.ndarray:
        """S(v) itself for one input vector v (eq. 10), for tests and plots."""
        v = np.asarray(v, dtype=float)
        d2 = ((v[None, :] - self.centres[:, None]) ** 2).sum(axis=1)
        return np.exp(-d2 * self.inv_w2)

    def squared_norm(self, norm2: float, total: float, dim: float) -> float:
        """||S(v)||^2 from ||v||^2, sum(v) and m = dim v (see :func:`squared_norm_diagonal`)."""
        return float(
            squared_norm_diagonal(
                float(norm2), float(total), float(dim), self.centres, self.inv_w2
            )
        )


@kernel
def squared_norm_diagonal(norm2, total, m, centres, inv_w2):
    """
    Return ||S(v)||^2 of eq. (10) with centres on the diagonal.

    ||S(v)||^2 = sum_k exp(-2 ||v - c_k 1||^2 / zeta^2), from ||v||^2 = ``norm2``, sum(v) =
    ``total`` and m = dim v: ||v - c 1||^2 = ||v||^2 - 2 c sum(v) + m c^2.
    """
    acc = 0.0
    for k in range(centres.shape[0]):
        c = centres[k]
        acc += math.exp(-2.0 * inv_w2 * (norm2 - 2.0 * c * total + m * c * c))
    return acc
