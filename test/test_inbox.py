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
core.inbox: a follower's links and inbox against plain reference models of each rule (no ROS here).

Each reference below is the rule written out as plainly as it can be (no pruning, no early exits);
hypothesis drives the objects and the references with the same random message sequences: drops,
outage cuts, content and sender rejections, repeats of used samples, out-of-order arrival.
"""

import math
import os

from hypothesis import given, settings
from hypothesis import strategies as st
from multiagent_ptc.core import scenario
from multiagent_ptc.core.agent import AgentBatch
from multiagent_ptc.core.inbox import BAG, Inbox, Link, LOCKSTEP, newest_step, REALTIME
from multiagent_ptc.core.inputs import InputCheck, REASONS
from multiagent_ptc.core.loss import Dropper
from multiagent_ptc.core.outage import hold, LEADER, Outage, Outages
from multiagent_ptc.core.runahead import RunAhead, topic_depth
from multiagent_ptc.core.stamps import stamp_ns, step_of
import numpy as np
import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NAMES = ('j1', 'j2')
DT = 0.001
WINDOW, AGENTS = 4, 3
SENDER, RECEIVER = 0, 1
INITIAL = np.array([[0.5, -0.5], [0.0, 0.0]])


def sample(s: int, variant: int = 0) -> np.ndarray:
    """
    Return the (2, n) sample the sender sends for step s.

    A variant: the same step, other values.
    """
    return np.array([[s + 0.25 * variant, -s], [0.5 * s, 1.0 + variant]])


def outages_of(spans):
    return Outages([Outage(k0 * DT, k1 * DT, ((SENDER, RECEIVER),)) for k0, k1 in spans], DT)


def cut_steps(spans) -> set:
    return {k for k0, k1 in spans for k in range(k0, k1)}


def make_link(mode, spans=(), start_step=0, dropper=None):
    check = InputCheck(
        NAMES,
        DT,
        WINDOW,
        'follower_1',
        mode='realtime' if mode == REALTIME else 'lockstep',
        agents=AGENTS,
        horizon=1.0,
    )
    return Link(
        SENDER,
        INITIAL,
        mode,
        RunAhead(WINDOW, AGENTS),
        outages=outages_of(spans),
        receiver=RECEIVER,
        check=None if mode == BAG else check,
        dropper=dropper,
        start_step=start_step,
        repeats=True,
    )


def send(link, step, values, now, frame='follower_1', nan=False):
    q, v = values.tolist()
    if nan:
        q = [math.nan, q[1]]
    return link.receive(stamp_ns(step, DT), frame, NAMES, q, v, now)


# --------------------------------------------------------------------------- message sequences

spans_st = st.lists(
    st.tuples(st.integers(0, 30), st.integers(1, 8)).map(lambda t: (t[0], t[0] + t[1])), max_size=3
)
# per step s: what the sender's message of step s is, how many steps early it arrives, whether a
# repeat of an older step (the same values, or other values) arrives with it
step_st = st.tuples(
    st.sampled_from(['good', 'good', 'good', 'nan', 'nan_then_good', 'sender_then_good']),
    st.integers(0, 3),
    st.sampled_from([None, 'same', 'other']),
    st.integers(1, 12),
)


def schedule(plan, K):
    """
    {arrival step.

    [(step, kind, variant)]}: the messages that arrive before the receiver computes that step, in
    the plan's order (out-of-order arrival: early steps mixed with late repeats).
    """
    arrivals = {k: [] for k in range(K)}
    for s, (kind, early, repeat, back) in enumerate(plan):
        at = max(0, s - early)
        if kind == 'nan_then_good':
            arrivals[at] += [(s, 'nan', 0), (s, 'good', 0)]
        elif kind == 'sender_then_good':
            arrivals[at] += [(s, 'sender', 0), (s, 'good', 0)]
        else:
            arrivals[at].append((s, kind, 0))
        if repeat is not None and s - back >= 0:
            arrivals[at].insert(0, (s - back, 'good', 0 if repeat == 'same' else 1))
    return arrivals


# --------------------------------------------------------------------------- reference models


def reference_lockstep(arrivals, K, cut, start_step=0):
    """
    Apply the lockstep rule, plainly.

    Per message, in the checks' order: its step cut -> dropped; a wrong sender -> rejected; NaN ->
    rejected (its step held if the stamp is fine); a step already consumed -> history (before
    start_step), a repeat of the sample used there, or rejected; too far ahead -> rejected; else
    buffered. Input of step k: cut -> the last used; buffered -> it; else the last used.
    """
    ahead = RunAhead(WINDOW, AGENTS).future
    last, buf, bad, used = INITIAL, {}, set(), {}
    count = {
        'cut': 0,
        'held': 0,
        'repeated': 0,
        'history_skipped': 0,
        'rejected': dict.fromkeys(REASONS, 0),
    }
    inputs, ready = [], []
    for k in range(start_step, K):
        for s, kind, variant in arrivals.get(k, []):
            values = sample(s, variant)
            if s in cut:
                count['cut'] += 1
            elif kind == 'sender':
                count['rejected']['sender'] += 1
            elif kind == 'nan':
                count['rejected']['non_finite'] += 1
                if k <= s <= k + ahead:
                    bad.add(s)
            elif s < k and s < start_step:
                count['history_skipped'] += 1
            elif s < k and s in used and np.array_equal(used[s], values):
                count['repeated'] += 1
            elif s < k:
                count['rejected']['stale_stamp'] += 1
            elif s > k + ahead:
                count['rejected']['future_stamp'] += 1
            else:
                buf[s] = values
        ready.append(k in buf or k in bad or k in cut)
        if k in cut:
            value = last
        elif k in buf:
            value = buf.pop(k)
        else:
            count['held'] += 1
            value = last
        used[k] = last = value
        inputs.append(value)
    return inputs, ready, count


def reference_newest(received, k, initial=INITIAL):
    """Realtime and bag: the newest received sample of step <= k, else the initial one."""
    steps = [s for s in received if s <= k]
    return received[max(steps)] if steps else initial


# --------------------------------------------------------------------------- properties


@settings(max_examples=150, deadline=None)
@given(st.lists(step_st, min_size=1, max_size=40), spans_st)
def test_lockstep_link_equals_the_reference(plan, spans):
    K = len(plan)
    arrivals, cut = schedule(plan, K), cut_steps(spans)
    want, want_ready, count = reference_lockstep(arrivals, K, cut)
    link = make_link(LOCKSTEP, spans)
    for k in range(K):
        for s, kind, variant in arrivals[k]:
            send(
                link,
                s,
                sample(s, variant),
                k,
                frame='leader' if kind == 'sender' else 'follower_1',
                nan=kind == 'nan',
            )
        assert link.ready(k) == want_ready[k], k
        assert np.array_equal(link.input(k), want[k]), k
    assert (link.cut, link.held, link.repeated, link.history_skipped) == (
        count['cut'],
        count['held'],
        count['repeated'],
        count['history_skipped'],
    )
    assert link.rejected == count['rejected']


@settings(max_examples=60, deadline=None)
@given(st.lists(step_st, min_size=12, max_size=30), st.integers(1, 10))
def test_a_resumed_link_skips_the_history_before_its_first_step(plan, start):
    K = len(plan)
    arrivals = schedule(plan, K)
    # a resumed follower gets the transient-local history at once, before its first step
    first = [m for k in range(start + 1) for m in arrivals[k]]
    arrivals = {start: first, **{k: arrivals[k] for k in range(start + 1, K)}}
    want, _, count = reference_lockstep(arrivals, K, set(), start_step=start)
    link = make_link(LOCKSTEP, start_step=start)
    for k in range(start, K):
        for s, kind, variant in arrivals.get(k, []):
            send(
                link,
                s,
                sample(s, variant),
                k,
                frame='leader' if kind == 'sender' else 'follower_1',
                nan=kind == 'nan',
            )
        assert np.array_equal(link.input(k), want[k - start]), k
    assert link.history_skipped == count['history_skipped']
    assert link.rejected == count['rejected']


@settings(max_examples=150, deadline=None)
@given(
    st.lists(st.tuples(st.integers(0, 60), st.booleans()), max_size=80),
    spans_st,
    st.integers(0, 3),
)
def test_realtime_link_uses_the_newest_sample_at_or_before_k(arrivals, spans, seed):
    """
    Messages of random steps arrive in random order between the receiver's steps.

    Some are dropped.
    """
    link = make_link(REALTIME, spans, dropper=Dropper(0.3, seed, 'test'))
    shadow = Dropper(0.3, seed, 'test')  # the same seeded stream: which arrivals are dropped
    cut, received, late = cut_steps(spans), {}, 0
    arrivals = sorted(
        arrivals, key=lambda a: a[1]
    )  # some arrive before the steps start, the rest after
    split = sum(1 for _, before in arrivals if before)
    for s, _ in arrivals[:split]:
        send(link, s, sample(s), 0)
        if not shadow.drop() and s not in cut:
            received[s] = sample(s)
    rest = iter(arrivals[split:])
    for k in range(0, 70):
        for s, _ in [next(rest, (None, None)) for _ in range(2)]:
            if s is not None:
                send(link, s, sample(s), k)
                if not shadow.drop() and s not in cut and abs(s - k) <= 1000:
                    received[s] = sample(s)
        late += k not in received
        assert np.array_equal(link.input(k), reference_newest(received, k)), k
    assert link.late == late and link.dropped == shadow.dropped
    assert link.newest == max(received, default=-1)


def test_a_silent_realtime_link_holds_its_newest_sample_also_beside_a_future_one():
    """
    Old samples are pruned (bounded memory), never the one in use.

    Here samples 0..9 and one of a sender whose clock is ahead (step 60), then silence.
    """
    link = make_link(REALTIME)
    for s in list(range(10)) + [60]:
        send(link, s, sample(s), 0)
    for k in range(10, 40):
        assert np.array_equal(link.input(k), sample(9)), k
    assert len(link.buf) <= RunAhead(WINDOW, AGENTS).prune and link.late == 30


@settings(max_examples=100, deadline=None)
@given(st.lists(st.booleans(), min_size=1, max_size=60), spans_st)
def test_bag_link_holds_cut_steps_else_the_newest_sample(present, spans):
    """
    ``rerun``'s rule.

    Cut -> the sample used at the step before, else step k's own, or the newest one before it (not
    a cut step's: the node never received those), or the initial one.
    """
    link = make_link(BAG, spans)
    cut, received, last, late = cut_steps(spans), {}, INITIAL, 0
    for k, here in enumerate(present):
        if here:
            link.put(k, sample(k))
            if k not in cut:
                received[k] = sample(k)
        if k in cut:
            want = last
        else:
            want = reference_newest(received, k)
            late += k not in received
        assert np.array_equal(link.input(k), want), k
        last = want
    assert link.late == late and link.cut == sum(
        1 for k, here in enumerate(present) if here and k in cut
    )


def test_the_hold_rule_is_one_function_for_a_link_and_a_batch():
    held, fresh = np.zeros((3, 2, 2)), np.ones((3, 2, 2))
    mask = np.array([True, False, True])
    batch = hold(mask[:, None, None], held, fresh)
    for a in range(3):
        assert np.array_equal(hold(bool(mask[a]), held[a], fresh[a]), batch[a])
        assert np.array_equal(
            hold(bool(mask[a]), held[a], None if mask[a] else fresh[a]), batch[a]
        )


# --------------------------------------------------------------------------- the inbox


@pytest.fixture(scope='module')
def paper():
    """
    Return the paper's team with follower 2 pinned as well.

    A follower that hears a neighbour and the leader.
    """
    sc = scenario.load(os.path.join(REPO, 'config', 'paper.yaml'))
    return sc.with_changes({'graph.pinning': [1, 1, 0]})


class Log:
    """A node's logger that keeps the lines."""

    def __init__(self):
        self.lines = []

    def warning(self, text):
        self.lines.append(('WARN', text))

    def info(self, text):
        self.lines.append(('INFO', text))


def message(sc, sender, k, q=None):
    name = 'leader' if sender == LEADER else f'follower_{sender + 1}'
    q = list(sc.initial.q[0]) if q is None else q
    return (stamp_ns(k, sc.simulation.dt), name, sc.joint_names, q, [0.0] * sc.dof)


def test_the_leader_is_one_more_link_of_the_inbox(paper):
    sc = paper
    pinned = [i for i in range(sc.agents) if sc.graph.pinning[i] > 0]
    free = [i for i in range(sc.agents) if sc.graph.pinning[i] == 0 and sc.graph.in_neighbours[i]]
    assert pinned and free
    inbox = Inbox(AgentBatch(sc, [pinned[0]]), LOCKSTEP, 50)
    assert list(inbox.links) == list(sc.graph.in_neighbours[pinned[0]]) + [LEADER]
    assert inbox.missing(0) == [inbox.links[s].name for s in inbox.links] and not inbox.ready(0)
    for s in inbox.links:
        assert inbox.receive(s, *message(sc, s, 0), now=0)
    assert inbox.ready(0) and inbox.missing(0) == []
    nbr, leader = inbox.inputs(0)
    assert nbr.shape == (1, inbox.batch.slots, 2, sc.dof) and leader.shape == (2, sc.dof)
    unpinned = Inbox(AgentBatch(sc, [free[0]]), LOCKSTEP, 50)
    assert LEADER not in unpinned.links
    for s in unpinned.links:
        unpinned.receive(s, *message(sc, s, 0), now=0)
    assert not unpinned.inputs(0)[1].any()  # zeros: b_i = 0


def test_inbox_counts_and_tells_each_kind_once(paper):
    sc = paper
    i = next(i for i in range(sc.agents) if sc.graph.pinning[i] > 0 and sc.graph.in_neighbours[i])
    log = Log()
    inbox = Inbox(AgentBatch(sc, [i]), LOCKSTEP, 50, log=log, topics={LEADER: '/leader/reference'})
    j = sc.graph.in_neighbours[i][0]
    nan = [math.nan] * sc.dof
    for k in range(3):
        for s in inbox.links:
            bad = s == LEADER and k > 0
            heard = inbox.receive(s, *message(sc, s, k, nan if bad else None), now=k)
            assert heard  # a content rejection with a good stamp: its step is held, not waited for
        inbox.receive(
            j,
            *message(sc, j, k)[:1],
            'follower_9',
            sc.joint_names,
            list(sc.initial.q[0]),
            [0.0] * sc.dof,
            k,
        )
        assert inbox.ready(k)
        inbox.inputs(k)
    assert inbox.rejected['non_finite'] == 2 and inbox.rejected['sender'] == 3
    assert inbox.total('held') == 2 and inbox.links[LEADER].held == 2
    warnings = [text for level, text in log.lines if level == 'WARN']
    assert sum('rejected a message on /leader/reference (non_finite:' in w for w in warnings) == 1
    assert sum(f'rejected a message on {inbox.links[j].name} (sender:' in w for w in warnings) == 1
    assert sum('the message of leader for this step was rejected' in w for w in warnings) == 1
    # the leader's last good sample is the one of step 0, y_d(0)
    assert np.array_equal(inbox.links[LEADER].last, np.array([sc.initial.q[0], np.zeros(sc.dof)]))


def test_inbox_reports_a_silent_link_stale_and_back_in_order(paper):
    sc = paper
    i = next(i for i in range(sc.agents) if sc.graph.pinning[i] > 0 and sc.graph.in_neighbours[i])
    log = Log()
    inbox = Inbox(AgentBatch(sc, [i]), REALTIME, 50, stale_after=0.01, log=log)
    inbox.begin(0)
    senders = list(inbox.links)
    silent = int(0.01 / sc.simulation.dt) + 1
    names = ['leader'] + [inbox.links[s].name for s in senders if s != LEADER]
    for k in range(4 * silent):
        for s in senders:
            # the leader falls silent first, then the neighbours; all speak again at 3 silent
            if not (2 < k < 3 * silent if s == LEADER else 5 < k < 3 * silent):
                inbox.receive(s, *message(sc, s, k), now=k)
        inbox.watch(k)
        if k == 3 * silent - 1:
            assert inbox.stale == names
        inbox.inputs(k)
    assert inbox.stale == [] and inbox.total('stale') == len(names)
    assert sum(' is stale ' in text for _, text in log.lines) == len(names)
    assert sum(' is back after ' in text for _, text in log.lines) == len(names)


def test_lockstep_holding_a_rejected_input_is_bounded_by_stale_after(paper):
    """
    A sender whose messages are all rejected is held for at most stale_after seconds.

    Rejected for their content; stale_after seconds of steps in a row; then :meth:`Inbox.starved`
    names it and its rejections. A good sample starts the count again; the steps of a scenario's
    outage are not rejections and do not count.
    """
    sc = paper
    dt = sc.simulation.dt
    i = next(i for i in range(sc.agents) if sc.graph.pinning[i] > 0 and sc.graph.in_neighbours[i])
    j = sc.graph.in_neighbours[i][0]
    inbox = Inbox(AgentBatch(sc, [i]), LOCKSTEP, 50, stale_after=10 * dt)
    assert inbox.max_held == 10
    nan = [math.nan] * sc.dof
    good_steps = {5}  # one good message of j among the rejected ones
    starved_at = None
    for k in range(40):
        for s in inbox.links:
            bad = s == j and k not in good_steps
            assert inbox.receive(s, *message(sc, s, k, nan if bad else None), now=k)
        assert inbox.ready(k)
        inbox.inputs(k)
        if inbox.starved() is not None:
            starved_at = k
            break
    # held at 0..4, good at 5, held again from 6: the 11th held step in a row (step 16) is one too
    # many
    assert starved_at == 16 and inbox.links[j].held_run == 11
    why = inbox.starved()
    assert (
        f'no good input from {inbox.links[j].name} for 11 steps' in why
        and 'stale_after = 0.01 s' in why
    )
    assert '16 messages rejected (non_finite 16)' in why
    assert all(link.held_run == 0 for s, link in inbox.links.items() if s != j)
    # without a bound (stale_after inf, the default of a bare Inbox) nothing is ever starved
    free = Inbox(AgentBatch(sc, [i]), LOCKSTEP, 50)
    for k in range(40):
        for s in free.links:
            free.receive(s, *message(sc, s, k, nan if s == j else None), now=k)
        free.inputs(k)
    assert free.starved() is None and free.links[j].held == 40


def test_lockstep_cut_steps_are_not_rejections_and_do_not_count_as_held():
    link = make_link(LOCKSTEP, spans=[(3, 8)])
    for k in range(12):
        if not link.cut_at(k):
            send(link, k, sample(k), now=k, nan=k >= 1)
        assert link.ready(k)
        link.input(k)
    # held at 1, 2 and 8..11 (6 rejected steps); the cut steps 3..7 are the outage's, not counted
    assert link.held == 6 and link.held_run == 6 and link.cut == 0
    assert link.rejections() == '6 messages rejected (non_finite 6)'


def test_realtime_a_sender_of_only_rejected_messages_goes_stale_with_its_rejections(paper):
    sc = paper
    i = next(i for i in range(sc.agents) if sc.graph.pinning[i] > 0 and sc.graph.in_neighbours[i])
    j = sc.graph.in_neighbours[i][0]
    log = Log()
    inbox = Inbox(AgentBatch(sc, [i]), REALTIME, 50, stale_after=0.01, log=log)
    inbox.begin(0)
    nan = [math.nan] * sc.dof
    went_stale = None
    for k in range(30):
        for s in inbox.links:
            inbox.receive(s, *message(sc, s, k, nan if s == j and k >= 3 else None), now=k)
        inbox.watch(k)
        if went_stale is None and inbox.stale:
            went_stale = k
        inbox.inputs(k)
    name = inbox.links[j].name
    assert inbox.stale == [name]  # the rejected messages are no samples: it stays stale
    assert went_stale == 2 + int(round(0.01 / sc.simulation.dt)) + 1
    warn = [text for level, text in log.lines if level == 'WARN' and ' is stale ' in text]
    assert len(warn) == 1 and name in warn[0] and 'messages rejected (non_finite' in warn[0]
    assert 'holding its last sample (step 2)' in warn[0]


# --------------------------------------------------------------------------- run-ahead and stamps


def test_run_ahead_bounds_keep_their_values():
    for window, agents in [(1, 1), (4, 3), (50, 3), (50, 100), (300, 7)]:
        r = RunAhead(window, agents)
        assert r.lead == window + agents
        assert r.future == 4 * window + agents
        assert r.checkpoint_lag == window + agents + 2
        assert r.consumed_keep == 2 * window + agents + 4
        assert r.prune == 2 * window
        assert r.topic_depth == topic_depth(window) == max(1000, 4 * window)
        assert r.recorder_depth == max(10000, 40 * window)


@given(
    st.integers(0, 10**7),
    st.sampled_from([0.001, 1 / 3000, 0.005, 0.0007]),
    st.integers(-2000, 2000),
)
def test_a_stamp_is_a_step_on_the_grid_within_a_microsecond(k, dt, offset):
    ns = stamp_ns(k, dt) + offset
    assert step_of(stamp_ns(k, dt), dt) == k
    want = k if abs(offset) <= 999 else None
    if abs(offset) <= 999 or abs(offset) > 1001:  # 1 ns of float rounding at the edge
        assert step_of(ns, dt) == (want if ns >= 0 else None)
    assert step_of(-1, dt) is None


def test_newest_step_is_the_newest_at_or_before_k():
    assert newest_step([3, 7, 5, 9], 8) == 7 and newest_step([5, 6], 4) is None
