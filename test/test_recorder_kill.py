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
A SIGKILLed recorder loses a bounded part of the team's run, measured against the team's clock.

The paper team in lockstep, recorded, at full speed. A witness in the test process hears the
leader's /clock (the team's step). The recorder is killed mid-run; for the next 0.8 s (less than
the recorder's 1 s liveliness lease, during which the leader still waits for it) the witness notes
the newest step the team reached: at least the team's step at the kill. The recovered bag must hold
every state and reference up to that step minus ``RunAhead.recorder_lead`` (0.25 s here): the loss
against the team's clock is at most that, within the 0.5 s the recorder promises.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time

from conftest import child_env, PAPER, REPO
from launching import GraphProbe, Team
import numpy as np
import pytest
import yaml

pytestmark = pytest.mark.slow  # a whole recorded team


def test_a_killed_recorder_loses_at_most_the_recorder_lead_of_team_time(tmp_path):
    from multiagent_ptc.core.runahead import RunAhead
    from multiagent_ptc.core.stamps import step_of
    from multiagent_ptc.nodes.common import CLOCK_TOPIC, ns_of, qos_profile
    from multiagent_ptc.recorded_run import load_run
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    data = yaml.safe_load(open(PAPER, encoding='utf-8'))
    data['simulation']['horizon'] = 5.0
    path = tmp_path / 'paper5.yaml'
    path.write_text(yaml.safe_dump(data))
    team = Team(str(path), str(tmp_path), params={'window': 50})
    dt = team.sc.simulation.dt
    lead = RunAhead(50, team.sc.agents).recorder_lead(dt)
    assert lead * dt <= 0.5
    team.start()
    probe = GraphProbe(team.domain)
    seen = []  # (wall time, team step) of every /clock the witness gets
    probe.node.create_subscription(
        Clock,
        CLOCK_TOPIC,
        lambda m: seen.append((time.time(), step_of(ns_of(m.clock), dt))),
        qos_profile(RunAhead(50, team.sc.agents).topic_depth),
    )
    executor = SingleThreadedExecutor(context=probe.context)
    executor.add_node(probe.node)
    try:
        deadline = time.monotonic() + 120
        while not seen or seen[-1][1] < 1500:  # 1.5 s into the run: stepping at full speed
            assert time.monotonic() < deadline, team.logs()
            executor.spin_once(timeout_sec=0.05)
        killed_at = time.time()
        team.procs['recorder'].send_signal(signal.SIGKILL)
        while time.time() < killed_at + 0.8:
            executor.spin_once(timeout_sec=0.02)
        team_step = max(k for t, k in seen)  # >= the team's step at the kill
        codes = team.wait(timeout=120)
    finally:
        executor.shutdown()
        probe.close()
        team.stop()  # whatever still runs after a failure
    assert codes['recorder'] == -signal.SIGKILL
    assert all(codes[n] == 0 for n in codes if n != 'recorder'), team.logs(codes=codes)
    assert 'the recorder is gone' in team.log('leader')
    res = subprocess.run(
        [sys.executable, '-m', 'multiagent_ptc.cli', 'bag', 'recover', team.bag],
        cwd=REPO,
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    run = load_run(team.bag)
    series = [run.yd[:, 0]] + [run.q[:, i, 0] for i in range(team.sc.agents)]
    # every state and reference of the bag, from step 0 on without a gap, up to its end
    ends = []
    for s in series:
        gaps = np.flatnonzero(np.isnan(s))
        ends.append(int(gaps[0]) - 1 if gaps.size else len(s) - 1)
    bag_end = min(ends)
    lost = team_step - bag_end
    print(
        f'recorder killed at team step >= {team_step}; the bag holds every state up to step '
        f'{bag_end}: {lost} steps ({lost * dt:.3f} s) of team time lost, bound {lead} '
        f'({lead * dt:.3f} s)'
    )
    assert 0 < bag_end < team_step
    assert lost <= lead, (team_step, bag_end, lead)
