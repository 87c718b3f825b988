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
core.inputs: the checks a follower applies to every neighbour and leader message.

No ROS here.
"""

import math

from multiagent_ptc.core.inputs import Accepted, CONTENT_REASONS, InputCheck, REASONS, Rejected
import numpy as np
import pytest

NAMES = ('joint1', 'joint2')
DT = 0.001
MS = 1_000_000  # ns in one step of DT


def lock(window=50, agents=3, sender='follower_1'):
    return InputCheck(NAMES, DT, window, sender, agents=agents)


def good(check, k, now, frame='follower_1', q=(0.1, -0.2), v=(0.3, 0.4), names=NAMES):
    return check.check(k * MS, frame, names, q, v, now)


def test_a_good_message_is_accepted_with_its_step_and_values():
    r = good(lock(), 7, 5)
    assert isinstance(r, Accepted) and r.ok
    assert r.k == 7
    np.testing.assert_array_equal(r.q, [0.1, -0.2])
    np.testing.assert_array_equal(r.v, [0.3, 0.4])
    assert r.q.dtype == float


def test_the_values_are_taken_as_given_bit_for_bit():
    import array

    q = array.array('d', [0.1 + 1e-17, math.pi])  # what rclpy hands over for float64[]
    r = lock().check(3 * MS, 'follower_1', list(NAMES), q, array.array('d', [1e-300, -0.0]), 3)
    assert r.ok and r.q.tolist() == list(q) and r.v.tolist() == [1e-300, -0.0]


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize('field', ['q', 'v'])
def test_non_finite_position_or_velocity_is_rejected(bad, field):
    vals = {'q': [0.0, 0.0], 'v': [0.0, 0.0]}
    vals[field][1] = bad
    r = good(lock(), 4, 4, q=vals['q'], v=vals['v'])
    assert isinstance(r, Rejected) and not r.ok
    assert r.reason == 'non_finite'
    assert ('position[1]' if field == 'q' else 'velocity[1]') in r.detail
    assert r.step == 4  # stamp and sender fine: it names the step it was meant for


@pytest.mark.parametrize(
    'names,q,v',
    [
        (NAMES, (0.0,), (0.0, 0.0)),
        (NAMES, (0.0, 0.0), (0.0, 0.0, 0.0)),
        (NAMES + ('joint3',), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
        ((), (0.0, 0.0), (0.0, 0.0)),
        (NAMES, (), ()),
    ],
)
def test_wrong_number_of_joints_is_rejected(names, q, v):
    r = good(lock(), 4, 4, names=names, q=q, v=v)
    assert r.reason == 'joint_count' and r.step == 4


@pytest.mark.parametrize('names', [('joint2', 'joint1'), ('joint1', 'elbow'), ('', '')])
def test_wrong_joint_names_are_rejected(names):
    r = good(lock(), 4, 4, names=names)
    assert r.reason == 'joint_names' and r.step == 4


def test_a_message_from_another_node_is_rejected_as_sender():
    for frame in ('follower_2', 'leader', '', 'follower_10'):
        r = good(lock(), 4, 4, frame=frame)
        assert r.reason == 'sender' and r.step is None, frame
    assert good(InputCheck(NAMES, DT, 50, 'leader'), 4, 4, frame='leader').ok


def test_lockstep_stamps_of_consumed_steps_are_stale():
    c = lock()
    assert good(c, 10, 10).ok  # the step being waited for
    for k in (9, 0):
        r = good(c, k, 10)
        assert r.reason == 'stale_stamp' and r.step is None and 'already consumed' in r.detail


@pytest.mark.parametrize('ns', [10 * MS + MS // 2, 10 * MS + 2000, -MS, -1])
def test_stamps_off_the_step_grid_or_negative_are_stale(ns):
    r = lock().check(ns, 'follower_1', NAMES, (0.0, 0.0), (0.0, 0.0), 0)
    assert r.reason == 'stale_stamp'


def test_stamps_within_a_microsecond_of_the_grid_are_on_it():
    c = lock()
    assert c.check(10 * MS + 999, 'follower_1', NAMES, (0.0, 0.0), (0.0, 0.0), 10).k == 10
    assert c.check(10 * MS - 999, 'follower_1', NAMES, (0.0, 0.0), (0.0, 0.0), 10).k == 10
    # the nodes' own stamps, for a dt that is not a round number of ns steps
    from multiagent_ptc.core.stamps import stamp_ns

    c3 = InputCheck(NAMES, 1 / 3000, 50, 'leader')
    for k in (0, 1, 2, 2999, 30001):
        assert c3.check(stamp_ns(k, 1 / 3000), 'leader', NAMES, (0.0, 0.0), (0.0, 0.0), k).k == k


def test_lockstep_future_bound_is_4_windows_plus_the_team_size():
    c = lock(window=50, agents=3)
    assert good(c, 100 + 203, 100).ok
    r = good(c, 100 + 204, 100)
    assert r.reason == 'future_stamp' and r.step is None
    assert good(c, 10**9, 0).reason == 'future_stamp'


def test_realtime_stamps_may_be_horizon_seconds_behind_or_ahead():
    c = InputCheck(NAMES, DT, 50, 'follower_1', mode='realtime', horizon=2.0)
    now = 5000
    assert good(
        c, now - 1, now
    ).ok  # late inputs are normal in realtime: the newest of step <= k is used
    assert good(c, now - 2000, now).ok and good(c, now + 2000, now).ok
    assert good(c, now - 2001, now).reason == 'stale_stamp'
    assert good(c, now + 2001, now).reason == 'future_stamp'


def test_checks_run_in_a_fixed_order_and_content_rejections_name_their_step_only_if_well_stamped():
    c = lock()
    # the sender first, then the shape, then the names, then the values, then the stamp
    assert c.check(0, 'x', ('a',), (math.nan,), (), 5).reason == 'sender'
    assert c.check(0, 'follower_1', ('a',), (math.nan,), (), 5).reason == 'joint_count'
    assert (
        c.check(0, 'follower_1', ('a', 'b'), (math.nan, 0.0), (0.0, 0.0), 5).reason
        == 'joint_names'
    )
    r = c.check(0, 'follower_1', NAMES, (math.nan, 0.0), (0.0, 0.0), 5)
    assert r.reason == 'non_finite' and r.step is None  # step 0 is consumed: nothing to hold
    r = c.check(10**12, 'follower_1', NAMES, (math.nan, 0.0), (0.0, 0.0), 5)
    assert r.reason == 'non_finite' and r.step is None  # far future: nothing to hold
    assert c.check(6 * MS, 'follower_1', NAMES, (math.nan, 0.0), (0.0, 0.0), 5).step == 6


def test_the_reasons_are_a_fixed_set():
    assert REASONS == (
        'non_finite',
        'out_of_range',
        'joint_count',
        'joint_names',
        'stale_stamp',
        'future_stamp',
        'sender',
    )
    assert set(CONTENT_REASONS) < set(REASONS)


def test_bad_construction_is_refused():
    with pytest.raises(ValueError):
        InputCheck(NAMES, DT, 50, 'leader', mode='fast')
    with pytest.raises(ValueError):
        InputCheck(NAMES, 0.0, 50, 'leader')
    with pytest.raises(ValueError):
        InputCheck(NAMES, DT, 0, 'leader')


def test_the_module_does_not_import_rclpy():
    import subprocess
    import sys

    code = "import sys, multiagent_ptc.core.inputs; sys.exit(1 if 'rclpy' in sys.modules else 0)"
    from conftest import child_env, REPO

    assert (
        subprocess.run(
            [sys.executable, '-c', code], cwd=REPO, env=child_env(), timeout=60
        ).returncode
        == 0
    )


def test_finite_values_beyond_the_limit_are_out_of_range_and_name_the_step():
    chk = InputCheck(['j1', 'j2'], dt=0.001, window=10, sender='follower_1', limit=1000.0)
    r = chk.check(5_000_000, 'follower_1', ['j1', 'j2'], [0.0, 1e200], [0.0, 0.0], now=5)
    assert (
        isinstance(r, Rejected)
        and r.reason == 'out_of_range'
        and r.step == 5
        and 'position[1]' in r.detail
    )
    r = chk.check(5_000_000, 'follower_1', ['j1', 'j2'], [0.0, 0.0], [-2e3, 0.0], now=5)
    assert r.reason == 'out_of_range' and 'velocity[0]' in r.detail
    assert isinstance(
        chk.check(5_000_000, 'follower_1', ['j1', 'j2'], [1000.0, 0.0], [0.0, 0.0], now=5),
        Accepted,
    )


def test_newest_step_is_the_newest_at_or_before_k():
    from multiagent_ptc.core.inbox import newest_step

    assert newest_step([3, 7, 5, 9], 8) == 7
    assert newest_step({4: 'a', 2: 'b'}, 4) == 4
    assert newest_step([5, 6], 4) is None and newest_step([], 0) is None
