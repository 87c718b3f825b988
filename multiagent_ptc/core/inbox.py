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
A follower's inbox: every message it receives, from arrival to "the input of step k". Pure.

One :class:`Link` per incoming link (in-neighbour j, or the leader: sender :data:`~.outage.LEADER`)
takes each message through the same pipeline, in this order:

1. injected loss (:class:`~.loss.Dropper`, ``drop_rate``): a dropped message is as if it never
   arrived (counted ``dropped``);
2. the scenario's outages (:mod:`~.outage`): a message of a step its link is cut at is dropped on
   arrival (counted ``cut``), as if the link had carried nothing;
3. the checks (:class:`~.inputs.InputCheck`): an accepted sample is buffered by its step; a
   rejected message is counted per reason, unless it is a harmless old one: history from before
   this process's first step (``history_skipped``: a resumed follower) or, in lockstep, a
   restarted in-neighbour sending again a sample this follower has already used, recognised by its
   values (``repeated``). Rejected messages do not count as "heard from".

:meth:`Link.input` gives the input of step k, by the rule of the run's mode:

``lockstep`` (a follower node; :meth:`Link.ready` first): the link cut at step k -> the held
  sample (the hold rule, :func:`~.outage.hold`, as the in-process simulator); step k's message
  rejected for its content and no good one arrived -> the last good sample, counted ``held`` (a
  rejection for the sender or the stamp names no step of the real sender: the follower waits for
  it as usual); else step k's own sample. Holding is bounded: after ``stale_after`` seconds of
  steps held in a row (:attr:`Inbox.max_held`) :meth:`Inbox.starved` names the link, and the node
  stops.
``realtime`` (a follower node): the newest sample of step <= k (what existed at t_k), counted
  ``late`` if it is not step k's own; the initial sample while there is none. A link without a new
  good sample (silent, or sending only rejected messages) holds its newest one; :meth:`Inbox.watch`
  reports it stale after ``stale_after`` seconds, with its rejections, and back.
``bag`` (``multiagent-ptc rerun``, samples given by :meth:`Link.put`): the link cut at step k ->
  the held sample, else the realtime rule (in a lockstep bag: step k's own sample).

The held sample and the last good sample are one: what the receiver used at its last step, at first
the sender's initial sample from the scenario (:func:`~.outage.initial_sample`).

:class:`Inbox` holds one follower's links, the leader's being one more when b_i > 0, and hands
the inputs of step k to :meth:`~.agent.AgentBatch.step`.
"""

from __future__ import annotations

import math

import numpy as np

from .inputs import InputCheck, REASONS
from .loss import Dropper
from .modes import BAG, LOCKSTEP, REALTIME
from .outage import hold, initial_sample, LEADER
from .runahead import RunAhead
from .stamps import step_of

COUNTERS = ('dropped', 'cut', 'held', 'repeated', 'history_skipped', 'late', 'stale')
"""The counters of a link (and, summed, of an inbox) besides ``rejected`` (one per reason)."""


def sender_name(sender: int) -> str:
    """Return the frame_id a sender stamps on its messages: ``follower_<j + 1>`` or ``leader``."""
    return 'leader' if sender == LEADER else f'follower_{sender + 1}'


def newest_step(steps, k: int) -> int | None:
    """Return the newest of ``steps`` (any order) that is <= k, or None if there is none."""
    best = None
    for s in steps:
        if s <= k and (best is None or s > best):
            best = s
    return best


class Link:
    """
    One incoming link of one follower.

    Its messages, its rule for the input of step k, its counters.

    ``sender``: 0-based follower index or LEADER; ``initial``: the (2, n) sample before any;
    ``mode``: LOCKSTEP, REALTIME or BAG; ``runahead``: the run's bounds (the samples kept);
    ``outages`` and ``receiver`` (0-based): the cut steps of the link; ``check``: the InputCheck of
    :meth:`receive` (None for BAG); ``dropper``: injected loss or None; ``start_step``: this
    process's first step; ``repeats``: recognise a restarted sender's repeats (lockstep).
    """

    def __init__(
        self,
        sender: int,
        initial,
        mode: str,
        runahead: RunAhead,
        *,
        outages=None,
        receiver: int = 0,
        check: InputCheck | None = None,
        dropper: Dropper | None = None,
        start_step: int = 0,
        repeats: bool = False,
    ):
        if mode not in (LOCKSTEP, REALTIME, BAG):
            raise ValueError(f'mode must be {LOCKSTEP!r}, {REALTIME!r} or {BAG!r}, not {mode!r}')
        self.sender, self.name, self.mode = int(sender), sender_name(sender), mode
        self.initial = self.last = np.asarray(initial, dtype=float)
        self.check, self.dropper, self.start_step = check, dropper, start_step
        self._outages, self._receiver = outages, int(receiver)
        self.spans = outages.intervals(self._receiver, self.sender) if outages else ()
        self.keep, self.prune = runahead.consumed_keep, runahead.prune
        self.buf: dict = {}  # step -> (2, n) sample
        self.bad: set = set()  # lockstep: steps whose message was rejected for its content
        self.consumed = (
            {} if repeats and mode == LOCKSTEP else None
        )  # step -> the sample used there
        self.newest = -1  # the newest step received
        self.age = 0  # realtime: steps between the step an input was used at and its own step
        self.stale_since = None  # realtime: the step it went stale at, while it is
        self.held_run = 0  # lockstep: the steps held in a row since the last good sample used
        for name in COUNTERS:
            setattr(self, name, 0)
        self.rejected = dict.fromkeys(REASONS, 0)

    def cut_at(self, k: int) -> bool:
        """Whether the link is cut at step k (the scenario's outages)."""
        return bool(self.spans) and self._outages.cut(self._receiver, self.sender, k)

    # -- arrival
    def receive(self, stamp_ns: int, frame_id: str, names, position, velocity, now: int):
        """
        Pass one received message through the pipeline (module docstring).

        ``now``: the step the follower is at. Returns the check's verdict (Accepted, or a Rejected
        it counted), or None when the message was dropped, cut, or recognised as a harmless old
        one.
        """
        if self.dropper is not None and self.dropper.drop():
            self.dropped += 1
            return None
        if self.spans:
            k = step_of(stamp_ns, self.check.dt)
            if k is not None and self._cut(k):
                return None
        r = self.check.check(stamp_ns, frame_id, names, position, velocity, now)
        if r.ok:
            self._store(r.k, np.array((r.q, r.v), dtype=float))
            return r
        if self._harmless(r, stamp_ns, position, velocity):
            return None
        self.rejected[r.reason] += 1
        if r.step is not None and self.mode == LOCKSTEP:
            self.bad.add(
                r.step
            )  # that step's message will not come: hold the last good sample there
        return r

    def put(self, k: int, sample) -> None:
        """
        Store a sample of step k that needs no check (a recorded one).

        It is dropped if the link is cut at k.
        """
        if not self._cut(k):
            self._store(k, np.asarray(sample, dtype=float))

    def _cut(self, k: int) -> bool:
        if self.cut_at(k):
            self.cut += 1
            return True
        return False

    def _store(self, k: int, sample: np.ndarray) -> None:
        self.buf[k] = sample
        if k > self.newest:
            self.newest = k

    def _harmless(self, r, stamp_ns: int, position, velocity) -> bool:
        """
        Tell whether a stale-stamp rejection is harmless.

        Harmless: history from before this process's first step, or a restarted sender's repeat of
        a sample already used (counted, not rejected).
        """
        if r.reason != 'stale_stamp':
            return False
        k = step_of(stamp_ns, self.check.dt)
        if k is None:
            return False
        if k < self.start_step:
            self.history_skipped += 1
            return True
        seen = self.consumed.get(k) if self.consumed is not None else None
        if (
            seen is not None
            and np.array_equal(seen[0], position)
            and np.array_equal(seen[1], velocity)
        ):
            self.repeated += 1
            return True
        return False

    # -- the input of step k
    def ready(self, k: int) -> bool:
        """
        Lockstep.

        Whether the input of step k is known (its message is here, or will not come: rejected for
        its content, or the link is cut).
        """
        return k in self.buf or k in self.bad or self.cut_at(k)

    def input(self, k: int) -> np.ndarray:  # noqa: A003 (an attribute: shadows nothing)
        """
        Return the (2, n) input of step k by the mode's rule (module docstring).

        Call once per step, in step order (lockstep: when :meth:`ready`).
        """
        if self.mode == LOCKSTEP:
            self.bad.discard(k)
            cut = self.cut_at(k)
            fresh = None if cut else self.buf.pop(k, None)
            if fresh is None and not cut:
                self.held += 1  # step k's message was rejected for its content
                self.held_run += 1
            elif fresh is not None:
                self.held_run = 0
            value = hold(fresh is None, self.last, fresh)
            if self.consumed is not None:
                self.consumed[k] = value
                self.consumed.pop(k - self.keep, None)
        elif self.mode == BAG and self.cut_at(k):
            value = hold(True, self.last, None)
        else:
            value = self._newest(k)
        self.last = value
        return value

    def rejections(self) -> str:
        """
        Return the rejections of this link so far.

        E.g. ``500 messages rejected (non_finite 500)``.
        """
        n = sum(self.rejected.values())
        per = ', '.join(f'{reason} {m}' for reason, m in self.rejected.items() if m)
        return f'{n} messages rejected ({per})' if n else 'no message rejected'

    def _newest(self, k: int) -> np.ndarray:
        """
        Return the newest sample of step <= k, counted late if it is not step k's.

        The initial one if none. Samples more than ``prune`` steps old are dropped (bounded
        memory), but never the newest one nor the one used now (a silent link holds it, also when a
        sender's clock is ahead).
        """
        buf = self.buf
        used = k if k in buf else newest_step(buf, k)
        if used != k:
            self.late += 1
        self.age = k - (0 if used is None else used)  # the initial value is step 0's
        item = self.initial if used is None else buf[used]
        if len(buf) > self.prune:
            newest = max(buf)
            for s in [s for s in buf if s < k - self.prune and s != newest and s != used]:
                del buf[s]
        return item


class Inbox:
    """
    Every incoming link of one follower.

    ``batch`` (its AgentBatch of one), ``mode`` (LOCKSTEP, REALTIME or BAG), the run's ``window``;
    ``horizon`` (realtime: the checks' stamp horizon, s), ``stale_after`` (s of simulated time
    without a good sample: realtime reports the link stale, lockstep stops holding it,
    :attr:`max_held`), ``start_step``, ``drop_rate`` / ``drop_seed`` (injected loss); ``log``: an
    object with ``warning`` and ``info`` (a node's logger) for the first rejection of each reason,
    the first held input and stale links, or None; ``topics``: {sender: the name to log for its
    link} (default the sender's name).
    """

    def __init__(
        self,
        batch,
        mode: str,
        window: int = 1,
        *,
        horizon: float = 5.0,
        stale_after: float = math.inf,
        start_step: int = 0,
        drop_rate: float = 0.0,
        drop_seed: int = 0,
        log=None,
        topics=None,
    ):
        sc = batch.scenario
        i = batch.ids[0]
        self.batch, self.mode, self.dt, self.log = batch, mode, sc.simulation.dt, log
        self.stale_after = stale_after
        # Lockstep bounds the held steps by simulated time, not by the wall clock: the outcome of a
        # lockstep run must not depend on the machine's speed (on a wall-clock bound a fast run
        # could finish on invented input where a slow one fails); realtime's stale bound is the
        # same time.
        self.max_held = (
            math.ceil(stale_after / self.dt - 1e-9) if math.isfinite(stale_after) else math.inf
        )
        self.runahead = ahead = RunAhead(int(window), sc.agents)
        self.pinned = sc.graph.pinning[i] > 0
        senders = list(sc.graph.in_neighbours[i]) + ([LEADER] if self.pinned else [])
        self.links: dict[int, Link] = {}
        for s in senders:
            name = sender_name(s)
            check = (
                None
                if mode == BAG
                else InputCheck(
                    sc.joint_names,
                    dt=sc.simulation.dt,
                    window=window,
                    sender=name,
                    mode=mode,
                    agents=sc.agents,
                    horizon=horizon,
                    limit=sc.simulation.max_state,
                )
            )
            dropper = (
                Dropper(drop_rate, drop_seed, f'{sender_name(i)}<-{name}')
                if drop_rate > 0
                else None
            )
            self.links[s] = Link(
                s,
                initial_sample(sc, s),
                mode,
                ahead,
                outages=sc.outages,
                receiver=i,
                check=check,
                dropper=dropper,
                start_step=start_step,
                repeats=s != LEADER,
            )
        self.topics = {s: (topics or {}).get(s, link.name) for s, link in self.links.items()}
        self._neighbours = [self.links[j] for j in sc.graph.in_neighbours[i]]
        self._leader = self.links.get(LEADER)
        self._no_leader = np.zeros((2, batch.dof))
        self._held_told = False

    def begin(self, k0: int) -> None:
        """
        Make k0 this process's first step.

        Older history is skipped, and a link is stale only after ``stale_after`` seconds of this
        process's run.
        """
        for link in self.links.values():
            link.start_step = k0
            link.newest = max(link.newest, k0)

    def receive(
        self, sender: int, stamp_ns: int, frame_id: str, names, position, velocity, now: int
    ) -> bool:
        """
        Receive a message on the link of ``sender``.

        Whether it counts as heard from (for a node's timeout): accepted, or (lockstep) rejected
        for its content with a good stamp (its step does not wait).
        """
        r = self.links[sender].receive(stamp_ns, frame_id, names, position, velocity, now)
        if r is None or r.ok:
            return r is not None
        if self.log is not None and self.rejected[r.reason] == 1:
            self.log.warning(
                f'rejected a message on {self.topics[sender]} ({r.reason}: {r.detail}); further '
                f'{r.reason} rejections are only counted (diagnostics rejected_{r.reason})'
            )
        return r.step is not None and self.mode == LOCKSTEP

    def put(self, sender: int, k: int, sample) -> None:
        """Store a recorded sample of step k on the link of ``sender`` (:meth:`Link.put`)."""
        self.links[sender].put(k, sample)

    def ready(self, k: int) -> bool:
        return all(link.ready(k) for link in self.links.values())

    def missing(self, k: int) -> list[str]:
        """Return the names of the links whose input of step k is not known yet (lockstep)."""
        return [link.name for link in self.links.values() if not link.ready(k)]

    def inputs(self, k: int):
        """
        (nbr (1, S, 2, n), leader (2, n)) of step k for :meth:`~.agent.AgentBatch.step`.

        The leader input is zeros when the follower is not pinned (b_i = 0).
        """
        states = {link.sender: link.input(k) for link in self._neighbours}
        leader = self._no_leader if self._leader is None else self._leader.input(k)
        if not self._held_told and self.mode == LOCKSTEP:
            held = [link for link in self.links.values() if link.held]
            if held:
                self._held_told = True
                if self.log is not None:
                    self.log.warning(
                        f'step {k}: the message of {held[0].name} for this step was rejected; '
                        'using its last good value (further held inputs are only counted: '
                        'diagnostics held_inputs)'
                    )
        return self.batch.neighbour_array(states), leader

    @property
    def input_age(self) -> int:
        """Realtime: the age of the oldest input the last :meth:`inputs` returned, in steps."""
        return max((link.age for link in self.links.values()), default=0)

    def starved(self) -> str | None:
        """
        Lockstep.

        Why the run cannot go on, when a link has been held for more than :attr:`max_held` steps in
        a row (its sender sends only rejected messages), else None.
        """
        for link in self.links.values():
            if link.held_run > self.max_held:
                return (
                    f'no good input from {link.name} for {link.held_run} steps (more than '
                    f'stale_after = {self.stale_after:g} s), its last good sample held meanwhile; '
                    f'{link.rejections()}'
                )
        return None

    def watch(self, k: int) -> None:
        """
        Realtime.

        Report a link stale when it has had no new sample for ``stale_after`` seconds, and back
        when it has one again (its newest sample is held meanwhile).
        """
        for link in self.links.values():
            if (k - link.newest) * self.dt > self.stale_after:
                if link.stale_since is None:
                    link.stale_since = k
                    link.stale += 1
                    held = (
                        'its last sample (step %d)' % link.newest
                        if link.newest >= 0
                        else 'the initial value'
                    )
                    if self.log is not None:
                        self.log.warning(
                            f'step {k}: {link.name} is stale (no new good sample for '
                            f'{self.stale_after:g} s; {link.rejections()}); holding {held}'
                        )
            elif link.stale_since is not None:
                since, link.stale_since = link.stale_since, None
                if self.log is not None:
                    self.log.info(
                        f'step {k}: {link.name} is back after '
                        f'{(k - since) * self.dt + self.stale_after:.2f} s without samples'
                    )

    # -- the counters, summed over the links (the diagnostics)
    @property
    def rejected(self) -> dict:
        return {
            reason: sum(link.rejected[reason] for link in self.links.values())
            for reason in REASONS
        }

    def total(self, counter: str) -> int:
        """One of :data:`COUNTERS`, summed over the links."""
        return sum(getattr(link, counter) for link in self.links.values())

    @property
    def stale(self) -> list[str]:
        """Return the links stale now, in the order they went stale."""
        return [
            link.name
            for link in sorted(
                (x for x in self.links.values() if x.stale_since is not None),
                key=lambda x: x.stale_since,
            )
        ]
