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
The arm: a Pinocchio model from a URDF, and the plant dynamics of eqs. (1)-(2).

M(q), C(q, q')q' + G(q) and forward dynamics all come from Pinocchio. A :class:`Team`
holds several arms in one Pinocchio model (each arm its own kinematic tree under the
universe), so that one ``aba`` call advances every arm of a batch; Pinocchio's
recursions never mix trees, so each arm's numbers are bit-identical to a single-arm
model's (checked in ``test/test_arm.py``). One follower node uses a Team of one.
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys
import tempfile

import numpy as np
import pinocchio as pin

from .errors import ConfigError
from .jit import kernel
from .signals import Sinusoid

PACKAGE_URDF_DIR = os.path.join(
    os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'urdf'
)


def resolve_urdf(path: str, base_dir: str | None = None) -> str:
    """
    Return a URDF path as given in a scenario.

    Absolute, relative to the scenario file, or a packaged name.
    """
    candidates = [path] if os.path.isabs(path) else []
    if not os.path.isabs(path):
        if base_dir:
            candidates.append(os.path.join(base_dir, path))
        candidates.append(os.path.join(PACKAGE_URDF_DIR, path))
        candidates.append(os.path.abspath(path))
    for c in candidates:
        if os.path.isfile(c):
            return os.path.abspath(c)
    raise ConfigError(
        'arm.urdf', 'file not found (absolute, relative to the scenario, or a packaged URDF)', path
    )


@contextlib.contextmanager
def _stderr_captured():
    """
    Collect what C++ code writes to file descriptor 2.

    Urdfdom prints its own error lines there.
    """
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield tmp
        finally:
            os.dup2(saved, 2)
            os.close(saved)


def load_arm(urdf_path: str, gravity: float = 9.81) -> pin.Model:
    """
    Return a fixed-base Pinocchio model from a URDF, gravity ``-gravity`` along z.

    A file Pinocchio cannot parse gives one ConfigError line; urdfdom's own messages are folded
    into it.
    """
    try:
        with open(urdf_path, encoding='utf-8') as f:
            xml = f.read()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(
            'arm.urdf', f'cannot read the file ({type(exc).__name__})', urdf_path
        ) from None
    with _stderr_captured() as err:
        try:
            model = pin.buildModelFromXML(xml)
            failure = None
        except Exception as exc:  # Pinocchio raises a bare RuntimeError / ValueError on bad XML
            failure = str(exc).strip()
        err.seek(0)
        printed = err.read().decode('utf-8', 'replace').strip()
    if (
        failure is None and 'Error:' in printed
    ):  # urdfdom drops some bad values (a mass "abc") and goes on
        failure = ''
    if failure is not None:
        lines = [ln.strip() for ln in (printed + '\n' + failure).splitlines() if ln.strip()]
        detail = lines[0] if lines else 'unknown error'
        raise ConfigError('arm.urdf', f'not a valid URDF ({detail})', urdf_path) from None
    if model.nq != model.nv:
        raise ConfigError(
            'arm.urdf', 'only joints with nq == nv (revolute, prismatic) are supported', urdf_path
        )
    if model.nv < 1:
        raise ConfigError('arm.urdf', 'the URDF has no movable joint', urdf_path)
    model.gravity = pin.Motion(np.array([0.0, 0.0, -float(gravity)]), np.zeros(3))
    return model


def scaled_arm(model: pin.Model, mass_scale: float = 1.0, length_scale: float = 1.0) -> pin.Model:
    """
    Return a copy of ``model`` with scaled masses and lengths.

    Every link's mass is scaled by ``mass_scale`` and every length (joint placements, centres of
    mass) by ``length_scale``; rotational inertia about the COM scales with mass x length^2. The
    plant of a robustness study: the controller keeps the nominal model for M_i.
    """
    arm = pin.Model(model)
    for j in range(1, arm.njoints):
        placement = arm.jointPlacements[j]
        arm.jointPlacements[j] = pin.SE3(placement.rotation, placement.translation * length_scale)
        inertia = arm.inertias[j]
        arm.inertias[j] = pin.Inertia(
            inertia.mass * mass_scale,
            inertia.lever * length_scale,
            inertia.inertia * (mass_scale * length_scale**2),
        )
    return arm


def joint_names(model: pin.Model) -> list[str]:
    return [model.names[j] for j in range(1, model.njoints)]


class Team:
    """Several arms in one Pinocchio model; state vectors are flat, arm a at [a*n, (a+1)*n)."""

    def __init__(self, arms: list[pin.Model]):
        if not arms:
            raise ValueError('a team needs at least one arm')
        n = arms[0].nv
        if any(a.nv != n for a in arms):
            raise ConfigError('arm', 'every arm of a team must have the same number of joints')
        model = pin.Model()
        model.gravity = arms[0].gravity
        for k, arm in enumerate(arms):
            idmap = {0: 0}
            for jid in range(1, arm.njoints):
                new = model.addJoint(
                    idmap[arm.parents[jid]],
                    arm.joints[jid],
                    arm.jointPlacements[jid],
                    f'arm{k}/{arm.names[jid]}',
                )
                model.appendBodyToJoint(new, arm.inertias[jid], pin.SE3.Identity())
                idmap[jid] = new
        self.model = model
        self.data = model.createData()
        # q'' = aba(q, q', u) of the whole team: one call into Pinocchio (the integrator's)
        self.forward = functools.partial(pin.aba, model, self.data)
        self.size = len(arms)
        self.dof = n
        base = np.arange(self.size)[:, None, None] * n
        r = np.arange(n)
        # flat indices of the diagonal blocks of an (N n) x (N n) matrix
        self._blocks = (
            (base + r[None, :, None]) * (self.size * n) + base + r[None, None, :]
        )  # (N, n, n)

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Return q'' = M^-1 (u - C q' - G) for flat state (eq. 2); u already includes -f_dis."""
        return pin.aba(self.model, self.data, q, v, u)

    def mass_blocks(self, q: np.ndarray) -> np.ndarray:
        """M_i(q_i) for every arm, shape (N, n, n)."""
        return pin.crba(self.model, self.data, q).take(self._blocks)

    def mass_and_inverse_blocks(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(M_i, M_i^-1) for every arm, each (N, n, n), both from Pinocchio."""
        M, Minv = self.mass_and_inverse(q)
        return M.take(self._blocks), Minv.take(self._blocks)

    def mass_and_inverse(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """
        Return (M(q), M(q)^-1) of the team.

        (N n, N n) block diagonal, from Pinocchio, in fresh arrays.
        """
        return pin.crba(self.model, self.data, q), pin.computeMinverse(self.model, self.data, q)

    def nonlinear_effects(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(q, q') q' + G(q), flat."""
        return pin.nonLinearEffects(self.model, self.data, q, v).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q), flat."""
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()


class ChunkedTeam:
    """
    Many arms (a sweep's runs stacked into one batch) as Teams of at most ``chunk`` arms each.

    Each arm is its own kinematic tree in any Team, so its numbers are those of one large Team; the
    chunks spare the (N n)^2 matrices of one model and its building, whose costs grow faster
    than N.
    ``keys`` (one per arm, e.g. its mass and length scales): chunks of the same keys share one Team
    (every call copies its result out). The methods the batch uses (:attr:`forward`,
    :meth:`mass_and_inverse`, :meth:`gravity`) take and give flat arrays as :class:`Team` does.
    """

    def __init__(self, arms: list[pin.Model], chunk: int, keys: list | None = None):
        self.size, self.dof = len(arms), arms[0].nv
        keys = list(range(self.size)) if keys is None else list(keys)
        built: dict[tuple, Team] = {}
        self._spans = []
        for a in range(0, self.size, chunk):
            key = tuple(keys[a:a + chunk])  # fmt: skip
            if key not in built:
                built[key] = Team(arms[a:a + chunk])  # fmt: skip
            team = built[key]
            self._spans.append((team, a * self.dof, (a + team.size) * self.dof))
        self._width = min(chunk, self.size) * self.dof

    def forward(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Return q'' = M^-1 (u - C q' - G) for flat state (eq. 2), chunk by chunk."""
        return np.concatenate([p.forward(q[a:b], v[a:b], u[a:b]) for p, a, b in self._spans])

    def mass_and_inverse(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """
        Return M and M^-1 as the rows of their diagonal blocks.

        Each is (N n, chunk n) (N n, chunk n): arm a's block at
        rows [a n, (a+1) n), columns from (a n) mod (chunk n), the layout that
        :func:`~.controller.control_batch` reads (a Team's square matrices are the one-chunk case).
        Columns past a shorter last chunk are left unset.
        """
        M = np.empty((self.size * self.dof, self._width))
        Minv = np.empty_like(M)
        for p, a, b in self._spans:
            M[a:b, : b - a], Minv[a:b, : b - a] = p.mass_and_inverse(q[a:b])
        return M, Minv

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q), flat."""
        return np.concatenate([p.gravity(q[a:b]) for p, a, b in self._spans])


class Integrator:
    """
    One fixed step of the arms under a held input (zero-order hold over [t_k, t_k+1)).

    The state is one flat array x = [q; q'] (q of every arm, then q' of every arm). ``method``
    is ``rk4`` (classic Runge-Kutta; f_dis evaluated at the stage times t_k, t_k + dt/2,
    t_k+1) or ``euler``. Only elementwise NumPy operations and the RK4 weighted sum as a
    reduction over the four stages (a last axis of length 4 for any batch), so a batch of arms
    integrates bit-identically to the same arms one by one.
    """

    CHUNK = 4096  # half-steps of f_dis tabulated at a time

    def __init__(self, team: Team, disturbance: Sinusoid, dt: float, method: str = 'rk4'):
        if method not in ('rk4', 'euler'):
            raise ValueError(f'unknown integrator {method!r}')
        self.team = team
        self.disturbance = disturbance
        self.dt = dt
        self.method = method
        self._m = team.size * team.dof
        self._table_start = 0
        self._table = np.zeros((0, self._m))
        # stage steps dt/2, dt/2, dt and the RK4 weights
        self._stages = (0.5 * dt, 0.5 * dt, dt)
        self._weights = (dt / 6.0, dt / 3.0, dt / 3.0, dt / 6.0)
        # the inputs at t_k, t_k + dt/2, t_k+1 and the stage states x_2..x_4 with their q and q'
        # views: scratch written in place every step (the result x_k+1 is a fresh array)
        m = self._m
        self._inputs = np.empty((3, m))
        self._stage_states = [(xs, xs[:m], xs[m:]) for xs in np.empty((3, 2 * m))]

    def disturbance_rows(self, j: int, count: int = 3) -> np.ndarray:
        """
        f_dis at the half-step times (j + r) dt/2, r < count, for every arm: shape (count, N n).

        Each value is computed once with scalar math (tabulated in chunks), so every process
        agrees.
        """
        i = j - self._table_start
        if i < 0 or i + count > len(self._table):
            self._table_start = j
            h = 0.5 * self.dt
            cols = self.disturbance.value_columns([(j + r) * h for r in range(self.CHUNK + count)])
            self._table = np.tile(
                np.array(cols).reshape(-1, self.CHUNK + count).T, (1, self.team.size)
            )
            i = 0
        return self._table[i:i + count]  # fmt: skip

    def step(self, x: np.ndarray, u: np.ndarray, k: int) -> np.ndarray:
        """
        Return x at t_{k+1} from x at t_k = k dt with the input u (flat, N n) held.

        f_dis enters as u - f_dis.

        RK4: x_{k+1} = x + dt/6 k_1 + dt/3 k_2 + dt/3 k_3 + dt/6 k_4 with k_s = [q'_s; q''_s],
        q''_s from Pinocchio's ABA at the stage state; the stage states and the weighted sum are
        elementwise (:func:`_stage`, :func:`_rk4_sum`), so a batch of arms integrates
        bit-identically to the arms one by one.
        """
        aba, m = self.team.forward, self._m
        if self.method == 'euler':
            _inputs_into(u, self.disturbance_rows(2 * k, 1), self._inputs[:1])
            return _euler(x, aba(x[:m], x[m:], self._inputs[0]), self.dt)
        U = self._inputs  # inputs at t_k, t_k + dt/2, t_k+1
        _inputs_into(u, self.disturbance_rows(2 * k, 3), U)
        (x2, q2, v2), (x3, q3, v3), (x4, q4, v4) = self._stage_states
        h1, h2, h3 = self._stages
        a1 = aba(x[:m], x[m:], U[0])
        _stage(x, x[m:], a1, h1, x2)
        a2 = aba(q2, v2, U[1])
        _stage(x, v2, a2, h2, x3)
        a3 = aba(q3, v3, U[1])
        _stage(x, v3, a3, h3, x4)
        a4 = aba(q4, v4, U[2])
        out = np.empty(2 * m)
        _rk4_sum(x, x2, x3, x4, a1, a2, a3, a4, self._weights, out)
        return out


@kernel
def _inputs_into(u, fdis, out):
    """
    Write u - f_dis(t) into ``out``.

    For each row of tabulated disturbances (eq. 2: the input the arm sees).
    """
    for r in range(fdis.shape[0]):
        for j in range(u.shape[0]):
            out[r, j] = u[j] - fdis[r, j]


@kernel
def _stage(x, v, a, h, out):
    """
    Write the RK4 stage state x + h k into ``out``.

    k = [v; a] (the previous stage's q' and q''). The callers pass buffers: a compiled function
    that returns a new array costs more to call.
    """
    m = v.shape[0]
    for j in range(m):
        out[j] = x[j] + h * v[j]
        out[m + j] = x[m + j] + h * a[j]


@kernel
def _rk4_sum(x, x2, x3, x4, a1, a2, a3, a4, w, out):
    """
    Write the RK4 sum x + w1 k1 + w2 k2 + w3 k3 + w4 k4 into ``out``.

    k_s = [q'_s; q''_s] (q'_1 = x's velocities).
    """
    m = a1.shape[0]
    w1, w2, w3, w4 = w
    for j in range(m):
        out[j] = x[j] + (w1 * x[m + j] + w2 * x2[m + j] + w3 * x3[m + j] + w4 * x4[m + j])
        out[m + j] = x[m + j] + (w1 * a1[j] + w2 * a2[j] + w3 * a3[j] + w4 * a4[j])


@kernel
def _euler(x, a, dt):
    """Return x + dt [q'; q'']."""
    m = a.shape[0]
    out = np.empty(2 * m)
    for j in range(m):
        out[j] = x[j] + dt * x[m + j]
        out[m + j] = x[m + j] + dt * a[j]
    return out
