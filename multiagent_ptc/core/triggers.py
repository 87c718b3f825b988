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
Event triggers behind one interface, per agent of a batch (eq. 40 and the baselines).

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

from dataclasses import dataclass
import math
import operator

import numpy as np


@dataclass(frozen=True)
class TriggerParams:
    """The ``trigger`` section of a scenario: which rule (``type``) and the constants of each."""

    # switching, fixed, relative, time, periodic, dynamic or dwell
    type: str  # noqa: A003 (the scenario key)
    rule: str  # per_joint or norm
    rho: float  # the switching threshold of eq. (40)
    n1: float
    n2: float
    D: float
    fixed_threshold: float  # the fixed threshold's m (default n2)
    relative_delta: float  # the relative threshold's delta (default rho)
    relative_offset: float  # the relative threshold's m (default n1)
    period_steps: int  # the periodic trigger's period (default 1)
    dynamic_lambda: float = 10.0  # the dynamic trigger's decay rate of eta (1/s)
    dynamic_theta: float = (
        0.01  # the dynamic trigger's weight of eta (s): fire when excess >= eta / theta
    )
    dwell_steps: int = 10  # the dwell trigger's least number of steps between two events


def _choose(condition, a, b):
    """Pick a or b: ``np.where`` for one float (a node's bounds; a sweep's take ``np.where``)."""
    return a if condition else b


class Trigger:
    """
    Base class.

    Held input, last event step, and the loop over agents; subclasses define :meth:`fires`.
    """

    name = 'trigger'

    def state(self) -> dict:
        """
        Return the trigger's own state beyond the held input and the event steps.

        A checkpoint keeps it; none for a static rule.
        """
        return {}

    def load_state(self, state: dict) -> None:
        """Put back what :meth:`state` gave."""

    def __init__(self, rule: str = 'per_joint'):
        if rule not in ('per_joint', 'norm'):
            raise ValueError(f'unknown trigger rule {rule!r}')
        self.rule = rule
        self._held: list[list[float]] = []
        self.last_event: list[int] = []

    def reset(self, agents: int, dof: int) -> None:
        self._held = [[0.0] * dof for _ in range(agents)]
        self._held_array = None
        self._limits = [None] * agents  # limits(held) per agent, set at each event
        self.last_event = [-1] * agents
        self.refused = [0] * agents  # events not sent because omega_i was not finite

    @property
    def held(self) -> np.ndarray:
        """
        Return the last transmitted (held) input tau_i of every agent, (N, n).

        Rebuilt only after an event; the array is never modified in place (treat it as read-only).
        """
        if self._held_array is None:
            self._held_array = np.array(self._held)
            self._held_array.flags.writeable = False
        return self._held_array

    def bound(self, t, where=_choose):
        """
        Return the threshold on |e| for a held input of size t (threshold rules).

        ``t`` a float; or an array of them with ``where=np.where`` (:class:`RowsTrigger`): the
        same formula, the same operations on each element, so the same floats.
        """
        raise NotImplementedError

    def limits(self, held: list[float]) -> list[float]:
        """
        Return the thresholds on |e| for a held input.

        bound(|tau_j|) per joint, or [bound(||tau||)] for the norm rule. They change only with tau,
        i.e. at events, so :meth:`update` keeps them per agent.
        """
        if self.rule == 'norm':
            return [self.bound(math.sqrt(sum(t * t for t in held)))]
        return [self.bound(abs(t)) for t in held]

    def fires(
        self, step: int, last_event: int, omega: list[float], held: list[float], limits=None
    ) -> bool:
        """
        Tell whether one agent transmits, given its omega_i and held tau_i (per joint).

        ``limits`` = :meth:`limits` of ``held`` if already known.
        """
        if limits is None:
            limits = self.limits(held)
        return self.fires_rows(step, [last_event], [omega], [held], [limits])[0]

    def fires_rows(self, step: int, last_events, omegas, helds, limits) -> list[bool]:
        """
        :meth:`fires` for every agent (rows of floats).

        |e_j| = |omega_j - tau_j| >= limit_j for some joint j (per_joint), or ||e|| >= limit
        (norm). An agent that never transmitted always does.
        """
        if self.rule == 'norm':
            return [
                last < 0 or math.sqrt(sum((w - t) * (w - t) for w, t in zip(om, h))) >= lim[0]
                for last, om, h, lim in zip(last_events, omegas, helds, limits)
            ]
        ge, sub = operator.ge, operator.sub
        return [
            last < 0 or any(map(ge, map(abs, map(sub, om, h)), lim))
            for last, om, h, lim in zip(last_events, omegas, helds, limits)
        ]

    def update(self, step: int, omega) -> list[bool]:
        """
        Decide this step's events for every agent, update the held input, return the event flags.

        An event whose omega_i has a NaN or inf is refused: no transmission, the held tau_i stays
        the last finite one, and ``refused[i]`` counts it.

        ``omega``: (N, n) array or N lists of n floats.
        """
        if isinstance(omega, np.ndarray):
            omega = omega.tolist()
        held, last, lim = self._held, self.last_event, self._limits
        flags = self.fires_rows(step, last, omega, held, lim)
        if True in flags:
            for i, fire in enumerate(flags):
                if fire and not all(map(math.isfinite, omega[i])):
                    # never transmit a non-finite input: keep the last finite one, count the
                    # refusal
                    flags[i] = False
                    self.refused[i] += 1
                elif fire:
                    held[i] = omega[i]
                    lim[i] = self.limits(omega[i])
                    last[i] = step
            self._held_array = None
        return flags


class SwitchingThreshold(Trigger):
    """
    The paper's switching threshold (eq. 40, cited as 41), with e = omega - tau.

    fire when |e| >= rho |tau| + n1 while |tau| < D (relative), or |e| >= n2 while |tau| >= D
    (fixed).
    """

    name = 'switching'

    def __init__(self, rho: float, n1: float, n2: float, D: float, rule: str = 'per_joint'):
        super().__init__(rule)
        self.rho, self.n1, self.n2, self.D = rho, n1, n2, D

    def bound(self, t, where=_choose):
        return where(t < self.D, self.rho * t + self.n1, self.n2)


class FixedThreshold(Trigger):
    """Fixed threshold: fire when |e| >= m (the paper's Ref. [21])."""

    name = 'fixed'

    def __init__(self, threshold: float, rule: str = 'per_joint'):
        super().__init__(rule)
        self.threshold = threshold

    def bound(self, t, where=_choose):
        return self.threshold


class RelativeThreshold(Trigger):
    """Relative threshold: fire when |e| >= delta |tau| + m (the paper's Ref. [22])."""

    name = 'relative'

    def __init__(self, delta: float, offset: float, rule: str = 'per_joint'):
        super().__init__(rule)
        self.delta, self.offset = delta, offset

    def bound(self, t, where=_choose):
        return self.delta * t + self.offset


class Periodic(Trigger):
    """
    Time-triggered: transmit every ``period`` steps.

    Period 1: every step, the classic baseline.
    """

    def __init__(self, period: int = 1):
        super().__init__('per_joint')
        self.period = int(period)
        self.name = 'time' if self.period == 1 else f'periodic_{self.period}'

    def limits(self, held):
        return None

    def fires_rows(self, step, last_events, omegas, helds, limits):
        return [last < 0 or step - last >= self.period for last in last_events]


class DynamicThreshold(SwitchingThreshold):
    """
    A dynamic event trigger (not in the paper.

    The dynamic rule of Girard, IEEE TAC 60(7), 2015, on the switching threshold of eq. (40)):
    agent i keeps an internal variable eta_i >= 0 and fires when

        theta_d * x_k >= eta_k,   x_k = max_j (|e_j| - b_j)   (per_joint; ||e|| - b for ``norm``),

    b_j the switching threshold of eq. (40) and e = omega - tau. Between samples

        eta_k+1 = max(0, (1 - lambda_d dt) eta_k - dt x_k),

    with x_k = -min_j b_j at an event (e is 0 after it). While |e| stays below the threshold eta
    grows (a credit of ~ b / lambda_d), and an excess of e beyond it is spent from the credit
    before an event is sent: the short excursions that a static threshold answers with a burst of
    events are absorbed, a lasting one still fires once eta is spent (eta = 0 is the static rule).
    The filter state eta lives in the trigger, so the nodes and the simulator run it alike.
    """

    name = 'dynamic'

    def __init__(
        self, rho, n1, n2, D, lam: float, theta: float, dt: float, rule: str = 'per_joint'
    ):
        super().__init__(rho, n1, n2, D, rule)
        self.lam, self.theta_d, self.dt = lam, theta, dt

    def reset(self, agents: int, dof: int) -> None:
        super().reset(agents, dof)
        self.eta = [0.0] * agents
        self._excess = [0.0] * agents

    def state(self) -> dict:
        return {'eta': [float(e) for e in self.eta]}

    def load_state(self, state: dict) -> None:
        eta = [float(e) for e in state['eta']]
        if len(eta) != len(self.eta):
            raise ValueError(f'{len(eta)} values of eta for {len(self.eta)} agents')
        self.eta = eta

    def fires_rows(self, step, last_events, omegas, helds, limits) -> list[bool]:
        out, excess, eta, th = [], self._excess, self.eta, self.theta_d
        for a, (last, om, h, lim) in enumerate(zip(last_events, omegas, helds, limits)):
            if last < 0:
                out.append(True)
                continue
            if self.rule == 'norm':
                x = math.sqrt(sum((w - t) * (w - t) for w, t in zip(om, h))) - lim[0]
            else:
                x = max(abs(w - t) - b for w, t, b in zip(om, h, lim))
            excess[a] = x
            out.append(th * x >= eta[a])
        return out

    def update(self, step: int, omega) -> list[bool]:
        flags = super().update(step, omega)
        keep, dt = max(0.0, 1.0 - self.lam * self.dt), self.dt
        for a, fired in enumerate(flags):
            x = -min(self._limits[a]) if fired else self._excess[a]
            self.eta[a] = max(0.0, keep * self.eta[a] - dt * x)
        return flags


class DwellThreshold(SwitchingThreshold):
    """
    The switching threshold of eq. (40) with a dwell time (not in the paper).

    A time-regularized event trigger (Tabuada, IEEE TAC 52(9), 2007, and Heemels et al., CDC
    2012): agent i fires at step k when

        k - k_last >= h   and   the switching rule fires (|e_j| >= b_j for some joint j),

    h = ``dwell`` steps and k_last the step of its last event. The held tau_i between events is a
    zero-order hold of omega_i, and the sampled loop tolerates holds of several steps at about the
    time-triggered error (the slowest stable periodic update sends few messages); within a hold,
    omega_i rings with the loop's own motion, so a static threshold small enough to keep the
    error answers it with bursts of events a few steps apart. The dwell cuts
    those bursts to one event per h steps, while a slowly changing omega_i still waits for the
    threshold, i.e. is held longer than h. h must stay below the slowest stable periodic hold
    (benchmarks/trigger_study.py --dwell). No state beyond the last event step, which every
    trigger keeps (h = 1 is the switching rule).
    """

    name = 'dwell'

    def __init__(self, rho, n1, n2, D, dwell: int, rule: str = 'per_joint'):
        super().__init__(rho, n1, n2, D, rule)
        self.dwell = int(dwell)

    def fires_rows(self, step, last_events, omegas, helds, limits) -> list[bool]:
        h = self.dwell
        out = super().fires_rows(step, last_events, omegas, helds, limits)
        return [last < 0 or (fire and step - last >= h) for last, fire in zip(last_events, out)]


class RowsTrigger:
    """
    A static per-joint threshold rule or a periodic one, on arrays, for a large batch.

    Switching, fixed or relative, for the runs of a sweep (core/agent.py): the test of
    :meth:`Trigger.fires_rows` and the update of :meth:`Trigger.update` on arrays, the thresholds
    of each event from the rule's own :meth:`Trigger.bound` on arrays. The same comparisons of the
    same floats, so the same events.
    """

    def __init__(self, rule: Trigger):
        self.rule, self.name = rule, rule.name

    @staticmethod
    def supports(rule: Trigger) -> bool:
        """Whether the rule is one this class runs (not the norm rule, not the dynamic trigger)."""
        return (
            type(rule) in (SwitchingThreshold, FixedThreshold, RelativeThreshold, Periodic)
            and rule.rule == 'per_joint'
        )

    def reset(self, agents: int, dof: int) -> None:
        self.held = np.zeros((agents, dof))
        self.held.flags.writeable = False
        self._limits = np.full((agents, dof), np.inf)  # before the first event: fire anyway
        self.last_event = np.full(agents, -1)
        self.refused = np.zeros(agents, dtype=int)

    def update(self, step: int, omega: np.ndarray) -> np.ndarray:
        """
        Apply :meth:`Trigger.update` to every agent; return the event flags (N,).

        ``held`` is a new array after an event.
        """
        last = self.last_event
        if isinstance(self.rule, Periodic):
            flags = (last < 0) | (step - last >= self.rule.period)
        else:
            flags = (last < 0) | (np.abs(omega - self.held) >= self._limits).any(axis=1)
        if flags.any():
            finite = np.isfinite(omega).all(axis=1)
            self.refused += flags & ~finite  # never send a non-finite input (see Trigger.update)
            flags &= finite
            fired = np.flatnonzero(flags)
            held = self.held.copy()
            held[fired] = omega[fired]
            held.flags.writeable = False
            self.held = held
            last[fired] = step
            if not isinstance(self.rule, Periodic):  # Trigger.limits of the per_joint rule
                self._limits[fired] = self.rule.bound(np.abs(omega[fired]), np.where)
        return flags


def make_trigger(spec: TriggerParams, dt: float = 0.001) -> Trigger:
    """
    Return a trigger from a validated ``trigger`` section of a scenario (``dt``.

    The control period, which the dynamic trigger's filter steps with).
    """
    kind, rule = spec.type, spec.rule
    if kind == 'switching':
        return SwitchingThreshold(spec.rho, spec.n1, spec.n2, spec.D, rule)
    if kind == 'fixed':
        return FixedThreshold(spec.fixed_threshold, rule)
    if kind == 'relative':
        return RelativeThreshold(spec.relative_delta, spec.relative_offset, rule)
    if kind == 'time':
        return Periodic(1)
    if kind == 'periodic':
        return Periodic(spec.period_steps)
    if kind == 'dynamic':
        return DynamicThreshold(
            spec.rho, spec.n1, spec.n2, spec.D, spec.dynamic_lambda, spec.dynamic_theta, dt, rule
        )
    if kind == 'dwell':
        return DwellThreshold(spec.rho, spec.n1, spec.n2, spec.D, spec.dwell_steps, rule)
    raise ValueError(f'unknown trigger type {kind!r}')
