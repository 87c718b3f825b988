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

"""A realtime node's scheduling (nodes/common.py), each case in a child process of its own."""

import os
import subprocess
import sys
import textwrap

from conftest import child_env, REPO
import pytest

CHILD = textwrap.dedent(
    """
    import logging, os, sys, threading
    from multiagent_ptc.nodes.common import control_loop_priority, run_at_nice
    if sys.argv[1] == 'denied':  # as where the system permits neither
        def refuse(*args):
            raise PermissionError(1, 'Operation not permitted')
        os.sched_setscheduler = os.setpriority = refuse
    logging.basicConfig(format='%(message)s')
    log = logging.getLogger('x')
    other = threading.Thread(target=threading.Event().wait, daemon=True)
    other.start()  # a thread that exists already, as the middleware's do
    main = threading.get_native_id()

    def look(what):
        tids = [int(t) for t in os.listdir('/proc/self/task')]
        rest = {os.sched_getscheduler(t) for t in tids if t != main}
        nices = {os.getpriority(os.PRIO_PROCESS, t) for t in tids}
        print(what, os.sched_getscheduler(0), sorted(rest), sorted(nices))

    print('nice', run_at_nice(-5, log))
    look('before')
    for _ in range(2):  # a second loop of the same process: no second warning
        with control_loop_priority(int(sys.argv[2]), log) as raised:
            look(f'in {raised}')
    look('after')
    """
)


def run_child(how: str, priority: int) -> list[list[str]]:
    res = subprocess.run(
        [sys.executable, '-c', CHILD, how, str(priority)],
        cwd=REPO,
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 0, res.stderr
    return [ln.split(maxsplit=1) for ln in res.stdout.splitlines()], res.stderr


OTHER, FIFO = os.SCHED_OTHER, os.SCHED_FIFO


@pytest.mark.skipif(os.geteuid() != 0, reason='SCHED_FIFO and nice -5 need root here')
def test_only_the_control_loop_thread_runs_fifo_and_only_inside_the_loop():
    lines, err = run_child('root', 50)
    assert lines == [
        ['nice', 'True'],
        ['before', f'{OTHER} [{OTHER}] [-5]'],  # every thread at nice -5
        ['in', f'True {FIFO} [{OTHER}] [-5]'],  # the loop's thread only
        ['in', f'True {FIFO} [{OTHER}] [-5]'],
        ['after', f'{OTHER} [{OTHER}] [-5]'],
    ], lines
    assert err == ''


@pytest.mark.skipif(os.geteuid() != 0, reason='nice -5 needs root here')
def test_priority_0_leaves_the_loop_at_its_nice_value():
    lines, err = run_child('root', 0)
    assert lines[2:4] == [['in', f'False {OTHER} [{OTHER}] [-5]']] * 2, lines
    assert err == ''


def test_where_neither_is_permitted_the_node_says_so_once_each_and_goes_on():
    lines, err = run_child('denied', 50)
    assert lines[0] == ['nice', 'False'] and lines[2][1].startswith('False'), lines
    warnings = err.splitlines()
    assert len(warnings) == 2, err
    assert 'cannot run at nice -5' in warnings[0]
    assert 'control loop at SCHED_FIFO priority 50 (realtime_priority' in warnings[1]
