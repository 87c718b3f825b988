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

"""Post-run checks of a team's bag shared by the tests and the benchmarks."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .launcher import Team


def assert_equals_simulation(team: 'Team') -> None:
    """
    Assert that the recorded lockstep run of ``team`` equals the in-process simulation.

    The simulation of its scenario, to 1e-9: states, reference, events, tau (held and applied) and
    every theta_hat sample of the diagnostics.
    """
    from multiagent_ptc.core.simulator import simulate
    from multiagent_ptc.recorded_run import load_run
    import numpy as np

    ref = simulate(team.sc)
    run = load_run(team.bag)
    assert run.complete
    assert run.q.shape == ref.q.shape and len(run.times) == team.sc.steps + 1
    np.testing.assert_allclose(run.q, ref.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.dq, ref.dq, rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.yd, ref.yd, rtol=0, atol=1e-12)
    assert np.array_equal(run.events, ref.events)
    np.testing.assert_allclose(run.tau, ref.tau, rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.applied, ref.applied, rtol=0, atol=1e-9)
    for i, samples in enumerate(run.theta_samples):
        assert samples
        for step, value in samples:
            assert abs(value - ref.theta[step, i]) <= 1e-9
