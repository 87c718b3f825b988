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
Scenario files, property-based: hypothesis throws random wrong files at the loader.

Every case starts from a valid scenario (config/paper.yaml or config/three_link_team.yaml) and
corrupts one to three parts of it: wrong types (strings, lists, mappings, null, booleans where
numbers belong), wrong shapes of vectors and matrices, NaN and infinities, negative weights,
graphs with a follower the leader cannot reach, out-of-range constants (alpha, beta, rho, T_rho,
sigma, epsilon, dt, ...), unknown keys, missing keys and sections, a missing or broken URDF; or it
replaces the whole file (YAML that is not a mapping, malformed YAML, bytes that are not UTF-8).

The property: ``scenario.load`` either raises :class:`ConfigError` whose ``str()`` is one line
naming the field - one the corruption touched, or one that depends on it (dt for the horizon,
the URDF's joint count for the leader's vectors, ...) - or, for a corruption that happens to be
valid, loads; then the core can build the scenario's agents. A corruption that is certainly invalid
must be rejected, and one that is certainly valid on its own must load. Never another exception,
never a warning, never a byte on stderr (urdfdom prints its own messages). A few cases run through
``multiagent-ptc validate``: exit code 2, exactly one stderr line, no traceback.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
import contextlib
import copy
from dataclasses import dataclass, field
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
import warnings

from conftest import child_env, REPO
from hypothesis import given, HealthCheck, note, settings
from hypothesis import strategies as st
from hypothesis.errors import InvalidArgument
from multiagent_ptc.core import scenario
from multiagent_ptc.core.agent import AgentBatch
from multiagent_ptc.core.arm import PACKAGE_URDF_DIR
from multiagent_ptc.core.errors import ConfigError
import pytest
import yaml

NAN, INF = float('nan'), float('inf')
BIG = 10**400  # a YAML integer no float can hold


def _read(name):
    with open(os.path.join(REPO, 'config', name), encoding='utf-8') as f:
        return yaml.safe_load(f)


BASES = {'paper': _read('paper.yaml'), 'three_link_team': _read('three_link_team.yaml')}
DOF = {'paper': 2, 'three_link_team': 3}
AGENTS = {'paper': 3, 'three_link_team': 5}
URDF_OF = {'paper': 'two_link.urdf', 'three_link_team': 'three_link.urdf'}
OTHER_URDF = {'paper': 'three_link.urdf', 'three_link_team': 'two_link.urdf'}


def _urdf_text(name):
    with open(os.path.join(PACKAGE_URDF_DIR, name), encoding='utf-8') as f:
        return f.read()


URDF_TEXT = {name: _urdf_text(name) for name in ('two_link.urdf', 'three_link.urdf')}

SETTINGS = {
    'deadline': None,
    'database': None,
    'suppress_health_check': [HealthCheck.too_slow, HealthCheck.data_too_large],
}
SCALE = float(
    os.environ.get('PTC_PROPERTY_SCALE', '1')
)  # e.g. 20 for a long hunt; 1 keeps this file near 20 s


def _examples(n: int) -> int:
    return max(1, int(n * SCALE))


# --------------------------------------------------------------------------- what may be named

# a value that breaks another field's rule: the error may name that field instead
DEPENDS = {
    'controller.alpha': {
        'controller.beta',
        'controller.T_rho',
        'controller.lambda10',
        'controller.lambda20',
    },
    'controller.beta': {'controller.T_rho'},
    'trigger.rho': {'controller.n_bar', 'trigger.relative_delta'},
    'trigger.n1': {'controller.n_bar', 'trigger.relative_offset'},
    'trigger.n2': {'controller.n_bar', 'trigger.fixed_threshold'},
    'simulation.dt': {'simulation.horizon'},
    'rbf.low': {'rbf.high', 'rbf.width'},
    'rbf.high': {'rbf.low', 'rbf.width'},
    'rbf.width': {'rbf.low', 'rbf.high'},
    'graph.adjacency': {'graph', 'initial', 'outages'},
    'graph.pinning': {'graph', 'outages'},
    'graph': {'initial', 'outages'},
    'simulation.horizon': {'simulation.dt', 'outages'},
    'arm.urdf': {'leader', 'disturbance', 'initial', 'simulation.torque_limit'},
    'arm': {'leader', 'disturbance', 'initial', 'simulation.torque_limit'},
}


def _covers(a: str, b: str) -> bool:
    """
    Tell whether field b is a or lies inside a.

    ``graph`` covers ``graph.pinning``, ``outages`` covers ``outages[0].end``.
    """
    return b == a or b.startswith(a + '.') or b.startswith(a + '[')


def _overlap(a: str, b: str) -> bool:
    return _covers(a, b) or _covers(b, a)


def _blame(path: str) -> set:
    out, todo = set(), [path]
    while todo:
        p = todo.pop()
        if p in out:
            continue
        out.add(p)
        todo.extend(d for k, deps in DEPENDS.items() if _overlap(k, p) for d in deps)
    return out


@dataclass
class Edit:
    target: str  # the field it changes (a section, section.key, or "scenario" for the whole file)
    what: str
    invalid: bool = False  # certainly rejected (as long as none of `assumes` changed too)
    valid: bool = False  # certainly loads when it is the only edit
    assumes: tuple = ()  # fields whose base value makes `invalid` certain
    blame: set = field(default_factory=set)
    text: str | None = None  # the message must contain this when it names `target`
    exact: str | None = None  # the field the error must name when this is the only edit


@dataclass
class Case:
    base: str
    data: object  # a dict to dump as YAML, or the whole file as str / bytes
    edits: list = field(default_factory=list)
    files: dict = field(
        default_factory=dict
    )  # other files next to the scenario: name -> str / bytes
    any_field: bool = False  # the whole file was replaced: any field may be named

    def free(self, target: str) -> bool:
        return not any(_overlap(target, e.target) for e in self.edits)

    def add(self, edit: Edit):
        edit.blame = edit.blame or _blame(edit.target)
        self.edits.append(edit)
        with contextlib.suppress(
            InvalidArgument
        ):  # outside a hypothesis test there is nobody to note it for
            note(f'{edit.target}: {edit.what}')

    @property
    def must_fail(self) -> bool:
        for e in self.edits:
            others = [o.target for o in self.edits if o is not e]
            if e.invalid and not any(_overlap(a, t) for a in e.assumes for t in others):
                return True
        return False

    @property
    def must_load(self) -> bool:
        return len(self.edits) == 1 and self.edits[0].valid

    @property
    def blame(self) -> set:
        return set().union(*(e.blame for e in self.edits))


# --------------------------------------------------------------------------- values


def _text(**kw):
    return st.text(max_size=kw.pop('max_size', 12), **kw)


junk_lists = st.lists(st.one_of(st.integers(), st.floats(), _text(max_size=3)), max_size=4)
junk_dicts = st.dictionaries(_text(max_size=4), st.integers(), max_size=2)
junk = st.one_of(_text(), st.none(), st.booleans(), junk_lists, junk_dicts)  # never a number
finite = st.floats(allow_nan=False, allow_infinity=False)
not_finite = st.sampled_from([NAN, INF, -INF])
EXTREMES = [
    BIG,
    -BIG,
    0,
    1,
    -1,
    0.5,
    5e-324,
    -5e-324,
    1e-300,
    -1e-300,
    1e-160,
    1e154,
    -1e154,
    1e300,
    -1e300,
    1e308,
    -1e308,
]
any_number = st.one_of(st.floats(), st.integers(), st.sampled_from(EXTREMES))
non_integer = st.floats(min_value=-1e9, max_value=1e9).filter(lambda x: not x.is_integer())


def _pos_bad():
    return st.one_of(st.floats(max_value=0.0), st.integers(max_value=0), not_finite)


def _unit_bad():
    return st.one_of(
        st.floats(max_value=0.0),
        st.floats(min_value=1.0),
        st.integers(max_value=0),
        st.integers(min_value=1),
        not_finite,
    )


# path -> (rule(x, data) True when valid on its own, integer field, sane values, certainly bad
# values(data), assumes)
def _positive(lo, hi):
    return (lambda x, d: x > 0, False, st.floats(lo, hi), lambda d: _pos_bad(), ())


SCALARS = {
    'controller.T_rho': _positive(0.01, 10.0),
    'controller.sigma': _positive(0.1, 10.0),
    'controller.l1': _positive(0.1, 10.0),
    'controller.l2': _positive(0.1, 10.0),
    'controller.epsilon': _positive(0.01, 1.0),
    'controller.lambda10': _positive(1e-6, 1.0),
    'controller.lambda20': _positive(1e-6, 1.0),
    'controller.alpha': (
        lambda x, d: 0 < x < 1,
        False,
        st.floats(0.05, 0.95),
        lambda d: _unit_bad(),
        (),
    ),
    'controller.beta': (
        lambda x, d: x > 1,
        False,
        st.floats(1.1, 10.0),
        lambda d: st.one_of(st.floats(max_value=1.0), st.integers(max_value=1), not_finite),
        (),
    ),
    'controller.theta0': (
        lambda x, d: True,
        False,
        st.floats(-10.0, 10.0),
        lambda d: not_finite,
        (),
    ),
    'trigger.rho': (
        lambda x, d: 0 < x < 1,
        False,
        st.floats(0.05, 0.95),
        lambda d: _unit_bad(),
        (),
    ),
    'trigger.relative_delta': (
        lambda x, d: 0 < x < 1,
        False,
        st.floats(0.05, 0.95),
        lambda d: _unit_bad(),
        (),
    ),
    'trigger.n1': _positive(0.1, 5.0),
    'trigger.n2': _positive(0.1, 5.0),
    'trigger.D': _positive(0.1, 10.0),
    'trigger.fixed_threshold': _positive(0.1, 10.0),
    'trigger.relative_offset': _positive(0.1, 10.0),
    'trigger.period_steps': (
        lambda x, d: x >= 1,
        True,
        st.integers(1, 100),
        lambda d: st.one_of(st.integers(max_value=0), non_integer, not_finite),
        (),
    ),
    'rbf.nodes': (
        lambda x, d: x >= 2,
        True,
        st.integers(2, 40),
        lambda d: st.one_of(st.integers(max_value=1), non_integer, not_finite),
        (),
    ),
    'rbf.low': (lambda x, d: True, False, st.floats(-5.0, 1.9), lambda d: not_finite, ()),
    'rbf.high': (
        lambda x, d: x > d['rbf']['low'],
        False,
        st.floats(-1.9, 5.0),
        lambda d: st.one_of(st.floats(max_value=d['rbf']['low']), not_finite),
        ('rbf.low',),
    ),
    'rbf.width': _positive(0.1, 10.0),
    'simulation.dt': (
        lambda x, d: 0 < x <= d['simulation']['horizon'],
        False,
        st.floats(1e-4, 0.1),
        lambda d: st.one_of(
            st.floats(max_value=0.0),
            not_finite,
            st.floats(min_value=d['simulation']['horizon'], exclude_min=True),
        ),
        ('simulation.horizon',),
    ),
    'simulation.horizon': (
        lambda x, d: x >= d['simulation']['dt'],
        False,
        st.floats(0.01, 100.0),
        lambda d: st.one_of(
            st.floats(max_value=d['simulation']['dt'], exclude_max=True), not_finite
        ),
        ('simulation.dt',),
    ),
    'simulation.max_state': _positive(1.0, 1e6),
    'metrics.nu': _positive(0.001, 1.0),
    'arm.gravity': (
        lambda x, d: x >= 0,
        False,
        st.floats(0.0, 20.0),
        lambda d: st.one_of(st.floats(max_value=-1e-300), st.integers(max_value=-1), not_finite),
        (),
    ),
}
ENUMS = {
    'controller.gamma': ('lemma7', 'algorithm1'),
    'trigger.type': scenario.TRIGGER_TYPES,
    'trigger.rule': ('per_joint', 'norm'),
    'simulation.integrator': ('rk4', 'euler'),
}
REQUIRED_KEYS = {
    'graph': {'adjacency', 'pinning'},
    'arm': {'urdf'},
    'leader': {'amplitude'},
    'trigger': {'rho', 'n1', 'n2', 'D'},
    'disturbance': {'amplitude'},  # unless the whole section is empty
    'simulation': {'dt', 'horizon'},
    'controller': {
        'T_rho',
        'sigma',
        'l1',
        'l2',
        'alpha',
        'beta',
        'epsilon',
        'lambda10',
        'lambda20',
    },
}


def _assumed_intact(d, path) -> bool:
    """
    Tell whether every field the rule of ``path`` reads is still a finite number in ``d``.

    An earlier edit of the same case may have deleted or corrupted it (``rbf.low`` for
    ``rbf.high``); the rule cannot be judged then, so the edit is not made.
    """
    for other in SCALARS[path][4]:
        sec, key = other.split('.')
        v = d.get(sec, {}).get(key) if isinstance(d.get(sec), dict) else None
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not _fits_a_float(v):
            return False
    return True


def _fits_a_float(v) -> bool:
    """Whether ``v`` is a finite float, or an int that converts to one (10**400 does not)."""
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def _breaks_rule(path, x, d) -> bool:
    """Return a number certainly rejected by the rule of `path` alone."""
    rule, integer = SCALARS[path][:2]
    try:
        f = float(x)
    except OverflowError:
        return True
    if not math.isfinite(f) or (integer and not f.is_integer()):
        return True
    return not rule(int(f) if integer else f, d)


# --------------------------------------------------------------------------- edits of one part


def scalar_edit(draw, case):
    path = draw(st.sampled_from(sorted(SCALARS) + sorted(ENUMS) + ['controller.n_bar']))
    if not case.free(path):
        return
    d = case.data
    sec, key = path.split('.')
    kind = draw(st.sampled_from(['junk', 'bad', 'number', 'sane']))
    if path in ENUMS:
        allowed = ENUMS[path]
        if kind == 'sane':
            x = draw(st.sampled_from(allowed))
        else:
            x = draw(st.one_of(junk, any_number).filter(lambda v: v not in allowed))
        d[sec][key] = x
        case.add(Edit(path, f'= {x!r}', invalid=x not in allowed, valid=x in allowed, exact=path))
        return
    if (
        path == 'controller.n_bar'
    ):  # 'auto' or a number >= max(n1, n2)/(1 - rho) = 0.875 in both bases
        x = draw(
            {
                'junk': junk.filter(lambda v: v != 'auto'),
                'bad': st.one_of(st.floats(max_value=0.87), not_finite),
                'number': any_number,
                'sane': st.one_of(st.just('auto'), st.floats(1.0, 100.0)),
            }[kind]
        )
        d[sec][key] = x
        certain = kind in ('junk', 'bad')
        case.add(
            Edit(
                path,
                f'= {x!r}',
                invalid=certain,
                valid=kind == 'sane',
                assumes=('trigger',),
                exact=path if certain else None,
            )
        )
        return
    rule, integer, sane, bad, assumes = SCALARS[path]
    if not _assumed_intact(d, path):
        return
    if kind == 'junk':
        x = draw(junk)
        invalid = True
    elif kind == 'bad':
        x = draw(bad(d))
        invalid = True
    elif kind == 'number':
        x = draw(any_number)
        invalid = _breaks_rule(path, x, d)
    else:
        x = draw(sane)
        invalid = False
    d[sec][key] = x
    exact = (
        path if kind == 'junk' or (kind == 'bad' and path != 'simulation.dt') else None
    )  # dt > horizon: names the horizon
    case.add(
        Edit(
            path,
            f'{kind} = {x!r}',
            invalid=invalid,
            valid=kind == 'sane',
            assumes=assumes,
            exact=exact,
        )
    )


VECTORS = [
    f'{sec}.{key}'
    for sec in ('leader', 'disturbance')
    for key in ('amplitude', 'frequency', 'phase', 'offset')
]
MATRICES = [
    'graph.adjacency',
    'graph.pinning',
    'initial.q',
    'initial.dq',
    'simulation.torque_limit',
] + VECTORS
WEIGHTS = {'graph.adjacency', 'graph.pinning', 'simulation.torque_limit'}


def _rows(value):
    return [list(r) if isinstance(r, list) else r for r in value]


def matrix_edit(draw, case):
    path = draw(st.sampled_from(MATRICES))
    if not case.free(path):
        return
    d = case.data
    sec, key = path.split('.')
    n, N = DOF[case.base], AGENTS[case.base]
    current = d[sec].get(key)
    if current is None:  # torque_limit: null in both bases
        current = [1.0] * n
    shape_assumes = {
        'graph.adjacency': (),
        'graph.pinning': ('graph.adjacency',),
        'initial.q': ('arm', 'graph'),
        'initial.dq': ('arm', 'graph'),
    }.get(path, ('arm',))
    kind = draw(st.sampled_from(['junk', 'entry', 'shape', 'random', 'sane']))
    if kind == 'junk':
        x = draw(st.one_of(_text(), st.none(), st.booleans(), junk_dicts, any_number))
        if path == 'simulation.torque_limit':  # null or a number > 0 is allowed there
            invalid, valid = x is not None and _breaks_rule_positive(x), x is None
        else:
            invalid, valid = True, False
        d[sec][key] = x
        case.add(
            Edit(
                path,
                f'junk = {x!r}',
                invalid=invalid,
                valid=valid,
                exact=path if invalid else None,
            )
        )
        return
    if kind == 'entry':  # one entry broken
        x = _rows(current)
        bad = st.one_of(not_finite, junk.filter(lambda v: v != []), st.just([[1.0]]), st.just(BIG))
        if path in WEIGHTS:
            bad = st.one_of(
                bad, st.floats(max_value=-1e-300), st.integers(max_value=-1)
            )  # not -0.0: that is >= 0
        value = draw(bad)
        i = draw(st.integers(0, len(x) - 1))
        if isinstance(x[i], list):
            x[i][draw(st.integers(0, len(x[i]) - 1))] = (
                value  # on the diagonal of A: a self-loop, rejected too
            )
        else:
            x[i] = value
        d[sec][key] = x
        case.add(Edit(path, f'entry = {value!r}', invalid=True, exact=path))
        return
    if kind == 'shape':
        x = _rows(current)
        how = draw(st.sampled_from(['drop', 'append', 'wrap', 'empty', 'ragged', 'deep']))
        if how == 'drop':
            del x[draw(st.integers(0, len(x) - 1))]
        elif how == 'append':
            x.append(copy.deepcopy(x[-1]))
        elif how == 'wrap':
            x = [x]
        elif how == 'empty':
            x = []
        elif how == 'ragged':
            if isinstance(x[0], list):
                x[0] = x[0] + [0.0]
            else:
                x = [x, [0.0]]
        else:
            x = [[x]]
        d[sec][key] = x
        # wrapping a pinning vector, or dropping an agent from a matrix of initial states, is still
        # a shape error; wrapping an initial vector gives a 1 x n matrix: wrong for N > 1 agents
        # (both bases have 3 or 5)
        case.add(
            Edit(path, f'shape {how} = {x!r}', invalid=True, assumes=shape_assumes, exact=path)
        )
        return
    if kind == 'random':
        x = draw(
            st.lists(
                st.one_of(
                    st.floats(-3, 3), st.integers(0, 3), st.lists(st.floats(0, 3), max_size=4)
                ),
                max_size=6,
            )
        )
        d[sec][key] = x
        case.add(Edit(path, f'random = {x!r}'))
        return
    # sane
    if path.startswith('graph.'):
        return  # graph_edit makes valid graphs
    if path.startswith('initial.') and draw(st.booleans()):
        x = [draw(st.lists(st.floats(-1, 1), min_size=n, max_size=n)) for _ in range(N)]
    else:
        lo = 0.5 if path == 'simulation.torque_limit' else -2.0
        x = draw(st.lists(st.floats(lo, 2.0), min_size=n, max_size=n))
    d[sec][key] = x
    case.add(Edit(path, f'sane = {x!r}', valid=True))


extreme = st.one_of(
    st.sampled_from(EXTREMES), st.floats(allow_nan=False), st.integers(-(10**310), 10**310)
)


def extreme_edit(draw, case):
    """
    Draw a number at or near the ends of the float range.

    In a numeric field or one entry of a vector or matrix: rejected by its own rule, by a derived
    one (a gain that overflows), or loaded, and then the core builds.
    """
    d = case.data
    path = draw(st.sampled_from(sorted(SCALARS) + MATRICES))
    if not case.free(path):
        return
    sec, key = path.split('.')
    x = draw(extreme)
    if path in SCALARS:
        if not _assumed_intact(d, path):
            return
        d[sec][key] = x
        case.add(
            Edit(
                path,
                f'extreme = {x!r}',
                invalid=_breaks_rule(path, x, d),
                assumes=SCALARS[path][4],
            )
        )
        return
    value = _rows(d[sec].get(key) or [1.0] * DOF[case.base])
    i = draw(st.integers(0, len(value) - 1))
    if isinstance(value[i], list):
        j = draw(st.integers(0, len(value[i]) - 1))
        if i == j:  # the diagonal of A: a self-loop unless 0
            value[i][j] = x
            invalid = x != 0
        else:
            value[i][j] = x
            invalid = False
    else:
        value[i] = x
        invalid = path == 'simulation.torque_limit' and x <= 0
    invalid = (
        invalid or (path in WEIGHTS and x < 0) or abs(x) > 1.8e308
    )  # an integer no float holds
    d[sec][key] = value
    case.add(Edit(path, f'entry extreme = {x!r}', invalid=invalid))


def _is_num(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _breaks_rule_positive(x):
    if not _is_num(x):
        return True
    try:
        f = float(x)
    except OverflowError:
        return True
    return not (math.isfinite(f) and f > 0)


def _unreachable(A, b):
    N = len(b)
    reached = {i for i in range(N) if b[i] > 0}
    todo = list(reached)
    while todo:
        j = todo.pop()
        for i in range(N):
            if A[i][j] > 0 and i not in reached:
                reached.add(i)
                todo.append(i)
    return [i for i in range(N) if i not in reached]


def graph_edit(draw, case):
    """
    Draw a random graph of 1 to 6 followers.

    Valid when the leader reaches everyone, else rejected naming them.
    """
    if not case.free('graph'):
        return
    N = draw(st.integers(1, 6))
    weight = st.sampled_from([0, 0, 0, 0.5, 1, 2])
    A = [[0 if i == j else draw(weight) for j in range(N)] for i in range(N)]
    b = [draw(st.sampled_from([0, 0, 1, 1.5])) for _ in range(N)]
    case.data['graph'] = {'adjacency': A, 'pinning': b}
    lost = _unreachable(A, b)
    if lost:
        names = ', '.join(str(i + 1) for i in lost)
        case.add(
            Edit(
                'graph',
                f'unreachable {names}: A = {A}, b = {b}',
                invalid=True,
                blame={'graph'},
                text=f'follower(s) {names} are not',
                exact='graph',
            )
        )
    else:
        case.add(Edit('graph', f'reachable: A = {A}, b = {b}', valid=True))


def unknown_key_edit(draw, case):
    sections = [s for s, keys in scenario.SECTIONS.items() if keys is not None]
    sec = draw(st.sampled_from([None] + sections))
    key = draw(st.one_of(_text(), st.integers(), st.booleans(), st.none()))
    if sec is None:
        if key in scenario.SECTIONS:
            return
        path = scenario._key(key)
        if not case.free(path) or any(_covers(s, path) for s in scenario.SECTIONS):
            return  # e.g. a key "graph.x": overlaps the graph section's edits
        case.data[key] = draw(st.one_of(junk, any_number))
    else:
        path = f'{sec}.{scenario._key(key)}'
        if (
            key in scenario.SECTIONS[sec]
            or not case.free(path)
            or not isinstance(case.data.get(sec), dict)
        ):
            return
        case.data.setdefault(sec, {})[key] = draw(st.one_of(junk, any_number))
    case.add(Edit(path, 'unknown key', invalid=True, blame={path}, exact=path))


def missing_edit(draw, case):
    d = case.data
    known = scenario.SECTIONS
    paths = [s for s in d if s in known] + [
        f'{s}.{k}'
        for s, v in d.items()
        if s in known and isinstance(v, dict)
        for k in v
        if k in known[s]
    ]
    path = draw(st.sampled_from(sorted(paths)))
    if not case.free(path):
        return
    if '.' in path:
        sec, key = path.split('.')
        del d[sec][key]
        required = key in REQUIRED_KEYS.get(sec, ())
    else:
        del d[path]
        required = path in scenario.REQUIRED
    case.add(
        Edit(
            path, 'deleted', invalid=required, valid=not required, exact=path if required else None
        )
    )


def section_edit(draw, case):
    path = draw(st.sampled_from(sorted(scenario.SECTIONS)))
    if not case.free(path):
        return
    if path in ('name', 'description'):
        x = draw(st.one_of(junk, any_number, st.from_regex(r'\A[A-Za-z0-9_.-]{1,12}\Z')))
        ok = isinstance(x, str) and (
            path == 'description' or (x and x.isprintable() and not any(c in x for c in '/\\ '))
        )
        case.data[path] = x
        case.add(Edit(path, f'= {x!r}', invalid=not ok, valid=ok, exact=path))
        return
    x = draw(st.one_of(st.none(), st.just({}), _text(), st.booleans(), junk_lists, any_number))
    case.data[path] = x
    if (
        path == 'outages'
    ):  # a list, not a mapping: absent, null or [] is no outage; list items must be mappings
        ok = x is None or x == []
        case.add(
            Edit(
                path,
                f'= {x!r}',
                invalid=not ok,
                valid=ok,
                exact=None if ok else ('outages[0]' if isinstance(x, list) else 'outages'),
            )
        )
        return
    empty = x is None or x == {}
    needed = path in scenario.REQUIRED and bool(REQUIRED_KEYS.get(path))
    case.add(
        Edit(
            path,
            f'section = {x!r}',
            invalid=not empty or needed,
            valid=empty and not needed,
            exact=None if empty else path,
        )
    )  # an empty section: names its first required key


def _mutated_urdf(draw, text):
    """Draw a valid URDF with one to three random edits (may still be valid)."""
    import re

    for _ in range(draw(st.integers(1, 3))):
        how = draw(st.sampled_from(['attr', 'drop', 'cut', 'dup']))
        if how == 'attr':
            spots = list(re.finditer(r'="([^"]*)"', text))
            m = draw(st.sampled_from(spots))
            value = draw(
                st.one_of(
                    st.sampled_from(
                        [
                            '',
                            'nan',
                            'inf',
                            '-1',
                            '1e400',
                            'abc',
                            '0 0',
                            '1 2 3 4',
                            '0 0 0',
                            'floating',
                            'continuous',
                            'planar',
                            'fixed',
                            'prismatic',
                            'link1',
                            'nolink',
                            '&amp;',
                            '<',
                            '&',
                        ]
                    ),
                    _text(max_size=6),
                )
            )
            text = text[:m.start(1)] + value + text[m.end(1):]  # fmt: skip
        elif how == 'drop':
            spots = list(
                re.finditer(
                    r'<(joint|link|inertial|origin|axis|mass|inertia|limit|parent|child)\b'
                    r'[^>]*?(/>|>.*?</\1>)',
                    text,
                    re.S,
                )
            )
            m = draw(st.sampled_from(spots))
            text = text[:m.start()] + text[m.end():]  # fmt: skip
        elif how == 'cut':
            i = draw(st.integers(0, len(text)))
            text = text[:i] + text[i + draw(st.integers(1, 80)):]  # fmt: skip
        else:
            spots = list(re.finditer(r'<(joint|link)\b.*?</\1>', text, re.S))
            m = draw(st.sampled_from(spots))
            i = text.rfind('</robot>')
            text = text[:i] + m.group(0) + text[i:] if i >= 0 else text + m.group(0)
        if not text:
            break
    return text


_ROBOT = '<?xml version="1.0"?><robot name="r">{}</robot>'
_LINK = (
    '<link name="{}"><inertial><origin xyz="0.5 0 0"/><mass value="{}"/>'
    '<inertia ixx="{}" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>'
)
_JOINT = (
    '<joint name="{}" type="{}"><parent link="{}"/><child link="{}"/><axis xyz="{}"/>'
    '<limit lower="-9" upper="9" effort="9" velocity="9"/></joint>'
)


def _arm(types=('revolute', 'revolute'), mass='1', ixx='0', axis='0 -1 0'):
    links = ['<link name="base"/>'] + [_LINK.format(f'l{i}', mass, ixx) for i in range(len(types))]
    joints = [
        _JOINT.format(f'j{i}', t, 'base' if i == 0 else f'l{i - 1}', f'l{i}', axis)
        for i, t in enumerate(types)
    ]
    return _ROBOT.format(''.join(links + joints))


BROKEN_URDFS = {
    'empty': '',
    'not xml': 'this is not xml',
    'unclosed': "<robot name='x'><link name='a'><joint",
    'wrong root': '<foo/>',
    'no joint': "<robot name='x'><link name='a'/></robot>",
    'no robot name': "<robot><link name='a'/></robot>",
    'missing child': _arm().replace('child link="l1"', 'child link="nowhere"'),
    'two roots': _arm().replace('</robot>', '<link name="orphan"/></robot>'),
    'duplicate link': _arm().replace('link name="l1"', 'link name="l0"'),
    'floating joint': _arm(('revolute', 'floating')),
    'continuous joint': _arm(('continuous', 'revolute')),
    'unknown joint type': _arm(('revolute', 'bogus')),
    'mass not a number': _arm(mass='abc'),
    'mass nan': _arm(mass='nan'),
    'negative mass': _arm(mass='-1'),
    'negative inertia': _arm(ixx='-5'),
    'zero axis': _arm(axis='0 0 0'),
    'axis not numbers': _arm(axis='a b c'),
    'massless': _arm(mass='0'),
    'deep xml': "<robot name='x'>" + '<a>' * 5000 + '</a>' * 5000 + '</robot>',
    'latin-1 bytes': _arm().replace('name="r"', 'name="r\xe9"').encode('latin-1'),
    'binary': b'\x00\xff\xfe garbage \x89PNG',
}


def urdf_edit(draw, case):
    if not case.free('arm.urdf'):
        return
    d = case.data
    kind = draw(
        st.sampled_from(
            ['missing', 'not a string', 'broken', 'random', 'mutated', 'other arm', 'copy']
        )
    )
    if kind == 'missing':
        name = draw(
            st.one_of(
                st.just('.'),
                st.just('/nonexistent/arm.urdf'),
                st.from_regex(r'\A[A-Za-z0-9_]{1,10}\Z').map(lambda s: f'missing_{s}.urdf'),
            )
        )
        d['arm']['urdf'] = name
        case.add(
            Edit(
                'arm.urdf', f'missing {name!r}', invalid=True, blame={'arm.urdf'}, exact='arm.urdf'
            )
        )
        return
    if kind == 'not a string':
        x = draw(st.one_of(st.none(), st.booleans(), junk_lists, junk_dicts, any_number))
        d['arm']['urdf'] = x
        case.add(Edit('arm.urdf', f'= {x!r}', invalid=True, blame={'arm.urdf'}, exact='arm.urdf'))
        return
    d['arm']['urdf'] = 'arm.urdf'  # relative to the scenario file
    if kind == 'broken':
        which = draw(st.sampled_from(sorted(BROKEN_URDFS)))
        case.files['arm.urdf'] = BROKEN_URDFS[which]
        case.add(
            Edit(
                'arm.urdf', f'broken: {which}', invalid=True, blame={'arm.urdf'}, exact='arm.urdf'
            )
        )
    elif kind == 'random':
        content = draw(st.one_of(st.text(max_size=200), st.binary(max_size=200)))
        case.files['arm.urdf'] = content
        case.add(
            Edit(
                'arm.urdf',
                f'random {content!r}',
                invalid=True,
                blame={'arm.urdf'},
                exact='arm.urdf',
            )
        )
    elif kind == 'mutated':
        content = _mutated_urdf(draw, URDF_TEXT[URDF_OF[case.base]])
        case.files['arm.urdf'] = content
        case.add(Edit('arm.urdf', f'mutated {content!r}'))
    elif (
        kind == 'other arm'
    ):  # a valid URDF with the wrong number of joints for the scenario's vectors
        case.files['arm.urdf'] = URDF_TEXT[OTHER_URDF[case.base]]
        case.add(
            Edit(
                'arm.urdf',
                'the other arm',
                invalid=True,
                assumes=('leader', 'disturbance', 'initial', 'simulation.torque_limit'),
                exact='leader.amplitude',
            )
        )
    else:
        case.files['arm.urdf'] = URDF_TEXT[URDF_OF[case.base]]
        case.add(Edit('arm.urdf', 'a copy next to the scenario', valid=True))


def _edges(base):
    """
    Return every edge of a base scenario's graph as [sender, receiver].

    1-based; 'leader' for b_i > 0.
    """
    g = BASES[base]['graph']
    A, b = g['adjacency'], g['pinning']
    N = len(A)
    return [['leader', i + 1] for i in range(N) if b[i] > 0] + [
        [j + 1, i + 1] for i in range(N) for j in range(N) if A[i][j] > 0
    ]


def outage_edit(draw, case):
    """
    Draw a random ``outages`` list.

    Valid entries (on the base graph, inside the horizon) with at most one bad entry, whose error
    must name its field (``outages[m].start``, ``outages[m].links[p]``, ...).
    """
    if not case.free('outages'):
        return
    base = BASES[case.base]
    horizon = base['simulation']['horizon']
    edges = _edges(case.base)
    N = len(base['graph']['adjacency'])

    def good():
        start = draw(st.floats(0.0, horizon * 0.99))
        end = start + draw(st.floats(1e-3, 5.0))
        links = (
            'all'
            if draw(st.booleans())
            else draw(st.lists(st.sampled_from(edges), min_size=1, max_size=4))
        )
        return {'start': start, 'end': end, 'links': links}

    entries = [good() for _ in range(draw(st.integers(0, 3)))]
    kind = draw(
        st.sampled_from(
            [
                'valid',
                'valid',
                'end <= start',
                'start < 0',
                'start >= horizon',
                'not an edge',
                'receiver',
                'sender',
                'start junk',
                'end not finite',
                'links junk',
                'pair junk',
                'unknown key',
                'missing',
            ]
        )
    )
    assumes = ('graph', 'simulation.horizon')
    if kind == 'valid':
        case.data['outages'] = entries
        case.add(Edit('outages', f'valid {entries!r}', valid=True))
        return
    m = draw(st.integers(0, len(entries)))
    e = good()
    where = f'outages[{m}]'
    if kind == 'end <= start':
        e['end'] = e['start'] - draw(st.floats(0.0, 10.0))
        field = f'{where}.end'
    elif kind == 'start < 0':
        e['start'] = -draw(st.floats(1e-9, 10.0))
        field = f'{where}.start'
    elif kind == 'start >= horizon':
        e['start'] = horizon + draw(st.floats(0.0, 100.0))
        e['end'] = e['start'] + 1.0
        field = f'{where}.start'
    elif kind in ('not an edge', 'receiver', 'sender', 'pair junk'):
        if kind == 'not an edge':
            non_edges = [
                [s, r]
                for s in ['leader'] + list(range(1, N + 1))
                for r in range(1, N + 1)
                if [s, r] not in edges
            ]
            bad = draw(st.sampled_from(non_edges))
        elif kind == 'receiver':
            bad = [
                draw(st.sampled_from(edges))[0],
                draw(
                    st.one_of(
                        st.integers(max_value=0), st.integers(min_value=N + 1), junk, st.floats()
                    )
                ),
            ]
        elif kind == 'sender':
            bad = [
                draw(
                    st.one_of(
                        st.integers(max_value=0),
                        st.integers(min_value=N + 1),
                        st.floats(),
                        st.booleans(),
                        _text().filter(lambda t: t != 'leader'),
                    )
                ),
                draw(st.sampled_from(edges))[1],
            ]
        else:
            bad = draw(
                st.one_of(junk, any_number, st.lists(st.integers(1, N), max_size=4)).filter(
                    lambda x: not (isinstance(x, list) and len(x) == 2)
                )
            )  # a pair of numbers may be an edge
        links = draw(st.lists(st.sampled_from(edges), max_size=3))
        p = draw(st.integers(0, len(links)))
        e['links'] = links[:p] + [bad] + links[p:]
        field = f'{where}.links[{p}]'
    elif kind == 'start junk':
        e['start'] = draw(st.one_of(junk, not_finite, st.just(BIG)))
        field = f'{where}.start'
    elif kind == 'end not finite':
        e['end'] = draw(st.one_of(not_finite, st.just(BIG)))
        field = f'{where}.end'
    elif kind == 'links junk':
        e['links'] = draw(
            st.one_of(junk, any_number).filter(
                lambda x: x != 'all' and (not isinstance(x, list) or x == [])
            )
        )  # items of a list are named links[p]
        field = f'{where}.links'
    elif kind == 'unknown key':
        key = draw(
            st.one_of(_text(), st.integers(), st.booleans()).filter(
                lambda k: k not in ('start', 'end', 'links')
            )
        )
        e[key] = draw(st.one_of(junk, any_number))
        field = f'{where}.{scenario._key(key)}'
    else:
        key = draw(st.sampled_from(['start', 'end', 'links']))
        del e[key]
        field = f'{where}.{key}'
    case.data['outages'] = entries[:m] + [e] + entries[m:]
    case.add(
        Edit(
            'outages',
            f'{kind}: {case.data["outages"]!r}',
            invalid=True,
            assumes=assumes,
            exact=field,
        )
    )


EDITS = [
    scalar_edit,
    scalar_edit,
    scalar_edit,
    matrix_edit,
    matrix_edit,
    extreme_edit,
    graph_edit,
    unknown_key_edit,
    missing_edit,
    section_edit,
    urdf_edit,
    outage_edit,
]


@st.composite
def corrupted(draw, edits=tuple(EDITS), most=3):
    """Draw a base scenario with one to `most` parts corrupted."""
    base = draw(st.sampled_from(sorted(BASES)))
    case = Case(base, copy.deepcopy(BASES[base]))
    for _ in range(draw(st.integers(1, most))):
        draw(st.sampled_from(edits))(draw, case)
    if not case.edits:  # every draw collided (rare): one edit on a fresh part
        scalar_edit(draw, case)
    return case


def _dump(data) -> str:
    return yaml.safe_dump(data, sort_keys=False)


@st.composite
def broken_file(draw):
    """
    Draw a whole file to replace the scenario.

    Not a mapping, malformed YAML, not UTF-8, cut short, or random.
    """
    base = draw(st.sampled_from(sorted(BASES)))
    text = _dump(BASES[base])
    kind = draw(
        st.sampled_from(
            ['not a mapping', 'malformed', 'not utf-8', 'cut', 'random text', 'random bytes']
        )
    )
    case = Case(base, None)
    if kind == 'not a mapping':
        value = draw(
            st.one_of(
                st.none(),
                st.booleans(),
                any_number,
                _text(),
                st.lists(st.one_of(st.integers(), _text()), max_size=3),
            )
        )
        case.data = _dump(value) if draw(st.booleans()) else ('' if value is None else str(value))
        case.add(
            Edit('scenario', f'{case.data!r}', invalid=True, blame={'scenario'}, exact='scenario')
        )
        try:
            case.any_field = isinstance(
                yaml.safe_load(case.data), dict
            )  # str() of some text reads as a mapping ("a: 1")
        except Exception:
            pass  # not YAML at all: "scenario" it is
        return case
    if kind == 'malformed':
        depth = draw(st.integers(2000, 20000))
        breaker = draw(
            st.sampled_from(
                [
                    'x: !!float abc',
                    'x: !!int abc',
                    'x: !!timestamp nope',
                    'x: !!bool maybe',
                    'x: !!int 0x',
                    'x: !!python/object:os.system ls',
                    'x: [1, 2',
                    'x: {a: 1',
                    '\tx: 1',
                    'x: *undefined',
                    'x: a: b',
                    '"unterminated',
                    "x: 'a",
                    'x: @',
                    'x: `',
                    '---\nb: 1',
                    '%YAML 1.1',
                    '- 1',
                    'x: !!float [1]',
                    'x: ' + '[' * depth + ']' * depth,
                    'x: ' + '{a: ' * depth + '1' + '}' * depth,
                ]
            )
        )
        lines = text.splitlines()
        where = draw(
            st.sampled_from([len(lines), len(lines)] + ([0] if breaker[0] not in '-%' else []))
        )
        case.data = '\n'.join(lines[:where] + [breaker] + lines[where:]) + '\n'
        case.add(
            Edit(
                'scenario',
                f'malformed at line {where + 1}: {breaker[:40]!r}',
                invalid=True,
                blame={'scenario'},
                text='YAML',
                exact='scenario',
            )
        )
        return case
    if kind == 'not utf-8':
        raw = text.encode('utf-8')
        i = draw(st.integers(0, len(raw)))
        bad = draw(
            st.sampled_from([b'\xff', b'\xfe', b'\xc0\xaf', b'\x80', b'\xe2\x82', b'\xed\xa0\x80'])
        )
        case.data = raw[:i] + bad + raw[i:]
        case.add(
            Edit(
                'scenario',
                f'byte {bad!r} at {i}',
                invalid=True,
                blame={'scenario'},
                text='UTF-8',
                exact='scenario',
            )
        )
        return case
    case.any_field = True
    if kind == 'cut':
        i = draw(st.integers(0, len(text)))
        case.data = text[:i]
        case.add(Edit('scenario', f'cut at {i}'))
    elif kind == 'random text':
        case.data = draw(st.text(max_size=300))
        case.add(Edit('scenario', f'random {case.data!r}', invalid=True))
    else:
        case.data = draw(st.binary(max_size=300))
        case.add(Edit('scenario', f'random {case.data!r}', invalid=True))
    return case


# --------------------------------------------------------------------------- checking one case


@contextlib.contextmanager
def _fd2_captured(out: list):
    """
    Capture what anything (C++ included) writes to file descriptor 2, appending to `out`.

    As bytes.
    """
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            out.append(tmp.read())


def _write_case(case: Case, folder: str) -> str:
    for name, content in case.files.items():
        mode, kw = ('wb', {}) if isinstance(content, bytes) else ('w', {'encoding': 'utf-8'})
        with open(os.path.join(folder, name), mode, **kw) as f:
            f.write(content)
    path = os.path.join(folder, 'scenario.yaml')
    content = case.data if isinstance(case.data, (str, bytes)) else _dump(case.data)
    mode, kw = ('wb', {}) if isinstance(content, bytes) else ('w', {'encoding': 'utf-8'})
    with open(path, mode, **kw) as f:
        f.write(content)
    return path


def _check_error(case: Case, exc: ConfigError, path: str, text: str):
    assert text.strip() and len(text.splitlines()) == 1, repr(text)
    assert '\n' not in text and '\r' not in text
    assert exc.field and exc.field in text, (exc.field, text)
    if not case.any_field:
        assert any(_covers(b, exc.field) for b in case.blame), (
            f'names {exc.field!r}, not one of {sorted(case.blame)}: {text}'
        )
    for e in case.edits:
        if e.text and exc.field == e.target:
            assert e.text in text, text
    if len(case.edits) == 1 and case.edits[0].exact and not case.any_field:
        assert exc.field == case.edits[0].exact, text


def _load_case(case: Case, folder: str):
    """Load the case's file; check the property; the Scenario if it loaded."""
    path = _write_case(case, folder)
    stderr: list = []
    with warnings.catch_warnings(), _fd2_captured(stderr):
        warnings.simplefilter(
            'error'
        )  # a warning would be a second line on the command line's stderr
        try:
            loaded = scenario.load(path)
        except ConfigError as exc:
            loaded, error = None, exc
    assert stderr[0] == b'', stderr[0]
    if loaded is None:
        msg = str(error)
        assert msg.startswith(path + ': ') or path in msg, (
            msg
        )  # names the file (a file it cannot read: as the value)
        _check_error(case, error, path, msg)
        assert not case.must_load, f'a valid edit was rejected: {msg}'
        return None
    assert not case.must_fail, 'a certainly invalid file loaded'
    return loaded


def _builds(s):
    """
    Check that what the loader accepted, the core can build.

    The first thing simulate and every follower do.
    """
    if s.rbf.nodes > 1000:
        return  # only memory bounds that
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        assert math.isfinite(s.controller.gamma) and math.isfinite(s.graph.min_singular_value())
        assert s.steps >= 1
        AgentBatch(s, range(s.agents))


@pytest.fixture(scope='module')
def workdir(tmp_path_factory):
    return str(tmp_path_factory.mktemp('scenario_properties'))


@contextlib.contextmanager
def _folder(workdir):
    folder = tempfile.mkdtemp(dir=workdir)
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


# --------------------------------------------------------------------------- the properties


def test_the_bases_load_and_build(workdir):
    for base in BASES:
        with _folder(workdir) as folder:
            s = _load_case(Case(base, copy.deepcopy(BASES[base])), folder)
            assert s is not None and s.dof == DOF[base] and s.agents == AGENTS[base]
            _builds(s)


@pytest.mark.slow
@settings(max_examples=_examples(350), **SETTINGS)
@given(case=corrupted())
def test_corrupted_scenario_is_rejected_in_one_line_or_loads(workdir, case):
    with _folder(workdir) as folder:
        s = _load_case(case, folder)
        if s is not None:
            _builds(s)


@pytest.mark.slow
@settings(max_examples=_examples(120), **SETTINGS)
@given(case=corrupted(edits=(urdf_edit,), most=1))
def test_missing_or_broken_urdf_is_rejected_in_one_line(workdir, case):
    with _folder(workdir) as folder:
        s = _load_case(case, folder)
        if s is not None:
            _builds(s)


@pytest.mark.slow
@settings(max_examples=_examples(60), **SETTINGS)
@given(case=corrupted(edits=(graph_edit,), most=1))
def test_graph_loads_exactly_when_the_leader_reaches_every_follower(workdir, case):
    with _folder(workdir) as folder:
        s = _load_case(case, folder)  # must_fail / must_load: the edit knows which
        if s is not None:
            assert s.agents == len(case.data['graph']['pinning'])


@pytest.mark.slow
@settings(max_examples=_examples(100), **SETTINGS)
@given(case=corrupted(edits=(outage_edit,), most=1))
def test_outages_load_exactly_when_every_entry_is_valid(workdir, case):
    with _folder(workdir) as folder:
        s = _load_case(case, folder)  # must_fail / must_load, and the exact field of a bad entry
        if s is not None:
            assert len(s.outages) == len(case.data['outages'])
            for entry, o in zip(case.data['outages'], s.outages):
                assert (
                    o.start == entry['start']
                    and o.end == entry['end']
                    and o.everything == (entry['links'] == 'all')
                )


@pytest.mark.slow
@settings(max_examples=_examples(150), **SETTINGS)
@given(case=broken_file())
def test_broken_file_is_rejected_in_one_line(workdir, case):
    with _folder(workdir) as folder:
        _load_case(case, folder)


@pytest.mark.slow
@settings(max_examples=_examples(150), **SETTINGS)
@given(case=corrupted(edits=(extreme_edit,)))
def test_extreme_numbers_are_rejected_or_the_core_builds(workdir, case):
    with _folder(workdir) as folder:
        s = _load_case(case, folder)
        if s is not None:
            _builds(s)


@pytest.mark.parametrize(
    'path',
    [
        'controller.alpha',
        'trigger.rho',
        'controller.T_rho',
        'controller.beta',
        'simulation.dt',
        'controller.sigma',
        'controller.epsilon',
    ],
)
def test_out_of_range_constant_rejected_naming_it(workdir, path):
    """Each constant's out-of-range values, checked one by one (the random cases mix them)."""
    bad = SCALARS[path][3]

    @settings(max_examples=15, **SETTINGS)
    @given(x=bad(BASES['paper']))
    def check(x):
        case = Case('paper', copy.deepcopy(BASES['paper']))
        sec, key = path.split('.')
        case.data[sec][key] = x
        above_horizon = path == 'simulation.dt' and 0 < x < INF
        case.add(
            Edit(
                path,
                f'= {x!r}',
                invalid=True,
                exact='simulation.horizon' if above_horizon else path,
            )
        )
        with _folder(workdir) as folder:
            assert _load_case(case, folder) is None

    check()


def _yaml_with(data: dict, path: str, value: str) -> str:
    """Return `data` as YAML with the value at `path` written as the YAML text `value`."""
    d = copy.deepcopy(data)
    marker = '@@VALUE@@'
    if '.' in path:
        sec, key = path.split('.')
        d[sec][key] = marker
    else:
        d[path] = marker
    return _dump(d).replace(f"'{marker}'", value)


def _alias_bomb(levels: int = 9) -> str:
    """
    Return a YAML list of 10^levels numbers in a few hundred bytes.

    Each level ten aliases of the one below.
    """
    expr = '&a0 [' + ', '.join(['1'] * 10) + ']'
    for i in range(1, levels):
        expr = f'&a{i} [{expr}, ' + ', '.join([f'*a{i - 1}'] * 9) + ']'
    return expr


def _wide_rows(width: int = 4000) -> str:
    """Return a width x width matrix of zeros from one written row and width - 1 aliases of it."""
    return '[&r [' + ', '.join(['0'] * width) + '], ' + ', '.join(['*r'] * (width - 1)) + ']'


@pytest.mark.parametrize(
    'path, value',
    [
        ('graph.adjacency', _alias_bomb()),
        ('graph.adjacency', _wide_rows()),
        ('graph.pinning', _alias_bomb()),
        ('leader.amplitude', _alias_bomb()),
        ('initial.q', _alias_bomb()),
        ('initial.q', _wide_rows()),
        ('controller.alpha', _alias_bomb()),
        ('description', _alias_bomb()),
        ('name', _alias_bomb()),
        ('simulation.torque_limit', _alias_bomb()),
    ],
    ids=lambda v: v if len(v) < 40 else f'{len(v)} bytes',
)
def test_yaml_alias_bomb_rejected_at_once(workdir, path, value):
    """
    Aliases of aliases (10^9 entries from 500 bytes).

    One line naming the field, without expanding it: this process's CPU time (not the wall
    clock, which a loaded machine stretches) stays far below what 10^9 entries would take.
    """
    case = Case('paper', _yaml_with(BASES['paper'], path, value))
    case.add(Edit(path, 'alias bomb', invalid=True, exact=path))
    start = time.process_time()
    with _folder(workdir) as folder:
        assert _load_case(case, folder) is None
    assert time.process_time() - start < 2.0


# ------------------------------------------------------------------------ through the command line


def _validate(path: str, *extra: str):
    return subprocess.run(
        [sys.executable, '-m', 'multiagent_ptc.cli', 'validate', path, *extra],
        cwd=REPO,
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )


def _one_stderr_line(proc, field_name):
    problems = []
    if proc.returncode != 2:
        problems.append(f'exit code {proc.returncode}')
    if 'Traceback' in proc.stderr:
        problems.append('a traceback')
    lines = proc.stderr.splitlines()
    if len(lines) != 1 or not lines[0].strip():
        problems.append(f'{len(lines)} stderr lines')
    elif field_name not in lines[0]:
        problems.append(f'{field_name!r} not named')
    return problems


def _case(target, edit, base='paper', files=None):
    d = copy.deepcopy(BASES[base])
    data = edit(d)
    return Case(base, d if data is None else data, files=files or {}), target


def _setter(path, value):
    sec, key = path.split('.')

    def edit(d):
        d[sec][key] = value

    return edit


# one of each kind, most of them files that gave a traceback or a wrong 'ok' before the loader was
# fixed; the rest of the kinds run in process above, and test_scenario.py runs a few more through
# the command line
CLI_CASES = {
    'alpha-string': _case('controller.alpha', _setter('controller.alpha', '0.5')),
    'adjacency-string-entry': _case(
        'graph.adjacency', _setter('graph.adjacency', [[0, 0, 0], ['1', 0, 0], [2, 0, 0]])
    ),
    'unreachable-follower': _case(
        'graph', _setter('graph.adjacency', [[0, 0, 0], [1, 0, 0], [0, 0, 0]])
    ),
    'beta-overflows-gamma': _case('controller.beta', _setter('controller.beta', 1e308)),
    'dt-too-small-for-horizon': _case(
        'simulation.dt', lambda d: d['simulation'].update(dt=1e-300, horizon=1e300)
    ),
    'urdf-mass-not-a-number': _case(
        'arm.urdf',
        _setter('arm.urdf', 'arm.urdf'),
        files={'arm.urdf': BROKEN_URDFS['mass not a number']},
    ),
    'urdf-missing-child': _case(
        'arm.urdf',
        _setter('arm.urdf', 'arm.urdf'),
        files={'arm.urdf': BROKEN_URDFS['missing child']},
    ),
    'urdf-wrong-joint-count': _case('leader.amplitude', _setter('arm.urdf', 'three_link.urdf')),
    'yaml-float-tag': _case('scenario', lambda d: _dump(d) + 'x: !!float abc\n'),
    'yaml-deep': _case('scenario', lambda d: 'x: ' + '[' * 5000 + ']' * 5000 + '\n'),
    'yaml-alias-bomb': _case(
        'graph.adjacency', lambda d: _yaml_with(d, 'graph.adjacency', _alias_bomb())
    ),
    'not-utf-8': _case('scenario', lambda d: b'\xff\xfe' + _dump(d).encode()),
}


@pytest.mark.slow
def test_cli_validate_fixed_bad_files(workdir):
    """
    One file of each kind through `multiagent-ptc validate` (two at a time.

    Each is a Python start, ~0.6 s).
    """
    jobs = {}
    for name, (case, target) in CLI_CASES.items():
        folder = tempfile.mkdtemp(dir=workdir)
        jobs[name] = (_write_case(case, folder), target)
    jobs['override-not-yaml'] = (os.path.join(REPO, 'config', 'paper.yaml'), 'controller.alpha')
    extra = {'override-not-yaml': ('--set', 'controller.alpha=!!float abc')}
    with ThreadPoolExecutor(max_workers=2) as pool:
        procs = {
            name: pool.submit(_validate, path, *extra.get(name, ()))
            for name, (path, _) in jobs.items()
        }
    failures = {}
    for name, future in procs.items():
        proc = future.result()
        problems = _one_stderr_line(proc, jobs[name][1])
        if problems:
            failures[name] = (problems, proc.stderr[-500:])
    assert not failures, failures


@pytest.mark.slow
@settings(max_examples=4, **SETTINGS)
@given(case=st.one_of(corrupted(), broken_file()).filter(lambda c: c.must_fail))
def test_cli_validate_random_bad_file(workdir, case):
    with _folder(workdir) as folder:
        path = _write_case(case, folder)
        proc = _validate(path)
    problems = _one_stderr_line(proc, 'error: ')
    assert not problems, (problems, proc.stderr[-500:])
    if (
        not case.any_field
    ):  # "error: FILE: FIELD: rule", or "error: FIELD: rule (got FILE)" for a file it cannot read
        line = proc.stderr.strip()[len('error: '):]  # fmt: skip
        line = line[len(path) + 2:] if line.startswith(path + ': ') else line  # fmt: skip
        named = line.split(': ', 1)[0]
        assert any(_covers(b, named) for b in case.blame), (sorted(case.blame), proc.stderr)
