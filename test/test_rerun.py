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
Re-running one follower against a bag's inputs.

Exact on a lockstep bag, and a doctored input is found.
"""

import json
import os
import subprocess
import sys

from conftest import child_env, NOT_TIMED, REPO
import numpy as np
import pytest

REFERENCE = os.path.join(REPO, 'bags', 'reference')

pytestmark = pytest.mark.slow  # the whole reference bag re-run, and CLI subprocesses


@pytest.fixture(scope='module')
def reference_run():
    from multiagent_ptc.recorded_run import load_run

    return load_run(REFERENCE)


def test_rerun_of_a_lockstep_bag_agrees_to_1e9(reference_run):
    from multiagent_ptc.rerun import rerun, scenario_of_bag

    scen = scenario_of_bag(REFERENCE)
    for agent in (1, 2):
        rep = rerun(reference_run, scen, agent)
        assert rep.agrees, rep.summary()
        assert (
            rep.max_state_error <= 1e-9
            and rep.max_tau_error <= 1e-9
            and rep.max_theta_error <= 1e-9
        )
        assert rep.missing_inputs == 0


def copy_bag(src: str, dst: str, keep=None, change=None) -> int:
    """
    Copy a bag message by message.

    Only those with ``keep(topic, step)`` (default all), each passed through ``change(topic, step,
    msg)`` (True: it was changed); returns the changes made.
    """
    from mcap.reader import make_reader
    from multiagent_ptc.bag import BagWriter, read_bag
    from multiagent_ptc.bag.metadata import read_metadata
    from multiagent_ptc.core.stamps import step_of
    from multiagent_ptc.nodes.common import message_class, stamp_of_cdr
    from rclpy.serialization import deserialize_message, serialize_message

    custom = read_metadata(src)['custom_data']
    dt = json.loads(custom['multiagent_ptc.run'])['dt']
    w = BagWriter(dst, custom_data=custom)
    mcap = [os.path.join(src, f) for f in os.listdir(src) if f.endswith('.mcap')][0]
    with open(mcap, 'rb') as f:
        for att in make_reader(f).iter_attachments():
            w.add_attachment(att.name, att.media_type, att.data)
    changed = 0
    for t, type_name, log_time, data in read_bag(src):
        w.add_topic(t, type_name)
        step = step_of(stamp_of_cdr(data), dt)
        if keep is not None and not keep(t, step):
            continue
        if change is not None:
            msg = deserialize_message(data, message_class(type_name))
            if change(t, step, msg):
                data = serialize_message(msg)
                changed += 1
        w.write(t, data, log_time)
    w.close()
    return changed


def doctor(src: str, dst: str, topic: str, step: int, delta: float, keep=None) -> None:
    """Copy a bag, adding ``delta`` to position[0] of the ``topic`` message of ``step``."""

    def change(t, k, msg):
        if t == topic and k == step:
            msg.position[0] += delta
            return True
        return False

    assert copy_bag(src, dst, keep, change) == 1


def test_rerun_reports_the_step_of_a_doctored_neighbour_message(tmp_path):
    bad = str(tmp_path / 'doctored')
    doctor(REFERENCE, bad, '/follower_1/joint_states', 5000, 0.5)
    res = subprocess.run(
        [
            sys.executable,
            '-m',
            'multiagent_ptc.cli',
            'rerun',
            bad,
            '--agent',
            '2',
            '--json',
            str(tmp_path / 'report.json'),
        ],
        cwd=REPO,
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 1, res.stdout + res.stderr
    assert 'diverges at step 5000' in res.stdout
    report = json.loads((tmp_path / 'report.json').read_text())
    assert report['first']['step'] == 5000
    # the same follower against the untouched bag agrees (exit 0)
    ok = subprocess.run(
        [sys.executable, '-m', 'multiagent_ptc.cli', 'rerun', REFERENCE, '--agent', '3'],
        cwd=REPO,
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert ok.returncode == 0 and 'agrees within 1e-09' in ok.stdout


def test_rerun_rejects_a_bad_agent_with_one_line(tmp_path):
    res = subprocess.run(
        [sys.executable, '-m', 'multiagent_ptc.cli', 'rerun', REFERENCE, '--agent', '9'],
        cwd=REPO,
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and '--agent' in lines[0]


@pytest.mark.realtime
def test_rerun_of_a_realtime_bag_reports_the_difference(tmp_path):
    """A realtime run: the re-run uses the newest input of step <= k and reports how far it is."""
    from launching import Team
    from multiagent_ptc.recorded_run import load_run
    from multiagent_ptc.rerun import rerun
    import yaml

    data = yaml.safe_load(open(os.path.join(REPO, 'config', 'paper.yaml'), encoding='utf-8'))
    data['simulation'].update(
        horizon=1.0, dt=0.005, torque_limit=300.0
    )  # 200 Hz: slack for a loaded machine
    path = tmp_path / 'rt.yaml'
    path.write_text(yaml.safe_dump(data))
    # the leader's start barrier: every follower ready, then the start
    team = Team(str(path), str(tmp_path), mode='realtime', params=NOT_TIMED)
    team.start()
    codes = team.wait(timeout=120)
    assert all(c == 0 for c in codes.values()), team.failures(codes)
    run = load_run(team.bag)
    rep = rerun(run, team.sc, 2, tolerance=1e-3)
    assert np.isfinite(rep.max_state_error)
    assert rep.mode == 'realtime' and rep.steps == team.sc.steps == len(run.times) - 1
    verdict = 'agrees within 0.001' if rep.agrees else f'diverges at step {rep.first.step} '
    head = f'follower 2 re-run against {team.sc.steps} recorded steps (realtime): '
    assert rep.summary().startswith(head) and verdict in rep.summary(), rep.summary()


def cut_short(topic: str, step: int, ends: dict) -> bool:
    """
    Return a run stopped early.

    The messages of each node up to its own last step (``ends``: by node).
    """
    node = topic.split('/')[1] if topic.startswith('/follower_') else 'leader'
    return step <= ends[node]


ENDS = {'leader': 1700, 'follower_1': 1652, 'follower_2': 1650, 'follower_3': 1651}


def test_rerun_of_a_bag_that_ends_early_compares_up_to_its_end(tmp_path):
    """
    A bag of a run stopped at step ~1650 of 10000.

    Each follower agrees up to the last step the bag holds its state for (and the inputs it came
    from), and the summary says where the bag ends.
    """
    short = str(tmp_path / 'short')
    copy_bag(REFERENCE, short, lambda t, k: cut_short(t, k, ENDS))
    for agent in (1, 2, 3):
        res = subprocess.run(
            [
                sys.executable,
                '-m',
                'multiagent_ptc.cli',
                'rerun',
                short,
                '--agent',
                str(agent),
                '--json',
                str(tmp_path / f'r{agent}.json'),
            ],
            cwd=REPO,
            env=child_env(),
            capture_output=True,
            text=True,
            timeout=300,
        )
        end = ENDS[f'follower_{agent}']
        assert res.returncode == 0, res.stdout + res.stderr
        head = res.stdout.splitlines()[0]
        assert head.startswith(
            f'follower {agent} re-run against steps 0..{end} of 10000 (the bag ends at step {end})'
        ), head
        assert head.endswith(f'agrees within 1e-09 up to step {end}'), head
        assert json.loads((tmp_path / f'r{agent}.json').read_text())['end'] == end


def test_a_bag_that_ends_early_still_shows_a_divergence_before_its_end(tmp_path):
    bad = str(tmp_path / 'short_doctored')
    doctor(
        REFERENCE,
        bad,
        '/follower_1/joint_states',
        1000,
        0.5,
        keep=lambda t, k: cut_short(t, k, ENDS),
    )
    from multiagent_ptc.recorded_run import load_run
    from multiagent_ptc.rerun import rerun, scenario_of_bag

    rep = rerun(load_run(bad), scenario_of_bag(bad), 2)
    assert not rep.agrees and rep.first.step == 1000 and rep.end == 1650
    assert (
        'diverges at step 1000' in rep.summary() and 'the bag ends at step 1650' in rep.summary()
    )
    # an input that ends before the follower's own state bounds the comparison: follower 3 hears
    # follower 1 only, whose states end at 1600 here, so its state of 1601 is the last comparable
    ends = dict(ENDS, follower_1=1600)
    short = str(tmp_path / 'short_inputs')
    copy_bag(REFERENCE, short, lambda t, k: cut_short(t, k, ends))
    rep = rerun(load_run(short), scenario_of_bag(short), 3)
    assert rep.agrees and rep.end == 1601, rep.summary()
