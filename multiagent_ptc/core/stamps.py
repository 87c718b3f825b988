"""
Stamps and steps: every message of a run is stamped with simulated time t_k = k dt (both modes).

The one conversion each way, used by the nodes, the input checks and the bag readers.
"""

from __future__ import annotations

GRID_TOLERANCE_NS = 1000
"""A stamp within 1 us of k dt is on the step grid (float products k dt differ by far less)."""


def stamp_ns(k: int, dt: float) -> int:
    """Return simulated time of step k in nanoseconds."""
    return int(round(k * dt * 1e9))


def step_of(ns: int, dt: float) -> int | None:
    """
    Return the step of a stamp, or None if it is negative or off the grid.

    Off the grid: more than :data:`GRID_TOLERANCE_NS` away (a received message may come from
    anywhere).
    """
    if ns < 0:
        return None
    k = int(round(ns / (dt * 1e9)))
    if abs(ns - int(round(k * (dt * 1e9)))) > GRID_TOLERANCE_NS:
        return None
    return k
