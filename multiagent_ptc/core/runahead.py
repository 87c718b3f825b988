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
The run-ahead rules.

How far apart in steps the nodes of a lockstep run can be, and every bound derived from that (queue
depths, the checkpoint lag, the samples a follower keeps). Pure.

The one bound is :attr:`RunAhead.lead` = window + agents: how many steps a legitimate in-neighbour
(or the leader) can be ahead of a follower: the leader publishes step k only when every follower
has reported step k - window, and a follower that is d <= agents hops from the leader is at most d
steps ahead of it (each follower waits for its in-neighbours' states). Everything else here is
that bound plus a margin whose reason is written next to it.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

RECORDER_LAG = 0.25
"""Lockstep, recorded: seconds of team time the recorder's newest flushed step may be behind the
leader (:meth:`RunAhead.recorder_lead`). Half of the 0.5 s a SIGKILLed recorder may lose at most:
the leader holds the team at this bound, so the loss is at most the bound itself."""

MIN_TOPIC_DEPTH = 1000
"""The least keep-last depth of a run's topics, whatever the window (cheap; generous for few)."""


def topic_depth(window: int) -> int:
    """
    Return the keep-last depth of a run's topics (transient local).

    4 windows, the window part of the future bound (:attr:`RunAhead.future`), at least
    :data:`MIN_TOPIC_DEPTH`; so a late or restarted reader gets the history it recomputes from
    (:attr:`RunAhead.restart_reach` steps back, as long as that is below this depth: agents <= 2
    window - 2, or agents <= 1000 - 2 window - 2).
    """
    return max(MIN_TOPIC_DEPTH, 4 * int(window))


@dataclass(frozen=True)
class RunAhead:
    """
    The run-ahead bounds of a run with ``window`` and ``agents`` followers.

    ``window``: the leader's run-ahead window, in steps.
    """

    window: int
    agents: int

    @property
    def lead(self) -> int:
        """
        Return how many steps an in-neighbour or the leader can be ahead of a follower.

        A legitimate one; see the module docstring.
        """
        return self.window + self.agents

    @property
    def startup_steps(self) -> int:
        """
        Lockstep: the steps a node may still be held by the team's start-up.

        The leader publishes steps 0 .. window - 1 and holds step ``window`` until every follower
        has reported once: the team's start barrier, which waits for the slowest node's discovery
        and start-up wait (seconds on a loaded machine). A follower is at most ``lead`` steps past
        the leader, so up to step ``lead`` every wait (of a follower, of the recorder) may be that
        barrier, bounded by the start-up timeout rather than the plain one.
        """
        return self.lead

    @property
    def future(self) -> int:
        """
        Lockstep.

        A received stamp more than this many steps ahead of the follower's step is rejected
        (``future_stamp``, core/inputs.py): the lead plus three windows of slack, so that only a
        sender that is not playing by the rules is ever rejected, never a legitimate one.
        """
        return self.lead + 3 * self.window

    @property
    def checkpoint_lag(self) -> int:
        """
        Lockstep.

        A follower's checkpoint file holds its newest snapshot at least this many steps old.
        Published is not delivered (the last messages of a killed process may never have left it);
        an out-neighbour is at most ``lead`` steps behind and has used every state before its own
        step, so everything older than ``lead`` + 1 steps was delivered; + 1 step of margin.
        """
        return self.lead + 2

    @property
    def restart_reach(self) -> int:
        """
        How far back a restarted follower recomputes (and sends again).

        Its checkpoint is up to ``checkpoint_lag`` plus ``checkpoint_every`` (<= window) steps old.
        """
        return self.checkpoint_lag + self.window

    @property
    def consumed_keep(self) -> int:
        """
        Lockstep.

        The steps of used samples a follower keeps to recognise a restarted in-neighbour's repeats
        by value: ``restart_reach`` plus 2 steps of margin.
        """
        return self.restart_reach + 2

    @property
    def prune(self) -> int:
        """
        Realtime.

        A follower keeps the received samples of the last 2 windows of steps (bounded memory; the
        newest sample is always kept, a silent input holds it).
        """
        return 2 * self.window

    @property
    def topic_depth(self) -> int:
        """Return the keep-last depth of the run's topics (:func:`topic_depth`)."""
        return topic_depth(self.window)

    def recorder_lead(self, dt: float) -> int:
        """
        Lockstep, recorded.

        The leader publishes step k only when the recorder has flushed every state and reference up
        to step k - this (so a SIGKILLed recorder loses at most this many steps of the team's
        time): :data:`RECORDER_LAG` seconds, and at least 2 windows (the followers' own spread
        behind the leader, with a window of slack, so the recorder alone rarely holds the team).
        """
        return max(math.ceil(RECORDER_LAG / dt - 1e-9), 2 * self.window)

    @property
    def recorder_depth(self) -> int:
        """
        Return the recorder's keep-last depth.

        10 times the topics' (it writes every message to disk while it receives; a slow write must
        not cost it a message).
        """
        return 10 * self.topic_depth
