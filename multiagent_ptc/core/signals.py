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
Time signals: the leader reference y_d(t) (eq. 3) and the disturbance f_dis(t) (eq. 1).

Both are per-joint sinusoids ``offset + amplitude * sin(frequency * t + phase)``, evaluated
with scalar ``math.sin`` so that every process computes bit-identical values for the same t.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np


@dataclass(frozen=True)
class Sinusoid:
    """offset_j + amplitude_j sin(frequency_j t + phase_j), j = 1..n."""

    amplitude: tuple[float, ...]
    frequency: tuple[float, ...]
    phase: tuple[float, ...]
    offset: tuple[float, ...]

    @classmethod
    def zero(cls, n: int) -> 'Sinusoid':
        z = (0.0,) * n
        return cls(z, z, z, z)

    @property
    def dim(self) -> int:
        return len(self.amplitude)

    def value_columns(self, times) -> list[list[float]]:
        """Return the value on a list of times, one list per joint."""
        sin = math.sin
        return [
            [o + a * sin(w * t + p) for t in times]
            for a, w, p, o in zip(self.amplitude, self.frequency, self.phase, self.offset)
        ]

    def rate_columns(self, times) -> list[list[float]]:
        """d/dt of :meth:`value_columns`."""
        cos = math.cos
        return [
            [a * w * cos(w * t + p) for t in times]
            for a, w, p in zip(self.amplitude, self.frequency, self.phase)
        ]

    def value_list(self, t: float) -> list[float]:
        return [c[0] for c in self.value_columns((t,))]

    def rate_list(self, t: float) -> list[float]:
        return [c[0] for c in self.rate_columns((t,))]

    def value(self, t: float) -> np.ndarray:
        return np.array(self.value_list(t))

    def rate(self, t: float) -> np.ndarray:
        """d/dt of :meth:`value`."""
        return np.array(self.rate_list(t))

    def sample(self, times) -> tuple[np.ndarray, np.ndarray]:
        """
        Return the value and rate on a time grid, shapes (K, n).

        With the same scalar arithmetic.
        """
        ts = [float(t) for t in times]
        K = len(ts)
        return (
            np.array(self.value_columns(ts)).reshape(self.dim, K).T.copy(),
            np.array(self.rate_columns(ts)).reshape(self.dim, K).T.copy(),
        )
