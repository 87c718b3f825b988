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
Shared fixtures.

Every process a test starts runs localhost-only in a ROS domain of its own (the package's policy:
multiagent_ptc/team/domain.py).
"""

import os
import sys

from multiagent_ptc.team.domain import DISCOVERY_RANGE, fresh_domain, node_env
import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PAPER = os.path.join(REPO, 'config', 'paper.yaml')
# What sits in the package root but is not its source, so the linters (test_flake8, test_pep257,
# test_copyright, test_headers) leave it out: the venv, colcon's spaces when colcon runs in the
# package itself, and recorded bags. ament's linters skip folders named with a leading '.' or '_'
# on their own; the venv is named here for the checks that do not.
NOT_SOURCES = ('.venv', 'build', 'install', 'log', 'bags')

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = DISCOVERY_RANGE
os.environ.setdefault('ROS_DOMAIN_ID', str(fresh_domain()))


def child_env(**extra) -> dict:
    """
    Environment for a subprocess.

    The repo importable, DDS isolated (localhost-only discovery), none of the ROS wheels' bootstrap
    variables (see multiagent_ptc.team.domain).
    """
    return node_env(pythonpath=REPO, **extra)


@pytest.fixture(scope='session')
def paper():
    from multiagent_ptc.core import scenario

    return scenario.load(PAPER)


@pytest.fixture(scope='session')
def paper_run(paper):
    """Return the paper scenario simulated once (10 s, dt 1 ms) for the tests that score it."""
    from multiagent_ptc.core.simulator import simulate

    return simulate(paper)


PYTHON = sys.executable
