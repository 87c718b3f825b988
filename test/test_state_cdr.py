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
A follower's state as CDR written in place (nodes/common.py StateCdr).

Its bytes must deserialise to exactly the JointState that the follower's message path
(Follower._joint_state) builds for the same step and values: every float64 bit for bit (negative
zero, infinities, NaN payloads), the stamp, the frame and the joint names, for 2- and 3-joint arms;
one template reused step after step carries nothing over; no byte of it is left uninitialised.
Read back (StateCdr.read, how a follower takes its inputs), any received message either reads as
exactly its stamp, position and velocity, or is not of the layout (None) and goes the message way.
"""

from __future__ import annotations

import math
import struct
import types

from hypothesis import given, settings
from hypothesis import strategies as st
from multiagent_ptc.core.stamps import stamp_ns
from multiagent_ptc.nodes.common import StateCdr
from multiagent_ptc.nodes.follower import Follower
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

# a name is UTF-8 text (it comes from a scenario file): no lone surrogate, no NUL
CHARS = st.characters(blacklist_categories=('Cs',), blacklist_characters='\x00')
DTS = (0.001, 0.0005, 0.01, 0.002)
# frames as a follower names them (follower_<i>, the same under a namespace) and the namespaced,
# long and non-ASCII ones a template must carry just as well
FRAMES = st.one_of(
    st.integers(1, 99).map(lambda i: f'follower_{i}'),
    st.from_regex(r'\A(/[a-z_][a-z0-9_]{0,12}){1,4}/follower_[1-9]\Z'),
    st.text(CHARS, max_size=300),
)
NAMES = st.text(CHARS, min_size=1, max_size=300)
VALUES = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(
    [-0.0, 0.0, math.inf, -math.inf, math.nan, 5e-324, -1.7976931348623157e308]
)


def old_message(frame: str, names: list[str], dt: float, k: int, q, v, effort) -> JointState:
    """Return the message Follower._joint_state builds (the path the state took before)."""
    me = types.SimpleNamespace(JointState=JointState, dt=dt, joint_names=names, number=0)
    msg = Follower._joint_state(me, k, q, v, effort)
    msg.header.frame_id = frame
    return msg


def bits(values) -> list[bytes]:
    return [struct.pack('<d', x) for x in values]


def assert_same(data: bytes, want: JointState) -> None:
    got = deserialize_message(data, JointState)
    assert (got.header.stamp.sec, got.header.stamp.nanosec) == (
        want.header.stamp.sec,
        want.header.stamp.nanosec,
    )
    assert got.header.frame_id == want.header.frame_id
    assert list(got.name) == list(want.name)
    for field in ('position', 'velocity', 'effort'):
        assert bits(getattr(got, field)) == bits(getattr(want, field)), field
    # the message path's own serialisation deserialises to the same message
    again = deserialize_message(serialize_message(want), JointState)
    for field in ('position', 'velocity', 'effort'):
        assert bits(getattr(again, field)) == bits(getattr(got, field)), field


@st.composite
def states(draw):
    n = draw(st.sampled_from([2, 3]))
    names = draw(st.lists(NAMES, min_size=n, max_size=n))
    steps = draw(
        st.lists(
            st.tuples(
                st.integers(0, 10**7),
                *[st.lists(VALUES, min_size=n, max_size=n) for _ in range(3)],
            ),
            min_size=1,
            max_size=4,
        )
    )
    return draw(FRAMES), names, draw(st.sampled_from(DTS)), steps


@settings(max_examples=300, deadline=None)
@given(states())
def test_cdr_state_is_the_message_state(case):
    frame, names, dt, steps = case
    zeros = np.zeros(len(names))
    cdr = StateCdr(old_message(frame, names, dt, 0, zeros, zeros, zeros))
    for k, q, v, effort in steps:  # one template, step after step
        q, v, effort = (np.array(x, dtype=float) for x in (q, v, effort))
        data = cdr.state(stamp_ns(k, dt), q, v, effort)
        assert_same(data, old_message(frame, names, dt, k, q, v, effort))


@pytest.mark.parametrize('n', [2, 3])
def test_template_bytes_are_all_written(n):
    """Two templates of one shape are byte for byte equal: no uninitialised padding goes out."""
    names = [f'joint_{i}' * (i + 1) for i in range(n)]
    zeros = np.zeros(n)
    made = [
        StateCdr(old_message('follower_2', names, 0.001, 0, zeros, zeros, zeros)).state(
            stamp_ns(7, 0.001), zeros + 1.5, zeros - 2.0, zeros
        )
        for _ in range(3)
    ]
    assert made[0] == made[1] == made[2]
    # exactly the CDR length: nothing past the last effort float64
    assert len(made[0]) <= len(serialize_message(deserialize_message(made[0], JointState)))
    assert made[0].endswith(struct.pack('<d', 0.0) * n)


def test_template_needs_one_value_per_joint():
    msg = old_message('follower_1', ['a', 'b'], 0.001, 0, [0.0], [0.0], [0.0])
    with pytest.raises(ValueError, match='one position, velocity and effort per joint'):
        StateCdr(msg)


def received(frame: str, names: list[str], k: int, q, v, effort) -> JointState:
    msg = JointState(name=names, position=q, velocity=v, effort=effort)
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns(k, 0.001), 1_000_000_000)
    return msg


@st.composite
def inputs(draw):
    """Draw a layout and a received message: of it, or off it in one field."""
    n = draw(st.sampled_from([2, 3]))
    names = draw(st.lists(NAMES, min_size=n, max_size=n))
    frame = draw(FRAMES)
    got = {
        'frame': frame,
        'names': names,
        'q': draw(st.lists(VALUES, min_size=n, max_size=n)),
        'v': draw(st.lists(VALUES, min_size=n, max_size=n)),
        'effort': draw(st.lists(VALUES, max_size=4)),  # any length: not read
    }
    off = draw(st.sampled_from([None, 'frame', 'names', 'q', 'v']))
    if off == 'frame':
        got['frame'] = draw(FRAMES)
    elif off == 'names':
        got['names'] = draw(st.lists(NAMES, max_size=4))
    elif off in ('q', 'v'):
        got[off] = draw(st.lists(VALUES, max_size=4))
    return frame, names, got, draw(st.integers(0, 10**7))


@settings(max_examples=300, deadline=None)
@given(inputs())
def test_read_is_the_message_or_none(case):
    frame, names, got, k = case
    zeros = np.zeros(len(names))
    layout = StateCdr(received(frame, names, 0, zeros, zeros, zeros))
    msg = received(got['frame'], got['names'], k, got['q'], got['v'], got['effort'])
    data = serialize_message(msg)  # rmw's bytes, uninitialised padding and all
    of_layout = (msg.header.frame_id, list(msg.name), len(msg.position), len(msg.velocity)) == (
        frame,
        names,
        len(names),
        len(names),
    )
    read = layout.read(data)
    if not of_layout:
        assert read is None
        return
    assert read is not None
    ns, q, v = read
    assert ns == stamp_ns(k, 0.001)
    assert bits(q) == bits(msg.position) and bits(v) == bits(msg.velocity)
    assert (layout.frame_id, layout.names) == (msg.header.frame_id, list(msg.name))


def test_read_refuses_short_and_big_endian_data():
    zeros = np.zeros(2)
    layout = StateCdr(received('leader', ['a', 'b'], 0, zeros, zeros, zeros))
    data = layout.state(5, zeros + 1, zeros + 2, zeros)
    assert layout.read(data) is not None
    assert layout.read(data[: layout.read_end - 1]) is None
    assert layout.read(b'\x00\x00' + data[2:]) is None
