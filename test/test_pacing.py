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
The realtime pacing loop (core/pacing.py) on a clock of the test's, and the arm's coasting step.

A step whose period has passed is skipped (the arm coasts under the held tau); the others are
computed in their own period, never before it.
"""

from __future__ import annotations

from multiagent_ptc.core.agent import AgentBatch
from multiagent_ptc.core.pacing import pace_realtime
import numpy as np


class FakeClock:
    """Epoch seconds that move only when the loop waits or works (``spin``, ``work``)."""

    def __init__(self, t: float = 100.0):
        self.t = t
        self.waits = []

    def __call__(self) -> float:
        return self.t

    def spin(self, seconds: float) -> None:
        assert 0 < seconds <= 0.05
        self.waits.append(seconds)
        self.t += seconds


def _run(clock, start, K, dt, cost):
    """Pace K steps; ``cost(k)``: the seconds step k takes. Return (stepped, coasted)."""
    stepped, coasted = [], []

    def step(k):
        stepped.append((k, clock()))
        clock.t += cost(k)

    def coast(k, first):
        coasted.append((k, first))

    pace_realtime(start, 0, K, dt, clock.spin, coast, step, clock=clock)
    return stepped, coasted


def test_every_step_in_its_own_period_when_the_loop_keeps_time():
    clock, dt = FakeClock(), 0.004
    stepped, coasted = _run(clock, clock.t + 0.5, 100, dt, lambda k: 0.001)
    assert coasted == [] and [k for k, _ in stepped] == list(range(100))
    for k, t in stepped:  # never early, within its period
        assert 100.5 + k * dt <= t < 100.5 + (k + 1) * dt


def test_a_late_start_skips_the_steps_whose_time_is_gone():
    clock, dt = FakeClock(), 0.004
    # the loop begins 10.5 periods after the start: steps 0..9 are gone, step 10 is in its period
    stepped, coasted = _run(clock, clock.t - 10.5 * dt, 20, dt, lambda k: 0.0)
    assert [k for k, _ in coasted] == list(range(10))
    assert [first for _, first in coasted] == [True] + [False] * 9  # one fall behind, 10 skipped
    assert [k for k, _ in stepped] == list(range(10, 20))


def test_a_step_that_takes_two_periods_makes_the_next_ones_coast_and_the_loop_catches_up():
    clock, dt = FakeClock(), 0.004
    stepped, coasted = _run(clock, clock.t, 30, dt, lambda k: 2.5 * dt if k == 5 else 0.0)
    # step 5 ends in step 7's period: 6 is gone and skipped, 7 is computed late within its period
    assert [k for k, _ in coasted] == [6]
    assert [k for k, _ in stepped] == [k for k in range(30) if k != 6]
    for k, t in stepped:
        assert 100.0 + k * dt <= t < 100.0 + (k + 1) * dt


def test_coasting_slower_than_a_period_still_computes_a_step_every_pass():
    clock, dt = FakeClock(), 0.004
    stepped, coasted = [], []

    def step(k):
        stepped.append(k)

    def coast(k, first):
        coasted.append(k)
        clock.t += 2 * dt  # each skipped step costs two periods: the loop never catches up

    pace_realtime(clock.t - 3.5 * dt, 0, 200, dt, clock.spin, coast, step, clock=clock)
    assert stepped[:2] == [3, 9] and len(stepped) > 3  # after 3 coasted, after 5 more, ...
    assert sorted(stepped + coasted) == list(range(200))


def test_coast_moves_the_arm_under_the_held_tau_and_leaves_theta_and_the_trigger(paper):
    batch = AgentBatch(paper, [0, 1, 2])
    nbr = batch.team_neighbour_array()
    yd, yd_rate = paper.leader.sample([0.0])
    batch.step(0, nbr, np.stack([yd[0], yd_rate[0]]))
    held, theta = batch.trigger.held.copy(), batch.theta.copy()
    x = batch.x.copy()
    applied = batch.coast(1)
    limit = paper.simulation.torque_limit
    want_tau = held if limit is None else np.clip(held, -limit, limit)
    np.testing.assert_array_equal(applied, want_tau)
    # the integrator's own step from the same state with the same torque (a second batch)
    ref = AgentBatch(paper, [0, 1, 2])
    np.testing.assert_array_equal(batch.x, ref.integrator.step(x, want_tau.reshape(-1), 1))
    assert not np.array_equal(batch.x, x)  # the arms moved
    np.testing.assert_array_equal(batch.theta, theta)
    np.testing.assert_array_equal(batch.trigger.held, held)
    assert batch.step_index == 2
