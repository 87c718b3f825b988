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
Stamps and steps: every message of a run is stamped with simulated time t_k = k dt (both modes).

The one conversion each way, used by the nodes, the input checks and the bag readers.
"""

from __future__ import annotations

NS_PER_S = 1_000_000_000
"""Nanoseconds per second: a ROS time's (sec, nanosec) split and its stamps in ns."""

GRID_TOLERANCE_NS = 1000
"""A stamp within 1 us of k dt is on the step grid (float products k dt differ by far less)."""


def stamp_ns(k: int, dt: float) -> int:
    """Return simulated time of step k in nanoseconds."""
    return int(round(k * dt * NS_PER_S))


def step_of(ns: int, dt: float) -> int | None:
    """
    Return the step of a stamp, or None if it is negative or off the grid.

    Off the grid: more than :data:`GRID_TOLERANCE_NS` away (a received message may come from
    anywhere).
    """
    if ns < 0:
        return None
    k = int(round(ns / (dt * NS_PER_S)))
    if abs(ns - int(round(k * (dt * NS_PER_S)))) > GRID_TOLERANCE_NS:
        return None
    return k
