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
Scenario files: load a YAML file, validate every value, build typed objects.

Every bad value raises :class:`ConfigError` whose message is one line naming the field
and the rule. Nothing is built until the whole file has been checked.
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, field, replace
import math
import os
import re

import numpy as np
import yaml

from .controller import beta_region_for_torque, ControllerParams
from .errors import ConfigError
from .graph import CommunicationGraph
from .outage import Outages, parse_outages
from .signals import Sinusoid
from .triggers import TriggerParams

SECTIONS = {
    'name': None,
    'description': None,
    'graph': {'adjacency', 'pinning'},
    'arm': {'urdf', 'gravity'},
    'controller': {
        'T_rho',
        'sigma',
        'l1',
        'l2',
        'alpha',
        'beta',
        'gamma',
        'epsilon',
        'lambda10',
        'lambda20',
        'n_bar',
        'theta0',
        'beta_region',
        'theta_update',
        'nbar_term',
        'velocity_feedforward',
        'gravity_compensation',
        'torque_scaling',
    },
    'rbf': {'nodes', 'low', 'high', 'width'},
    'trigger': {
        'type',
        'rule',
        'rho',
        'n1',
        'n2',
        'D',
        'fixed_threshold',
        'relative_delta',
        'relative_offset',
        'period_steps',
        'dynamic_lambda',
        'dynamic_theta',
        'dwell_steps',
    },
    'leader': {'amplitude', 'frequency', 'phase', 'offset'},
    'disturbance': {'amplitude', 'frequency', 'phase', 'offset'},
    'initial': {'q', 'dq'},
    'simulation': {'dt', 'horizon', 'integrator', 'torque_limit', 'max_state'},
    'metrics': {'nu'},
    'plant': {'mass_scale', 'length_scale'},
    'outages': None,  # a list, not a mapping: see core/outage.py
}
REQUIRED = ('graph', 'arm', 'controller', 'trigger', 'leader', 'simulation')
TRIGGER_TYPES = ('switching', 'fixed', 'relative', 'time', 'periodic', 'dynamic', 'dwell')


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _num(sec: dict, key: str, path: str, rule: str, check, default=None, integer: bool = False):
    where = f'{path}.{key}'
    if key not in sec:
        if default is None:
            raise ConfigError(where, 'is required')
        return default
    x = sec[key]
    if not _is_number(x):
        raise ConfigError(where, 'must be ' + ('an integer' if integer else 'a number'), x)
    try:
        f = float(x)
    except OverflowError:  # an integer too large for a float
        raise ConfigError(where, rule, x) from None
    if integer and math.isfinite(f) and not f.is_integer():
        raise ConfigError(where, 'must be an integer', x)
    if not math.isfinite(f):
        raise ConfigError(where, rule, f)
    x = int(f) if integer else f
    if not check(x):
        raise ConfigError(where, rule, x)
    return x


def _key(k) -> str:
    """
    Return a key as it may appear in a one-line message.

    Its repr if it holds a newline or other control, or is empty or starts or ends with a space, so
    that it can be seen.
    """
    text = str(k)
    return text if text and text.isprintable() and text.strip() == text else repr(text)


def _finite(value) -> bool:
    """Whether ``value()`` gives a finite float (False if the arithmetic itself fails)."""
    try:
        return math.isfinite(value())
    except (OverflowError, ValueError, ZeroDivisionError):
        return False


def _check_gains(p: ControllerParams) -> None:
    """Constants each in range can still overflow the gains the controller derives from them."""
    if not _finite(lambda: 2.0 ** ((1.0 + p.beta) / 2.0) * p.gamma):
        raise ConfigError(
            'controller.beta',
            'too large (gamma and 2^((1+beta)/2) gamma of eqs. 14, 51 must be finite)',
            p.beta,
        )
    if not _finite(lambda: 2.0 ** ((1.0 + p.beta) / 2.0) * p.gamma / p.T_rho):
        raise ConfigError(
            'controller.T_rho',
            'too small for beta (2^((1+beta)/2) gamma / T_rho of eq. 51 must be finite)',
            p.T_rho,
        )
    for key, lam in (('lambda10', p.lambda10), ('lambda20', p.lambda20)):
        if not (
            _finite(lambda: lam ** ((p.alpha - 1.0) / 2.0))
            and _finite(lambda: lam ** ((p.alpha - 3.0) / 2.0))
        ):
            raise ConfigError(
                f'controller.{key}',
                f'too small for alpha ({key}^((alpha-3)/2) of eq. 28 must be finite)',
                lam,
            )
    for key, ell in (('l1', p.l1), ('l2', p.l2)):
        if not _finite(lambda: 1.0 / (2.0 * ell * ell)):
            raise ConfigError(
                f'controller.{key}', f'too small (1/(2 {key}^2) of eq. 51 must be finite)', ell
            )
    if not _finite(lambda: 1.0 / p.epsilon):
        raise ConfigError(
            'controller.epsilon', 'too small (1/epsilon of eq. 40 must be finite)', p.epsilon
        )


def _check_arm(arm, urdf: str) -> None:
    """
    Reject a URDF that Pinocchio accepted but that describes no physical arm.

    Bad masses, or a joint that moves nothing.
    """
    import pinocchio as pin

    for j in range(1, arm.njoints):
        inertia = arm.inertias[j]
        rot = np.asarray(inertia.inertia)
        if not (
            math.isfinite(inertia.mass)
            and inertia.mass >= 0
            and np.all(np.isfinite(inertia.lever))
            and np.all(np.isfinite(rot))
        ):
            raise ConfigError(
                'arm.urdf',
                f'not a valid URDF (the body of joint {_key(arm.names[j])} needs a finite mass >= '
                '0)',
                urdf,
            )
        if np.linalg.eigvalsh(rot).min() < -1e-9 * max(1.0, float(np.abs(rot).max())):
            raise ConfigError(
                'arm.urdf',
                f'not a valid URDF (the inertia of the body of joint {_key(arm.names[j])} '
                'is not positive semi-definite)',
                urdf,
            )
    M = pin.crba(arm, arm.createData(), pin.neutral(arm))
    M = np.triu(M) + np.triu(M, 1).T
    try:
        ok = np.all(np.isfinite(M)) and np.linalg.cholesky(M) is not None
    except np.linalg.LinAlgError:
        ok = False
    if not ok:
        raise ConfigError(
            'arm.urdf',
            'not a valid URDF (the mass matrix M(q) at q = 0 is not positive definite: '
            'some joint moves no mass)',
            urdf,
        )


def _mass_max(arm) -> float:
    """
    Return the largest eigenvalue of the arm's M(q) at q = 0 (for a chain of revolute joints.

    Stretched out).
    """
    import pinocchio as pin

    M = pin.crba(arm, arm.createData(), pin.neutral(arm))
    return float(np.linalg.eigvalsh(np.triu(M) + np.triu(M, 1).T).max())


def _check_xml(path: str) -> None:
    """
    Reject a URDF that is not well-formed XML before urdfdom parses it.

    Urdfdom writes its own multi-line errors straight to stderr.
    """
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ConfigError('arm.urdf', f'not a valid URDF (XML: {exc})', path) from None
    except (OSError, UnicodeError) as exc:
        raise ConfigError('arm.urdf', f'cannot read file ({type(exc).__name__})', path) from None
    if root.tag != 'robot':
        raise ConfigError(
            'arm.urdf',
            f'not a valid URDF (root element <{_key(root.tag)}>, expected <robot>)',
            path,
        )


MAX_ENTRIES = (
    10**7
)  # of one vector or matrix (N = 3162 followers); YAML aliases can make far more from a short file


def _matrix(x, where: str, shape_rule: str) -> np.ndarray:
    """
    Return a vector or matrix of numbers.

    A list, or a list of equally long lists, of numbers (nothing deeper).
    """
    if not isinstance(x, list):
        raise ConfigError(where, shape_rule, x)
    # checked by hand before NumPy sees it: NumPy would turn "1.5" or None into a float, a
    # self-referencing YAML list (&a [*a]) has no end, and aliases of aliases can stand for
    # billions of entries
    if any(isinstance(item, list) for item in x):
        if not all(isinstance(item, list) and len(item) == len(x[0]) for item in x):
            raise ConfigError(
                where, shape_rule, x
            )  # rows of different lengths, or numbers mixed with rows
        size = len(x) * len(x[0])
    else:
        size = len(x)
    if size > MAX_ENTRIES:
        raise ConfigError(where, f'too large (more than {MAX_ENTRIES} entries)')
    leaves = [v for item in x for v in item] if size and isinstance(x[0], list) else x
    if any(isinstance(v, (list, dict)) for v in leaves):
        raise ConfigError(where, shape_rule, x)
    if any(isinstance(v, bool) for v in leaves):
        raise ConfigError(where, 'entries must be numbers, not booleans', x)
    if not all(_is_number(v) for v in leaves):
        raise ConfigError(where, 'entries must be numbers', x)
    try:
        arr = np.array(x, dtype=float)
    except OverflowError:  # an integer too large for a float
        raise ConfigError(where, 'entries must be finite numbers', x) from None
    if not np.all(np.isfinite(arr)):
        raise ConfigError(where, 'entries must be finite numbers', x)
    return arr


def _vector(
    sec: dict, key: str, path: str, n: int, default=None, check=None, rule=None
) -> np.ndarray:
    where = f'{path}.{key}'
    if key not in sec:
        if default is None:
            raise ConfigError(where, 'is required')
        return np.full(n, float(default))
    arr = _matrix(sec[key], where, f'must be a list of {n} numbers (one per joint)')
    if arr.shape != (n,):
        raise ConfigError(where, f'must be a list of {n} numbers (one per joint)', sec[key])
    if check is not None and not np.all(check(arr)):
        raise ConfigError(where, rule, sec[key])
    return arr


@dataclass(frozen=True)
class ArmParams:
    """The ``arm`` section: the URDF every follower's arm is built from, and gravity."""

    urdf: str  # absolute path of the file (resolved against the scenario's folder)
    gravity: float


@dataclass(frozen=True)
class RBFParams:
    """The ``rbf`` section: q evenly spaced centres in [low, high] and their width (eq. 10)."""

    nodes: int
    low: float
    high: float
    width: float


@dataclass(frozen=True)
class InitialState:
    """The ``initial`` section: q_i(0) and q_i'(0) of every follower, (N, n) each."""

    q: np.ndarray
    dq: np.ndarray


@dataclass(frozen=True)
class SimulationParams:
    """
    The ``simulation`` section.

    The control period dt, the horizon and the plant's integration.
    """

    dt: float
    horizon: float
    integrator: str  # rk4 or euler
    torque_limit: np.ndarray | None  # per joint, (n,); None: no saturation
    max_state: float  # a state component beyond it is a divergence


@dataclass(frozen=True)
class MetricsParams:
    """The ``metrics`` section: the tracking tolerance nu the settling time is measured into."""

    nu: float


@dataclass(frozen=True)
class PlantParams:
    """
    The ``plant`` section.

    The plant's masses and lengths relative to the URDF the controller assumes for M_i (eq. 46),
    per follower, (N,) each (a robustness study; 1 = the same arm).
    """

    mass_scale: np.ndarray
    length_scale: np.ndarray


@dataclass(frozen=True)
class Scenario:
    """
    A validated scenario, one typed section per section of the file.

    Every value has been checked against its rule.
    """

    name: str
    description: str
    source: str | None
    graph: CommunicationGraph
    arm: ArmParams
    dof: int  # n, the URDF's movable joints
    joint_names: tuple[str, ...]
    controller: ControllerParams
    rbf: RBFParams
    trigger: TriggerParams
    leader: Sinusoid
    disturbance: Sinusoid
    initial: InitialState
    simulation: SimulationParams
    metrics: MetricsParams
    plant: PlantParams
    # communication outages (core/outage.py); empty: none
    outages: Outages = field(default_factory=Outages)
    raw: dict = field(repr=False, compare=False, default_factory=dict)

    @property
    def agents(self) -> int:
        return self.graph.size

    @property
    def steps(self) -> int:
        """Return number of control steps K: samples at t_k = k dt, k = 0..K."""
        return int(round(self.simulation.horizon / self.simulation.dt))

    def with_changes(self, changes: dict) -> 'Scenario':
        """
        Return the same scenario with ``{"section.key".

        value}`` changed (``"outages"``: the list replaced as a whole), validated again like a
        file.
        """
        raw = copy.deepcopy(self.raw)
        for path, value in changes.items():
            if path == 'outages':  # a list: replaced as a whole
                raw[path] = copy.deepcopy(value)
                continue
            section, _, key = path.partition('.')
            if not section or not key:
                raise ConfigError(
                    path, "must name a key as section.key (or 'outages')", source=self.source
                )
            if raw.get(section) is None:
                raw[section] = {}
            if not isinstance(raw[section], dict):
                raise ConfigError(section, 'is not a section that takes keys', source=self.source)
            raw[section][key] = copy.deepcopy(value)
        try:
            return from_dict(raw, source=self.source)
        except ConfigError as exc:
            raise (exc.with_source(self.source) if self.source else exc) from None

    def summary(self, mode: str | None = None) -> dict:
        """
        Return what a report needs to know of the run without the scenario file (JSON types).

        So does the analysis of a bag recorded in ``mode``.
        """
        sim, c = self.simulation, self.controller
        return {
            'name': self.name,
            **({'mode': mode} if mode is not None else {}),
            'source': self.source,
            'agents': self.agents,
            'dof': self.dof,
            'dt': sim.dt,
            'horizon': sim.horizon,
            'steps': self.steps,
            'trigger': asdict(self.trigger),
            'T_rho': c.T_rho,
            'gamma': c.gamma,
            'nu': self.metrics.nu,
            'theta0': c.theta0,
            'integrator': sim.integrator,
            'joint_names': list(self.joint_names),
            'torque_limit': None if sim.torque_limit is None else sim.torque_limit.tolist(),
        }


# YAML 1.2 floats (1e-3, 1E+7, -2e5, 1.0e5): PyYAML's YAML 1.1 rule needs a dot and a signed
# exponent and would read them as strings. Added after PyYAML's own resolvers, so that an integer
# stays an int.
_FLOAT_12 = re.compile(
    r'^[-+]?(?:[0-9]+[eE][-+]?[0-9]+|[0-9]*\.[0-9]+(?:[eE][-+]?[0-9]+)?'
    r'|[0-9]+\.[0-9]*(?:[eE][-+]?[0-9]+)?)$'
)


def _with_floats(base):
    loader = type(f'Scenario{base.__name__}', (base,), {})
    loader.add_implicit_resolver('tag:yaml.org,2002:float', _FLOAT_12, list('-+.0123456789'))
    return loader


PyLoader = _with_floats(yaml.SafeLoader)
# the C parser (libyaml) where PyYAML was built with it: the same resolvers and checks, far faster
# on large files
Loader = _with_floats(yaml.CSafeLoader) if getattr(yaml, '__with_libyaml__', False) else PyLoader


def _check_duplicates(root) -> None:
    """
    Refuse a mapping that holds one key twice (PyYAML keeps the last silently).

    The key's path and lines. Walks the node graph once per node, so that aliases (also of
    themselves) cost nothing.
    """
    seen, stack = set(), [(root, '')]
    while stack:
        node, path = stack.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        if isinstance(node, yaml.MappingNode):
            first = {}
            for key, value in node.value:
                name = key.value if isinstance(key, yaml.ScalarNode) else None
                where = f'{path}.{_key(name)}' if path else _key(name)
                if name is not None and key.tag != 'tag:yaml.org,2002:merge':
                    if (key.tag, name) in first:
                        raise ConfigError(
                            where,
                            f'duplicate key (lines {first[key.tag, name] + 1} and '
                            f'{key.start_mark.line + 1}; a key may appear once)',
                        )
                    first[key.tag, name] = key.start_mark.line
                stack.append((value, where if name is not None else path))
        elif isinstance(node, yaml.SequenceNode):
            stack.extend((item, f'{path}[{i}]') for i, item in enumerate(node.value))


def parse_yaml(text: str, loader=None):
    """
    ``text`` as YAML, read the way every scenario and user YAML file is read.

    Safe tags only, YAML 1.2 floats, no duplicate keys (ConfigError naming the key). YAML errors
    are PyYAML's.
    """
    reader = (loader or Loader)(text)
    try:
        node = reader.get_single_node()
        if node is None:
            return None
        _check_duplicates(node)
        return reader.construct_document(node)
    finally:
        reader.dispose()


def load(path: str) -> Scenario:
    """Read and validate a scenario file. Raises ConfigError (one line, names the field)."""
    try:
        with open(path, encoding='utf-8') as f:
            text = f.read()
    except OSError as exc:
        # the path as the source, whole (a value in "got" is cut at 80 characters)
        raise ConfigError('scenario', f'cannot read file ({exc.strerror})', source=path) from None
    except UnicodeDecodeError:
        raise ConfigError('scenario', 'not a UTF-8 text file', source=path) from None
    try:
        data = parse_yaml(text)
    except ConfigError as exc:
        raise exc.with_source(path) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' at line {mark.line + 1}' if mark is not None else ''
        raise ConfigError('scenario', f'not valid YAML{where}', source=path) from None
    except (
        ValueError,
        TypeError,
        AttributeError,
        KeyError,
        IndexError,
        OverflowError,
        RecursionError,
    ) as exc:
        # PyYAML's own constructors fail this way on some tagged values (!!float abc,
        # !!timestamp x, !!bool maybe) and its composer recurses once per level of nesting
        raise ConfigError(
            'scenario', f'not valid YAML ({type(exc).__name__})', source=path
        ) from None
    try:
        return from_dict(data, source=path)
    except ConfigError as exc:
        raise exc.with_source(path) from None


def from_dict(data, source: str | None = None) -> Scenario:
    """Validate a scenario given as a dict (the parsed YAML)."""
    if not isinstance(data, dict):
        raise ConfigError('scenario', 'must be a mapping of sections', type(data).__name__)
    for key in data:
        if key not in SECTIONS:
            raise ConfigError(_key(key), 'unknown section (allowed: ' + ', '.join(SECTIONS) + ')')
    for key in REQUIRED:
        if key not in data:
            raise ConfigError(key, 'section is required')
    secs = {}
    for key, allowed in SECTIONS.items():
        if allowed is None:
            continue
        sec = data.get(key, {})
        if sec is None:
            sec = {}
        if not isinstance(sec, dict):
            raise ConfigError(key, 'must be a mapping', sec)
        for k in sec:
            if k not in allowed:
                raise ConfigError(
                    f'{key}.{_key(k)}', 'unknown key (allowed: ' + ', '.join(sorted(allowed)) + ')'
                )
        secs[key] = sec
    name = data.get(
        'name', os.path.splitext(os.path.basename(source))[0] if source else 'scenario'
    )
    if (
        not isinstance(name, str)
        or not name
        or not name.isprintable()
        or any(c in name for c in '/\\ ')
    ):
        raise ConfigError(
            'name', 'must be a non-empty printable string without spaces or slashes', name
        )
    description = data.get('description', '')
    if not isinstance(description, str):
        raise ConfigError('description', 'must be a string', description)

    # graph
    g = secs['graph']
    for key in ('adjacency', 'pinning'):
        if key not in g:
            raise ConfigError(f'graph.{key}', 'is required')
    A = _matrix(g['adjacency'], 'graph.adjacency', 'must be a square N x N matrix')
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] < 1:
        raise ConfigError('graph.adjacency', 'must be a square N x N matrix', g['adjacency'])
    b = _matrix(g['pinning'], 'graph.pinning', 'must be a list of N weights')
    graph = CommunicationGraph(A, b)
    N = graph.size
    with np.errstate(
        over='ignore', invalid='ignore'
    ):  # weights each finite may still overflow these sums
        if not np.all(np.isfinite(graph.in_degree)):
            raise ConfigError(
                'graph.adjacency', 'weights too large (the in-degrees d_i must be finite)'
            )
        if not np.all(np.isfinite(graph.in_degree + graph.pinning)):
            raise ConfigError('graph.pinning', 'weights too large (d_i + b_i must be finite)')
        if not math.isfinite(graph.min_singular_value()):
            raise ConfigError('graph', 'weights too large (sigma(L + B) of eq. 4 must be finite)')

    # arm
    from .arm import joint_names, load_arm, resolve_urdf  # Pinocchio only once the rest is valid

    arm_sec = secs['arm']
    if 'urdf' not in arm_sec or not isinstance(arm_sec['urdf'], str):
        raise ConfigError('arm.urdf', 'is required (a path to a URDF file)', arm_sec.get('urdf'))
    gravity = _num(arm_sec, 'gravity', 'arm', 'must be >= 0', lambda x: x >= 0, default=9.81)

    # controller
    c = secs['controller']
    pos = lambda x: x > 0  # noqa: E731
    T_rho = _num(c, 'T_rho', 'controller', 'must be > 0 (the predefined time, seconds)', pos)
    sigma = _num(c, 'sigma', 'controller', 'must be > 0', pos)
    l1 = _num(c, 'l1', 'controller', 'must be > 0', pos)
    l2 = _num(c, 'l2', 'controller', 'must be > 0', pos)
    alpha = _num(c, 'alpha', 'controller', 'must be in (0, 1)', lambda x: 0 < x < 1)
    beta = _num(c, 'beta', 'controller', 'must be > 1', lambda x: x > 1)
    gamma_rule = c.get('gamma', 'lemma7')
    if gamma_rule not in ('lemma7', 'algorithm1'):
        raise ConfigError('controller.gamma', "must be 'lemma7' or 'algorithm1'", gamma_rule)
    epsilon = _num(c, 'epsilon', 'controller', 'must be > 0', pos)
    lambda10 = _num(c, 'lambda10', 'controller', 'must be > 0', pos)
    lambda20 = _num(c, 'lambda20', 'controller', 'must be > 0', pos)
    theta0 = _num(
        c, 'theta0', 'controller', 'must be a finite number', lambda x: True, default=0.0
    )
    beta_region = (
        None  # not in the paper: see ControllerParams.beta_region; "torque_limit": set below
    )
    region_rule = "must be null, 'torque_limit' or a number > 0 (a bound on z^T z)"
    region_from_limit = c.get('beta_region') == 'torque_limit'
    for key, on in (
        ('beta_region', region_from_limit),
        ('torque_scaling', c.get('torque_scaling') is True),
    ):
        if on and secs['simulation'].get('torque_limit') is None:
            raise ConfigError(f'controller.{key}', 'needs simulation.torque_limit', c[key])
    if c.get('beta_region') is not None and not region_from_limit:
        beta_region = _num(c, 'beta_region', 'controller', region_rule, pos)
    choices = {}
    for key, allowed, default in (
        ('theta_update', ('euler', 'implicit'), 'implicit'),
        ('nbar_term', ('scalar', 'per_joint'), 'scalar'),
    ):
        choices[key] = c.get(key, default)
        if choices[key] not in allowed:
            raise ConfigError(
                f'controller.{key}',
                'must be ' + ' or '.join(f"'{a}'" for a in allowed),
                choices[key],
            )
    for key in ('velocity_feedforward', 'gravity_compensation', 'torque_scaling'):
        choices[key] = c.get(key, False)
        if not isinstance(choices[key], bool):
            raise ConfigError(f'controller.{key}', 'must be true or false', choices[key])

    # trigger
    t = dict(secs['trigger'])
    ttype = t.get('type', 'switching')
    if ttype not in TRIGGER_TYPES:
        raise ConfigError('trigger.type', 'must be one of ' + ', '.join(TRIGGER_TYPES), ttype)
    rule = t.get('rule', 'per_joint')
    if rule not in ('per_joint', 'norm'):
        raise ConfigError('trigger.rule', "must be 'per_joint' or 'norm'", rule)
    rho = _num(t, 'rho', 'trigger', 'must be in (0, 1)', lambda x: 0 < x < 1)
    n1 = _num(t, 'n1', 'trigger', 'must be > 0', pos)
    n2 = _num(t, 'n2', 'trigger', 'must be > 0', pos)
    D = _num(t, 'D', 'trigger', 'must be > 0', pos)
    trig = TriggerParams(
        ttype,
        rule,
        rho,
        n1,
        n2,
        D,
        fixed_threshold=_num(t, 'fixed_threshold', 'trigger', 'must be > 0', pos, default=n2),
        relative_delta=_num(
            t, 'relative_delta', 'trigger', 'must be in (0, 1)', lambda x: 0 < x < 1, default=rho
        ),
        relative_offset=_num(t, 'relative_offset', 'trigger', 'must be > 0', pos, default=n1),
        period_steps=_num(
            t,
            'period_steps',
            'trigger',
            'must be an integer >= 1',
            lambda x: x >= 1,
            default=1,
            integer=True,
        ),
        dynamic_lambda=_num(
            t,
            'dynamic_lambda',
            'trigger',
            'must be >= 0 (a decay rate, 1/s)',
            lambda x: x >= 0,
            default=10.0,
        ),
        dynamic_theta=_num(
            t, 'dynamic_theta', 'trigger', 'must be > 0 (seconds)', pos, default=0.01
        ),
        dwell_steps=_num(
            t,
            'dwell_steps',
            'trigger',
            'must be an integer >= 1',
            lambda x: x >= 1,
            default=TriggerParams.dwell_steps,
            integer=True,
        ),
    )

    n_bar_min = max(n1, n2) / (1.0 - rho)
    if not math.isfinite(n_bar_min):
        raise ConfigError(
            'controller.n_bar',
            'needs a finite max(n1, n2)/(1 - rho) (trigger.n1, n2, rho)',
            n_bar_min,
        )
    nb = c.get('n_bar', 'auto')
    if nb == 'auto':
        n_bar = n_bar_min
    else:
        n_bar = _num(
            c,
            'n_bar',
            'controller',
            f"must be 'auto' or a number >= max(n1, n2)/(1 - rho) = {n_bar_min:.6g}",
            lambda x: x >= n_bar_min * (1 - 1e-12),
        )
    params = ControllerParams(
        T_rho,
        sigma,
        l1,
        l2,
        alpha,
        beta,
        lambda10,
        lambda20,
        epsilon,
        rho,
        n_bar,
        gamma_rule,
        beta_region,
        theta0,
        choices['theta_update'],
        choices['nbar_term'],
        choices['velocity_feedforward'],
        choices['gravity_compensation'],
        choices['torque_scaling'],
    )
    _check_gains(params)

    # rbf
    r = secs['rbf']
    rbf_nodes = _num(
        r,
        'nodes',
        'rbf',
        'must be an integer >= 2 (eq. 9: q > 1)',
        lambda x: x >= 2,
        default=11,
        integer=True,
    )
    rbf_low = _num(r, 'low', 'rbf', 'must be a finite number', lambda x: True, default=-2.0)
    rbf_high = _num(
        r, 'high', 'rbf', 'must be greater than rbf.low', lambda x: x > rbf_low, default=2.0
    )
    rbf_width = _num(r, 'width', 'rbf', 'must be > 0', pos, default=2.0)
    if not math.isfinite(rbf_high - rbf_low):
        raise ConfigError('rbf.high', 'high - low must be finite', rbf_high)
    if not _finite(lambda: 1.0 / rbf_width**2):
        raise ConfigError('rbf.width', 'too small (1/width^2 of eq. 10 must be finite)', rbf_width)
    # the exponents of eq. (10) hold m c_k^2 / width^2 for an input of dimension m: finite up to
    # m = 1e6
    c_key, c = max((('rbf.low', rbf_low), ('rbf.high', rbf_high)), key=lambda kv: abs(kv[1]))
    c_max = abs(c)
    if not _finite(lambda: 1e6 * c_max**2):
        raise ConfigError(c_key, "too large (the centres' c_k^2 of eq. 10 must be finite)", c)
    if not _finite(lambda: 1e6 * (c_max / rbf_width) ** 2):
        raise ConfigError(
            'rbf.width',
            'too small for the centre range (c_k^2 / width^2 of eq. 10 must be finite)',
            rbf_width,
        )

    # simulation
    s = secs['simulation']
    dt = _num(s, 'dt', 'simulation', 'must be > 0 (seconds)', pos)
    horizon = _num(
        s, 'horizon', 'simulation', 'must be > 0 and at least one step dt', lambda x: x >= dt
    )
    if not math.isfinite(horizon / dt):
        raise ConfigError(
            'simulation.dt', 'too small for the horizon (horizon / dt steps must be finite)', dt
        )
    integrator = s.get('integrator', 'rk4')
    if integrator not in ('rk4', 'euler'):
        raise ConfigError('simulation.integrator', "must be 'rk4' or 'euler'", integrator)
    max_state = _num(s, 'max_state', 'simulation', 'must be > 0', pos, default=1e3)

    outages = parse_outages(data.get('outages'), graph, horizon, dt)

    m = secs['metrics']
    nu = _num(m, 'nu', 'metrics', 'must be > 0 (radians)', pos, default=0.05)

    # the arm file last among the checks that need no dimension, then everything with n
    urdf = resolve_urdf(
        arm_sec['urdf'], os.path.dirname(os.path.abspath(source)) if source else None
    )
    _check_xml(urdf)
    arm = load_arm(urdf, gravity)
    _check_arm(arm, urdf)
    n = arm.nv

    def sinusoid(sec: dict, path: str, required: bool) -> Sinusoid:
        if not sec and not required:
            return Sinusoid.zero(n)
        return Sinusoid(
            tuple(_vector(sec, 'amplitude', path, n).tolist()),
            tuple(_vector(sec, 'frequency', path, n, default=0.0).tolist()),
            tuple(_vector(sec, 'phase', path, n, default=0.0).tolist()),
            tuple(_vector(sec, 'offset', path, n, default=0.0).tolist()),
        )

    leader = sinusoid(secs['leader'], 'leader', True)
    disturbance = sinusoid(secs['disturbance'], 'disturbance', False)

    def initial(key: str) -> np.ndarray:
        sec = secs['initial']
        if key not in sec:
            return np.zeros((N, n))
        arr = _matrix(
            sec[key], f'initial.{key}', f'must be a list of {n} numbers or an N x {n} matrix'
        )
        if arr.shape == (n,):
            return np.tile(arr, (N, 1))
        if arr.shape != (N, n):
            raise ConfigError(
                f'initial.{key}', f'must be a list of {n} numbers or a {N} x {n} matrix', sec[key]
            )
        return arr

    q0, dq0 = initial('q'), initial('dq')

    def plant_scale(key: str) -> np.ndarray:
        sec = secs.get('plant') or {}
        rule = f'must be a number > 0 or a list of {N} numbers > 0 (one per follower)'
        if key not in sec:
            return np.ones(N)
        if _is_number(sec[key]):
            return np.full(N, _num(sec, key, 'plant', rule, lambda x: 0 < x < 1e3))
        arr = _matrix(sec[key], f'plant.{key}', rule)
        if arr.shape != (N,) or not (arr > 0).all() or not (arr < 1e3).all():
            raise ConfigError(f'plant.{key}', rule, sec[key])
        return arr

    plant_mass_scale, plant_length_scale = plant_scale('mass_scale'), plant_scale('length_scale')
    limit = s.get('torque_limit')
    if limit is None:
        torque_limit = None
    elif _is_number(limit):
        torque_limit = np.full(
            n,
            _num(
                s,
                'torque_limit',
                'simulation',
                'must be > 0, a list of n values > 0, or null',
                pos,
            ),
        )
    else:
        torque_limit = _vector(
            s,
            'torque_limit',
            'simulation',
            n,
            check=lambda a: a > 0,
            rule='must be > 0, a list of n values > 0, or null',
        )
    if region_from_limit:
        params = replace(
            params,
            beta_region=beta_region_for_torque(params, float(torque_limit.min()), _mass_max(arm)),
        )

    return Scenario(
        name=name,
        description=description,
        source=source,
        graph=graph,
        arm=ArmParams(urdf, gravity),
        dof=n,
        joint_names=tuple(joint_names(arm)),
        controller=params,
        rbf=RBFParams(rbf_nodes, rbf_low, rbf_high, rbf_width),
        trigger=trig,
        leader=leader,
        disturbance=disturbance,
        initial=InitialState(q0, dq0),
        simulation=SimulationParams(dt, horizon, integrator, torque_limit, max_state),
        metrics=MetricsParams(nu),
        plant=PlantParams(plant_mass_scale, plant_length_scale),
        outages=outages,
        raw=copy.deepcopy(data),
    )
