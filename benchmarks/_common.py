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
What the benchmark scripts share.

The environment of the node processes they start, and writing a result table as JSON under
benchmarks/results/.
"""

from __future__ import annotations

import json
import os
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

from multiagent_ptc.team.domain import node_env  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402


def team_env(domain: int, **extra) -> dict:
    """
    Return the environment for scripts/launch_team.sh.

    The domain policy's (localhost-only discovery in ``domain``, this repo's package first) with
    this venv's entry points.
    """
    return node_env(
        domain,
        pythonpath=REPO,
        VIRTUAL_ENV=os.path.dirname(os.path.dirname(sys.executable)),
        **extra,
    )


def write_result(name: str, payload: dict) -> str:
    """
    benchmarks/results/<name>.json with ``payload``, the time of the measurement and the load.

    The load average at its end, which says how busy the machine was. Returns the path.
    """
    os.makedirs(os.path.join(REPO, 'benchmarks', 'results'), exist_ok=True)
    path = os.path.join(REPO, 'benchmarks', 'results', f'{name}.json')
    stamp = {'measured': time.strftime('%Y-%m-%d %H:%M:%S'), 'load_average': os.getloadavg()}
    with open(path, 'w', encoding='utf-8') as f:
        json.dump({**stamp, **payload}, f, indent=2)
    return path


def graph(kind: str, N: int, seed: int = 0) -> dict:
    """
    Adjacency and pinning.

    ``chain`` (i hears i-1), ``star`` (every follower hears follower 1), ``random`` (a random
    spanning tree from follower 1 plus N/2 extra random edges).
    """
    A = np.zeros((N, N))
    if kind == 'chain':
        for i in range(1, N):
            A[i, i - 1] = 1.0
    elif kind == 'star':
        A[1:, 0] = 1.0
    elif kind == 'random':
        rng = np.random.default_rng(seed)
        order = [0] + list(rng.permutation(np.arange(1, N)))
        for pos in range(1, N):
            A[order[pos], order[rng.integers(0, pos)]] = 1.0
        for _ in range(N // 2):
            i, j = rng.choice(N, 2, replace=False)
            A[i, j] = 1.0
    else:
        raise ValueError(kind)
    b = [1.0] + [0.0] * (N - 1)
    return {'adjacency': A.tolist(), 'pinning': b}


def scale_scenario(kind: str, N: int, horizon: float, work: str) -> str:
    """
    Write the paper scenario with ``N`` followers on a ``kind`` graph (:func:`graph`).

    ``horizon`` seconds long, into ``work``; return its path (``<kind><N>.yaml``).
    """
    with open(os.path.join(REPO, 'config', 'paper.yaml'), encoding='utf-8') as f:
        data = yaml.safe_load(f)
    data['graph'] = graph(kind, N)
    data['simulation']['horizon'] = horizon
    data['name'] = f'{kind}{N}'
    path = os.path.join(work, f'{kind}{N}.yaml')
    with open(path, 'w', encoding='utf-8') as f:
        yaml.safe_dump(data, f)
    return path
