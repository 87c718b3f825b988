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
import signal
import subprocess
import sys
import time

from multiagent_ptc.team.domain import DISCOVERY_RANGE, DOMAIN_SHARE, fresh_domain, node_env
import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PAPER = os.path.join(REPO, 'config', 'paper.yaml')
# the parameters of a realtime run whose subject is not keeping time (tracking, outages, restarts):
# it passes however many steps a loaded machine makes it miss (test_timekeeping.py is about those)
NOT_TIMED = {'missed_steps_bound': 1.0}
# What sits in the package root but is not its source, so the linters (test_flake8, test_pep257,
# test_copyright, test_headers) leave it out: the venv, colcon's spaces when colcon runs in the
# package itself, and recorded bags. ament's linters skip folders named with a leading '.' or '_'
# on their own; the venv is named here for the checks that do not.
NOT_SOURCES = ('.venv', 'build', 'install', 'log', 'bags')

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = DISCOVERY_RANGE
# A parallel run (pytest-xdist): worker i of n, and every process it starts, takes its domains
# from share i of n only, its own session domain included, so that no two workers' teams ever
# meet in one domain (a single ROS_DOMAIN_ID cannot serve several workers at once).
_WORKER = os.environ.get('PYTEST_XDIST_WORKER')
_WORKERS = os.environ.get('PYTEST_XDIST_WORKER_COUNT')
if _WORKER and _WORKERS:
    os.environ[DOMAIN_SHARE] = f'{int(_WORKER.removeprefix("gw"))}/{_WORKERS}'
    os.environ.pop('ROS_DOMAIN_ID', None)
os.environ.setdefault('ROS_DOMAIN_ID', str(fresh_domain()))

#: The busy loop of ``--cpu-hogs``: a shell that never sleeps, one core's worth of load.
HOG = ['/bin/sh', '-c', 'while :; do :; done']


def busy_elsewhere(samples: int = 20, every: float = 0.05) -> int:
    """
    Return how many tasks other than this one are running, the fewest of a second's samples.

    Linux's ``procs_running`` (/proc/stat) counts this process too; the fewest over the samples
    counts what runs all the time (busy loops), not a task that happened to be woken.
    """
    seen = []
    for _ in range(samples):
        with open('/proc/stat', encoding='ascii') as f:
            line = next(ln for ln in f if ln.startswith('procs_running'))
        seen.append(int(line.split()[1]) - 1)
        time.sleep(every)
    return max(0, min(seen))


def pytest_addoption(parser):
    parser.addoption(
        '--cpu-hogs',
        type=int,
        default=0,
        metavar='N',
        help=(
            'run the whole session beside N busy loops: start as many as the machine lacks '
            '(make test: 2)'
        ),
    )


def pytest_configure(config):
    hogs = config.getoption('--cpu-hogs')
    if hogs < 0:
        raise pytest.UsageError('--cpu-hogs: must be a whole number >= 0')
    if hogs and not _WORKER:  # the controller starts them once; the workers run beside them
        # the load is N busy loops beside the suite: those already running (another job on a CI
        # box) count, so that the suite is not run beside twice the load it means
        config._cpu_hogs_found = min(hogs, busy_elsewhere())
        # each in a process group of its own (killed as one) but in this session: under Linux's
        # autogroup scheduling a session of its own would weigh each busy loop as much as the
        # whole suite, where two busy loops here compete thread for thread as any two would
        config._cpu_hogs = [
            subprocess.Popen(HOG, process_group=0) for _ in range(hogs - config._cpu_hogs_found)
        ]
        print(  # also under -q, so that a CI log says what load the suite ran beside
            f'cpu hogs: {len(config._cpu_hogs)} busy loops started beside the tests, '
            f'{config._cpu_hogs_found} found running',
            file=sys.stderr,
        )


def pytest_unconfigure(config):
    for hog in getattr(config, '_cpu_hogs', ()):
        os.killpg(hog.pid, signal.SIGKILL)
        hog.wait()


@pytest.hookimpl(tryfirst=True)  # before pytest-xdist reads the groups
def pytest_collection_modifyitems(config, items):
    """
    Put the tests into pytest-xdist groups (``--dist loadgroup``, make test).

    The tests that share a module fixture (a team run that several tests read), directly or
    through another test's fixtures, stay together on one worker, so that it runs once; a test
    without one goes to whichever worker is free. The realtime tests run one after another on one
    worker: two realtime teams at once on 2 cores would fight over the cores at the same (realtime)
    priority; beside the other workers' tests, which run at normal priority, each keeps its time.
    """
    parent: dict[str, str] = {}

    def root(key: str) -> str:
        while parent.setdefault(key, key) != key:
            key = parent[key]
        return key

    shared = {}
    for item in items:
        info = getattr(item, '_fixtureinfo', None)
        defs = info.name2fixturedefs if info is not None else {}
        keys = [
            f'{item.module.__name__}::{name}'
            for name, fixturedefs in defs.items()
            if any(d.scope in ('module', 'class', 'package') for d in fixturedefs)
        ]
        shared[item] = keys
        for key in keys[1:]:
            parent[root(key)] = root(keys[0])
    for item in items:
        if item.get_closest_marker('realtime') is not None:
            item.add_marker(pytest.mark.xdist_group('realtime'))
        elif shared[item]:
            item.add_marker(pytest.mark.xdist_group(root(shared[item][0])))


@pytest.fixture(autouse=True)
def _no_node_left():
    """
    Stop every node a test's teams still run when it ends (a failed test's, mostly).

    A team left running (a realtime one at SCHED_FIFO, a 300 s horizon) would load the machine
    for the tests after it. The teams of module fixtures are made before this and stay.
    """
    import launching

    before = len(launching.CREATED)
    yield
    for team in launching.CREATED[before:]:
        if any(p.poll() is None for p in team.procs.values()):
            team.stop(grace=10.0)
    del launching.CREATED[before:]


def child_env(**extra) -> dict:
    """
    Environment for a subprocess.

    The repo importable, DDS isolated (localhost-only discovery), none of the ROS wheels' bootstrap
    variables (see multiagent_ptc.team.domain).
    """
    return node_env(pythonpath=REPO, **extra)


def cli_process(*argv, timeout: float = 120) -> subprocess.CompletedProcess:
    """Run ``multiagent-ptc ARGV...`` as a child process of this repo; its output as text."""
    return subprocess.run(
        [sys.executable, '-m', 'multiagent_ptc.cli', *map(str, argv)],
        cwd=REPO,
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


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
