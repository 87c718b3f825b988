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
Communication outages (denial of service): chosen links cut for chosen intervals. Pure (no rclpy).

The paper leaves communication failures to future work; this module is the project's model of one.

Scenario section ``outages`` (optional; absent, ``null`` or ``[]``: no outage, and every run is
bit for bit the run without the section)::

    outages:
      - {start: 3.0, end: 4.0, links: all}                  # every edge of the graph
      - {start: 6.0, end: 6.5, links: [[leader, 1], [1, 3]]} # [sender, receiver] pairs

In the file, followers are numbered 1..N (as in the paper and the topics ``/follower_<i>/...``);
``sender`` is a follower number or the string ``leader``, ``receiver`` a follower number. ``all``
means every edge of the graph: every a_ij > 0 (j -> i) and every leader link b_i > 0.
In code (this module's :class:`Outages`, :class:`Outage`), followers are 0-based and the leader
is :data:`LEADER` (-1).

Semantics (choices the paper leaves open, made here):

* Time grid: step k has t_k = k * dt (the float product, as the simulator's ``times`` and the
  nodes' stamps). Step k is *cut* on a link when ``start <= t_k < end`` for some entry naming that
  link (half-open interval; entries may overlap).
* On a cut step the receiving follower does not get the sender's sample of step k; it uses the last
  sample it did receive on that link: the sample of the last uncut step before k. If every step
  from 0 to k is cut, that is the sample of step 0 (the sender's initial state of the scenario, or
  y_d(0), y_d'(0) for the leader), which every follower knows from the scenario file: a cut at
  step 0 therefore changes nothing at step 0.
* The receiver keeps its own state, controller, adaptive law and trigger running, and its own
  transmissions (tau_i to its arm) are not affected: only the neighbour/leader *inputs* are held.
  This is the follower node's "hold the last good input" rule, so a lockstep distributed run with
  outages executes the same operations as :func:`~.simulator.simulate`.
* A cut link carries nothing; the sender does not notice (no acknowledgement, no retransmission
  of the missed samples after the outage: the receiver just gets the current sample again).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from .errors import ConfigError

LEADER = -1
"""The sender index of the leader link in :class:`Outages` (followers are 0..N-1)."""

ENTRY_KEYS = ('start', 'end', 'links')


def step_range(start: float, end: float, dt: float) -> tuple[int, int]:
    """
    (k0, k1).

    The steps k with ``start <= k * dt < end`` are k0 <= k < k1 (float products, exactly).
    """

    def first_at_or_after(t: float) -> int:
        k = max(0, int(math.ceil(t / dt)))
        while k > 0 and (k - 1) * dt >= t:
            k -= 1
        while k * dt < t:
            k += 1
        return k

    k0, k1 = first_at_or_after(start), first_at_or_after(end)
    return k0, max(k0, k1)


@dataclass(frozen=True)
class Outage:
    """
    One entry of the ``outages`` section.

    Links (sender, receiver), 0-based, sender LEADER for the leader, cut for start <= t_k < end.
    """

    start: float
    end: float
    links: tuple[tuple[int, int], ...]
    everything: bool = False  # the file said ``links: all``

    def label(self) -> str:
        """Return the entry as a user reads it (1-based)."""
        if self.everything:
            what = 'all links'
        else:
            what = ', '.join(
                f'{"leader" if s == LEADER else s + 1}->{r + 1}' for s, r in self.links
            )
        return f'[{self.start:g}, {self.end:g}) s: {what}'

    def as_dict(self) -> dict:
        """1-based, as in the file."""
        return {
            'start': self.start,
            'end': self.end,
            'links': 'all'
            if self.everything
            else [['leader' if s == LEADER else s + 1, r + 1] for s, r in self.links],
        }


class Outages:
    """
    The cut steps of every link of a scenario.

    ``entries``: :class:`Outage` (0-based links); ``dt``: the step [s]. A follower's inbox asks
    (core/inbox.py) :meth:`cut` per received sample (receiver = its own 0-based index, sender = the
    in-neighbour's 0-based index or :data:`LEADER`); the simulator asks :meth:`neighbour_masks` and
    :meth:`leader_masks` once. Falsy when there is no entry (then nothing is ever cut).
    """

    def __init__(self, entries=(), dt: float = 1.0):
        self.entries: tuple[Outage, ...] = tuple(entries)
        self.dt = float(dt)
        spans: dict[tuple[int, int], list[tuple[int, int]]] = {}
        for e in self.entries:
            k0, k1 = step_range(e.start, e.end, self.dt)
            if k1 <= k0:
                continue
            for s, r in e.links:
                spans.setdefault((int(r), int(s)), []).append((k0, k1))
        # per (receiver, sender): merged, sorted half-open step intervals [k0, k1)
        self._spans = {key: tuple(_merge(v)) for key, v in spans.items()}

    def __bool__(self) -> bool:
        return bool(self.entries)

    def __len__(self) -> int:
        return len(self.entries)

    def __iter__(self):
        return iter(self.entries)

    def __eq__(self, other) -> bool:
        return isinstance(other, Outages) and self.entries == other.entries and self.dt == other.dt

    def __repr__(self) -> str:
        return f'Outages({[e.label() for e in self.entries]}, dt={self.dt:g})'

    def cut(self, receiver: int, sender: int, k: int) -> bool:
        """
        Tell whether follower ``receiver`` misses the sample of step ``k`` from ``sender``.

        ``receiver``: a 0-based follower index; ``sender``: a 0-based follower index, or
        :data:`LEADER`.
        """
        spans = self._spans.get((receiver, sender))
        if not spans:
            return False
        for k0, k1 in spans:
            if k < k0:
                return False
            if k < k1:
                return True
        return False

    def intervals(self, receiver: int, sender: int) -> tuple[tuple[int, int], ...]:
        """Return the merged cut steps [k0, k1) of one link, sorted."""
        return self._spans.get((receiver, sender), ())

    def neighbour_masks(self, receivers, slot_sources, slot_masks, steps: int) -> np.ndarray:
        """
        Return the (steps, N, S) bool masks.

        Step k of slot s of batch agent a (follower ``receivers[a]``) is cut. ``slot_sources`` (N,
        S): the in-neighbour of each slot (0-based); ``slot_masks`` (N, S): 1 on real slots, 0 on
        padding (never cut).
        """
        src = np.asarray(slot_sources)
        N, S = src.shape
        out = np.zeros((steps, N, S), dtype=bool)
        for a, i in enumerate(receivers):
            for s in range(S):
                if slot_masks[a][s]:
                    for k0, k1 in self.intervals(int(i), int(src[a, s])):
                        out[k0:k1, a, s] = True
        return out

    def leader_masks(self, receivers, steps: int) -> np.ndarray:
        """Return the (steps, N) bool masks: step k of the leader link of batch agent a is cut."""
        out = np.zeros((steps, len(receivers)), dtype=bool)
        for a, i in enumerate(receivers):
            for k0, k1 in self.intervals(int(i), LEADER):
                out[k0:k1, a] = True
        return out


def _merge(spans):
    out = []
    for k0, k1 in sorted(spans):
        if out and k0 <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], k1))
        else:
            out.append((k0, k1))
    return out


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _time(entry: dict, key: str, where: str) -> float:
    if key not in entry:
        raise ConfigError(f'{where}.{key}', 'is required (seconds)')
    x = entry[key]
    if not _is_number(x):
        raise ConfigError(f'{where}.{key}', 'must be a number (seconds)', x)
    try:
        f = float(x)
    except OverflowError:
        raise ConfigError(f'{where}.{key}', 'must be a finite number (seconds)', x) from None
    if not math.isfinite(f):
        raise ConfigError(f'{where}.{key}', 'must be a finite number (seconds)', f)
    return f


def _follower(x, N: int, where: str, role: str) -> int:
    """Turn a 1-based follower number into a 0-based index."""
    if not (isinstance(x, int) and not isinstance(x, bool)) or not 1 <= x <= N:
        extra = " or 'leader'" if role == 'sender' else ''
        raise ConfigError(where, f'{role} must be a follower number 1..{N}{extra}', x)
    return x - 1


def parse_outages(data, graph, horizon: float, dt: float, key=None) -> Outages:
    """
    Validate the ``outages`` section (the parsed YAML) against the graph and the horizon.

    One :class:`ConfigError` naming the field (``outages``, ``outages[1].links[0]``, ...; list
    positions 0-based as in the YAML list) for the first bad value.
    """
    if data is None:
        return Outages((), dt)
    if not isinstance(data, list):
        raise ConfigError(
            'outages', 'must be a list of {start, end, links} entries (or absent)', data
        )
    A, b, N = graph.adjacency, graph.pinning, graph.size
    every = tuple(
        [(LEADER, i) for i in range(N) if b[i] > 0]
        + [(j, i) for i in range(N) for j in graph.in_neighbours[i]]
    )
    entries = []
    for m, entry in enumerate(data):
        where = f'outages[{m}]'
        if not isinstance(entry, dict):
            raise ConfigError(where, 'must be a mapping with start, end, links', entry)
        for k in entry:
            if k not in ENTRY_KEYS:
                text = str(k)  # as scenario._key shows a key
                name = text if text and text.isprintable() and text.strip() == text else repr(text)
                raise ConfigError(
                    f'{where}.{name}', 'unknown key (allowed: ' + ', '.join(ENTRY_KEYS) + ')'
                )
        start = _time(entry, 'start', where)
        end = _time(entry, 'end', where)
        if start < 0:
            raise ConfigError(f'{where}.start', 'must be >= 0 (seconds)', start)
        if not end > start:
            raise ConfigError(
                f'{where}.end', f'must be greater than start = {start:g} (seconds)', end
            )
        if not start < horizon:
            raise ConfigError(
                f'{where}.start',
                f'must be before the end of the run (simulation.horizon = {horizon:g} s)',
                start,
            )
        if 'links' not in entry:
            raise ConfigError(
                f'{where}.links', "is required ('all' or a list of [sender, receiver] pairs)"
            )
        links = entry['links']
        if links == 'all':
            entries.append(Outage(start, end, every, True))
            continue
        if not isinstance(links, list) or not links:
            raise ConfigError(
                f'{where}.links',
                "must be 'all' or a non-empty list of [sender, receiver] pairs",
                links,
            )
        pairs = []
        for p, pair in enumerate(links):
            lw = f'{where}.links[{p}]'
            if not isinstance(pair, list) or len(pair) != 2:
                raise ConfigError(
                    lw,
                    "must be a pair [sender, receiver] (sender a follower number or 'leader')",
                    pair,
                )
            sender, receiver = pair
            r = _follower(receiver, N, lw, 'receiver')
            if sender == 'leader':
                if not b[r] > 0:
                    raise ConfigError(
                        lw,
                        f'not an edge of the graph: follower {r + 1} does not hear the leader '
                        f'(graph.pinning[{r}] = 0)',
                        pair,
                    )
                pairs.append((LEADER, r))
                continue
            s = _follower(sender, N, lw, 'sender')
            if not A[r, s] > 0:
                raise ConfigError(
                    lw,
                    f'not an edge of the graph: follower {r + 1} does not hear follower {s + 1} '
                    f'(graph.adjacency[{r}][{s}] = 0)',
                    pair,
                )
            pairs.append((s, r))
        entries.append(Outage(start, end, tuple(pairs), False))
    return Outages(entries, dt)


def initial_sample(scenario, sender: int) -> np.ndarray:
    """
    (2, n).

    What a receiver holds on a link before it has received anything (the hold rule's sample of step
    0): (q_j(0), q_j'(0)) of follower ``sender`` (0-based) from the scenario, or (y_d(0), y_d'(0))
    for :data:`LEADER` (the same scalar arithmetic as the simulator's samples).
    """
    if sender == LEADER:
        return np.array([scenario.leader.value(0.0), scenario.leader.rate(0.0)], dtype=float)
    return np.array([scenario.initial.q[sender], scenario.initial.dq[sender]], dtype=float)


def hold(cut, held, fresh):
    """
    Apply the hold rule (module docstring), the one implementation for one link and for a batch.

    The sample a receiver uses at a step is ``held`` (the one it used at the step before) where its
    link is cut, else ``fresh``; what it uses becomes its next ``held``. ``cut``: a bool (one link;
    ``fresh`` may then be None: a lockstep node does not wait for a cut step's message) or a bool
    mask that broadcasts against the samples (a batch of slots or agents).
    """
    return np.where(cut, held, held if fresh is None else fresh)


class HeldInputs:
    """
    The hold rule for a batch whose inputs all come from one process (the simulator).

    Built once from the :class:`Outages`, the batch's slots (:class:`~.agent.AgentBatch` ``ids``,
    ``slot_sources``, ``graph_rows`` masks) and the inputs of step 0; then called once per step
    with the fresh inputs of step k (every sender's sample of step k) and returns what the agents
    received (:func:`hold`): on an uncut step the fresh arrays themselves (the same objects, so
    such a step executes exactly what a run without outages does), on a cut step a (N, S, 2, n)
    slot array and a (N, 2, n) leader array in which every cut slot holds its last received sample.
    A follower node (a batch of one) applies the same rule per link (:class:`~.inbox.Link`).
    """

    def __init__(
        self, outages: Outages, receivers, slot_sources, slot_masks, steps: int, nbr0, leader0
    ):
        self.neighbour_cut = outages.neighbour_masks(
            receivers, slot_sources, slot_masks, steps
        )  # (K, N, S)
        self.leader_cut = outages.leader_masks(receivers, steps)  # (K, N)
        self.any_cut = self.neighbour_cut.any(axis=(1, 2)) | self.leader_cut.any(axis=1)  # (K,)
        self.held_nbr = np.asarray(
            nbr0, dtype=float
        )  # (N, S, 2, n): the last received slot samples
        self.held_leader = np.asarray(
            leader0, dtype=float
        )  # (2, n) shared or (N, 2, n): the last received y_d, y_d'

    def __call__(self, k: int, nbr: np.ndarray, leader: np.ndarray):
        if not self.any_cut[k]:
            self.held_nbr, self.held_leader = nbr, leader
            return nbr, leader
        nbr = hold(self.neighbour_cut[k][:, :, None, None], self.held_nbr, nbr)
        leader = hold(self.leader_cut[k][:, None, None], self.held_leader, leader)
        self.held_nbr, self.held_leader = nbr, leader
        return nbr, leader
