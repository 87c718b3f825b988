"""Time signals: the leader reference y_d(t) (eq. 3) and the disturbance f_dis(t) (eq. 1).

Both are per-joint sinusoids ``offset + amplitude * sin(frequency * t + phase)``, evaluated
with scalar ``math.sin`` so that every process computes bit-identical values for the same t.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Sinusoid:
    """offset_j + amplitude_j sin(frequency_j t + phase_j), j = 1..n."""

    amplitude: tuple[float, ...]
    frequency: tuple[float, ...]
    phase: tuple[float, ...]
    offset: tuple[float, ...]

    @classmethod
    def zero(cls, n: int) -> "Sinusoid":
        z = (0.0,) * n
        return cls(z, z, z, z)

    @property
    def dim(self) -> int:
        return len(self.amplitude)

    def value_list(self, t: float) -> list[float]:
        return [o + a * math.sin(w * t + p) for a, w, p, o in zip(self.amplitude, self.frequency, self.phase, self.offset)]

    def rate_list(self, t: float) -> list[float]:
        return [a * w * math.cos(w * t + p) for a, w, p in zip(self.amplitude, self.frequency, self.phase)]

    def value(self, t: float) -> np.ndarray:
        return np.array(self.value_list(t))

    def rate(self, t: float) -> np.ndarray:
        """d/dt of :meth:`value`."""
        return np.array(self.rate_list(t))

    def sample(self, times) -> tuple[np.ndarray, np.ndarray]:
        """value and rate on a time grid, shapes (K, n), with the same scalar arithmetic."""
        return (np.array([self.value_list(float(t)) for t in times]).reshape(len(times), self.dim),
                np.array([self.rate_list(float(t)) for t in times]).reshape(len(times), self.dim))
