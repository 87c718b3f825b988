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
Re-run one follower of a recorded run, in process, against the inputs the bag recorded.

Follower i is stepped by the core's AgentBatch (a batch of one, exactly as the follower node runs)
with the leader's and its in-neighbours' messages from the bag, step by step, and what it computes
(its state, tau_i events and values, theta_hat_i) is compared with what the recorded follower
published. For a lockstep bag the two agree to 1e-9 (bit for bit when the code is unchanged); for a
realtime bag the inputs of step k are the newest messages of step <= k, as the node used them, and
the difference is reported. The first step where they part is the place to look when one robot
misbehaves. The bag's samples go through the node's rule for the input of step k
(:class:`~.core.inbox.Inbox`, mode ``bag``): with communication outages in the scenario
(core/outage.py) a cut link's input is the last sample used before; else step k's own sample, or
the newest one before it, or (none at all) the sender's initial sample.

A bag that ends early (a run stopped with Ctrl-C, a recorder killed) is compared up to its end: the
last step whose state of follower i is recorded with every input it was computed from before it
(:func:`recorded_end`); the summary names that step.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import glob
import os

import numpy as np

from .core import scenario as scenario_mod
from .core.agent import AgentBatch
from .core.errors import ConfigError
from .core.inbox import BAG, Inbox
from .core.outage import LEADER


@dataclass
class Divergence:
    step: int
    time: float
    what: str


@dataclass
class RerunReport:
    agent: int  # 1-based
    mode: str
    steps: int
    tolerance: float
    max_state_error: float = 0.0
    max_tau_error: float = 0.0
    max_theta_error: float = 0.0
    event_mismatches: int = 0
    first: Divergence | None = None
    missing_inputs: int = 0
    notes: list = field(default_factory=list)
    end: int | None = (
        None  # the last step compared (the run's last, ``steps``, unless the bag ends early)
    )

    @property
    def agrees(self) -> bool:
        return self.first is None

    @property
    def ends_early(self) -> bool:
        return self.end is not None and self.end < self.steps

    def summary(self) -> str:
        against = (
            f'steps 0..{self.end} of {self.steps} (the bag ends at step {self.end})'
            if self.ends_early
            else f'{self.steps} recorded steps'
        )
        head = (
            f'follower {self.agent} re-run against {against} ({self.mode}): max |state diff| '
            f'{self.max_state_error:.3g}, max |tau diff| {self.max_tau_error:.3g}, max |theta '
            f'diff| {self.max_theta_error:.3g}, event mismatches {self.event_mismatches}'
        )
        if self.first is None:
            return (
                head
                + f'; agrees within {self.tolerance:g}'
                + (f' up to step {self.end}' if self.ends_early else '')
            )
        return (
            head + f'; diverges at step {self.first.step} (t = {self.first.time:.4f} s): '
            f'{self.first.what}'
        )


def scenario_of_bag(bag_dir: str, override: str | None = None):
    """
    Return the scenario a bag was recorded with.

    ``override`` if given, else the copy stored in the bag.
    """
    if override:
        return scenario_mod.load(override)
    from mcap.reader import make_reader

    for path in sorted(glob.glob(os.path.join(bag_dir, '*.mcap'))):
        with open(path, 'rb') as f:
            for att in make_reader(f).iter_attachments():
                if att.name == 'scenario.yaml':
                    import yaml

                    try:
                        return scenario_mod.from_dict(yaml.safe_load(att.data.decode('utf-8')))
                    except ConfigError as exc:
                        raise ConfigError(
                            '--scenario',
                            f"the bag's scenario does not load here ({exc}); "
                            'give the file with --scenario',
                        ) from None
    raise ConfigError(
        '--scenario', 'the bag holds no scenario.yaml attachment; give the file with --scenario'
    )


def last_recorded(samples) -> int:
    """
    Return the last step of a (K+1, ...) array of recorded samples that holds one (not NaN).

    -1 if none.
    """
    held = np.flatnonzero(np.isfinite(samples.reshape(len(samples), -1)).all(axis=1))
    return int(held[-1]) if held.size else -1


def recorded_end(own, inputs) -> int:
    """
    Return the last step a re-run can be compared up to.

    Follower i's state of step k is computed from the inputs of step k - 1, so the last recorded
    own state, at most one step after the last recorded sample of any input; -1 when the bag holds
    no state of the follower.
    """
    end = last_recorded(own)
    for samples in inputs:
        end = min(end, last_recorded(samples) + 1)
    return end


def rerun(run, scenario, agent: int, tolerance: float = 1e-9) -> RerunReport:
    """Step follower ``agent`` (1-based) of ``scenario`` against the RecordedRun ``run``."""
    N, K = scenario.agents, len(run.times) - 1
    if not 1 <= agent <= N:
        raise ConfigError('--agent', f'must be in 1..{N}', agent)
    i = agent - 1
    batch = AgentBatch(scenario, [i])
    graph = scenario.graph
    nbrs = graph.in_neighbours[i]
    pinned = graph.pinning[i] > 0
    mode = run.constants.get('mode', 'lockstep')
    rep = RerunReport(agent, mode, K, tolerance)
    lead = np.stack((run.yd, run.yd_rate), axis=1)  # (K+1, 2, n)
    nbr_states = {j: np.stack((run.q[:, j], run.dq[:, j]), axis=1) for j in nbrs}  # (K+1, 2, n)
    diag = dict(run.theta_samples[i])
    own = np.stack((run.q[:, i], run.dq[:, i]), axis=1)
    inbox = Inbox(batch, BAG)
    recorded = [(j, nbr_states[j]) for j in nbrs] + ([(LEADER, lead)] if pinned else [])
    end = rep.end = recorded_end(own, [samples for _, samples in recorded])
    if end < 0:
        raise ConfigError('--agent', f'the bag holds no state of follower {agent}', agent)
    if end < K:
        rep.notes.append(
            f'the bag ends at step {end} of {K} (t = {end * scenario.simulation.dt:.4f} s): '
            'compared up to there'
        )

    def diverge(k, what):
        if rep.first is None:
            rep.first = Divergence(k, k * scenario.simulation.dt, what)

    for k in range(end):
        # the recorded state at t_k against ours
        if np.isfinite(own[k]).all():
            err = float(np.abs(batch.state()[0] - own[k]).max())
            rep.max_state_error = max(rep.max_state_error, err)
            if err > tolerance:
                diverge(k, f'state differs by {err:.3g}')
        for sender, samples in recorded:
            if np.isfinite(samples[k]).all():  # a sample the bag does not hold is NaN (ros_io)
                inbox.put(sender, k, samples[k])
        r = batch.step(k, *inbox.inputs(k))
        recorded_event = bool(run.events[k, i])
        if bool(r.events[0]) != recorded_event:
            rep.event_mismatches += 1
            diverge(
                k,
                'the re-run '
                + ('transmits' if r.events[0] else 'does not transmit')
                + ' where the recorded follower '
                + ('did' if recorded_event else 'did not'),
            )
        if recorded_event and r.events[0]:
            err = float(np.abs(r.tau[0] - run.tau[k, i]).max())
            rep.max_tau_error = max(rep.max_tau_error, err)
            if err > tolerance:
                diverge(k, f'transmitted tau differs by {err:.3g}')
        if k + 1 in diag:
            err = abs(batch.theta[0] - diag[k + 1])
            rep.max_theta_error = max(rep.max_theta_error, err)
            if err > tolerance:
                diverge(k, f'theta_hat differs by {err:.3g} (diagnostics at step {k + 1})')
    err = float(np.abs(batch.state()[0] - own[end]).max())
    rep.max_state_error = max(rep.max_state_error, err)
    if err > tolerance:
        diverge(end, f'final state differs by {err:.3g}')
    rep.missing_inputs = inbox.total('late')
    if rep.missing_inputs:
        rep.notes.append(
            f'{rep.missing_inputs} inputs were not there for their own step (newest older one, or '
            'the initial one, used)'
        )
    return rep
