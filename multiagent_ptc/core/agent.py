"""One control step of a batch of followers: the code every run executes.

The in-process simulator steps all N followers as one batch; a follower node steps a batch
of one. Both call :meth:`AgentBatch.step`, so a lockstep distributed run and the simulator
execute the same floating-point operations per agent. Neighbour inputs come in S slots,
S = the largest in-degree of the graph, the same in every process; padding slots carry
zeros with weight 0 and add exact zeros.

Per step k (t_k = k dt), for each follower i of the batch:
  1. inputs: own state x_i(t_k), in-neighbours' states x_j(t_k), leader y_d(t_k), y_d'(t_k);
  2. controller: z_{i,1}, alpha_{i,1}, z_{i,2}, alpha_{i,2}, omega_i (eqs. 16, 27, 46, 40);
  3. trigger: transmit omega_i or keep the held tau_i (eq. 40);
  4. adaptive law: theta_hat_i(t_{k+1}) = theta_hat_i(t_k) + dt * eq. (51) (forward Euler, the
     update of a digital controller);
  5. plant: integrate eq. (2) over [t_k, t_{k+1}) with tau_i held (saturated if a limit is set).
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from .arm import Integrator, Team, load_arm
from .controller import Controller, consensus_error
from .rbf import RBFBasis
from .scenario import Scenario
from .triggers import make_trigger


class StepResult:
    """What one step computed at t_k, per agent of the batch.

    ``q``, ``v``, ``z1`` and ``omega`` are views made on access (the hot loop reads only theta, tau,
    applied and events); the arrays are not modified afterwards.
    """

    __slots__ = ("_x", "_z1", "_omega", "theta", "tau", "applied", "events")

    def __init__(self, x, z1, omega, theta, tau, applied, events):
        self._x, self._z1, self._omega = x, z1, omega
        self.theta = theta  # theta_hat_i(t_k), N floats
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
        return self._z1[:, 0]

    @property
    def omega(self) -> np.ndarray:
        """omega_i(t_k), (N, n)."""
        return self._omega


class AgentBatch:
    """The followers ``agents`` (0-based ids) of a scenario with their arms, controllers and triggers."""

    def __init__(self, scenario: Scenario, agents: Sequence[int]):
        self.scenario = sc = scenario
        self.ids = [int(i) for i in agents]
        graph = sc.graph
        N, n = len(self.ids), sc.dof
        self.size, self.dof, self.dt = N, n, sc.dt
        self.plant = Team([load_arm(sc.urdf, sc.gravity) for _ in self.ids])
        # the controller's model of M_i (eq. 46): the same URDF as the plant unless a study changes it
        self.model = Team([load_arm(sc.urdf, sc.gravity) for _ in self.ids])
        self.integrator = Integrator(self.plant, sc.disturbance, sc.dt, sc.integrator)
        self.controller = Controller(sc.controller)
        self.rbf = RBFBasis.evenly_spaced(sc.rbf_nodes, sc.rbf_low, sc.rbf_high, sc.rbf_width)
        self.trigger = make_trigger(sc.trigger)
        self.trigger.reset(N, n)
        b = graph.pinning[self.ids]
        self.pinned = [1.0 if x > 0 else 0.0 for x in b]
        self.b_col = b[:, None].copy()
        self.db = (graph.in_degree + graph.pinning)[self.ids].tolist()
        self.db_col = np.array(self.db).reshape(N, 1, 1)
        # in-neighbour slots, S = max in-degree of the whole graph (so every process pads alike)
        self.neighbours = [graph.in_neighbours[i] for i in self.ids]
        S = max((len(x) for x in graph.in_neighbours), default=0)
        self.slots = S
        self.slot_sources = np.array([[x[s] if s < len(x) else i for s in range(S)] for x, i in zip(self.neighbours, self.ids)], dtype=int).reshape(N, S)
        self.slot_weights = np.array([[graph.adjacency[i, x[s]] if s < len(x) else 0.0 for s in range(S)] for x, i in zip(self.neighbours, self.ids)]).reshape(N, S, 1)
        self.slot_mask = np.array([[1.0 if s < len(x) else 0.0 for s in range(S)] for x in self.neighbours]).reshape(N, S, 1, 1)
        # eq. (16) over the slots and then the leader: weights a_ij (0 on padding), then b_i
        self.z1_weights = np.concatenate((self.slot_weights, b.reshape(N, 1, 1)), axis=1)
        # RBF inputs (eqs. 25, 38): v_{i,1} = [q_i, q_j (j in N_i), y_d if b_i > 0], v_{i,2} = v_{i,1} and the
        # matching velocities. The buffer holds their parts and squares: [agent, value/square, position/velocity,
        # part, joint] with part 0 = own, 1..S = in-neighbours (masked), S+1 = leader (pinned agents only).
        m1 = [n * (1 + len(x) + (1 if p else 0)) for x, p in zip(self.neighbours, self.pinned)]
        # statistics per agent: (sum of positions, sum of velocities, squares of both, 1); v_{i,1} is made
        # of the position parts, v_{i,2} of both
        self.rbf_weights = self.rbf.exponent_weights([[m, 2 * m] for m in m1], [[[1.0, 0.0], [1.0, 1.0]]] * N)
        self._buf = buf = np.zeros((N, 2, 2, S + 2, n))
        self._parts = buf[:, 0]
        self._squares = buf[:, 1]
        self._flat = buf.reshape(N, 2, 2, (S + 2) * n)
        self._own = buf[:, 0, :, 0]
        self._own_q = buf[:, 0, 0, :1]
        self._slots_in = buf[:, 0, :, 1:S + 1]
        self._leader_in = buf[:, 0, :, S + 1]
        self._others = buf[:, 0, 0, 1:]
        self._part_mask = self.slot_mask.reshape(N, 1, S, 1)
        # rows of the pinned agents (the leader slot of the others stays zero)
        rows_p = [a for a, p in enumerate(self.pinned) if p]
        if not rows_p:
            self._leader_rows = None
        elif rows_p == list(range(rows_p[0], rows_p[-1] + 1)):
            self._leader_rows = slice(rows_p[0], rows_p[-1] + 1)
        else:
            self._leader_rows = rows_p
        self._stats = np.ones((N, 5))
        self._stats_sums = self._stats[:, :4].reshape(N, 2, 2)
        self._stats_b = self._stats[:, None, None, :]
        # flat indices into x of the (N, S, 2, n) slot array when every in-neighbour is in this batch
        rows = {i: a for a, i in enumerate(self.ids)}
        self._team_slots = None
        if all(j in rows for x in self.neighbours for j in x):
            src = np.array([[rows.get(int(j), a) for j in r] for a, r in enumerate(self.slot_sources)], dtype=int).reshape(N, S)
            self._team_slots = (np.arange(2)[None, None, :, None] * (N * n) + src[:, :, None, None] * n
                                + np.arange(n)[None, None, None, :])
        self.limit = sc.torque_limit
        # the state x = [q; q'] of every arm of the batch, flat (see Integrator)
        self.x = np.concatenate((sc.q0[self.ids].reshape(-1), sc.dq0[self.ids].reshape(-1))).astype(float)
        self.theta = [float(sc.theta0)] * N
        self.step_index = 0

    @property
    def q(self) -> np.ndarray:
        """x_{i,1} of every agent, flat (N n)."""
        return self.x[: self.size * self.dof]

    @property
    def v(self) -> np.ndarray:
        """x_{i,2} of every agent, flat (N n)."""
        return self.x[self.size * self.dof:]

    def state(self) -> np.ndarray:
        """(N, 2, n): (q_i, q_i') per agent, the layout of neighbour slots."""
        return self.x.reshape(2, self.size, self.dof).transpose(1, 0, 2)

    def neighbour_array(self, states: Mapping[int, tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
        """The (N, S, 2, n) slot array from {neighbour id: (q_j, v_j)} (a node's messages)."""
        out = np.zeros((self.size, self.slots, 2, self.dof))
        for a, nbrs in enumerate(self.neighbours):
            for s, j in enumerate(nbrs):
                out[a, s, 0] = states[j][0]
                out[a, s, 1] = states[j][1]
        return out

    def team_neighbour_array(self) -> np.ndarray:
        """The (N, S, 2, n) slot array from this batch's own states (every in-neighbour in the batch,
        as in the in-process simulator); padding slots repeat the agent's own state (masked in :meth:`step`)."""
        if self._team_slots is None:
            raise ValueError("some in-neighbour is not in this batch")
        return self.x.take(self._team_slots)

    def _load_inputs(self, nbr, leader) -> None:
        """Copy own state, in-neighbour slots (masked) and the leader (pinned agents only) into the parts buffer."""
        N, n = self.size, self.dof
        np.copyto(self._own, self.x.reshape(2, N, n).transpose(1, 0, 2))
        if self.slots:
            np.multiply(nbr.transpose(0, 2, 1, 3), self._part_mask, out=self._slots_in)
        if self._leader_rows is not None:
            self._leader_in[self._leader_rows] = leader

    def _rbf_norms(self) -> list:
        """[||S_{i,1}||^2, ||S_{i,2}||^2] per agent from the parts buffer (eqs. 10, 25, 38)."""
        np.multiply(self._parts, self._parts, out=self._squares)
        np.add.reduce(self._flat, axis=-1, out=self._stats_sums)
        return self.rbf.squared_norm_of_stats(self._stats_b, self.rbf_weights).tolist()

    def rbf_norms(self, nbr, leader) -> list:
        """[||S_{i,1}||^2, ||S_{i,2}||^2] per agent from the parts of v_{i,1} and v_{i,2} (eqs. 10, 25, 38)."""
        self._load_inputs(nbr, leader)
        return self._rbf_norms()

    def control(self, nbr, leader):
        """(z_{i,1} (N, 1, n), the controller's output) at the current state: steps 1-2 of :meth:`step`."""
        N, n = self.size, self.dof
        self._load_inputs(nbr, leader)
        z1 = consensus_error(self._own_q, self.z1_weights, self._others)
        S = self._rbf_norms()
        M, Minv = self.model.mass_and_inverse_blocks(self.x[: N * n])
        v = self.x[N * n:].reshape(N, 1, n)
        return z1, self.controller.compute(v, z1, self.db, self.db_col, self.theta, S, M, Minv)

    def step(self, k: int, nbr: np.ndarray, leader: np.ndarray) -> StepResult:
        """Advance every agent from t_k to t_{k+1}; return what was computed at t_k.

        ``nbr`` (N, S, 2, n): slot s of agent i holds (q_j, v_j) of its s-th in-neighbour at t_k.
        ``leader`` (2, n): (y_d, y_d') at t_k (only read by pinned agents; may be zeros elsewhere).
        """
        z1, out = self.control(nbr, leader)
        trigger = self.trigger
        events = trigger.update(k, out.omega)
        tau = trigger.held
        applied = tau if self.limit is None else np.clip(tau, -self.limit, self.limit)
        x, theta, dt = self.x, self.theta, self.dt
        result = StepResult(x, z1, out.omega, theta, tau, applied, events)
        self.theta = [th + dt * r for th, r in zip(theta, out.theta_rate)]
        self.x = self.integrator.step(x, applied.reshape(-1), k)
        self.step_index = k + 1
        return result

    def check(self) -> tuple[int, str] | None:
        """(batch index, what) of the first agent whose state is non-finite or runaway, else None."""
        lim = self.scenario.max_state
        # fast path: ||x||^2 < lim^2 implies every |x_j| < lim; NaN and inf fail the comparison
        if float(self.x @ self.x) < lim * lim and max(map(abs, self.theta)) < lim:
            return None
        x = np.concatenate([self.state().reshape(self.size, -1), np.array(self.theta)[:, None]], axis=1)
        bad = ~np.isfinite(x).all(axis=1)
        if bad.any():
            return int(np.flatnonzero(bad)[0]), "non-finite state"
        big = np.flatnonzero((np.abs(x) > lim).any(axis=1))
        if big.size == 0:
            return None  # large norm, but every component within the limit
        i = int(big[0])
        return i, f"state magnitude {np.abs(x[i]).max():.3g} exceeds simulation.max_state = {lim:g}"
