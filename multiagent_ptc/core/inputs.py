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
Validation of the inputs a follower receives: a neighbour's joint state or the leader's reference.

Pure (no rclpy): each received ``sensor_msgs/JointState`` goes to :meth:`InputCheck.check` as plain
values (from the follower's inbox, :class:`~.inbox.Link`), which gives back either
:class:`Accepted` ``(k, q, v)`` or :class:`Rejected` with one reason out of a fixed set, checked in
this order (the first that applies is the one counted):

``sender``
    ``header.frame_id`` is not the sender this topic belongs to (``follower_<j>`` on
    ``/follower_<j>/joint_states``, ``leader`` on ``/leader/reference``): the message comes from
    a node that is not this follower's in-neighbour (or the leader). Publisher GIDs would identify
    the writer itself, but rclpy's EventsExecutor, which the nodes use, crashes on subscription
    callbacks that take ``(msg, info)``; so the sender is identified by the frame_id the nodes
    stamp on every message. That catches a misconfigured or replaying node, not a malicious one
    that forges it.
``joint_count``
    ``name``, ``position`` or ``velocity`` does not have exactly one entry per joint of the
    scenario.
``joint_names``
    ``name`` is not the scenario's joint names in the scenario's order (no reordering by name).
``non_finite``
    a position or velocity is NaN or +-inf (``effort`` is not checked: the follower does not use
    it).
``out_of_range``
    a position or velocity is finite but larger in magnitude than ``limit`` (the follower passes
    the scenario's ``simulation.max_state``, the bound it holds its own state to): such a value
    would overflow the control law (z^T z to inf) and make tau non-finite.
``stale_stamp``
    the stamp is not on the step grid (:func:`~.stamps.step_of`: more than 1 us away from a
    multiple of dt, or negative), or its step k = round(t / dt) is too old: in lockstep, a step the
    follower has already consumed (k < the step it is at); in realtime, more than ``horizon``
    seconds behind the follower's clock.
``future_stamp``
    the step is too far ahead: in lockstep more than :attr:`~.runahead.RunAhead.future` steps ahead
    of the step the follower is at (a legitimate in-neighbour is never more than
    :attr:`~.runahead.RunAhead.lead` steps ahead; core/runahead.py has both and their reasons); in
    realtime more than ``horizon`` seconds ahead of the follower's clock (the nodes' clocks may
    start a few seconds apart when ``start_at`` is 0, so the step bound of lockstep does not apply
    there).

So a stamp is accepted iff it is on the grid and ``now - behind <= k <= now + ahead``, with
(behind, ahead) = (0, RunAhead.future) in lockstep and (horizon/dt, horizon/dt) in realtime.

A content rejection (``joint_count``, ``joint_names``, ``non_finite``, ``out_of_range``) of a
message whose frame_id and stamp are fine still names the step it was meant for
(:attr:`Rejected.step`): in lockstep the follower then uses the sender's last good sample for that
step instead of waiting for a message that will not come (:class:`~.inbox.Link`). A ``sender`` or
stamp rejection says nothing about the real sender's step, so the follower goes on waiting for it
(and fails with a clear error after its ``timeout`` if it never comes).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from .modes import LOCKSTEP, RUN_MODES
from .runahead import RunAhead
from .stamps import step_of

REASONS = (
    'non_finite',
    'out_of_range',
    'joint_count',
    'joint_names',
    'stale_stamp',
    'future_stamp',
    'sender',
)
"""Every reason a message can be rejected for (the diagnostics report one counter per reason)."""

CONTENT_REASONS = ('joint_count', 'joint_names', 'non_finite', 'out_of_range')


@dataclass(frozen=True)
class Accepted:
    k: int
    q: np.ndarray
    v: np.ndarray

    ok = True


@dataclass(frozen=True)
class Rejected:
    reason: str  # one of REASONS
    detail: str  # for the log line, e.g. "position[1] = nan"
    step: int | None = (
        None  # content rejections with a good stamp: the step the message was meant for
    )

    ok = False


class InputCheck:
    """
    The checks for one input stream (one neighbour's joint states, or the leader's reference).

    ``joint_names``: the scenario's joint names, in order; ``dt``: the step [s]; ``window``: the
    lockstep run-ahead window [steps]; ``sender``: the frame_id this stream's messages must carry;
    ``mode``: ``lockstep`` or ``realtime``; ``agents``: the team size (widens the lockstep future
    bound); ``horizon``: realtime only, seconds a stamp may be behind or ahead of the follower's
    clock.
    """

    def __init__(
        self,
        joint_names,
        dt: float,
        window: int,
        sender: str,
        mode: str = 'lockstep',
        agents: int = 1,
        horizon: float = 5.0,
        limit: float = math.inf,
    ):
        if mode not in RUN_MODES:
            raise ValueError(f'mode must be one of {RUN_MODES}, not {mode!r}')
        if not dt > 0 or window < 1 or not horizon > 0:
            raise ValueError('dt and horizon must be > 0 and window >= 1')
        self.names = list(joint_names)
        self.n = len(self.names)
        self.dt = float(dt)
        self.sender = sender
        self.mode = mode
        self.limit = float(limit)
        if mode == LOCKSTEP:
            self.behind, self.ahead = 0, RunAhead(int(window), int(agents)).future
        else:
            self.behind = self.ahead = max(1, int(math.ceil(horizon / self.dt)))

    def _stamp(self, stamp_ns: int, now: int) -> tuple[int | None, Rejected | None]:
        k = step_of(stamp_ns, self.dt)
        if k is None:
            return None, Rejected(
                'stale_stamp', f'stamp {stamp_ns} ns is not on the {self.dt:g} s step grid'
            )
        if k < now - self.behind:
            return None, Rejected(
                'stale_stamp',
                f'step {k} is older than step {now - self.behind} '
                + (
                    '(already consumed)'
                    if self.mode == LOCKSTEP
                    else f'(follower at step {now})'
                ),
            )
        if k > now + self.ahead:
            return None, Rejected(
                'future_stamp', f'step {k} is more than {self.ahead} steps ahead of step {now}'
            )
        return k, None

    def check(self, stamp_ns: int, frame_id: str, names, position, velocity, now: int):
        """
        Accepted(k, q, v) or Rejected(reason, detail, step).

        ``now``: the step the follower is at (lockstep: the step it waits for or computes;
        realtime: its wall-clock step).
        """
        if frame_id != self.sender:
            return Rejected('sender', f'frame_id {frame_id!r}, expected {self.sender!r}')
        names = list(names)
        if len(names) != self.n or len(position) != self.n or len(velocity) != self.n:
            why = Rejected(
                'joint_count',
                f'{len(names)} names, {len(position)} positions, {len(velocity)} velocities; '
                f'expected {self.n} of each',
            )
        elif names != self.names:
            why = Rejected('joint_names', f'names {names}, expected {self.names}')
        else:
            q = np.array(position, dtype=float)
            v = np.array(velocity, dtype=float)
            finite = np.isfinite(q).all() and np.isfinite(v).all()
            if (
                finite
                and np.abs(q).max(initial=0.0) <= self.limit
                and np.abs(v).max(initial=0.0) <= self.limit
            ):
                k, bad = self._stamp(stamp_ns, now)
                return bad if bad is not None else Accepted(k, q, v)
            if not finite:
                field, arr = ('position', q) if not np.isfinite(q).all() else ('velocity', v)
                idx = int(np.flatnonzero(~np.isfinite(arr))[0])
                why = Rejected('non_finite', f'{field}[{idx}] = {float(arr[idx])}')
            else:
                field, arr = (
                    ('position', q) if np.abs(q).max(initial=0.0) > self.limit else ('velocity', v)
                )
                idx = int(np.argmax(np.abs(arr)))
                why = Rejected(
                    'out_of_range',
                    f'{field}[{idx}] = {float(arr[idx]):.3g} exceeds {self.limit:g}',
                )
        k, bad = self._stamp(stamp_ns, now)
        return why if bad is not None else Rejected(why.reason, why.detail, k)
