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
The committed reference bag.

Readable by rosbags, complete, and scored by `analyze` like a simulation.
"""

import os

from conftest import cli_process, REPO
import numpy as np
import pytest

BAG = os.path.join(REPO, 'bags', 'reference')


def test_reference_bag_is_complete_and_rosbags_reads_it():
    from pathlib import Path

    from rosbags.highlevel import AnyReader

    counts = {}
    with AnyReader([Path(BAG)]) as reader:
        for conn, _, raw in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == '/follower_2/tau' and counts[conn.topic] == 1:
                msg = reader.deserialize(raw, conn.msgtype)
                assert len(msg.effort) == 2 and np.all(np.isfinite(msg.effort))
    assert counts['/leader/reference'] == 10001 and counts['/clock'] == 10001
    for i in (1, 2, 3):
        assert counts[f'/follower_{i}/joint_states'] == 10001
        assert 0 < counts[f'/follower_{i}/tau'] < 5000


@pytest.mark.slow
def test_analyze_scores_the_reference_bag(tmp_path):
    from multiagent_ptc.recorded_run import load_run

    run = load_run(BAG)
    assert run.complete and run.constants['mode'] == 'lockstep'
    err = np.linalg.norm(run.q - run.yd[:, None, :], axis=-1)
    assert err[run.times >= 0.2].max() < 0.1
    res = cli_process('analyze', BAG, '--out', tmp_path, timeout=300)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / 'metrics.json').is_file() and (tmp_path / 'tracking_error.png').is_file()


def test_reference_bag_offers_the_qos_the_team_reads_with():
    """
    Replayed as it is, it matches the followers' readers.

    Every state and reference topic offered reliable and transient local (qos_profile), the QoS a
    replay restores (nodes/replay.py).
    """
    from multiagent_ptc.bag import bag_info
    from multiagent_ptc.nodes.replay import qos_from_profiles
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    topics = {t['name']: t for t in bag_info(BAG)['topics']}
    for name in ['/leader/reference'] + [f'/follower_{i}/joint_states' for i in (1, 2, 3)]:
        q = qos_from_profiles(topics[name]['offered_qos_profiles'])
        want = (ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL)
        assert (q.reliability, q.durability) == want, name
