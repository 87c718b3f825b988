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
Scenario files.

The shipped paper.yaml, one-line rejection of every bad value, and `validate`.
"""

import copy
import math
import os
import subprocess
import sys

from multiagent_ptc.core import scenario
from multiagent_ptc.core.errors import ConfigError
import numpy as np
import pytest
import yaml

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PAPER = os.path.join(REPO, 'config', 'paper.yaml')

with open(PAPER, encoding='utf-8') as _f:
    PAPER_DICT = yaml.safe_load(_f)


# --------------------------------------------------------------------------- the shipped file


@pytest.fixture(scope='module')
def paper():
    return scenario.load(PAPER)


def test_paper_table1_controller(paper):
    c = paper.controller
    assert c.T_rho == 0.2
    assert c.sigma == 1.0
    assert c.l1 == 1.0 and c.l2 == 1.0
    assert c.alpha == 0.5
    assert c.beta == 3.0
    assert c.gamma_rule == 'lemma7'
    assert c.gamma == pytest.approx(5.327, abs=1e-3)  # Lemma 7, eq. (14)


def test_paper_table1_trigger(paper):
    t = paper.trigger
    assert t.type == 'switching'
    assert t.n1 == 0.5
    assert t.n2 == 0.7
    assert t.D == 10.0
    assert 0 < t.rho < 1


def test_paper_n_bar_auto(paper):
    t = paper.trigger
    assert PAPER_DICT['controller']['n_bar'] == 'auto'
    assert paper.controller.n_bar == pytest.approx(max(t.n1, t.n2) / (1 - t.rho), rel=1e-15)
    assert paper.controller.n_bar == pytest.approx(0.875)


def test_paper_arm(paper):
    assert paper.dof == 2
    assert paper.joint_names == ('joint1', 'joint2')
    assert paper.arm.gravity == 9.8
    assert os.path.isfile(paper.arm.urdf) and os.path.isabs(paper.arm.urdf)


def test_paper_graph_and_signals(paper):
    assert paper.agents == 3
    np.testing.assert_array_equal(paper.graph.adjacency, [[0, 0, 0], [1, 0, 0], [2, 0, 0]])
    np.testing.assert_array_equal(paper.graph.pinning, [1, 0, 0])
    assert paper.leader.amplitude == (1.0, 1.0)
    assert paper.leader.frequency == (math.pi / 2, math.pi / 2)
    np.testing.assert_array_equal(paper.initial.q, np.zeros((3, 2)))
    np.testing.assert_array_equal(paper.initial.dq, np.zeros((3, 2)))
    assert (
        paper.simulation.dt == 0.001 and paper.simulation.horizon == 10.0 and paper.steps == 10000
    )
    assert paper.simulation.torque_limit is None
    assert paper.name == 'paper' and paper.source == PAPER


def _write(tmp_path, data, name='scenario.yaml'):
    path = tmp_path / name
    if isinstance(data, bytes):
        path.write_bytes(data)
    elif isinstance(data, str):
        path.write_text(data, encoding='utf-8')
    else:
        path.write_text(yaml.safe_dump(data, sort_keys=False), encoding='utf-8')
    return path


def test_round_trip_of_paper_dict_loads(tmp_path):
    # the edits below start from this dict; unchanged, it must load (URDF found as a packaged name)
    s = scenario.load(str(_write(tmp_path, copy.deepcopy(PAPER_DICT))))
    assert s.dof == 2 and s.agents == 3


@pytest.mark.parametrize('n_bar', [0.875, 1.0, 5])
def test_explicit_n_bar_at_or_above_minimum_accepted(tmp_path, n_bar):
    d = copy.deepcopy(PAPER_DICT)
    d['controller']['n_bar'] = n_bar
    assert scenario.load(str(_write(tmp_path, d))).controller.n_bar == n_bar


def test_n_bar_auto_follows_rho(tmp_path):
    d = copy.deepcopy(PAPER_DICT)
    d['trigger']['rho'] = 0.5
    assert scenario.load(str(_write(tmp_path, d))).controller.n_bar == pytest.approx(0.7 / 0.5)


def test_torque_limit_scalar_and_list(tmp_path):
    d = copy.deepcopy(PAPER_DICT)
    d['simulation']['torque_limit'] = 50
    np.testing.assert_array_equal(
        scenario.load(str(_write(tmp_path, d))).simulation.torque_limit, [50.0, 50.0]
    )
    d['simulation']['torque_limit'] = [10, 20]
    np.testing.assert_array_equal(
        scenario.load(str(_write(tmp_path, d))).simulation.torque_limit, [10.0, 20.0]
    )


def test_initial_q_per_agent_matrix(tmp_path):
    d = copy.deepcopy(PAPER_DICT)
    d['initial']['q'] = [[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]]
    np.testing.assert_array_equal(
        scenario.load(str(_write(tmp_path, d))).initial.q, d['initial']['q']
    )


# --------------------------------------------------------------------------- bad edits


def _set(section, key, value):
    def edit(d, tmp_path):
        d[section][key] = value

    return edit


def _top(key, value):
    def edit(d, tmp_path):
        d[key] = value

    return edit


def _drop(section, key=None):
    def edit(d, tmp_path):
        if key is None:
            del d[section]
        else:
            del d[section][key]

    return edit


def _text(text):
    def edit(d, tmp_path):
        return text

    return edit


def _urdf_file(content: str):
    def edit(d, tmp_path):
        (tmp_path / 'arm.urdf').write_text(content, encoding='utf-8')
        d['arm']['urdf'] = 'arm.urdf'  # relative to the scenario file

    return edit


NAN = float('nan')
BIG = 10**400  # a YAML integer no float can hold

BAD = [
    # controller
    ('alpha-0', _set('controller', 'alpha', 0), 'controller.alpha'),
    ('alpha-1', _set('controller', 'alpha', 1), 'controller.alpha'),
    ('alpha-1.5', _set('controller', 'alpha', 1.5), 'controller.alpha'),
    ('alpha-neg', _set('controller', 'alpha', -0.1), 'controller.alpha'),
    ('alpha-str', _set('controller', 'alpha', 'x'), 'controller.alpha'),
    ('alpha-bool', _set('controller', 'alpha', True), 'controller.alpha'),
    ('alpha-nan', _set('controller', 'alpha', NAN), 'controller.alpha'),
    (
        'alpha-nan-literal',
        _text(open(PAPER, encoding='utf-8').read().replace('alpha: 0.5', 'alpha: .nan')),
        'controller.alpha',
    ),
    ('alpha-inf', _set('controller', 'alpha', float('inf')), 'controller.alpha'),
    ('alpha-null', _set('controller', 'alpha', None), 'controller.alpha'),
    ('alpha-list', _set('controller', 'alpha', [0.5]), 'controller.alpha'),
    ('alpha-huge-int', _set('controller', 'alpha', BIG), 'controller.alpha'),
    ('alpha-missing', _drop('controller', 'alpha'), 'controller.alpha'),
    ('beta-1', _set('controller', 'beta', 1), 'controller.beta'),
    ('beta-0.5', _set('controller', 'beta', 0.5), 'controller.beta'),
    ('T_rho-0', _set('controller', 'T_rho', 0), 'controller.T_rho'),
    ('T_rho-neg', _set('controller', 'T_rho', -1), 'controller.T_rho'),
    ('sigma-0', _set('controller', 'sigma', 0), 'controller.sigma'),
    ('gamma-foo', _set('controller', 'gamma', 'foo'), 'controller.gamma'),
    ('n_bar-small', _set('controller', 'n_bar', 0.1), 'controller.n_bar'),
    ('n_bar-str', _set('controller', 'n_bar', 'automatic'), 'controller.n_bar'),
    ('controller-unknown-key', _set('controller', 'kappa', 1.0), 'controller.kappa'),
    ('controller-not-mapping', _top('controller', [1, 2]), 'controller'),
    # trigger
    ('rho-0', _set('trigger', 'rho', 0), 'trigger.rho'),
    ('rho-1', _set('trigger', 'rho', 1), 'trigger.rho'),
    ('rho-1.2', _set('trigger', 'rho', 1.2), 'trigger.rho'),
    ('trigger-type-foo', _set('trigger', 'type', 'foo'), 'trigger.type'),
    ('trigger-rule-foo', _set('trigger', 'rule', 'foo'), 'trigger.rule'),
    ('period-steps-fraction', _set('trigger', 'period_steps', 1.5), 'trigger.period_steps'),
    ('period-steps-huge-int', _set('trigger', 'period_steps', BIG), 'trigger.period_steps'),
    ('D-0', _set('trigger', 'D', 0), 'trigger.D'),
    # simulation
    ('dt-0', _set('simulation', 'dt', 0), 'simulation.dt'),
    ('dt-neg', _set('simulation', 'dt', -0.001), 'simulation.dt'),
    ('horizon-below-dt', _set('simulation', 'horizon', 0.0005), 'simulation.horizon'),
    ('horizon-inf', _set('simulation', 'horizon', float('inf')), 'simulation.horizon'),
    ('torque-limit-neg', _set('simulation', 'torque_limit', -1), 'simulation.torque_limit'),
    ('torque-limit-nan', _set('simulation', 'torque_limit', NAN), 'simulation.torque_limit'),
    ('torque-limit-huge-int', _set('simulation', 'torque_limit', BIG), 'simulation.torque_limit'),
    (
        'torque-limit-list-neg',
        _set('simulation', 'torque_limit', [1, -1]),
        'simulation.torque_limit',
    ),
    (
        'torque-limit-list-len',
        _set('simulation', 'torque_limit', [1, 1, 1]),
        'simulation.torque_limit',
    ),
    ('integrator-foo', _set('simulation', 'integrator', 'foo'), 'simulation.integrator'),
    # graph
    (
        'adjacency-negative',
        _set('graph', 'adjacency', [[0, 0, 0], [-1, 0, 0], [2, 0, 0]]),
        'graph.adjacency',
    ),
    ('adjacency-2x3', _set('graph', 'adjacency', [[0, 0, 0], [1, 0, 0]]), 'graph.adjacency'),
    (
        'adjacency-ragged',
        _set('graph', 'adjacency', [[0, 0, 0], [1, 0], [2, 0, 0]]),
        'graph.adjacency',
    ),
    (
        'adjacency-string-entry',
        _set('graph', 'adjacency', [[0, 0, 0], ['x', 0, 0], [2, 0, 0]]),
        'graph.adjacency',
    ),
    (
        'adjacency-bool-entry',
        _set('graph', 'adjacency', [[0, 0, 0], [True, 0, 0], [2, 0, 0]]),
        'graph.adjacency',
    ),
    (
        'adjacency-nan',
        _set('graph', 'adjacency', [[0, 0, 0], [NAN, 0, 0], [2, 0, 0]]),
        'graph.adjacency',
    ),
    (
        'adjacency-huge-int',
        _set('graph', 'adjacency', [[0, 0, 0], [BIG, 0, 0], [2, 0, 0]]),
        'graph.adjacency',
    ),
    (
        'adjacency-self-loop',
        _set('graph', 'adjacency', [[1, 0, 0], [1, 0, 0], [2, 0, 0]]),
        'graph.adjacency',
    ),
    ('adjacency-mapping', _set('graph', 'adjacency', {'a': 1}), 'graph.adjacency'),
    ('adjacency-missing', _drop('graph', 'adjacency'), 'graph.adjacency'),
    ('pinning-length-2', _set('graph', 'pinning', [1, 0]), 'graph.pinning'),
    ('pinning-negative', _set('graph', 'pinning', [1, -1, 0]), 'graph.pinning'),
    ('pinning-none-pinned', _set('graph', 'pinning', [0, 0, 0]), 'graph'),
    (
        'follower-without-path',
        _set('graph', 'adjacency', [[0, 0, 0], [1, 0, 0], [0, 0, 0]]),
        'graph',
    ),
    # arm
    ('urdf-missing-file', _set('arm', 'urdf', 'does_not_exist.urdf'), 'arm.urdf'),
    ('urdf-not-a-string', _set('arm', 'urdf', 5), 'arm.urdf'),
    ('urdf-garbage-xml', _urdf_file("<robot name='x'><link name='a'><joint"), 'arm.urdf'),
    ('urdf-not-xml', _urdf_file('this is not xml at all'), 'arm.urdf'),
    ('urdf-wrong-root', _urdf_file('<foo/>'), 'arm.urdf'),
    ('urdf-no-joint', _urdf_file("<robot name='x'><link name='a'/></robot>"), 'arm.urdf'),
    ('gravity-neg', _set('arm', 'gravity', -9.8), 'arm.gravity'),
    # leader / disturbance / initial / rbf / metrics
    ('leader-amplitude-length', _set('leader', 'amplitude', [1.0]), 'leader.amplitude'),
    ('leader-amplitude-strings', _set('leader', 'amplitude', ['a', 'b']), 'leader.amplitude'),
    ('leader-missing', _drop('leader'), 'leader'),
    (
        'disturbance-frequency-length',
        _set('disturbance', 'frequency', [1.0, 1.0, 1.0]),
        'disturbance.frequency',
    ),
    ('initial-q-length', _set('initial', 'q', [0.0, 0.0, 0.0]), 'initial.q'),
    ('initial-q-matrix-rows', _set('initial', 'q', [[0.0, 0.0], [0.0, 0.0]]), 'initial.q'),
    ('initial-q-3d', _set('initial', 'q', [[[0.0, 0.0]]]), 'initial.q'),
    ('initial-q-nan', _set('initial', 'q', [NAN, 0.0]), 'initial.q'),
    ('initial-dq-string', _set('initial', 'dq', 'rest'), 'initial.dq'),
    ('rbf-high-below-low', _set('rbf', 'high', -3.0), 'rbf.high'),
    ('rbf-nodes-1', _set('rbf', 'nodes', 1), 'rbf.nodes'),
    ('metrics-nu-0', _set('metrics', 'nu', 0), 'metrics.nu'),
    # whole file
    ('unknown-section', _top('foo', {'a': 1}), 'foo'),
    ('unknown-section-newline-key', _top('foo\nbar', 1), "'foo\\nbar'"),
    ('name-with-space', _top('name', 'a b'), 'name'),
    ('description-not-string', _top('description', [1]), 'description'),
    ('not-yaml', _text('a: [1, 2'), 'scenario'),
    ('not-yaml-tab', _text('graph:\n\tadjacency: 1\n'), 'scenario'),
    ('yaml-list', _text('- 1\n- 2\n'), 'scenario'),
    ('yaml-scalar', _text('hello\n'), 'scenario'),
    ('empty-file', _text(''), 'scenario'),
    ('not-utf8', _text(b'\xff\xfe\x00garbage'), 'scenario'),
]


def _bad_file(tmp_path, edit):
    d = copy.deepcopy(PAPER_DICT)
    out = edit(d, tmp_path)
    return _write(tmp_path, d if out is None else out)


@pytest.mark.parametrize('edit, field', [pytest.param(e, f, id=i) for i, e, f in BAD])
def test_bad_edit_rejected_with_one_line(tmp_path, edit, field):
    path = _bad_file(tmp_path, edit)
    before = sorted(os.listdir(tmp_path))
    content = path.read_bytes()
    with pytest.raises(ConfigError) as info:
        scenario.load(str(path))
    exc = info.value
    msg = str(exc)
    assert field in msg
    assert exc.field == field
    assert '\n' not in msg and '\r' not in msg
    assert str(path) in msg  # names the file it came from
    # nothing half-done: no file created or changed next to the scenario
    assert sorted(os.listdir(tmp_path)) == before
    assert path.read_bytes() == content


def test_not_yaml_mentions_yaml(tmp_path):
    with pytest.raises(ConfigError) as info:
        scenario.load(str(_write(tmp_path, 'a: [1, 2')))
    assert 'YAML' in str(info.value)


def test_unreachable_follower_named(tmp_path):
    d = copy.deepcopy(PAPER_DICT)
    d['graph']['adjacency'] = [[0, 0, 0], [1, 0, 0], [0, 0, 0]]
    with pytest.raises(ConfigError) as info:
        scenario.load(str(_write(tmp_path, d)))
    assert 'follower(s) 3 ' in str(info.value)


def test_missing_scenario_file(tmp_path):
    with pytest.raises(ConfigError) as info:
        scenario.load(str(tmp_path / 'nope.yaml'))
    assert info.value.field == 'scenario' and '\n' not in str(info.value)
    assert os.listdir(tmp_path) == []


def test_got_value_is_shown_and_short(tmp_path):
    d = copy.deepcopy(PAPER_DICT)
    d['controller']['alpha'] = 1.5
    with pytest.raises(ConfigError) as info:
        scenario.load(str(_write(tmp_path, d)))
    assert str(info.value).endswith('controller.alpha: must be in (0, 1) (got 1.5)')
    d['controller']['alpha'] = BIG
    with pytest.raises(ConfigError) as info:
        scenario.load(str(_write(tmp_path, d)))
    assert len(str(info.value)) < 300


def test_from_dict_rejects_without_source():
    d = copy.deepcopy(PAPER_DICT)
    d['trigger']['rho'] = 1
    with pytest.raises(ConfigError) as info:
        scenario.from_dict(d)
    assert str(info.value).startswith('trigger.rho: ')


def test_from_dict_does_not_modify_its_input():
    d = copy.deepcopy(PAPER_DICT)
    d['controller']['alpha'] = 2
    snapshot = copy.deepcopy(d)
    with pytest.raises(ConfigError):
        scenario.from_dict(d)
    assert d == snapshot
    good = copy.deepcopy(PAPER_DICT)
    scenario.from_dict(good)
    assert good == PAPER_DICT


# --------------------------------------------------------------------------- the CLI


def _env():
    env = dict(os.environ)
    env['PYTHONPATH'] = REPO + os.pathsep + env.get('PYTHONPATH', '')
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = '77'
    return env


@pytest.fixture
def cli():
    def run(*args):
        return subprocess.run(
            [sys.executable, '-m', 'multiagent_ptc.cli', *args],
            cwd=REPO,
            env=_env(),
            capture_output=True,
            text=True,
            timeout=120,
        )

    return run


def _assert_one_line_error(proc, field):
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert 'Traceback' not in proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].strip(), proc.stderr
    assert field in lines[0]


@pytest.mark.slow
def test_cli_validate_good_file(cli):
    proc = cli('validate', 'config/paper.yaml')
    assert proc.returncode == 0, proc.stderr
    assert 'Traceback' not in proc.stderr
    assert 'ok' in proc.stdout


CLI_CASES = [
    'alpha-1.5',
    'follower-without-path',
    'urdf-garbage-xml',
    'unknown-section',
    'not-yaml',
    'initial-q-length',
    'alpha-huge-int',
]


@pytest.mark.slow
@pytest.mark.parametrize('case', CLI_CASES)
def test_cli_validate_bad_file(cli, tmp_path, case):
    ((_, edit, field),) = [c for c in BAD if c[0] == case]
    proc = cli('validate', str(_bad_file(tmp_path, edit)))
    _assert_one_line_error(proc, field)


@pytest.mark.slow
def test_cli_validate_missing_file(cli, tmp_path):
    _assert_one_line_error(cli('validate', str(tmp_path / 'nope.yaml')), 'scenario')


@pytest.mark.slow
def test_cli_validate_bad_override(cli):
    _assert_one_line_error(
        cli('validate', 'config/paper.yaml', '--set', 'controller.alpha=2'), 'controller.alpha'
    )


@pytest.mark.slow
def test_cli_validate_semantically_bad_urdf(cli, tmp_path):
    edit = _urdf_file(
        "<robot name='x'><link name='a'/><joint name='j' type='revolute'>"
        "<parent link='a'/><child link='missing'/></joint></robot>"
    )
    _assert_one_line_error(cli('validate', str(_bad_file(tmp_path, edit))), 'arm.urdf')
