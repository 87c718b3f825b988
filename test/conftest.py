"""Shared fixtures. Every process a test starts runs localhost-only in a ROS domain of its own."""

import os
import sys

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PAPER = os.path.join(REPO, "config", "paper.yaml")

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", "73")


def child_env(**extra) -> dict:
    """Environment for a subprocess: the repo importable, DDS isolated, no inherited LD_LIBRARY_PATH."""
    env = dict(os.environ)
    # the ROS wheels' bootstrap re-execs Python with its own LD_LIBRARY_PATH and a guard variable;
    # drop both so that the child bootstraps itself (whichever venv it belongs to)
    env.pop("LD_LIBRARY_PATH", None)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    env["PYTHONPATH"] = REPO + os.pathsep + env.get("PYTHONPATH", "")
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.update({k: str(v) for k, v in extra.items()})
    return env


@pytest.fixture(scope="session")
def paper():
    from multiagent_ptc.core import scenario

    return scenario.load(PAPER)


@pytest.fixture(scope="session")
def paper_run(paper):
    """The paper scenario simulated once (10 s, dt 1 ms) for the tests that score it."""
    from multiagent_ptc.core.simulator import simulate

    return simulate(paper)


PYTHON = sys.executable
