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

"""Each trigger fires exactly on its rule, on hand-made sequences of omega."""

from multiagent_ptc.core.triggers import (
    FixedThreshold,
    Periodic,
    RelativeThreshold,
    SwitchingThreshold,
)
import numpy as np
import pytest


def run(trigger, omegas, agents=1):
    """
    Feed omega_k (lists of per-agent vectors).

    Return the event flags per step and the held inputs.
    """
    trigger.reset(agents, len(omegas[0][0]))
    flags, held = [], []
    for k, om in enumerate(omegas):
        flags.append(trigger.update(k, np.array(om, dtype=float)))
        held.append(trigger.held.copy())
    return flags, held


# binary-exact parameters and values, so that "exactly at the threshold" is exact
RHO, N1, N2, D = 0.25, 0.5, 0.75, 10.0


def test_switching_relative_branch_below_D():
    # held 2.0 (< D): threshold rho |tau| + n1 = 1.0
    trig = SwitchingThreshold(RHO, N1, N2, D)
    flags, held = run(trig, [[[2.0]], [[2.96875]], [[3.0]], [[3.5]], [[4.25]]])
    # 3.0: |e| = 1.0 fires (>=); then held 3.0: threshold 1.25; 3.5 no; 4.25 fires
    assert [f[0] for f in flags] == [True, False, True, False, True]
    assert held[2][0, 0] == 3.0 and held[3][0, 0] == 3.0 and held[4][0, 0] == 4.25
    flags, _ = run(trig, [[[-2.0]], [[-1.0]]])  # negative inputs: |tau| = 2, |e| = 1
    assert [f[0] for f in flags] == [True, True]


def test_switching_fixed_branch_at_and_above_D():
    # held 20 (>= D): threshold n2 = 0.75, much tighter than rho |tau| + n1 = 5.5
    trig = SwitchingThreshold(RHO, N1, N2, D)
    flags, _ = run(trig, [[[20.0]], [[20.5]], [[20.75]], [[21.25]], [[21.5]]])
    assert [f[0] for f in flags] == [True, False, True, False, True]
    # exactly at |tau| = D the fixed branch applies; just below D the relative one
    flags, _ = run(trig, [[[10.0]], [[10.5]], [[10.75]]])
    assert [f[0] for f in flags] == [True, False, True]
    flags, _ = run(trig, [[[9.5]], [[12.0]], [[12.5]]])
    assert [f[0] for f in flags] == [
        True,
        False,
        True,
    ]  # held 9.5 < D: |e| = 2.5 < 2.875, then 3.0 fires


def test_switching_per_joint_and_norm_rules():
    omegas = [[[1.0, 1.0]], [[1.5, 1.5]], [[1.5, 2.0]]]
    per_joint = SwitchingThreshold(0.2, 0.5, 0.7, 10.0, rule='per_joint')
    # joint thresholds 0.7: |e| = 0.5, 0.5 -> no; then 0.5, 1.0 -> joint 2 fires, whole vector sent
    flags, held = run(per_joint, omegas)
    assert [f[0] for f in flags] == [True, False, True]
    np.testing.assert_array_equal(held[2], [[1.5, 2.0]])
    norm = SwitchingThreshold(0.2, 0.5, 0.7, 10.0, rule='norm')
    # ||tau|| = sqrt 2: threshold 0.2 sqrt2 + 0.5 = 0.783; ||e|| = 0.707 -> no; then ||(0.5, 1)|| =
    # 1.118 -> yes
    flags, _ = run(norm, omegas)
    assert [f[0] for f in flags] == [True, False, True]


def test_one_decision_per_agent_per_step_and_agents_independent():
    trig = SwitchingThreshold(0.2, 0.5, 0.7, 10.0)
    flags, held = run(trig, [[[0.0], [0.0]], [[5.0], [0.1]], [[5.0], [0.2]]], agents=2)
    # exactly one decision per agent per step
    assert flags == [[True, True], [True, False], [False, False]]
    assert trig.last_event == [1, 0]


def test_fixed_and_relative():
    fixed = FixedThreshold(0.7)
    flags, _ = run(fixed, [[[100.0]], [[100.6]], [[100.7]]])
    assert [f[0] for f in flags] == [True, False, True]
    rel = RelativeThreshold(delta=0.1, offset=0.5)
    # held 100: threshold 10.5
    flags, _ = run(rel, [[[100.0]], [[110.4]], [[110.5]]])
    assert [f[0] for f in flags] == [True, False, True]


def test_time_triggered_and_periodic():
    om = [[[float(k)]] for k in range(10)]
    flags, _ = run(Periodic(1), om)
    assert all(f[0] for f in flags)
    flags, held = run(Periodic(3), om)
    assert [k for k, f in enumerate(flags) if f[0]] == [0, 3, 6, 9]
    assert held[5][0, 0] == 3.0


@pytest.mark.parametrize(
    'trig',
    [
        SwitchingThreshold(0.2, 0.5, 0.7, 10.0),
        FixedThreshold(0.7),
        RelativeThreshold(0.2, 0.5),
        Periodic(4),
    ],
)
def test_first_sample_always_transmits(trig):
    flags, held = run(trig, [[[0.0, 0.0]], [[0.0, 0.0]]])
    assert flags[0] == [True] and flags[1] == [False]


@pytest.mark.parametrize(
    'make', [lambda: SwitchingThreshold(0.2, 0.5, 1.0, 10.0), lambda: Periodic(1)]
)
def test_a_non_finite_omega_is_never_transmitted(make):
    trig = make()
    trig.reset(2, 2)
    assert trig.update(0, [[1.0, 2.0], [3.0, 4.0]]) == [True, True]
    flags = trig.update(1, [[float('nan'), 50.0], [30.0, 40.0]])
    assert flags == [False, True]
    assert trig.held.tolist() == [[1.0, 2.0], [30.0, 40.0]] and trig.refused == [1, 0]
    flags = trig.update(2, [[float('inf'), 1.0], [30.0, 40.0]])
    assert flags[0] is False and trig.refused[0] == 2 and trig.held[0].tolist() == [1.0, 2.0]
    assert trig.last_event[0] == 0


def test_dynamic_trigger_is_the_switching_rule_without_credit_and_spends_its_credit():
    from multiagent_ptc.core.triggers import DynamicThreshold, SwitchingThreshold

    dyn = DynamicThreshold(0.2, 0.5, 0.7, 10.0, lam=10.0, theta=0.01, dt=0.001)
    sw = SwitchingThreshold(0.2, 0.5, 0.7, 10.0)
    for t in (dyn, sw):
        t.reset(1, 2)
    assert (
        dyn.update(0, [[1.0, 1.0]]) == sw.update(0, [[1.0, 1.0]]) == [True]
    )  # the first sample always
    # after the event, eta gained dt * min bound; e = 0 below the bound: eta grows, nothing fires
    assert dyn.eta[0] == pytest.approx(0.001 * 0.7)
    for k in range(1, 200):
        assert dyn.update(k, [[1.1, 1.0]]) == [False]
    eta = dyn.eta[0]
    assert eta > 0.01  # credit built up: ~ (b - |e|) / lambda
    # an excursion beyond the static bound: the switching rule fires at once, the dynamic one
    # spends eta first
    assert sw.update(200, [[1.0 + 0.8, 1.0]]) == [True]
    assert dyn.update(200, [[1.0 + 0.8, 1.0]]) == [False] and dyn.eta[0] < eta
    fired = next(k for k in range(201, 5000) if dyn.update(k, [[1.0 + 0.8, 1.0]])[0])
    assert fired > 201  # a lasting excursion still fires once the credit is spent
    # with no credit (eta = 0) the rule is the switching threshold's
    dyn.eta[0] = 0.0
    assert dyn.fires_rows(
        9999, [1], [[1.0 + 0.71, 1.0]], [[1.0, 1.0]], [sw.limits([1.0, 1.0])]
    ) == [True]


def test_dynamic_trigger_keys_are_validated(paper):
    from multiagent_ptc.core.errors import ConfigError

    sc = paper.with_changes({'trigger.type': 'dynamic', 'trigger.dynamic_theta': 0.002})
    assert sc.trigger.dynamic_theta == 0.002 and sc.trigger.dynamic_lambda == 10.0
    with pytest.raises(ConfigError, match='trigger.dynamic_theta'):
        paper.with_changes({'trigger.dynamic_theta': 0.0})
    with pytest.raises(ConfigError, match='trigger.dynamic_lambda'):
        paper.with_changes({'trigger.dynamic_lambda': -1.0})


def _dwell_reference(omegas, rho, n1, n2, D, dwell, rule):
    """
    Compute the dwell trigger's events in plain NumPy.

    Vectorised over the agents: the switching bound of
    eq. (40) on the held input, tested only once ``dwell`` steps have passed since the last
    event.
    """
    omegas = np.asarray(omegas, dtype=float)  # (K, N, n)
    held = np.zeros(omegas.shape[1:])
    last = np.full(omegas.shape[1], -1)
    flags = []
    for k, om in enumerate(omegas):
        if rule == 'norm':
            size = np.linalg.norm(held, axis=1, keepdims=True)
            err = np.linalg.norm(om - held, axis=1, keepdims=True)
        else:
            size, err = np.abs(held), np.abs(om - held)
        bound = np.where(size < D, rho * size + n1, n2)
        fire = (last < 0) | ((err >= bound).any(axis=1) & (k - last >= dwell))
        held[fire], last[fire] = om[fire], k
        flags.append(fire.tolist())
    return flags


@pytest.mark.parametrize('rule', ['per_joint', 'norm'])
@pytest.mark.parametrize('dwell', [1, 3, 7])
def test_dwell_trigger_equals_a_numpy_reference_of_its_rule(rule, dwell):
    from multiagent_ptc.core.triggers import DwellThreshold

    rng = np.random.default_rng(dwell)
    # a random walk across both branches of eq. (40) (|tau| below and above D), three agents
    start = np.array([0.0, 8.0, 20.0])[:, None]
    omegas = np.cumsum(rng.normal(0.0, 0.6, (400, 3, 2)), axis=0) + start
    trig = DwellThreshold(0.2, 0.5, 0.7, 10.0, dwell=dwell, rule=rule)
    flags, held = run(trig, omegas.tolist(), agents=3)
    expected = _dwell_reference(omegas, 0.2, 0.5, 0.7, 10.0, dwell, rule)
    assert flags == expected
    fired = np.array(expected)
    assert fired[1:].any() and not fired[1:].all()  # the rule decides, neither never nor always
    gaps = np.concatenate([np.diff(np.flatnonzero(fired[:, a])) for a in range(3)])
    assert gaps.min() >= dwell and (dwell == 1 or (gaps == dwell).any())  # the dwell binds
    if dwell == 1:  # no dwell: the switching rule itself
        switching = SwitchingThreshold(0.2, 0.5, 0.7, 10.0, rule=rule)
        assert flags == run(switching, omegas.tolist(), agents=3)[0]


def test_dwell_trigger_waits_then_fires_on_the_threshold_not_on_the_clock():
    from multiagent_ptc.core.triggers import DwellThreshold

    trig = DwellThreshold(RHO, N1, N2, D, dwell=3)
    # held 2.0: bound 1.0; |e| = 1 at step 1 and 2 is inside the dwell, fires at step 3; then a
    # constant omega never fires however long the hold (no clock: the dwell is a least gap only)
    flags, held = run(trig, [[[2.0]]] + [[[3.0]]] * 7)
    assert [f[0] for f in flags] == [True, False, False, True, False, False, False, False]
    assert held[2][0, 0] == 2.0 and held[3][0, 0] == 3.0 and trig.state() == {}


def test_dwell_trigger_key_is_validated(paper):
    from multiagent_ptc.core.errors import ConfigError
    from multiagent_ptc.core.triggers import DwellThreshold, make_trigger

    sc = paper.with_changes({'trigger.type': 'dwell', 'trigger.dwell_steps': 12})
    assert sc.trigger.dwell_steps == 12 and paper.trigger.dwell_steps == 10
    assert paper.trigger.type == 'switching'  # the paper's trigger stays the default
    trig = make_trigger(sc.trigger)
    assert isinstance(trig, DwellThreshold) and trig.dwell == 12 and trig.name == 'dwell'
    for bad, why in ((0, '>= 1'), (2.5, 'integer'), ('12', 'integer'), (True, 'integer')):
        with pytest.raises(ConfigError, match=f'trigger.dwell_steps.*{why}'):
            paper.with_changes({'trigger.dwell_steps': bad})


@pytest.mark.parametrize(
    'make',
    [
        lambda: SwitchingThreshold(0.2, 0.5, 0.7, 3.0),
        lambda: FixedThreshold(0.7),
        lambda: RelativeThreshold(0.2, 0.5),
        lambda: Periodic(3),
    ],
)
def test_rows_trigger_fires_as_the_rule_on_lists(make):
    """
    Check RowsTrigger against the rule itself.

    RowsTrigger (a sweep's batch of runs) gives the events, held inputs and refusals of the rule
    itself, on random omega crossing the thresholds and D, with a non-finite omega refused.
    """
    from multiagent_ptc.core.triggers import RowsTrigger

    rng = np.random.default_rng(2)
    omegas = np.cumsum(rng.normal(scale=0.4, size=(60, 5, 2)), axis=0) * 2.0
    omegas[7, 1, 0], omegas[0, 3, 1], omegas[20, 2, 1] = np.nan, np.inf, np.nan
    plain, rows = make(), RowsTrigger(make())
    assert RowsTrigger.supports(plain)
    plain.reset(5, 2)
    rows.reset(5, 2)
    for k, om in enumerate(omegas):
        assert rows.update(k, om).tolist() == plain.update(k, om)
        assert np.array_equal(rows.held, plain.held)
    assert rows.last_event.tolist() == plain.last_event and rows.refused.tolist() == plain.refused
    assert plain.refused[3] == 1  # its first omega (inf) refused, the next one sent
    if not isinstance(plain, Periodic):  # the thresholds: the rule's bound on arrays, bit for bit
        assert np.array_equal(rows._limits, np.array(plain._limits, dtype=float))
