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
The communication graph of the team (Section II.A of the paper).

Followers are numbered 0..N-1 in code (1..N in the paper and in user-facing text).
``adjacency[i][j] = a_ij > 0`` means follower i hears follower j (edge e_ji);
``pinning[i] = b_i > 0`` means follower i hears the leader.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import ConfigError


@dataclass(frozen=True)
class CommunicationGraph:
    """Adjacency A (N x N), pinning B = diag(b) and everything derived from them."""

    adjacency: np.ndarray
    pinning: np.ndarray
    in_neighbours: tuple[tuple[int, ...], ...] = field(init=False)

    def __post_init__(self):
        A = np.array(self.adjacency, dtype=float)
        b = np.array(self.pinning, dtype=float)
        if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] < 1:
            raise ConfigError('graph.adjacency', 'must be a square N x N matrix', A.shape)
        N = A.shape[0]
        if b.shape != (N,):
            raise ConfigError(
                'graph.pinning', f'must be a list of {N} weights (one per follower)', b.tolist()
            )
        if not np.all(np.isfinite(A)) or np.any(A < 0):
            raise ConfigError('graph.adjacency', 'weights must be finite and >= 0', A.tolist())
        if not np.all(np.isfinite(b)) or np.any(b < 0):
            raise ConfigError('graph.pinning', 'weights must be finite and >= 0', b.tolist())
        if np.any(np.diag(A) != 0):
            raise ConfigError(
                'graph.adjacency',
                'self-loops are not allowed (diagonal must be 0)',
                np.diag(A).tolist(),
            )
        object.__setattr__(self, 'adjacency', A)
        object.__setattr__(self, 'pinning', b)
        object.__setattr__(
            self,
            'in_neighbours',
            tuple(tuple(int(j) for j in np.flatnonzero(A[i] > 0)) for i in range(N)),
        )
        unreachable = self.unreachable_followers()
        if unreachable:
            names = ', '.join(str(i + 1) for i in unreachable)
            raise ConfigError(
                'graph',
                f'every follower must be reachable from the leader; follower(s) {names} are not',
            )

    @property
    def size(self) -> int:
        """Return number of followers N."""
        return self.adjacency.shape[0]

    @property
    def in_degree(self) -> np.ndarray:
        """d_i = sum_j a_ij (Section II.A)."""
        return self.adjacency.sum(axis=1)

    @property
    def laplacian(self) -> np.ndarray:
        """L = D - A (Section II.A)."""
        return np.diag(self.in_degree) - self.adjacency

    @property
    def pinning_matrix(self) -> np.ndarray:
        """B = diag(b_1, ..., b_N)."""
        return np.diag(self.pinning)

    def min_singular_value(self) -> float:
        """sigma(L + B), the smallest singular value in Lemma 1 (eq. 4)."""
        return float(np.linalg.svd(self.laplacian + self.pinning_matrix, compute_uv=False).min())

    def out_neighbours(self, j: int) -> tuple[int, ...]:
        """Followers that hear follower j."""
        return tuple(int(i) for i in np.flatnonzero(self.adjacency[:, j] > 0))

    def unreachable_followers(self) -> list[int]:
        """Followers with no directed path from the leader (the spanning-tree check)."""
        reached = {int(i) for i in np.flatnonzero(self.pinning > 0)}
        frontier = list(reached)
        while frontier:
            j = frontier.pop()
            for i in self.out_neighbours(j):
                if i not in reached:
                    reached.add(i)
                    frontier.append(i)
        return [i for i in range(self.size) if i not in reached]

    def has_cycle(self) -> bool:
        """
        Return True if the follower graph has a directed cycle.

        Then lockstep needs round trips.
        """
        N = self.size
        state = [0] * N  # 0 new, 1 on stack, 2 done

        def visit(i: int) -> bool:
            state[i] = 1
            for j in self.in_neighbours[i]:
                if state[j] == 1 or (state[j] == 0 and visit(j)):
                    return True
            state[i] = 2
            return False

        return any(state[i] == 0 and visit(i) for i in range(N))
