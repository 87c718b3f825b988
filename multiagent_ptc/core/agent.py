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
One control step of a batch of followers: the code every run executes.

The in-process simulator steps all N followers as one batch; a follower node steps a batch
of one. Both call :meth:`AgentBatch.step`, so a lockstep distributed run and the simulator
execute the same floating-point operations per agent. Neighbour inputs come in S slots,
S = the largest in-degree of the graph, the same in every process; padding slots carry
zeros with weight 0 and add exact zeros.

Per step k (t_k = k dt), for each follower i of the batch:
  1. inputs: own state x_i(t_k), in-neighbours' states x_j(t_k), leader y_d(t_k), y_d'(t_k);
  2. controller: z_{i,1}, alpha_{i,1}, z_{i,2}, alpha_{i,2}, omega_i (eqs. 16, 27, 46, 40);
  3. trigger: transmit omega_i or keep the held tau_i (eq. 40);
  4. adaptive law: theta_hat_i(t_{k+1}) from eq. (51) (``controller.theta_update``: implicit, the
     leakage at t_{k+1}, or forward Euler);
  5. plant: integrate eq. (2) over [t_k, t_{k+1}) with tau_i held (saturated if a limit is set).
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

from .arm import ChunkedTeam, Integrator, load_arm, scaled_arm, Team
from .controller import Controller, ControlOutput
from .jit import kernel
from .rbf import RBFBasis
from .scenario import Scenario
from .triggers import make_trigger, RowsTrigger


class StepResult:
    """
    What one step computed at t_k, per agent of the batch.

    ``q``, ``v``, ``z1`` and ``omega`` are views made on access (the hot loop reads only theta,
    tau, applied and events); the arrays are not modified afterwards.
    """

    __slots__ = ('_x', '_out', 'theta', 'tau', 'applied', 'events')

    def __init__(self, x, out: ControlOutput, theta, tau, applied, events):
        self._x, self._out = x, out
        self.theta = theta  # theta_hat_i(t_k), (N,)
        self.tau = tau  # held input tau_i(t_k) before saturation, (N, n)
        self.applied = applied  # input applied to the arm over [t_k, t_k+1), (N, n)
        self.events = events  # transmitted at t_k, N bools

    @property
    def q(self) -> np.ndarray:
        """x_{i,1}(t_k), (N, n)."""
        return self._x.reshape(2, *self.tau.shape)[0]

    @property
    def v(self) -> np.ndarray:
        """x_{i,2}(t_k), (N, n)."""
        return self._x.reshape(2, *self.tau.shape)[1]

    @property
    def z1(self) -> np.ndarray:
        """z_{i,1}(t_k), (N, n)."""
        return self._out.z1

    @property
    def omega(self) -> np.ndarray:
        """omega_i(t_k), (N, n)."""
        return self._out.omega


class AgentBatch:
    """
    The followers ``agents`` (0-based ids) of a scenario with their arms, controllers, triggers.

    ``runs``: scenarios of one configuration that differ only in their initial state and plant
    (the runs of a sweep); the batch then holds the agents of every run, run r's agent a at row
    r len(agents) + a, on a block-diagonal graph (a run's agents hear only their own run), and
    its arms in Pinocchio models of at most ``chunk`` arms (:class:`~.arm.ChunkedTeam`). Each
    row computes what it computes in a batch of its run alone.
    """

    def __init__(
        self,
        scenario: Scenario,
        agents: Sequence[int],
        runs: Sequence[Scenario] | None = None,
        chunk: int | None = None,
    ):
        self.scenario = sc = scenario
        self.ids = [int(i) for i in agents]
        runs = [sc] if runs is None else list(runs)
        graph = sc.graph
        R, n = len(runs), sc.dof
        N = R * len(self.ids)
        sim, arm, rbf = sc.simulation, sc.arm, sc.rbf
        self.size, self.dof, self.dt = N, n, sim.dt
        # the arms (eq. 2), with the masses and lengths of the scenario's plant section (1: the
        # URDF's)
        urdf = load_arm(arm.urdf, arm.gravity)
        scales = [
            (float(r.plant.mass_scale[i]), float(r.plant.length_scale[i]))
            for r in runs
            for i in self.ids
        ]
        arms = [scaled_arm(urdf, *s) for s in scales]
        if chunk is None or N <= chunk:
            self.plant = Team(arms)
            # the controller's model of M_i (eq. 46): always the URDF's arm
            self.model = Team([urdf] * N)
        else:
            self.plant = ChunkedTeam(arms, chunk, scales)
            self.model = ChunkedTeam([urdf] * N, chunk, [0] * N)
        self.integrator = Integrator(self.plant, sc.disturbance, sim.dt, sim.integrator)
        self.controller = Controller(sc.controller, sim.dt)
        self.rbf = RBFBasis.evenly_spaced(rbf.nodes, rbf.low, rbf.high, rbf.width)
        self.trigger = make_trigger(sc.trigger, sim.dt)
        if R > 1 and RowsTrigger.supports(self.trigger):  # the runs of a sweep: the rule on arrays
            self.trigger = RowsTrigger(self.trigger)
        self.trigger.reset(N, n)
        A = len(self.ids)  # the rows of one run
        b = graph.pinning[self.ids]
        self.pinned = [1.0 if x > 0 else 0.0 for x in b] * R
        # in-neighbour slots, S = max in-degree of the whole graph (so every process pads alike)
        self.neighbours = [graph.in_neighbours[i] for i in self.ids] * R
        S = max((len(x) for x in graph.in_neighbours), default=0)
        self.slots = S
        own = list(zip(self.neighbours, self.ids * R))
        self.slot_sources = np.array(
            [[x[s] if s < len(x) else i for s in range(S)] for x, i in own], dtype=int
        ).reshape(N, S)
        weights = [
            [graph.adjacency[i, x[s]] if s < len(x) else 0.0 for s in range(S)] for x, i in own
        ]
        masks = [[1.0 if s < len(x) else 0.0 for s in range(S)] for x in self.neighbours]
        # dim v_{i,1} (eq. 25): own position, the in-neighbours', the leader's if pinned
        m1 = [n * (1 + len(x) + (1 if p else 0)) for x, p in zip(self.neighbours, self.pinned)]
        db = list((graph.in_degree + graph.pinning)[self.ids]) * R
        # one row per agent: slot weights a_ij, slot masks, b_i, d_i + b_i, m (see
        # controller.control_batch)
        cols = zip(weights, masks, list(b) * R, db, m1)
        self.graph_rows = np.array(
            [w + mk + [float(bi), float(d), float(m)] for w, mk, bi, d, m in cols]
        ).reshape(N, 2 * S + 3)
        # flat indices into x of the (N, S, 2, n) slot array when every in-neighbour is in this
        # batch
        rows = {i: a for a, i in enumerate(self.ids)}
        self._team_slots = None
        if all(j in rows for x in self.neighbours for j in x):
            # row of slot s of agent a: its source's row in a's run (run start a - a % A)
            src = np.array(
                [
                    [rows.get(int(j), a % A) + a - a % A for j in r]
                    for a, r in enumerate(self.slot_sources)
                ],
                dtype=int,
            ).reshape(N, S)
            self._team_slots = (
                np.arange(2)[None, None, :, None] * (N * n)
                + src[:, :, None, None] * n
                + np.arange(n)[None, None, None, :]
            )
        self.limit = sim.torque_limit
        self.max_state = sim.max_state
        # the state x = [q; q'] of every arm of the batch, flat (see Integrator)
        self.x = np.concatenate(
            [r.initial.q[self.ids].reshape(-1) for r in runs]
            + [r.initial.dq[self.ids].reshape(-1) for r in runs]
        ).astype(float)
        self.theta = np.full(N, float(sc.controller.theta0))
        self.step_index = 0
        self._last = None  # (omega, tau) of the last step

    @property
    def q(self) -> np.ndarray:
        """x_{i,1} of every agent, flat (N n)."""
        return self.x[: self.size * self.dof]

    @property
    def v(self) -> np.ndarray:
        """x_{i,2} of every agent, flat (N n)."""
        return self.x[self.size * self.dof:]  # fmt: skip

    def state(self) -> np.ndarray:
        """(N, 2, n): (q_i, q_i') per agent, the layout of neighbour slots."""
        return self.x.reshape(2, self.size, self.dof).transpose(1, 0, 2)

    def neighbour_array(self, states: Mapping[int, tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
        """
        Return the (N, S, 2, n) slot array.

        From {neighbour id: (q_j, v_j)}, a node's messages.
        """
        out = np.zeros((self.size, self.slots, 2, self.dof))
        for a, nbrs in enumerate(self.neighbours):
            for s, j in enumerate(nbrs):
                out[a, s, 0] = states[j][0]
                out[a, s, 1] = states[j][1]
        return out

    def team_neighbour_array(self) -> np.ndarray:
        """
        Return the (N, S, 2, n) slot array from this batch's own states.

        Every in-neighbour is in the batch, as in the in-process simulator; padding slots repeat
        the agent's own state (masked in :meth:`step`).
        """
        if self._team_slots is None:
            raise ValueError('some in-neighbour is not in this batch')
        return self.x.take(self._team_slots)

    @property
    def theta(self) -> np.ndarray:
        """theta_hat_i of every agent, (N,) (a fresh array each step, never modified in place)."""
        return self._theta

    @theta.setter
    def theta(self, value) -> None:
        self._theta = np.array(value, dtype=float).reshape(self.size)

    def control(self, nbr, leader) -> ControlOutput:
        """
        Return the controller's output at the current state.

        Steps 1-2 of :meth:`step` (eqs. 16, 10, 27, 46, 40, 51;
        :func:`~.controller.control_batch`).
        """
        x = self.x
        q = x[: self.size * self.dof]
        M, Minv = self.model.mass_and_inverse(q)
        rbf = self.rbf
        out = self.controller.compute(
            x, nbr, leader, self.graph_rows, rbf.centres, rbf.inv_w2, self._theta, M, Minv
        )
        p = self.controller.p
        if p.gravity_compensation or p.torque_scaling:  # not in the paper: see ControllerParams
            omega = out.omega
            if p.gravity_compensation:
                omega += self.model.gravity(q).reshape(self.size, self.dof)
            if p.torque_scaling:  # the largest |omega_ij| / limit_j of each agent brought to <= 1
                over = (np.abs(omega) / self.limit).max(axis=1)
                omega *= np.where(over > 1.0, 1.0 / np.where(over > 1.0, over, 1.0), 1.0)[:, None]
                # the product can round a few ulps past the limit: the arm would clip that, so
                # the largest joint is set to the limit exactly (the direction moves by an ulp)
                np.clip(omega, -self.limit, self.limit, out=omega)
        return out

    def warm_up(self) -> None:
        """
        Load (or compile) the control law and the integrator once, without changing any state.

        A realtime node calls it at start-up so that its first step is not 0.2 s late.
        """
        nbr = np.zeros((self.size, self.slots, 2, self.dof))
        self.control(nbr, np.zeros((2, self.dof)))
        self.integrator.step(self.x, np.zeros(self.size * self.dof), 0)

    def step(self, k: int, nbr: np.ndarray, leader: np.ndarray) -> StepResult:
        """
        Advance every agent from t_k to t_{k+1}; return what was computed at t_k.

        ``nbr`` (N, S, 2, n): slot s of agent i holds (q_j, v_j) of its s-th in-neighbour at t_k.
        ``leader`` (2, n) or (1, 2, n): (y_d, y_d') at t_k, shared by the batch; or (N, 2, n): the
        sample each agent received (row a for batch agent a: with a communication outage,
        core/outage.py, one pinned agent may hold an older y_d than another). Only read by pinned
        agents; may be zeros elsewhere.
        """
        out = self.control(nbr, leader)
        omega, trigger = out.omega, self.trigger
        events = trigger.update(k, omega)
        tau = trigger.held
        applied = self.applied(tau)
        x = self.x
        result = StepResult(x, out, self._theta, tau, applied, events)
        self._last = (omega, tau)  # for the divergence report of check()
        self._theta = out.theta_next
        self.x = self.integrator.step(x, applied.reshape(-1), k)
        self.step_index = k + 1
        return result

    def applied(self, tau: np.ndarray) -> np.ndarray:
        """Return the torque the arms get for the held ``tau``: clipped to the limit, if any."""
        return tau if self.limit is None else np.clip(tau, -self.limit, self.limit)

    def coast(self, k: int) -> np.ndarray:
        """
        Advance every arm from t_k to t_{k+1} under the held tau, with no control computed.

        A realtime follower's step whose time has passed before it could be computed: a real arm
        moves on under its last command meanwhile. theta_hat and the trigger stay as they are (the
        controller did not run). Returns the torque applied.
        """
        applied = self.applied(self.trigger.held)
        self.x = self.integrator.step(self.x, applied.reshape(-1), k)
        self.step_index = k + 1
        return applied

    def check(self) -> tuple[int, str] | None:
        """
        (batch index, what) of the first agent whose state is non-finite or runaway, else None.

        ``what`` names the first bad quantity and its value (q, q' per joint, theta_hat), and the
        agent's last omega_i and held tau_i beside it.
        """
        lim = self.max_state
        if _within(self.x, self._theta, lim):  # the fast path, one compiled pass
            return None
        n = self.dof
        x = self._state_rows()
        bad = self.bad_rows(x)
        if not bad.any():
            return None  # large norm, but every component within the limit
        i = int(np.flatnonzero(bad)[0])
        j = int(np.flatnonzero(self._beyond(x[i]))[0])
        name = ('q', "q'")[j // n] + f' of joint {j % n + 1}' if j < 2 * n else 'theta_hat'
        value = x[i, j]
        what = (
            f'{name} = {value:.3g} is not finite'
            if not math.isfinite(value)
            else f'{name} = {value:.3g} exceeds simulation.max_state = {lim:g}'
        )
        if self._last is not None:
            omega, tau = self._last
            what += (
                f' (last max |omega| = {np.abs(omega[i]).max():.3g}, max |tau| = '
                f'{np.abs(tau[i]).max():.3g})'
            )
        return i, what

    def _state_rows(self) -> np.ndarray:
        """(N, 2 n + 1): q_i, q_i' and theta_hat_i of each agent."""
        return np.concatenate([self.state().reshape(self.size, -1), self._theta[:, None]], axis=1)

    def _beyond(self, values: np.ndarray) -> np.ndarray:
        """Elementwise: non-finite, or beyond simulation.max_state in magnitude."""
        return ~np.isfinite(values) | (np.abs(values) > self.max_state)

    def bad_rows(self, rows: np.ndarray | None = None) -> np.ndarray:
        """(N,) bools: whether agent i's state or theta_hat is non-finite or beyond max_state."""
        return self._beyond(self._state_rows() if rows is None else rows).any(axis=1)

    def divergence_hint(self, what: str) -> str:
        """Return the remedy that fits a divergence :meth:`check` reported as ``what``."""
        p = self.controller.p
        if what.startswith('theta_hat') and p.theta_update == 'euler':
            return (
                'forward Euler of eq. (51) is unstable for a large theta_hat: set '
                'controller.theta_update: implicit'
            )
        if self.limit is None:
            return 'use a smaller simulation.dt or set simulation.torque_limit'
        if p.beta_region is None:
            return (
                'use a smaller simulation.dt or bound the beta-term '
                '(controller.beta_region: torque_limit)'
            )
        return 'use a smaller simulation.dt or a smaller controller.beta_region'


@kernel
def _within(x, theta, lim):
    """
    Return whether every |x_j| and |theta_i| is <= lim (NaN is not).

    Then :meth:`AgentBatch.check` has nothing to report.
    """
    for v in x:
        if not abs(v) <= lim:
            return False
    for v in theta:
        if not abs(v) <= lim:
            return False
    return True
