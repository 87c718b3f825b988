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
