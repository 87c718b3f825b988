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

"""core.checkpoint: a restored follower computes bit for bit what the original would have."""

from __future__ import annotations

import json

from conftest import PAPER
import numpy as np
import pytest
import yaml


@pytest.fixture(scope='module', params=['switching', 'dynamic', 'dwell'])
def short(tmp_path_factory, request):
    """
    Run the paper scenario for 0.6 s with each trigger.

    With the paper's trigger, with the dynamic trigger (whose filter
    state the checkpoint must keep too) and with the dwell trigger (whose rule reads the restored
    last event step).
    """
    from multiagent_ptc.core import scenario
    from multiagent_ptc.core.simulator import simulate

    data = yaml.safe_load(open(PAPER, encoding='utf-8'))
    data['simulation']['horizon'] = 0.6
    data['trigger']['type'] = request.param
    path = tmp_path_factory.mktemp('ckpt') / 'short.yaml'
    path.write_text(yaml.safe_dump(data))
    sc = scenario.load(str(path))
    return str(path), sc, simulate(sc)


def _feed(batch, ref, k):
    """
    Feed agent 2 (index 1), which hears agent 1 (index 0) only.

    Its inputs of step k come from the reference run.
    """
    nbr = batch.neighbour_array({0: (ref.q[k, 0], ref.dq[k, 0])})
    return batch.step(k, nbr, np.array([ref.yd[k], ref.yd_rate[k]]))


def test_a_restored_batch_goes_on_bit_for_bit(short, tmp_path):
    from multiagent_ptc.core import checkpoint
    from multiagent_ptc.core.agent import AgentBatch

    path, sc, ref = short
    digest = checkpoint.file_digest(path)
    original = AgentBatch(sc, [1])
    c = 250  # past the first events: the trigger holds a non-trivial input
    for k in range(c):
        _feed(original, ref, k)
    assert original.trigger.last_event[0] > 0
    file = tmp_path / 'f2.ckpt'
    writer = checkpoint.CheckpointFile(str(file))
    writer.write(
        checkpoint.snapshot(AgentBatch(sc, [1]), 0, digest, 2)
    )  # an older one, in the other slot
    writer.write(checkpoint.snapshot(original, c, digest, 2, {'events': 7}))
    writer.close()
    snap = checkpoint.load(str(file), digest, 2)
    restored = AgentBatch(sc, [1])
    assert checkpoint.restore(restored, snap) == c and snap['extra'] == {'events': 7}
    for k in range(c, sc.steps):
        a, b = _feed(original, ref, k), _feed(restored, ref, k)
        assert (
            np.array_equal(a.tau, b.tau)
            and list(a.events) == list(b.events)
            and np.array_equal(a.theta, b.theta)
        )
        assert np.array_equal(original.x, restored.x)
    # and both equal the in-process simulation of the whole team
    np.testing.assert_array_equal(restored.q, ref.q[-1, 1])
    np.testing.assert_array_equal(restored.theta, ref.theta[-1, 1:2])


def test_a_fresh_batch_without_restore_differs(short):
    """The test above can fail: a batch not restored (initial state) goes elsewhere."""
    from multiagent_ptc.core.agent import AgentBatch

    _, sc, ref = short
    fresh = AgentBatch(sc, [1])
    for k in range(250, sc.steps):
        _feed(fresh, ref, k)
    assert not np.allclose(fresh.q, ref.q[-1, 1])


def _write_raw(path, snap, seq=1):
    import zlib

    from multiagent_ptc.core import checkpoint

    data = json.dumps(snap).encode()
    with open(path, 'wb') as f:
        f.write(checkpoint._HEAD.pack(checkpoint.MAGIC, len(data), seq, zlib.crc32(data)) + data)


@pytest.mark.parametrize(
    'edit, needle',
    [
        (lambda s: s.update(agent_id=3), 'belongs to follower_3'),
        (lambda s: s.update(scenario_sha256='0' * 64), 'another scenario'),
        (lambda s: s.update(format=99), 'not a checkpoint of format'),
    ],
)
def test_a_checkpoint_of_another_run_is_refused(short, tmp_path, edit, needle):
    from multiagent_ptc.core import checkpoint
    from multiagent_ptc.core.agent import AgentBatch
    from multiagent_ptc.core.errors import ConfigError

    path, sc, _ = short
    digest = checkpoint.file_digest(path)
    snap = checkpoint.snapshot(AgentBatch(sc, [1]), 0, digest, 2)
    edit(snap)
    file = tmp_path / 'c.ckpt'
    _write_raw(file, snap)
    with pytest.raises(ConfigError, match=needle) as info:
        checkpoint.load(str(file), digest, 2)
    assert 'checkpoint' in str(info.value) and '\n' not in str(info.value)


def test_a_broken_file_is_refused(short, tmp_path):
    from multiagent_ptc.core import checkpoint
    from multiagent_ptc.core.errors import ConfigError

    path, _, _ = short
    file = tmp_path / 'c.ckpt'
    file.write_text('{"format": 1, "x": [0.0,')  # not a checkpoint file
    with pytest.raises(ConfigError, match='no valid checkpoint'):
        checkpoint.load(str(file), checkpoint.file_digest(path), 2)


def test_a_write_cut_short_leaves_the_previous_checkpoint(short, tmp_path):
    from multiagent_ptc.core import checkpoint
    from multiagent_ptc.core.agent import AgentBatch

    path, sc, _ = short
    digest = checkpoint.file_digest(path)
    file = str(tmp_path / 'c.ckpt')
    w = checkpoint.CheckpointFile(file)
    batch = AgentBatch(sc, [1])
    for step in (10, 11, 12):
        w.write(checkpoint.snapshot(batch, step, digest, 2))
    w.close()
    assert checkpoint.load(file, digest, 2)['step'] == 12
    # the newest slot (sequence 3: offset SLOT) torn: its payload cut in the middle
    with open(file, 'r+b') as f:
        f.seek(checkpoint.SLOT + checkpoint._HEAD.size + 20)
        f.write(b'\0' * 40)
    assert checkpoint.load(file, digest, 2)['step'] == 11
    # a writer opened on it goes on after the newest valid sequence number and overwrites the torn
    # slot
    w = checkpoint.CheckpointFile(file)
    w.write(checkpoint.snapshot(batch, 13, digest, 2))
    w.close()
    assert checkpoint.load(file, digest, 2)['step'] == 13
