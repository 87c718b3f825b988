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
Every duration parameter of the nodes is checked at start.

A negative, zero, NaN or infinite value fails at once with one line naming the parameter and exit
code 2 (real node processes).
"""

import subprocess
import sys

from conftest import child_env, PAPER, REPO
from multiagent_ptc.team.domain import fresh_domain
import pytest

pytestmark = pytest.mark.slow  # starts node processes

# (node module, parameter, bad value as given on the command line)
BAD = [
    ('follower', 'timeout', '-1.0'),
    ('follower', 'timeout', '.nan'),
    ('follower', 'startup_timeout', '-1'),
    ('follower', 'stale_after', '0.0'),
    ('follower', 'stamp_horizon', '.inf'),
    ('follower', 'diagnostics_period', '.nan'),
    ('follower', 'start_at', '-5.0'),
    ('leader', 'timeout', '.nan'),
    ('leader', 'startup_timeout', '0'),
    ('recorder', 'flush_period', '-1.0'),
    ('recorder', 'flush_period', '2.0'),  # lockstep: the leader would take it for gone
    ('recorder', 'timeout', '.inf'),
]


def test_a_bad_duration_parameter_fails_at_once_with_one_line_and_exit_2(tmp_path):
    procs = []
    for n, (module, name, value) in enumerate(BAD):  # all at once: each start-up is mostly imports
        extra = {
            'follower': ['-p', 'agent_id:=2'],
            'recorder': ['-p', f'bag:={tmp_path / f"bag{n}"}'],
        }.get(module, [])
        cmd = [
            sys.executable,
            '-m',
            f'multiagent_ptc.nodes.{module}',
            '--ros-args',
            '-p',
            f'scenario:={PAPER}',
            *extra,
            '-p',
            f'{name}:={value}',
        ]
        procs.append(
            subprocess.Popen(
                cmd,
                cwd=REPO,
                # a domain each: participants of one domain starting at the same moment race for
                # their participant ids and Fast DDS may print a shared-memory port error
                env=child_env(ROS_DOMAIN_ID=fresh_domain()),
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
        )
    for (module, name, value), proc in zip(BAD, procs):
        out, err = proc.communicate(timeout=120)
        lines = [ln for ln in (out + err).splitlines() if ln.strip()]
        assert proc.returncode == 2, (module, name, value, out + err)
        assert len(lines) == 1 and lines[0].startswith(f'{module}: error: {name}'), lines
        rule = 'in lockstep' if value == '2.0' else 'must be a finite number of seconds'
        assert rule in lines[0], lines
