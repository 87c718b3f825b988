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
The package as a ROS user builds it.

Colcon into a workspace of its own, then a team from the install space alone, found the way ``ros2
run`` finds executables (the ament index gives the package's prefix, the executable is
``<prefix>/lib/multiagent_ptc/<name>``).

The workspace holds a copy of the repository's files, the team runs from a folder outside the
repository with only the install space on PYTHONPATH, so nothing here can be read from the source
tree. Skipped, saying so, where colcon is not installed (requirements-test.txt installs it).
"""

import os
import shutil
import subprocess
import sys

from conftest import child_env, REPO
import pytest

pytestmark = pytest.mark.slow

EXECUTABLES = ('leader', 'follower', 'follower_host', 'recorder', 'team', 'multiagent-ptc')


def _colcon():
    try:
        import colcon_core  # noqa: F401
        import colcon_ros  # noqa: F401
    except ImportError:
        pytest.skip('colcon is not installed (pip install colcon-common-extensions colcon-ros)')
    return [sys.executable, '-m', 'colcon']


def _copy_sources(dst: str) -> None:
    """
    Copy the files git tracks to ``dst``.

    The package as it is committed, plus uncommitted edits of those files.
    """
    listed = subprocess.run(['git', 'ls-files', '-z'], cwd=REPO, capture_output=True)
    if listed.returncode != 0:  # not a git checkout: everything but the usual outputs
        shutil.copytree(
            REPO,
            dst,
            ignore=shutil.ignore_patterns(
                '.git', '.venv', 'build', 'install', 'log', 'out', '__pycache__'
            ),
        )
        return
    for rel in listed.stdout.decode().split('\0'):
        if rel and os.path.isfile(os.path.join(REPO, rel)):
            os.makedirs(os.path.dirname(os.path.join(dst, rel)), exist_ok=True)
            shutil.copy2(os.path.join(REPO, rel), os.path.join(dst, rel))


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    colcon = _colcon()
    ws = tmp_path_factory.mktemp('ws')
    _copy_sources(str(ws / 'src' / 'multiagent_ptc'))
    env = child_env()
    env.pop('PYTHONPATH', None)  # colcon builds from src/, not from the repository
    res = subprocess.run(
        colcon + ['build', '--event-handlers', 'console_direct-'],
        cwd=ws,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    return ws


def _site_packages(prefix) -> str:
    found = sorted(prefix.glob('lib/python3*/site-packages'))
    assert found, f'no site-packages under {prefix}'
    return str(found[0])


def test_the_install_space_has_what_ros2_run_and_the_ament_index_need(workspace):
    prefix = workspace / 'install' / 'multiagent_ptc'
    for name in EXECUTABLES:
        exe = prefix / 'lib' / 'multiagent_ptc' / name
        assert exe.is_file() and os.access(exe, os.X_OK), exe
    assert (
        prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'multiagent_ptc'
    ).is_file()
    assert (prefix / 'share' / 'multiagent_ptc' / 'package.xml').is_file()
    configs = {p.name for p in (prefix / 'share' / 'multiagent_ptc' / 'config').iterdir()}
    assert {'paper.yaml', 'three_link_team.yaml'} <= configs
    site = _site_packages(prefix)
    assert os.path.isfile(os.path.join(site, 'multiagent_ptc', 'urdf', 'two_link.urdf'))


def test_a_team_runs_from_the_install_space_alone(workspace, tmp_path):
    """
    ``team`` and the nodes are found through the ament index.

    The scenario by its name under share/multiagent_ptc/config, a short lockstep run recorded and
    exited 0.
    """
    prefix = workspace / 'install' / 'multiagent_ptc'
    env = child_env()
    env['PYTHONPATH'] = _site_packages(prefix)  # the install space only, not the repository
    env['AMENT_PREFIX_PATH'] = str(prefix)
    lookup = (
        'from ament_index_python.packages import get_package_prefix; import os; '
        "print(os.path.join(get_package_prefix('multiagent_ptc'), 'lib', 'multiagent_ptc', "
        "'team'))"
    )
    found = subprocess.run(
        [sys.executable, '-c', lookup], cwd=tmp_path, env=env, capture_output=True, text=True
    )
    assert found.returncode == 0, found.stderr
    team = found.stdout.strip()
    assert team == str(prefix / 'lib' / 'multiagent_ptc' / 'team')
    scenario = tmp_path / 'short.yaml'
    with open(
        prefix / 'share' / 'multiagent_ptc' / 'config' / 'paper.yaml', encoding='utf-8'
    ) as f:
        text = f.read()
    scenario.write_text(text.replace('horizon: 10.0', 'horizon: 0.3'))
    assert 'horizon: 0.3' in scenario.read_text()
    res = subprocess.run(
        [
            team,
            str(scenario),
            '--name',
            'run',
            '--bags',
            str(tmp_path / 'bags'),
            '--no-analyze',
            '--hosts',
            '1',
            '--timeout',
            '60',
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    assert 'all 3 nodes exited 0' in res.stdout, res.stdout[-2000:]
    assert (tmp_path / 'bags' / 'run' / 'metadata.yaml').is_file()
    assert REPO not in res.stdout + res.stderr  # nothing came from the source tree
    # and the scenario by name, through the installed share/multiagent_ptc/config
    res = subprocess.run(
        [team, 'paper.yaml', '--name', 'x', '--bags', str(tmp_path / 'bags'), '--hosts', '9'],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 2 and "the scenario's 3 followers" in res.stderr, (
        res.stderr
    )  # found and loaded


def test_colcon_test_runs_pytest(workspace):
    """
    ``colcon test`` runs the suite with pytest (not unittest's 'Ran 0 tests').

    Here one module of it.
    """
    colcon = _colcon()
    env = child_env()
    env.pop('PYTHONPATH', None)
    res = subprocess.run(
        colcon
        + [
            'test',
            '--event-handlers',
            'console_direct-',
            '--pytest-args',
            'test/test_package_xml.py',
        ],
        cwd=workspace,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    result = subprocess.run(
        colcon + ['test-result', '--all'],
        cwd=workspace,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    # every test of the module ran there (its test functions: none is parametrized)
    import ast

    with open(os.path.join(REPO, 'test', 'test_package_xml.py'), encoding='utf-8') as f:
        tree = ast.parse(f.read())
    n = sum(isinstance(d, ast.FunctionDef) and d.name.startswith('test_') for d in tree.body)
    assert f'{n} tests, 0 errors, 0 failures' in result.stdout, result.stdout + result.stderr
