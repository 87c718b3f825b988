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
A signal during start-up is a stop, also where a compiled extension turned it into its own error.

(A SIGINT inside rclpy's deserialisation came out as pybind11's TypeError "Unable to convert
function return value", caused by Stopped, and the follower exited 1.)
"""

import subprocess
import sys

from conftest import child_env, REPO
from multiagent_ptc.nodes.common import Stopped, stopped_inside
import pytest


def raised(make):
    try:
        make()
    except Exception as exc:  # whatever came out
        return exc
    raise AssertionError('nothing raised')


def caused_by_stop():
    try:
        raise Stopped()
    except Stopped as stop:
        raise TypeError('Unable to convert function return value to a Python type!') from stop


def during_stop():
    try:
        raise Stopped()
    except Stopped:
        raise TypeError('raised while handling the stop')


def unrelated():
    raise TypeError('a real error')


def test_an_error_caused_by_a_stop_is_a_stop():
    assert stopped_inside(raised(caused_by_stop))
    assert stopped_inside(raised(during_stop))
    assert not stopped_inside(raised(unrelated))
    assert stopped_inside(Stopped())


PROCESS = """
import sys
from multiagent_ptc.nodes.common import run_process, Stopped

def body(argv, stop):
    if sys.argv[1] == 'stopped':
        try:
            raise Stopped()
        except Stopped as s:
            raise TypeError('Unable to convert function return value') from s
    raise TypeError('a real error')

sys.exit(run_process(body, 'node', ['node']))
"""


@pytest.mark.parametrize('kind, code', [('stopped', 0), ('failed', 1)])
def test_run_process_exits_0_for_a_stop_and_1_for_an_error(kind, code):
    res = subprocess.run(
        [sys.executable, '-c', PROCESS, kind],
        cwd=REPO,
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == code, res.stderr[-2000:]
    assert ('a real error' in res.stderr) == (kind == 'failed'), res.stderr[-2000:]
