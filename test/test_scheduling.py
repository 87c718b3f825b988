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

"""A realtime node's scheduling (nodes/common.py run_at_priority), in a child process."""

import os
import subprocess
import sys
import textwrap

from conftest import child_env, REPO
import pytest

CHILD = textwrap.dedent(
    """
    import logging, os, sys, threading
    from multiagent_ptc.nodes.common import run_at_priority
    if sys.argv[1] == 'denied':  # as where the system permits neither
        def refuse(*args):
            raise PermissionError(1, 'Operation not permitted')
        os.sched_setscheduler = os.setpriority = refuse
    logging.basicConfig(format='%(message)s')
    log = logging.getLogger('x')
    before = threading.Thread(target=threading.Event().wait, daemon=True)
    before.start()  # a thread that exists already, as the middleware's do
    got = run_at_priority(int(sys.argv[2]), -5, log)
    after = threading.Thread(target=threading.Event().wait, daemon=True)
    after.start()  # one started later inherits it
    tids = [int(t) for t in os.listdir('/proc/self/task')]
    policies = {os.sched_getscheduler(t) for t in tids}
    nices = {os.getpriority(os.PRIO_PROCESS, t) for t in tids}
    print(got, len(tids), sorted(policies), sorted(nices))
    """
)


def run_child(how: str, priority: int) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, '-c', CHILD, how, str(priority)],
        cwd=REPO,
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=60,
    )


@pytest.mark.skipif(os.geteuid() != 0, reason='SCHED_FIFO needs root (or CAP_SYS_NICE) here')
def test_every_thread_runs_fifo_where_permitted():
    res = run_child('root', 50)
    got, threads, policies, _ = res.stdout.split(maxsplit=3)
    assert got == 'fifo' and int(threads) >= 3, res.stdout + res.stderr
    assert policies == f'[{os.SCHED_FIFO}]', res.stdout


@pytest.mark.skipif(os.geteuid() != 0, reason='a lower nice value needs root here')
def test_priority_0_is_normal_scheduling_at_the_nice_value():
    res = run_child('root', 0)
    got, threads, policies, nices = res.stdout.split()
    assert got == 'nice' and int(threads) >= 3, res.stdout + res.stderr
    assert policies == f'[{os.SCHED_OTHER}]' and nices == '[-5]', res.stdout
    assert res.stderr == ''


def test_where_neither_is_permitted_the_node_says_so_once_each_and_goes_on():
    res = run_child('denied', 50)
    assert res.stdout.split()[0] == 'unchanged', res.stdout + res.stderr
    lines = res.stderr.splitlines()
    assert len(lines) == 2, res.stderr
    assert 'cannot run at SCHED_FIFO priority 50 (realtime_priority' in lines[0]
    assert 'cannot run at nice -5' in lines[1]
