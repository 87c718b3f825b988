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
The realtime pacing loop: step k at wall-clock time start + k dt, or skip it when its time is gone.

One loop for a follower process and for a host of followers (nodes/follower.py, nodes/host.py).
"""

from __future__ import annotations

import time
from typing import Callable


def due(start: float, k: int, dt: float) -> float:
    """Return the wall-clock time (epoch seconds) of step k of a run started at ``start``."""
    return start + k * dt


def lateness(start: float, k: int, dt: float, now: float) -> float:
    """Return how long after its time ``now`` is for step k, in steps (0.3: a third of one)."""
    return (now - due(start, k, dt)) / dt


def pace_realtime(
    start: float,
    k0: int,
    K: int,
    dt: float,
    spin: Callable[[float], None],
    coast: Callable[[int, bool], None],
    step: Callable[[int], None],
    clock: Callable[[], float] = time.time,
) -> None:
    """
    Run steps k0 .. K-1 on the wall clock: step k not before ``start + k dt``.

    ``spin(seconds)`` waits (for messages) at most that long, ``step(k)`` computes step k,
    ``coast(k, first)`` skips it (``first``: the first of a run of skipped steps). A step whose
    whole period has passed before it could start (the process was late: a loaded machine, a slow
    start) is skipped, so that a late follower catches up with the wall clock instead of
    stretching its time: its arm moves on under the held tau, as a real arm does under its last
    command, and the team's clocks stay together. The steps to skip are the ones gone when the
    loop looks, and the step after them is computed however long coasting them took: every pass
    computes a step, also where coasting costs more than a period. ``clock``: epoch seconds
    (``time.time``).
    """
    k = k0
    while k < K:
        target = due(start, k, dt)
        while (now := clock()) < target:
            spin(min(0.05, target - now))
        gone = min(int((now - start) / dt), K) - k  # steps k .. k + gone - 1: their periods passed
        for j in range(gone):
            coast(k + j, j == 0)
        k += max(gone, 0)
        if k < K:
            step(k)
            k += 1
