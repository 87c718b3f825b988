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
package.xml declares every dependency the package and its tests import, with rosdep keys.

The keys are checked against what rosdep resolves for ROS 2 Jazzy on Ubuntu 24.04 (rosdistro's
jazzy/distribution.yaml, rosdep/base.yaml and rosdep/python.yaml): a ROS package name, or a
rosdep key of a system or pip package. Imports are read from the source files (every ``import``
and ``from ... import`` at any depth), so an import added without its declaration fails here.
"""

import ast
import os
import re
import sys

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# Python import name -> the rosdep key that provides it. A third-party import missing here fails
# the test: find its key in rosdistro (rosdep/python.yaml, rosdep/base.yaml,
# jazzy/distribution.yaml).
KEYS = {
    'rclpy': 'rclpy',
    'rcl_interfaces': 'rcl_interfaces',
    'builtin_interfaces': 'builtin_interfaces',
    'std_msgs': 'std_msgs',
    'sensor_msgs': 'sensor_msgs',
    'rosgraph_msgs': 'rosgraph_msgs',
    'diagnostic_msgs': 'diagnostic_msgs',
    'ament_index_python': 'ament_index_python',
    'numpy': 'python3-numpy',
    'numba': 'python3-numba',
    'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib',
    'pinocchio': 'pinocchio',
    'mcap': 'mcap-ros2-support',  # no key of its own: mcap-ros2-support (pip) depends on it
    'pytest': 'python3-pytest',
    'hypothesis': 'python3-hypothesis',
    'rosbags': 'python3-rosbags-pip',
    'catkin_pkg': 'python3-catkin-pkg',
    'colcon_core': 'python3-colcon-common-extensions',
    'colcon_ros': 'python3-colcon-common-extensions',
    'ament_flake8': 'ament_flake8',
    'ament_pep257': 'ament_pep257',
    'ament_copyright': 'ament_copyright',
}
# imports of the package's optional extras (setup.py extras_require: module -> extra), which no
# rosdep key installs: package.xml leaves them out, and the code that imports them says, when they
# are missing, how to install them
OPTIONAL = {'distributed': 'cluster'}
RUNTIME_DIRS = ('multiagent_ptc',)
TEST_DIRS = ('test',)


def _imports(dirs) -> dict[str, str]:
    """Top-level module name -> a file importing it, for every absolute import under ``dirs``."""
    found = {}
    for d in dirs:
        for root, _dirs, files in os.walk(os.path.join(REPO, d)):
            for name in files:
                if not name.endswith('.py'):
                    continue
                path = os.path.join(root, name)
                with open(path, encoding='utf-8') as f:
                    tree = ast.parse(f.read(), path)
                for node in ast.walk(tree):
                    if (
                        isinstance(node, ast.Call)
                        and isinstance(node.func, ast.Attribute)
                        and node.func.attr == 'importorskip'
                        and node.args
                        and isinstance(node.args[0], ast.Constant)
                    ):
                        mods = [node.args[0].value]  # pytest.importorskip("module")
                    elif isinstance(node, ast.Import):
                        mods = [a.name for a in node.names]
                    elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                        mods = [node.module]
                    else:
                        continue
                    for m in mods:
                        found.setdefault(m.split('.')[0], os.path.relpath(path, REPO))
    return found


def _local(dirs) -> set[str]:
    """Modules of the repository itself (the package, the tests' helper modules)."""
    out = {'multiagent_ptc'}
    for d in dirs:
        out |= {n[:-3] for n in os.listdir(os.path.join(REPO, d)) if n.endswith('.py')}
    return out


def _third_party(dirs) -> dict[str, str]:
    local = _local(dirs)
    return {
        m: f
        for m, f in _imports(dirs).items()
        if m not in sys.stdlib_module_names
        and m not in local
        and m != '__future__'
        and m not in OPTIONAL
    }


def test_every_optional_import_is_an_extra_of_setup_py():
    with open(os.path.join(REPO, 'setup.py'), encoding='utf-8') as f:
        setup = f.read()
    for module, extra in OPTIONAL.items():
        assert re.search(rf"'{extra}': \[[^]]*'{module}\b", setup), (module, extra)


@pytest.fixture(scope='module')
def manifest():
    catkin_pkg = pytest.importorskip('catkin_pkg.package')
    pkg = catkin_pkg.parse_package(os.path.join(REPO, 'package.xml'))
    pkg.validate()
    return pkg


def test_package_xml_is_valid_ament_python(manifest):
    assert manifest.name == 'multiagent_ptc' and manifest.package_format == 3
    assert [e.content for e in manifest.exports if e.tagname == 'build_type'] == ['ament_python']
    assert manifest.licenses == ['Apache-2.0']


def test_every_runtime_import_is_an_exec_depend(manifest):
    declared = {d.name for d in manifest.exec_depends}
    missing = {m: f for m, f in _third_party(RUNTIME_DIRS).items() if KEYS.get(m) not in declared}
    assert not missing, f'imports without a declared exec_depend (import: file): {missing}'


def test_every_test_import_is_declared(manifest):
    declared = {d.name for d in manifest.exec_depends + manifest.test_depends}
    missing = {
        m: f
        for m, f in _third_party(RUNTIME_DIRS + TEST_DIRS).items()
        if KEYS.get(m) not in declared
    }
    assert not missing, f'imports without a declared dependency (import: file): {missing}'


def test_no_dependency_is_declared_that_nothing_imports(manifest):
    """A stale key costs every user an install."""
    used = {KEYS[m] for m in _third_party(RUNTIME_DIRS + TEST_DIRS) if m in KEYS}
    unused = {d.name for d in manifest.exec_depends + manifest.test_depends} - used
    assert not unused, f'declared but imported nowhere: {sorted(unused)}'
