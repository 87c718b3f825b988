"""Event triggers behind one interface, per agent of a batch (eq. 40 and the baselines).

A trigger holds, per agent, the transmitted (held) input tau_i(t) = omega_i(t_k) and the
step of the last event. At every sample it is handed omega_i and decides, once per step,
whether agent i transmits; an agent that has never transmitted always does.

``rule`` chooses how a vector input is tested: ``per_joint`` (default: every joint has its own
threshold, as the componentwise bound of eq. 42 needs; an event sends the whole vector when any
joint fires) or ``norm`` (the threshold applied to ||e|| and ||tau||).

The rules run on Python floats: for the few numbers of a team step this is several times
cheaper than NumPy calls, and it reads like the paper.
"""

from __future__ import annotations

import math

import numpy as np


class Trigger:
    """Base class: held input, last event step, and the loop over agents; subclasses define :meth:`fires`."""

    name = "trigger"

    def __init__(self, rule: str = "per_joint"):
        if rule not in ("per_joint", "norm"):
            raise ValueError(f"unknown trigger rule {rule!r}")
        self.rule = rule
        self._held: list[list[float]] = []
        self.last_event: list[int] = []

    def reset(self, agents: int, dof: int) -> None:
        self._held = [[0.0] * dof for _ in range(agents)]
        self.last_event = [-1] * agents

    @property
    def held(self) -> np.ndarray:
        """The held (last transmitted) input tau_i of every agent, (N, n)."""
        return np.array(self._held)

    def bound(self, t: float) -> float:
        """The threshold on |e| for a held input of size t (threshold rules)."""
        raise NotImplementedError

    def fires(self, step: int, last_event: int, omega: list[float], held: list[float]) -> bool:
        """Whether one agent transmits, given its omega_i and held tau_i (per joint)."""
        bound = self.bound
        if self.rule == "norm":
            e2 = sum((w - t) * (w - t) for w, t in zip(omega, held))
            return math.sqrt(e2) >= bound(math.sqrt(sum(t * t for t in held)))
        for w, t in zip(omega, held):
            if abs(w - t) >= bound(abs(t)):
                return True
        return False

    def update(self, step: int, omega: np.ndarray) -> list[bool]:
        """Decide this step's events for every agent, update the held input, return the event flags."""
        flags = []
        for i, om in enumerate(omega.tolist()):
            last = self.last_event[i]
            fire = last < 0 or self.fires(step, last, om, self._held[i])
            if fire:
                self._held[i] = om
                self.last_event[i] = step
            flags.append(fire)
        return flags


class SwitchingThreshold(Trigger):
    """The paper's switching threshold (eq. 40, cited as 41), with e = omega - tau:

    fire when |e| >= rho |tau| + n1 while |tau| < D (relative), or |e| >= n2 while |tau| >= D (fixed).
    """

    name = "switching"

    def __init__(self, rho: float, n1: float, n2: float, D: float, rule: str = "per_joint"):
        super().__init__(rule)
        self.rho, self.n1, self.n2, self.D = rho, n1, n2, D

    def bound(self, t: float) -> float:
        return self.rho * t + self.n1 if t < self.D else self.n2


class FixedThreshold(Trigger):
    """Fixed threshold: fire when |e| >= m (the paper's Ref. [21])."""

    name = "fixed"

    def __init__(self, threshold: float, rule: str = "per_joint"):
        super().__init__(rule)
        self.threshold = threshold

    def bound(self, t: float) -> float:
        return self.threshold


class RelativeThreshold(Trigger):
    """Relative threshold: fire when |e| >= delta |tau| + m (the paper's Ref. [22])."""

    name = "relative"

    def __init__(self, delta: float, offset: float, rule: str = "per_joint"):
        super().__init__(rule)
        self.delta, self.offset = delta, offset

    def bound(self, t: float) -> float:
        return self.delta * t + self.offset


class Periodic(Trigger):
    """Time-triggered: transmit every ``period`` steps (period 1: every step, the classic baseline)."""

    def __init__(self, period: int = 1):
        super().__init__("per_joint")
        self.period = int(period)
        self.name = "time" if self.period == 1 else f"periodic_{self.period}"

    def fires(self, step, last_event, omega, held):
        return step - last_event >= self.period


def make_trigger(spec: dict) -> Trigger:
    """A trigger from a validated ``trigger`` section of a scenario."""
    kind = spec["type"]
    rule = spec.get("rule", "per_joint")
    if kind == "switching":
        return SwitchingThreshold(spec["rho"], spec["n1"], spec["n2"], spec["D"], rule)
    if kind == "fixed":
        return FixedThreshold(spec["fixed_threshold"], rule)
    if kind == "relative":
        return RelativeThreshold(spec["relative_delta"], spec["relative_offset"], rule)
    if kind == "time":
        return Periodic(1)
    if kind == "periodic":
        return Periodic(spec["period_steps"])
    raise ValueError(f"unknown trigger type {kind!r}")
