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
Communication outages.

The ``outages`` scenario section, the hold rule of core/outage.py in the simulator, the outage
metrics, the CLI output and the figure.
"""

from __future__ import annotations

import copy
import json
import os

from conftest import REPO
from multiagent_ptc.core import scenario
from multiagent_ptc.core.agent import AgentBatch
from multiagent_ptc.core.errors import ConfigError
from multiagent_ptc.core.metrics import outage_metrics, result_outage_metrics, tracking_error
from multiagent_ptc.core.outage import (
    HeldInputs,
    initial_sample,
    LEADER,
    Outage,
    Outages,
    step_range,
)
from multiagent_ptc.core.simulator import simulate
import numpy as np
import pytest

ALL = {'start': 3.0, 'end': 3.5, 'links': 'all'}


def _with(paper, outages, **sections):
    raw = copy.deepcopy(paper.raw)
    raw['outages'] = outages
    for sec, values in sections.items():
        raw.setdefault(sec, {}).update(values)
    return scenario.from_dict(raw, source=paper.source)


# --------------------------------------------------------------------------- loader

BAD = [
    ('all', 'outages', 'must be a list'),
    ({'start': 1}, 'outages', 'must be a list'),
    ([5], 'outages[0]', 'must be a mapping'),
    ([{'start': 1.0, 'end': 2.0}], 'outages[0].links', 'is required'),
    ([{'end': 2.0, 'links': 'all'}], 'outages[0].start', 'is required'),
    ([{'start': 1.0, 'links': 'all'}], 'outages[0].end', 'is required'),
    ([{'start': 2.0, 'end': 2.0, 'links': 'all'}], 'outages[0].end', 'greater than start'),
    ([{'start': 3.0, 'end': 1.0, 'links': 'all'}], 'outages[0].end', 'greater than start'),
    ([{'start': -0.5, 'end': 1.0, 'links': 'all'}], 'outages[0].start', '>= 0'),
    ([{'start': 10.0, 'end': 11.0, 'links': 'all'}], 'outages[0].start', 'simulation.horizon'),
    ([{'start': '1', 'end': 2.0, 'links': 'all'}], 'outages[0].start', 'must be a number'),
    ([{'start': True, 'end': 2.0, 'links': 'all'}], 'outages[0].start', 'must be a number'),
    ([{'start': 1.0, 'end': float('nan'), 'links': 'all'}], 'outages[0].end', 'finite'),
    ([{'start': 1.0, 'end': float('inf'), 'links': 'all'}], 'outages[0].end', 'finite'),
    ([{'start': 1.0, 'end': 10**400, 'links': 'all'}], 'outages[0].end', 'finite'),
    (
        [{'start': 1.0, 'end': 2.0, 'links': 'some'}],
        'outages[0].links',
        "'all' or a non-empty list",
    ),
    ([{'start': 1.0, 'end': 2.0, 'links': []}], 'outages[0].links', "'all' or a non-empty list"),
    (
        [{'start': 1.0, 'end': 2.0, 'links': [[1]]}],
        'outages[0].links[0]',
        'pair [sender, receiver]',
    ),
    (
        [{'start': 1.0, 'end': 2.0, 'links': [1, 2]}],
        'outages[0].links[0]',
        'pair [sender, receiver]',
    ),
    (
        [{'start': 1.0, 'end': 2.0, 'links': [[2, 1]]}],
        'outages[0].links[0]',
        'not an edge of the graph',
    ),
    (
        [{'start': 1.0, 'end': 2.0, 'links': [[1, 1]]}],
        'outages[0].links[0]',
        'not an edge of the graph',
    ),
    (
        [{'start': 1.0, 'end': 2.0, 'links': [[2, 3]]}],
        'outages[0].links[0]',
        'not an edge of the graph',
    ),
    (
        [{'start': 1.0, 'end': 2.0, 'links': [['leader', 2]]}],
        'outages[0].links[0]',
        'does not hear the leader',
    ),
    (
        [{'start': 1.0, 'end': 2.0, 'links': [[1, 4]]}],
        'outages[0].links[0]',
        'receiver must be a follower number 1..3',
    ),
    ([{'start': 1.0, 'end': 2.0, 'links': [[1, 0]]}], 'outages[0].links[0]', 'receiver must be'),
    (
        [{'start': 1.0, 'end': 2.0, 'links': [[0, 2]]}],
        'outages[0].links[0]',
        "sender must be a follower number 1..3 or 'leader'",
    ),
    ([{'start': 1.0, 'end': 2.0, 'links': [[1.0, 2]]}], 'outages[0].links[0]', 'sender must be'),
    ([{'start': 1.0, 'end': 2.0, 'links': [[True, 2]]}], 'outages[0].links[0]', 'sender must be'),
    (
        [{'start': 1.0, 'end': 2.0, 'links': [['Leader', 2]]}],
        'outages[0].links[0]',
        'sender must be',
    ),
    (
        [{'start': 1.0, 'end': 2.0, 'links': [[1, 2], ['boss', 3]]}],
        'outages[0].links[1]',
        'sender must be',
    ),
    (
        [{'start': 1.0, 'end': 2.0, 'links': 'all', 'Links': 'all'}],
        'outages[0].Links',
        'unknown key',
    ),
    ([ALL, {'start': 1.0, 'end': 0.5, 'links': 'all'}], 'outages[1].end', 'greater than start'),
    (
        [ALL, {'start': 1.0, 'end': 2.0, 'links': [[1, 2], [3, 2]]}],
        'outages[1].links[1]',
        'not an edge',
    ),
]


@pytest.mark.parametrize(
    'outages, field, rule', BAD, ids=[f'{f}-{r[:20]}-{i}' for i, (_, f, r) in enumerate(BAD)]
)
def test_bad_outages_rejected_with_one_line_naming_the_field(paper, outages, field, rule):
    with pytest.raises(ConfigError) as info:
        _with(paper, outages)
    msg = str(info.value)
    assert len(msg.splitlines()) == 1 and '\n' not in msg
    assert info.value.field == field, msg
    assert msg.startswith(f'{field}: ') and rule in msg, msg


def test_bad_outage_in_a_file_exits_2_with_one_line(tmp_path, capsys):
    from multiagent_ptc import cli

    raw = copy.deepcopy(scenario.load(os.path.join(REPO, 'config', 'paper.yaml')).raw)
    raw['outages'] = [{'start': 1.0, 'end': 2.0, 'links': [[3, 1]]}]
    raw['arm']['urdf'] = os.path.join(REPO, 'multiagent_ptc', 'urdf', 'two_link.urdf')
    import yaml

    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(raw), encoding='utf-8')
    assert cli.main(['validate', str(path)]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and 'outages[0].links[0]: not an edge of the graph' in err, (
        err
    )
    assert 'Traceback' not in err


@pytest.mark.parametrize('empty', [None, []])
def test_absent_or_empty_section_is_no_outage(paper, empty):
    s = _with(paper, empty)
    assert not s.outages and len(s.outages) == 0 and not paper.outages
    assert not any(
        s.outages.cut(i, j, k) for i in range(3) for j in (LEADER, 0, 1, 2) for k in (0, 10, 5000)
    )


def test_links_all_and_pairs_stored_zero_based(paper):
    s = _with(paper, [ALL, {'start': 6.0, 'end': 6.5, 'links': [['leader', 1], [1, 3]]}])
    o = s.outages
    assert len(o) == 2 and o.dt == paper.simulation.dt
    # paper graph: b = (1, 0, 0); a_21 = 1, a_31 = 2 -> links leader->0, 0->1, 0->2 (0-based)
    assert o.entries[0].everything and set(o.entries[0].links) == {(LEADER, 0), (0, 1), (0, 2)}
    assert o.entries[1].links == ((LEADER, 0), (0, 2)) and not o.entries[1].everything
    assert o.entries[1].as_dict() == {'start': 6.0, 'end': 6.5, 'links': [['leader', 1], [1, 3]]}
    assert (
        o.cut(0, LEADER, 3000)
        and o.cut(1, 0, 3499)
        and not o.cut(1, 0, 3500)
        and not o.cut(1, 0, 2999)
    )
    assert (
        o.cut(2, 0, 6000)
        and not o.cut(1, 0, 6000)
        and o.cut(0, LEADER, 6499)
        and not o.cut(0, LEADER, 6500)
    )
    assert not o.cut(1, LEADER, 3200) and not o.cut(0, 1, 3200)  # not edges: never cut


def test_with_changes_replaces_the_outages_list(paper):
    s = paper.with_changes({'outages': [ALL]})
    assert len(s.outages) == 1
    assert not s.with_changes({'outages': []}).outages
    with pytest.raises(ConfigError, match=r'outages\[0\]\.end'):
        paper.with_changes({'outages': [{'start': 1.0, 'end': 0.0, 'links': 'all'}]})


# ------------------------------------------------------------------------- the step grid and cut()


@pytest.mark.parametrize('dt', [0.001, 0.0001, 0.003, 0.1, 1 / 3])
def test_step_range_is_exactly_start_le_k_dt_lt_end(dt):
    rng = np.random.default_rng(1)
    starts = list(rng.uniform(0, 5, 40)) + [0.0, 3.0, 2.9, 0.3, 7 * dt, 1234 * dt]
    for start in starts:
        for length in (dt / 3, dt, 0.5, 1.0, 17 * dt):
            end = start + length
            k0, k1 = step_range(start, end, dt)
            ks = np.arange(0, int((end + 1) / dt) + 3)
            want = np.flatnonzero((ks * dt >= start) & (ks * dt < end))
            got = np.arange(k0, k1)
            assert np.array_equal(got, want), (start, end, dt, k0, k1, want[:3])


def test_cut_equals_the_definition_for_overlapping_entries():
    dt = 0.01
    entries = [
        Outage(0.1, 0.3, ((LEADER, 0), (0, 1))),
        Outage(0.25, 0.5, ((0, 1),)),
        Outage(0.7, 0.705, ((0, 2),)),
        Outage(0.0, 0.02, ((0, 2), (LEADER, 0))),
    ]
    o = Outages(entries, dt)
    for r, s in [(0, LEADER), (1, 0), (2, 0), (1, LEADER), (2, 1)]:
        for k in range(100):
            want = any(e.start <= k * dt < e.end and (s, r) in e.links for e in entries)
            assert o.cut(r, s, k) == want, (r, s, k)
    assert o.intervals(1, 0) == ((10, 50),)  # [10, 30) and [25, 50) merged
    assert o.intervals(2, 0) == ((0, 2), (70, 71))


def test_held_inputs_on_uncut_steps_are_the_fresh_arrays():
    o = Outages([Outage(0.02, 0.04, ((LEADER, 0), (0, 1)))], 0.01)
    srcs, masks = (
        np.array([[0], [0]]),
        np.array([[0.0], [1.0]]),
    )  # agent 0: padding slot; agent 1 hears 0
    hold = HeldInputs(o, [0, 1], srcs, masks, 10, np.zeros((2, 1, 2, 1)), np.zeros((2, 1)))
    fresh = [(np.full((2, 1, 2, 1), float(k)), np.full((2, 1), 10.0 + k)) for k in range(10)]
    for k, (nbr, lead) in enumerate(fresh):
        got_nbr, got_lead = hold(k, nbr, lead)
        if k in (2, 3):  # cut: agent 1's slot and agent 0's leader hold step 1's samples
            assert got_nbr[1, 0, 0, 0] == 1.0 and got_nbr[0, 0, 0, 0] == k  # padding never cut
            assert (
                got_lead.shape == (2, 2, 1)
                and got_lead[0, 0, 0] == 11.0
                and got_lead[1, 0, 0] == 10.0 + k
            )
        else:
            assert got_nbr is nbr and got_lead is lead


# --------------------------------------------------------------------------- the simulator


def test_no_outage_section_runs_the_plain_loop_bit_for_bit(paper, paper_run):
    for empty in (None, []):
        r = simulate(_with(paper, empty))
        for key in ('q', 'dq', 'tau', 'events', 'theta'):
            assert np.array_equal(getattr(r, key), getattr(paper_run, key)), key


def test_cut_at_step_0_only_changes_nothing(paper):
    sc = paper.with_changes({'simulation.horizon': 0.5})
    base = simulate(sc)
    r = simulate(_with(sc, [{'start': 0.0, 'end': 0.0005, 'links': 'all'}]))
    assert r.scenario.outages.cut(0, LEADER, 0) and not r.scenario.outages.cut(0, LEADER, 1)
    assert np.array_equal(r.q, base.q) and np.array_equal(r.tau, base.tau)


def test_outage_run_equals_nominal_until_the_first_cut_step_then_differs(paper, paper_run):
    r = simulate(_with(paper, [ALL]))
    k0 = 3000
    # the state at t_k0 is computed from inputs before k0; tau at k0 already uses a held sample
    assert np.array_equal(r.q[: k0 + 1], paper_run.q[: k0 + 1]) and np.array_equal(
        r.tau[:k0], paper_run.tau[:k0]
    )
    assert not np.array_equal(r.q[k0 + 2:], paper_run.q[k0 + 2:])  # fmt: skip


def _last_uncut(entries, receiver, sender, k, dt):
    """Apply the hold rule, from the entries' definition alone (1-based links as in the file)."""

    def cut(m):
        return any(
            e['start'] <= m * dt < e['end']
            and (e['links'] == 'all' or [sender, receiver] in e['links'])
            for e in entries
        )

    while k > 0 and cut(k):
        k -= 1
    return k


def test_simulator_equals_a_loop_reference_of_the_hold_rule():
    """
    Step independent single-agent batches (what the nodes run) with inputs built by a plain loop.

    On a cut step, the sender's state at the last uncut step of the simulated run. Bit for bit the
    simulator.
    """
    base = scenario.load(os.path.join(REPO, 'config', 'three_link_team.yaml'))
    N = base.agents
    # every edge of this graph, 1-based (sender, receiver)
    edges = [['leader', i + 1] for i in range(N) if base.graph.pinning[i] > 0] + [
        [j + 1, i + 1] for i in range(N) for j in base.graph.in_neighbours[i]
    ]
    assert len(edges) >= 4
    entries = [
        {
            'start': 0.0,
            'end': 0.05,
            'links': [edges[1]],
        },  # cut from step 0: holds the initial state
        {'start': 0.1, 'end': 0.25, 'links': [edges[0], edges[2]]},
        {'start': 0.2, 'end': 0.3, 'links': [edges[2], edges[-1]]},  # overlaps the previous one
        {'start': 0.35, 'end': 0.4, 'links': 'all'},
    ]
    sc = _with(base, entries, simulation={'horizon': 0.5})
    r = simulate(sc)
    dt, K = sc.simulation.dt, sc.steps
    singles = [AgentBatch(sc, [i]) for i in range(N)]
    held_any = 0
    for k in range(K):
        for i, b in enumerate(singles):
            states = {}
            for j in sc.graph.in_neighbours[i]:
                m = _last_uncut(entries, i + 1, j + 1, k, dt)
                held_any += m != k
                states[j] = (r.q[m, j], r.dq[m, j])
            if sc.graph.pinning[i] > 0:
                m = _last_uncut(entries, i + 1, 'leader', k, dt)
                held_any += m != k
                leader = np.stack((r.yd[m], r.yd_rate[m]))
            else:
                leader = np.zeros((2, sc.dof))
            rs = b.step(k, b.neighbour_array(states), leader)
            assert np.array_equal(rs.tau[0], r.tau[k, i]) and rs.events[0] == r.events[k, i], (
                k,
                i,
            )
            assert np.array_equal(b.state()[0, 0], r.q[k + 1, i]), (k, i)
    assert held_any > 100  # the outages really held samples


def test_initial_sample_is_step_0(paper, paper_run):
    assert np.array_equal(
        initial_sample(paper, LEADER), np.stack((paper_run.yd[0], paper_run.yd_rate[0]))
    )
    assert np.array_equal(
        initial_sample(paper, 1), np.stack((paper_run.q[0, 1], paper_run.dq[0, 1]))
    )


def test_per_agent_leader_rows_equal_the_shared_sample_bit_for_bit(paper):
    sc = paper.with_changes({'initial.q': [[0.05, -0.05], [0.02, 0.03], [-0.04, 0.01]]})
    a, b = AgentBatch(sc, range(3)), AgentBatch(sc, range(3))
    times = np.arange(sc.steps + 1) * sc.simulation.dt
    yd, ydr = sc.leader.sample(times)
    for k in range(200):
        lead = np.stack((yd[k], ydr[k]))
        ra = a.step(k, a.team_neighbour_array(), lead)
        rb = b.step(k, b.team_neighbour_array(), np.repeat(lead[None], 3, axis=0))
        assert np.array_equal(ra.tau, rb.tau) and np.array_equal(a.x, b.x)


# ------------------------------------------------------------------------- degradation and metrics


@pytest.fixture(scope='module')
def outage_run(paper):
    return simulate(_with(paper, [ALL]))


def test_outage_degrades_tracking_and_the_team_recovers(outage_run, paper_run):
    rows = result_outage_metrics(outage_run)
    nominal = outage_metrics(
        paper_run.times,
        paper_run.q,
        paper_run.yd,
        paper_run.events,
        outage_run.scenario.outages,
        paper_run.scenario.metrics.nu,
    )
    assert len(rows) == 3 and [r.agent for r in rows] == [1, 2, 3]
    nu = outage_run.scenario.metrics.nu
    for r, n in zip(rows, nominal):
        assert (
            n.peak_error_during < nu and n.recovery_time == 0.0
        )  # without the outage: inside nu throughout
        assert r.peak_error_during > 5 * n.peak_error_during and r.peak_error_during > 2 * nu
        assert r.peak_error_before == pytest.approx(n.peak_error_before)
        assert r.recovery_time is not None and 0.0 < r.recovery_time < 0.5
        assert r.after_window == pytest.approx(6.5)
    err = tracking_error(outage_run.q, outage_run.yd)
    for r in rows:  # the recovery time is the last exit from nu after the outage
        k = int(round((3.5 + r.recovery_time) / outage_run.scenario.simulation.dt))
        assert (err[k:, r.agent - 1] <= nu).all() and err[k - 1, r.agent - 1] > nu


def test_outage_metrics_report_not_recovered_honestly():
    dt, K = 0.1, 40
    times = np.arange(K + 1) * dt
    yd = np.zeros((K + 1, 1))
    q = np.zeros((K + 1, 2, 1))
    q[10:15, :, 0] = 1.0  # both followers out of nu during [1.0, 1.5)
    q[15:18, 0, 0] = 0.5  # follower 1 back within nu at t = 1.8
    q[15:, 1, 0] = 0.3  # follower 2 never back
    q[30, 0, 0] = (
        0.2  # follower 1 out again at t = 3.0, in the next outage's window: not in the first's
    )
    events = np.zeros((K, 2), dtype=bool)
    events[10:15:2, 0] = True
    entries = [Outage(1.0, 1.5, ((LEADER, 0),)), Outage(3.0, 4.0, ((LEADER, 0),))]
    o = Outages(entries, dt)
    rows = outage_metrics(times, q, yd, events, o, 0.1)
    first = {r.agent: r for r in rows if r.outage == 1}
    second = {r.agent: r for r in rows if r.outage == 2}
    assert first[1].peak_error_during == 1.0 and first[1].peak_error_after == 0.5
    assert first[1].recovery_time == pytest.approx(0.3) and first[1].after_window == pytest.approx(
        1.4
    )
    assert first[1].events_during == 3 and first[2].events_during == 0
    assert first[1].peak_error_before == 0.0
    assert first[2].recovery_time is None  # never back within nu
    assert (
        second[1].peak_error_during == 0.2
        and second[1].recovery_time == 0.0
        and second[1].after_window == 0.0
    )
    assert second[2].recovery_time is None
    rows = outage_metrics(
        times, q, yd, events, Outages([Outage(3.5, 9.0, ((LEADER, 0),))], dt), 0.1
    )
    assert all(
        r.recovery_time is None and r.peak_error_after is None and r.after_window == 0.0
        for r in rows
    )


def test_paper_outage_config_loads_and_simulates_without_diverging():
    sc = scenario.load(os.path.join(REPO, 'config', 'paper_outage.yaml'))
    paper = scenario.load(os.path.join(REPO, 'config', 'paper.yaml'))
    assert sc.outages and sc.outages.entries[0].everything
    raw = copy.deepcopy(sc.raw)
    for key in ('outages', 'name', 'description'):
        raw.pop(key)
    assert raw == {
        k: v for k, v in paper.raw.items() if k not in ('name', 'description')
    }  # the paper's, plus the outage
    r = simulate(sc)
    assert np.all(np.isfinite(r.q)) and np.all(np.isfinite(r.tau))
    rows = result_outage_metrics(r)
    assert all(x.recovery_time is not None for x in rows)
    assert tracking_error(r.q, r.yd)[-1].max() < sc.metrics.nu


# ----------------------------------------------------------------- the command line and the figure


@pytest.mark.slow
def test_simulate_prints_and_writes_the_outage_metrics(tmp_path, capsys):
    from multiagent_ptc import cli

    out = tmp_path / 'run'
    code = cli.main(
        [
            'simulate',
            os.path.join(REPO, 'config', 'paper_outage.yaml'),
            '--set',
            'simulation.horizon=4.5',
            '--out',
            str(out),
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    assert 'communication outages' in text and 'recovery [s]' in text and '[3, 3.5)' in text
    data = json.loads((out / 'metrics.json').read_text())
    assert data['outages'] == [{'start': 3.0, 'end': 3.5, 'links': 'all'}]
    rows = data['outage_metrics']
    assert len(rows) == 3 and all(
        r['recovery_time'] is not None and r['peak_error_during'] > 0.2 for r in rows
    )
    assert (out / 'outage_error.png').stat().st_size > 10000 and (
        out / 'tracking_error.png'
    ).exists()


def test_simulate_without_outages_prints_no_outage_table(tmp_path, capsys):
    from multiagent_ptc import cli

    out = tmp_path / 'run'
    assert (
        cli.main(
            [
                'simulate',
                os.path.join(REPO, 'config', 'paper.yaml'),
                '--set',
                'simulation.horizon=0.5',
                '--out',
                str(out),
                '--no-figures',
            ]
        )
        == 0
    )
    assert 'communication outages' not in capsys.readouterr().out
    data = json.loads((out / 'metrics.json').read_text())
    assert 'outages' not in data and 'outage_metrics' not in data


def test_shade_outages_marks_only_overlapping_intervals():
    import matplotlib.pyplot as plt
    from multiagent_ptc.plots import shade_outages

    fig, ax = plt.subplots()
    assert shade_outages(ax, [(1.0, 2.0), (5.0, 6.0), (9.5, 12.0)], 0.0, 10.0) == 2 + 1
    assert shade_outages(ax, [(11.0, 12.0)], 0.0, 10.0) == 0
    assert shade_outages(ax, None) == 0
    labels = [h.get_label() for h in ax.get_legend_handles_labels()[0]]
    assert labels.count('communication outage') == 1
    plt.close(fig)


# --------------------------------------------------------------------------- the study command


def test_parse_links():
    from multiagent_ptc.cli.outage_study import parse_links

    assert parse_links('all') == 'all'
    assert parse_links('leader-1') == [['leader', 1]]
    assert parse_links('1-2+1-3') == [[1, 2], [1, 3]]
    for bad in ('1', 'leader', 'a-b', '1-2+', '1-2-3'):
        with pytest.raises(ConfigError, match='--links'):
            parse_links(bad)


@pytest.mark.slow
def test_outage_study_command_table_json_and_figures(tmp_path, capsys):
    from multiagent_ptc import cli

    out = tmp_path / 'study'
    code = cli.main(
        [
            'outage-study',
            os.path.join(REPO, 'config', 'paper.yaml'),
            '--set',
            'simulation.horizon=2.0',
            '--start',
            '0.5',
            '--lengths',
            '0.1,0.3',
            '--links',
            'all,1-2+1-3',
            '--out',
            str(out),
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    assert '5 runs' in text and 'peak during [rad]' in text and '1-2+1-3' in text
    data = json.loads((out / 'outage_study.json').read_text())
    runs = data['runs']
    assert [(r['links'], r['length']) for r in runs] == [
        ('all', 0.1),
        ('all', 0.3),
        ('1-2+1-3', 0.1),
        ('1-2+1-3', 0.3),
    ]
    for r in runs:
        assert r['outage']['end'] == pytest.approx(0.5 + r['length']) and len(r['agents']) == 3
        # the outage changed the run: worse than the baseline in the same window, for the receivers
        receivers = (1, 2, 3) if r['links'] == 'all' else (2, 3)
        for a, n in zip(r['agents'], r['nominal']):
            if a['agent'] in receivers:
                assert a['peak_error_during'] > n['peak_error_during']
            else:
                # follower 1 hears the leader on an uncut link: bit for bit the baseline to t = 2
                assert a['peak_error_during'] == n['peak_error_during']
    longer = {r['links']: r for r in runs if r['length'] == 0.3}
    shorter = {r['links']: r for r in runs if r['length'] == 0.1}
    for k in longer:
        assert max(a['peak_error_during'] for a in longer[k]['agents']) > max(
            a['peak_error_during'] for a in shorter[k]['agents']
        )
    assert (out / 'outage_peak.png').stat().st_size > 10000 and (
        out / 'outage_error.png'
    ).stat().st_size > 10000


def test_outage_study_rejects_bad_arguments_with_one_line(capsys):
    from multiagent_ptc import cli

    paper = os.path.join(REPO, 'config', 'paper.yaml')
    assert cli.main(['outage-study', paper, '--lengths', '0.1,x']) == 2
    assert (
        cli.main(['outage-study', paper, '--links', '2-1']) == 2
    )  # not an edge: the loader's message
    assert cli.main(['outage-study', paper, '--start', '20']) == 2  # after the horizon
    err = capsys.readouterr().err.splitlines()
    assert (
        len(err) == 3
        and '--lengths' in err[0]
        and 'outages[0].links[0]: not an edge' in err[1]
        and 'outages[0].start' in err[2]
    ), err


def test_held_links_per_agent_equal_the_simulator_bit_for_bit():
    """The node's view: one inbox Link per in-neighbour and leader link of a batch of one."""
    from multiagent_ptc.core.inbox import Link, LOCKSTEP
    from multiagent_ptc.core.runahead import RunAhead

    base = scenario.load(os.path.join(REPO, 'config', 'three_link_team.yaml'))
    sc = _with(
        base,
        [
            {'start': 0.0, 'end': 0.03, 'links': 'all'},
            {'start': 0.1, 'end': 0.2, 'links': 'all'},
            {'start': 0.15, 'end': 0.3, 'links': [['leader', 1]]},
        ],
        simulation={'horizon': 0.4},
    )
    r = simulate(sc)
    N = sc.agents
    singles = [AgentBatch(sc, [i]) for i in range(N)]
    ahead = RunAhead(50, N)

    def link(i, j):
        return Link(j, initial_sample(sc, j), LOCKSTEP, ahead, outages=sc.outages, receiver=i)

    links = [{j: link(i, j) for j in sc.graph.in_neighbours[i]} for i in range(N)]
    leaders = [link(i, LEADER) for i in range(N)]
    cuts = 0
    for k in range(sc.steps):
        states = {
            i: np.stack((b.q.copy(), b.v.copy())) for i, b in enumerate(singles)
        }  # what each publishes at k
        lead = np.stack((r.yd[k], r.yd_rate[k]))
        for i, b in enumerate(singles):
            for j, held in links[i].items():
                held.put(k, states[j])  # dropped on arrival if the link is cut at k
            got = {j: held.input(k) for j, held in links[i].items()}
            cuts += sum(held.cut_at(k) for held in links[i].values())
            leaders[i].put(k, lead)
            ld = leaders[i].input(k) if sc.graph.pinning[i] > 0 else np.zeros((2, sc.dof))
            rs = b.step(k, b.neighbour_array(got), ld)
            assert np.array_equal(rs.tau[0], r.tau[k, i]) and rs.events[0] == r.events[k, i], (
                k,
                i,
            )
    for i, b in enumerate(singles):
        assert np.array_equal(b.state()[0], np.stack((r.q[-1, i], r.dq[-1, i]))), i
    assert cuts > 100


def test_rerun_applies_the_hold_rule():
    """
    ``multiagent-ptc rerun``'s core against a simulated outage run shaped like a lockstep bag.

    Every follower agrees bit for bit; without the hold rule (no outages in the re-run's scenario)
    it parts.
    """
    from types import SimpleNamespace

    from multiagent_ptc.rerun import rerun

    sc = _with(
        scenario.load(os.path.join(REPO, 'config', 'paper.yaml')),
        [{'start': 0.1, 'end': 0.3, 'links': 'all'}],
        simulation={'horizon': 0.5},
    )
    r = simulate(sc)
    run = SimpleNamespace(
        times=r.times,
        q=r.q,
        dq=r.dq,
        yd=r.yd,
        yd_rate=r.yd_rate,
        events=r.events,
        tau=r.tau,
        theta_samples=[
            [(k, float(r.theta[k, i])) for k in range(0, sc.steps + 1, 50)]
            for i in range(sc.agents)
        ],
        constants={'mode': 'lockstep'},
    )
    for agent in (1, 2, 3):
        rep = rerun(run, sc, agent, 0.0)
        assert rep.agrees and rep.max_state_error == 0.0, rep.summary()
    rep = rerun(run, sc.with_changes({'outages': []}), 1, 1e-9)
    assert not rep.agrees and 0.1 <= rep.first.time <= 0.31, rep.summary()


@pytest.mark.slow
def test_analyze_scores_and_shades_the_outages_of_the_bags_scenario(tmp_path, capsys, monkeypatch):
    """
    ``analyze`` takes the outages from the scenario stored in the bag (here.

    A RecordedRun made from a simulation, and the scenario handed over in place of the bag's
    attachment).
    """
    from multiagent_ptc import cli
    from multiagent_ptc.cli import analyze
    from multiagent_ptc.recorded_run import RecordedRun

    sc = scenario.load(os.path.join(REPO, 'config', 'paper_outage.yaml')).with_changes(
        {'simulation.horizon': 4.5}
    )
    r = simulate(sc)
    c = {
        'name': sc.name,
        'mode': 'lockstep',
        'agents': sc.agents,
        'dt': sc.simulation.dt,
        'T_rho': sc.controller.T_rho,
        'nu': sc.metrics.nu,
        'joint_names': list(sc.joint_names),
    }
    run = RecordedRun(
        c,
        r.times,
        r.q,
        r.dq,
        r.yd,
        r.yd_rate,
        r.applied,
        r.tau,
        r.events,
        r.theta,
        counts={'x': 1},
        wall_span_s=4.5,
    )
    monkeypatch.setattr(analyze, 'load_recorded', lambda bag: run)
    monkeypatch.setattr('multiagent_ptc.rerun.scenario_of_bag', lambda bag, override=None: sc)
    out = tmp_path / 'analysis'
    assert cli.main(['analyze', 'some_bag', '--out', str(out)]) == 0
    assert 'communication outages' in capsys.readouterr().out
    data = json.loads((out / 'metrics.json').read_text())
    assert data['outage_metrics'] == [m.as_dict() for m in result_outage_metrics(r)]
    assert (out / 'outage_error.png').exists()
    # a bag whose scenario does not load here: scored without outages, no error
    monkeypatch.setattr(
        'multiagent_ptc.rerun.scenario_of_bag',
        lambda bag, override=None: (_ for _ in ()).throw(
            ConfigError('--scenario', 'does not load')
        ),
    )
    assert cli.main(['analyze', 'some_bag', '--out', str(tmp_path / 'plain'), '--no-figures']) == 0
    assert 'outage_metrics' not in json.loads((tmp_path / 'plain' / 'metrics.json').read_text())


def test_cli_set_replaces_the_outages_and_validate_names_them(capsys):
    from multiagent_ptc import cli

    paper = os.path.join(REPO, 'config', 'paper.yaml')
    assert (
        cli.main(
            ['validate', paper, '--set', 'outages=[{start: 1, end: 2, links: [[leader, 1]]}]']
        )
        == 0
    )
    assert 'outages: [1, 2) s: leader->1' in capsys.readouterr().out
    assert (
        cli.main(
            ['validate', os.path.join(REPO, 'config', 'paper_outage.yaml'), '--set', 'outages=[]']
        )
        == 0
    )
    assert 'outages' not in capsys.readouterr().out
    assert (
        cli.main(
            ['validate', paper, '--set', 'outages=[{start: 1, end: 2, links: [[leader, 2]]}]']
        )
        == 2
    )
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and 'outages[0].links[0]: not an edge' in err
