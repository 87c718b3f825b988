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
A follower's state on disk, so that a restarted process goes on where the crashed one stopped.

Pure (no rclpy). A checkpoint holds everything :meth:`AgentBatch.step` reads besides its inputs:
the arm state x = [q; q'], theta_hat, the trigger's held input, last event step and refusal count,
and the step index. The step is a pure function of (that state, the inputs, k) — the disturbance
and the leader are functions of t_k, the controller keeps nothing between steps — so a batch
restored from the checkpoint of step c and fed the same inputs computes bit for bit what the
original would have from step c on (test/test_checkpoint.py checks it).

The file has two slots of ``SLOT`` bytes; each write goes to the older slot, in one ``pwrite``: a
header (magic, length, sequence number, CRC-32) and the snapshot as JSON (Python writes floats with
``repr``, which reads back to the same double). A reader takes the valid slot with the highest
sequence number, so a write cut short leaves the previous checkpoint readable. A write costs a few
microseconds (writing a new file and renaming it over the old one cost ~0.5 ms here, too much for
every step of a 1 kHz loop). There is no fsync: the file must survive the process (SIGKILL, a
crash), not the machine (the page cache outlives a killed process); a power cut may lose the last
checkpoints.

It names its scenario (a SHA-256 of the scenario file's bytes) and follower, so a checkpoint of
another run is refused with a clear error rather than silently resumed.
"""

from __future__ import annotations

import collections
import hashlib
import json
import math
import os
import struct
import zlib

from .errors import ConfigError

FORMAT = 1
MAGIC = b'MPTC'
SLOT = 1 << 16  # bytes per slot (a snapshot of a 7-joint arm is ~1 kB)
_HEAD = struct.Struct('<4sIQI')  # magic, payload length, sequence number, CRC-32 of the payload


def file_digest(path: str) -> str:
    """SHA-256 of a file's bytes (the scenario's identity in a checkpoint)."""
    with open(path, 'rb') as f:
        return hashlib.sha256(f.read()).hexdigest()


def snapshot(
    batch, step: int, scenario_digest: str, agent_id: int, extra: dict | None = None
) -> dict:
    """
    Return the state of a batch of ONE follower at step ``step``, as plain data.

    The state before computing that step.

    ``extra``: the node's own bookkeeping (event counts, the team's start time, ...), stored as
    given.
    """
    if batch.size != 1:
        raise ValueError('a checkpoint holds one follower')
    trig = batch.trigger
    return {
        'format': FORMAT,
        'scenario_sha256': scenario_digest,
        'agent_id': int(agent_id),
        'step': int(step),
        'x': batch.x.tolist(),
        'theta': [float(t) for t in batch.theta],
        'held': [list(map(float, h)) for h in trig._held],
        'last_event': list(trig.last_event),
        'refused': list(trig.refused),
        'trigger_state': trig.state(),
        'extra': dict(extra or {}),
    }


class CheckpointFile:
    """The writer: two slots, each write to the older one (see the module docstring)."""

    def __init__(self, path: str):
        self.path = path
        self.seq = max((seq for seq, _ in _slots(path)), default=0)  # go on after a restored file
        self.fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)

    def write(self, snap: dict) -> None:
        data = json.dumps(snap, separators=(',', ':')).encode()
        if len(data) > SLOT - _HEAD.size:
            raise ValueError(f'checkpoint of {len(data)} bytes does not fit a slot of {SLOT}')
        self.seq += 1
        os.pwrite(
            self.fd,
            _HEAD.pack(MAGIC, len(data), self.seq, zlib.crc32(data)) + data,
            (self.seq % 2) * SLOT,
        )

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


def _slots(path: str) -> list[tuple[int, bytes]]:
    """
    Return (sequence number, payload) of every valid slot of a checkpoint file.

    None if the file does not exist.
    """
    try:
        with open(path, 'rb') as f:
            raw = f.read(2 * SLOT)
    except FileNotFoundError:
        return []
    out = []
    for off in (0, SLOT):
        head = raw[off:off + _HEAD.size]  # fmt: skip
        if len(head) < _HEAD.size:
            continue
        magic, length, seq, crc = _HEAD.unpack(head)
        data = raw[off + _HEAD.size:off + _HEAD.size + length]  # fmt: skip
        if magic == MAGIC and len(data) == length and zlib.crc32(data) == crc:
            out.append((seq, data))
    return out


def load(path: str, scenario_digest: str, agent_id: int) -> dict:
    """
    Read and check a checkpoint.

    A wrong or broken file is a ConfigError naming ``checkpoint``.
    """
    try:
        slots = _slots(path)
    except OSError as exc:
        raise ConfigError('checkpoint', f'cannot be read ({exc.strerror})', path) from None
    if not slots:
        raise ConfigError(
            'checkpoint', 'holds no valid checkpoint (not a checkpoint file, or broken)', path
        )
    try:
        snap = json.loads(max(slots)[1])
    except ValueError:
        raise ConfigError('checkpoint', 'is not a checkpoint file (broken JSON)', path) from None
    if not isinstance(snap, dict) or snap.get('format') != FORMAT:
        raise ConfigError('checkpoint', f'is not a checkpoint of format {FORMAT}', path)
    if snap.get('agent_id') != agent_id:
        raise ConfigError(
            'checkpoint',
            f'belongs to follower_{snap.get("agent_id")}, not follower_{agent_id}',
            path,
        )
    if snap.get('scenario_sha256') != scenario_digest:
        raise ConfigError(
            'checkpoint', 'was written for another scenario file (SHA-256 differs)', path
        )
    return snap


def restore(batch, snap: dict) -> int:
    """
    Put a checkpoint's state into a fresh batch of one follower.

    Returns the step to compute next.
    """
    x = [float(v) for v in snap['x']]
    if len(x) != batch.x.size or len(snap['held']) != 1 or len(snap['held'][0]) != batch.dof:
        raise ConfigError(
            'checkpoint', "does not fit this follower's arm (wrong number of joints)"
        )
    import numpy as np

    batch.x = np.array(x, dtype=float)
    batch.theta = snap['theta']
    trig = batch.trigger
    trig._held = [[float(v) for v in snap['held'][0]]]
    trig._held_array = None
    trig.last_event = [int(snap['last_event'][0])]
    trig.refused = [int(snap['refused'][0])]
    trig._limits = [trig.limits(trig._held[0]) if trig.last_event[0] >= 0 else None]
    try:  # a dynamic trigger's filter state (absent in a checkpoint of a static rule)
        trig.load_state(snap.get('trigger_state') or trig.state())
    except (KeyError, TypeError, ValueError):
        raise ConfigError(
            'checkpoint', "does not fit this follower's trigger (its state is missing or wrong)"
        ) from None
    step = int(snap['step'])
    batch.step_index = step
    if not all(map(math.isfinite, x)):
        raise ConfigError('checkpoint', 'holds a non-finite state')
    return step


class Checkpointer:
    """
    One follower's checkpoints.

    A snapshot every ``every`` steps, and a file that holds the newest snapshot at least ``lag``
    steps old (:attr:`~.runahead.RunAhead.checkpoint_lag` in lockstep: published is not delivered,
    so a restart recomputes and sends again whatever may have been lost; 0 in realtime, which does
    not recompute because the wall clock went on).

    ``directory``: where ``follower_<number>.ckpt`` lives; ``scenario_path``: the scenario file
    (its digest names the run); ``batch``: the follower's batch of one.
    """

    def __init__(
        self,
        directory: str,
        number: int,
        scenario_path: str,
        batch,
        every: int,
        lag: int,
        window: int,
    ):
        if not os.path.isdir(directory):
            raise ConfigError('checkpoint_dir', 'must be an existing directory', directory)
        self.check_every(every, window)
        self.path = os.path.join(directory, f'follower_{number}.ckpt')
        self.number, self.batch, self.every, self.lag = number, batch, every, lag
        self.digest = file_digest(scenario_path)
        self._snaps: collections.deque = collections.deque()
        self._file: CheckpointFile | None = None

    @staticmethod
    def check_every(every: int, window: int) -> None:
        """
        Check that ``checkpoint_every`` is in 1..window.

        Checked whether or not checkpoints are kept.
        """
        if not 1 <= every <= window:
            raise ConfigError(
                'checkpoint_every',
                f'must be in 1..window ({window}): a restarted follower '
                "recomputes from its in-neighbours' history, which covers a few windows",
                every,
            )

    def resume(self) -> dict | None:
        """
        Restore the file's snapshot into the batch.

        Returns it (``step``: the step to compute next, ``extra``: the node's bookkeeping), or None
        if there is no file yet.
        """
        if not os.path.exists(self.path):
            return None
        snap = load(self.path, self.digest, self.number)
        restore(self.batch, snap)
        return snap

    def due(self, step: int) -> bool:
        return step % self.every == 0

    def save(self, step: int, extra: dict) -> None:
        """
        Take a snapshot of step ``step`` (before computing it).

        Write the file when its snapshot changes.
        """
        snaps = self._snaps
        snaps.append(snapshot(self.batch, step, self.digest, self.number, extra))
        changed = len(snaps) == 1
        while len(snaps) > 1 and snaps[1]['step'] <= step - self.lag:
            snaps.popleft()
            changed = True
        if changed:
            if self._file is None:
                self._file = CheckpointFile(self.path)
            self._file.write(snaps[0])
