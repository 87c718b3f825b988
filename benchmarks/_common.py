"""What the benchmark scripts share: the environment of the node processes they start, and writing a
result table as JSON under benchmarks/results/."""

from __future__ import annotations

import json
import os
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def team_env(domain: int, **extra) -> dict:
    """The environment for scripts/launch_team.sh and the nodes: localhost-only discovery in ``domain``,
    this venv's entry points, no inherited LD_LIBRARY_PATH (the ROS wheels bootstrap their own)."""
    env = dict(os.environ)
    env.pop("LD_LIBRARY_PATH", None)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain),
               VIRTUAL_ENV=os.path.dirname(os.path.dirname(sys.executable)))
    env.update({k: str(v) for k, v in extra.items()})
    return env


def write_result(name: str, payload: dict) -> str:
    """benchmarks/results/<name>.json with ``payload`` and the time of the measurement; returns the path."""
    os.makedirs(os.path.join(REPO, "benchmarks", "results"), exist_ok=True)
    path = os.path.join(REPO, "benchmarks", "results", f"{name}.json")
    with open(path, "w", encoding="utf-8") as f:
        json.dump({"measured": time.strftime("%Y-%m-%d %H:%M:%S"), **payload}, f, indent=2)
    return path
