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

"""The realtime timekeeping (core/timekeeping.py) against NumPy on the same samples."""

from hypothesis import given, settings
from hypothesis import strategies as st
from multiagent_ptc.core.timekeeping import (
    AGE_RANGE,
    from_diagnostics,
    LATENESS_BINS,
    LATENESS_RANGE,
    MISSED_BOUND,
    Timekeeping,
)
import numpy as np
import pytest

lateness = st.floats(0.0, 1.5 * LATENESS_RANGE, allow_nan=False)
ages = st.integers(0, 2 * AGE_RANGE)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(lateness, ages), min_size=1, max_size=300), st.integers(0, 50))
def test_percentiles_and_counts_are_numpys_to_a_bin(samples, skipped):
    tk = Timekeeping()
    for late, age in samples:
        tk.step(late, age)
    for i in range(skipped):
        tk.skip(first=i == 0)
    late = np.array([s[0] for s in samples])
    age = np.array([s[1] for s in samples])
    for q in (50, 99):
        want = np.percentile(late, q, method='inverted_cdf')
        got = tk.lateness_at(q)
        if want < LATENESS_RANGE:  # resolved: the bin's lower edge
            assert got == pytest.approx(np.floor(want * LATENESS_BINS) / LATENESS_BINS)
        else:  # beyond the range: the maximum, an upper bound
            assert got == late.max()
        want_age = int(np.percentile(age, q, method='inverted_cdf'))
        assert tk.age_at(q) == (want_age if want_age < AGE_RANGE else age.max())
    assert tk.lateness_at(100) == late.max() and tk.age_at(100) == age.max()
    assert tk.overruns == int((late > 1.0).sum())
    assert tk.skipped == skipped and tk.fell_behind == (1 if skipped else 0)
    assert tk.steps == len(samples) + skipped
    assert tk.missed_share == pytest.approx((tk.overruns + skipped) / tk.steps)


def test_a_run_keeps_time_up_to_the_bound_and_not_past_it():
    tk = Timekeeping()
    steps = 1000
    missed = int(MISSED_BOUND * steps)
    for k in range(steps - missed):
        tk.step(0.2, 0)
    for k in range(missed):
        tk.skip(first=k == 0)
    assert tk.failure() is None
    tk.step(1.5, 3)  # one overrun more: past the bound
    why = tk.failure()
    assert why.startswith('did not keep time: ') and 'missed_steps_bound' in why
    assert f'{missed + 1} of {steps + 1} steps missed' in why
    assert f'{missed} skipped in 1 runs, 1 overran' in why  # one run of skipped steps


def test_the_diagnostics_strings_give_the_summary_back():
    tk = Timekeeping()
    for k in range(500):
        tk.step((k % 7) / 3.0, k % 5)
    tk.skip(True)
    values = {key: str(value) for key, value in tk.summary().items()}  # as KeyValues carry them
    assert from_diagnostics({**values, 'step': '500'}) == tk.summary()
    del values['input_age_max']
    assert from_diagnostics(values) is None  # a lockstep follower's diagnostics


def test_an_empty_run_kept_time_and_a_bad_bound_is_refused():
    assert Timekeeping().failure() is None
    assert Timekeeping().summary()['lateness_p99'] == 0.0
    with pytest.raises(ValueError):
        Timekeeping(1.5)


@pytest.mark.realtime
@pytest.mark.slow
def test_a_realtime_team_that_cannot_keep_time_does_not_exit_0(tmp_path):
    """The paper team at 10 kHz in one host: far more than this machine can step in time."""
    import subprocess
    import sys

    from conftest import child_env, PAPER, REPO
    from multiagent_ptc.team import fresh_domain
    import yaml

    data = yaml.safe_load(open(PAPER, encoding='utf-8'))
    data['simulation'].update(dt=0.0001, horizon=0.3)
    path = tmp_path / 'fast.yaml'
    path.write_text(yaml.safe_dump(data))
    res = subprocess.run(
        [sys.executable, '-m', 'multiagent_ptc.team', str(path), '--mode', 'realtime']
        + ['--hosts', '1', '--no-record'],
        cwd=REPO,
        env=child_env(ROS_DOMAIN_ID=fresh_domain()),
        capture_output=True,
        text=True,
        timeout=300,
    )
    # 4: it ran to its end late; 1: its arms diverged while they coasted (the line says why)
    assert res.returncode in (1, 4), res.stdout[-2000:] + res.stderr[-2000:]
    out = res.stdout + res.stderr
    assert 'did not keep time: ' in out and 'steps missed' in out, out[-3000:]
    if res.returncode == 4:
        assert 'host_1 (exit code 4: did not keep time)' in out, out[-3000:]
