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


def assert_equals_simulation(team: 'Team', stopped: bool = False) -> int:
    """
    Assert that the recorded lockstep run of ``team`` equals the in-process simulation.

    The simulation of its scenario, to 1e-9: states, reference, events, tau (held and applied) and
    every theta_hat sample of the diagnostics. ``stopped``: the team was stopped mid-run, so its
    bag holds its states and reference samples up to some step each (no gap before): up to the
    first of those, L, they are compared, and each agent's events up to its last one recorded.
    Returns L.
    """
    from multiagent_ptc.core.simulator import simulate
    from multiagent_ptc.recorded_run import load_run
    import numpy as np

    run = load_run(team.bag)
    K = team.sc.steps
    assert len(run.times) == K + 1
    if stopped:  # the states and the reference recorded: each a prefix of steps 0..L or more
        L = min(
            _prefix(np.isfinite(run.q).all(axis=(1, 2)), 'states'),
            _prefix(np.isfinite(run.yd).all(axis=1), 'reference samples'),
        )
        sc = team.sc.with_changes({'simulation.horizon': L * team.sc.simulation.dt})
    else:
        assert run.complete
        L, sc = K, team.sc
    ref = simulate(sc)
    assert ref.q.shape == run.q[: L + 1].shape
    np.testing.assert_allclose(run.q[: L + 1], ref.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.dq[: L + 1], ref.dq, rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.yd[: L + 1], ref.yd, rtol=0, atol=1e-12)
    E = L
    if stopped:  # an agent's events are known up to its last one recorded (in order, reliable):
        # those sent as the team stopped may not have reached the recorder, though the states
        # that followed did (their applied effort, compared below, shows each event's effect)
        last = [np.flatnonzero(fired)[-1] + 1 if fired.any() else 0 for fired in run.events[:L].T]
        E = int(min([L, *last]))
    assert np.array_equal(run.events[:E], ref.events[:E])
    np.testing.assert_allclose(run.tau[:E], ref.tau[:E], rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.applied[:L], ref.applied, rtol=0, atol=1e-9)
    for i, samples in enumerate(run.theta_samples):
        assert samples
        for step, value in samples:
            if step <= L:
                assert abs(value - ref.theta[step, i]) <= 1e-9
    return L


def _prefix(have, what: str) -> int:
    """Return the last step of the run of recorded steps from 0 (``have[k]``: step k recorded)."""
    import numpy as np

    last = int(np.argmin(have)) - 1 if not have.all() else len(have) - 1
    assert last >= 1 and not have[last + 1:].any(), f'the recorded {what} are not a prefix'
    return last
