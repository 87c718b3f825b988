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
Bad input to the command line and the scenario loader.

One line on stderr naming the flag or field and the rule, exit 2, nothing computed and nothing
written; and the output folder written whole or not at all.
"""

import glob
import os
import shutil

from conftest import PAPER, REPO
import pytest
import yaml

REFERENCE = os.path.join(REPO, 'bags', 'reference')
SHORT = ['--set', 'simulation.horizon=0.05']


def run_cli(capsys, *argv):
    """(exit code, stderr lines) of ``multiagent-ptc ARGV`` run in this process."""
    from multiagent_ptc import cli

    code = cli.main([str(a) for a in argv])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    return code, err


def assert_one_line(code, err, *words):
    assert code == 2 and len(err) == 1, (code, err)
    for w in words:
        assert w in err[0], err


def no_computation(monkeypatch):
    """Make any simulation, bag scoring or re-run fail the test: the checks must come first."""

    def boom(*a, **k):
        raise AssertionError('computed before checking the flags')

    monkeypatch.setattr('multiagent_ptc.core.simulator.simulate', boom)
    monkeypatch.setattr('multiagent_ptc.sweep.sweep', boom)
    monkeypatch.setattr('multiagent_ptc.outage_study.study', boom)
    monkeypatch.setattr('multiagent_ptc.rerun.rerun', boom)


# -------------------------------------------------------------------- numeric flags, at parse time


@pytest.mark.parametrize(
    'argv, flag, rule',
    [
        (
            ['rerun', REFERENCE, '--agent', '1', '--tolerance', 'nan'],
            '--tolerance',
            'finite number >= 0',
        ),
        (
            ['rerun', REFERENCE, '--agent', '1', '--tolerance=-1e-9'],
            '--tolerance',
            'finite number >= 0',
        ),
        (
            ['rerun', REFERENCE, '--agent', '1', '--tolerance', '-1'],
            '--tolerance',
            'finite number >= 0',
        ),
        (
            ['rerun', REFERENCE, '--agent', '1', '--tolerance', 'inf'],
            '--tolerance',
            'finite number >= 0',
        ),
        (['rerun', REFERENCE, '--agent', '0'], '--agent', 'integer >= 1'),
        (['sweep', PAPER, '--jobs', '-5'], '--jobs', 'integer >= 1'),
        (['sweep', PAPER, '--jobs', '0'], '--jobs', 'integer >= 1'),
        (['sweep', PAPER, '--runs', '-1'], '--runs', 'integer >= 0'),
        (['sweep', PAPER, '--large', '2.5'], '--large', 'integer >= 0'),
        (['sweep', PAPER, '--seed', '-1'], '--seed', 'integer >= 0'),
        (['sweep', PAPER, '--horizon', 'nan'], '--horizon', 'finite number > 0'),
        (['sweep', PAPER, '--nu', '0'], '--nu', 'finite number > 0'),
        (['sweep', PAPER, '--q-range', 'inf'], '--q-range', 'finite number > 0'),
        (['sweep', PAPER, '--mismatch', '1'], '--mismatch', '[0, 1)'),
        (['sweep', PAPER, '--mismatch', 'nan'], '--mismatch', '[0, 1)'),
    ],
)
def test_numeric_flags_are_checked_when_parsed(capsys, monkeypatch, argv, flag, rule):
    no_computation(monkeypatch)
    assert_one_line(*run_cli(capsys, *argv), f'argument {flag}', rule)


def test_flag_checkers_take_good_values():
    from multiagent_ptc.cli.common import COUNT, NONNEG, POSITIVE, POSITIVE_INT

    assert (
        POSITIVE_INT('3') == 3
        and COUNT('0') == 0
        and NONNEG('0') == 0.0
        and NONNEG('1e-9') == 1e-9
    )
    assert POSITIVE('2.5') == 2.5


# ------------------------------------------------------------------ flags checked before computing


@pytest.mark.parametrize(
    'argv, words',
    [
        (['compare', PAPER, *SHORT, '--triggers', 'periodic:0'], ('--triggers', 'steps >= 1')),
        (
            ['compare', PAPER, *SHORT, '--triggers', 'switching,periodic:x'],
            ('--triggers', 'whole number'),
        ),
        (['outage-study', PAPER, '--figure', 'x:y:z'], ('--figure', 'START:LINKS:LENGTH')),
        (['outage-study', PAPER, '--figure', '3:all'], ('--figure', 'START:LINKS:LENGTH')),
        (
            ['outage-study', PAPER, '--figure', '3:all:0.7'],
            ('--figure', 'names no run of the study'),
        ),
    ],
)
def test_bad_flags_stop_the_command_before_it_computes(capsys, monkeypatch, tmp_path, argv, words):
    no_computation(monkeypatch)
    out = tmp_path / 'out'
    assert_one_line(*run_cli(capsys, *argv, '--out', out), *words)
    assert os.listdir(tmp_path) == []


@pytest.mark.slow
@pytest.mark.parametrize(
    'command',
    [
        ['simulate', PAPER, *SHORT],
        ['compare', PAPER, *SHORT, '--triggers', 'fixed'],
        ['sweep', PAPER, '--runs', '1', '--large', '0', '--horizon', '0.6'],
        ['outage-study', PAPER, '--lengths', '0.1'],
        ['analyze', REFERENCE],
    ],
)
def test_an_output_folder_that_cannot_be_written_is_refused_before_computing(
    capsys, monkeypatch, tmp_path, command
):
    no_computation(monkeypatch)
    monkeypatch.setattr('multiagent_ptc.cli.analyze._run', lambda *a: pytest.fail('analyze ran'))
    assert_one_line(
        *run_cli(capsys, *command, '--out', '/proc/x'), '--out', 'cannot write a folder there'
    )
    afile = tmp_path / 'afile'
    afile.write_text('mine')
    assert_one_line(
        *run_cli(capsys, *command, '--out', afile), '--out', 'names an existing file, not a folder'
    )
    assert afile.read_text() == 'mine' and os.listdir(tmp_path) == ['afile']


def test_rerun_json_that_cannot_be_written_is_refused_before_the_bag_is_read(
    capsys, monkeypatch, tmp_path
):
    monkeypatch.setattr(
        'multiagent_ptc.cli.rerun.load_recorded', lambda bag: pytest.fail('bag read')
    )
    assert_one_line(
        *run_cli(capsys, 'rerun', REFERENCE, '--agent', '1', '--json', '/proc/x/y.json'),
        '--json',
        'cannot write a file there',
    )
    assert_one_line(
        *run_cli(capsys, 'rerun', REFERENCE, '--agent', '1', '--json', tmp_path),
        '--json',
        'names a folder, not a file',
    )


@pytest.mark.slow
def test_rerun_with_a_scenario_that_does_not_match_the_bag(capsys, monkeypatch):
    monkeypatch.setattr('multiagent_ptc.rerun.rerun', lambda *a: pytest.fail('re-ran'))
    code, err = run_cli(
        capsys,
        'rerun',
        '--scenario',
        os.path.join(REPO, 'config', 'three_link_team.yaml'),
        REFERENCE,
        '--agent',
        '1',
    )
    assert_one_line(
        code,
        err,
        '--scenario',
        'does not match the bag',
        'joints 3 in the scenario, 2 in the bag',
        'agents 5 in the scenario, 3 in the bag',
    )


# --------------------------------------------------------------------------- memory


def test_a_run_that_cannot_fit_in_memory_is_refused_with_its_size(capsys, monkeypatch, tmp_path):
    no_computation(monkeypatch)
    for command in (
        ['simulate'],
        ['compare', '--triggers', 'fixed'],
        ['outage-study', '--lengths', '0.1'],
    ):
        code, err = run_cli(
            capsys,
            command[0],
            PAPER,
            *command[1:],
            '--set',
            'simulation.horizon=1.0e+7',
            '--out',
            tmp_path / 'out',
        )
        assert_one_line(
            code, err, 'simulation.horizon', 'needs about', 'TiB of memory', 'available'
        )
    code, err = run_cli(
        capsys, 'sweep', PAPER, '--runs', '2', '--large', '0', '--horizon', '1e7', '--jobs', '2'
    )
    assert_one_line(code, err, 'simulation.horizon', 'needs about', '(2 runs at once)')
    assert os.listdir(tmp_path) == []


@pytest.mark.slow
def test_memory_estimate_grows_with_the_run_a_little_faster_than_its_peak():
    """
    What a run holds beyond the fixed cost of its batch, per step.

    Against the estimate's growth.
    """
    import tracemalloc

    from multiagent_ptc.core import scenario
    from multiagent_ptc.core.simulator import memory_estimate, simulate

    def peak(sc):
        tracemalloc.start()
        simulate(sc)
        got = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        return got

    for path, changes in (
        (PAPER, {}),
        (PAPER, {'simulation.torque_limit': 100.0}),
        (os.path.join(REPO, 'config', 'three_link_team.yaml'), {}),
        (os.path.join(REPO, 'config', 'paper_outage.yaml'), {}),
    ):
        sc = scenario.load(path).with_changes(changes)
        short, long = (sc.with_changes({'simulation.horizon': h}) for h in (4.0, 8.0))
        simulate(short)  # imports and caches first
        grown, estimated = peak(long) - peak(short), memory_estimate(long) - memory_estimate(short)
        assert grown <= estimated <= 1.3 * grown, (path, changes, grown, estimated)


# --------------------------------------------------------------------- bags a recorder left behind


@pytest.fixture(scope='module')
def broken_bags(tmp_path_factory):
    root = tmp_path_factory.mktemp('bags')
    killed = root / 'killed'
    shutil.copytree(REFERENCE, killed)
    with open(killed / 'reference_0.mcap', 'r+b') as f:
        f.truncate(1500000)
    bare = root / 'killed_without_metadata'
    shutil.copytree(killed, bare)
    os.remove(bare / 'metadata.yaml')
    empty = root / 'empty'
    empty.mkdir()
    (empty / 'run_0.mcap').write_bytes(b'')
    foreign = root / 'foreign'
    foreign.mkdir()
    (foreign / 'run_0.mcap').write_bytes(b'not an mcap file\n')
    return {'killed': killed, 'bare': bare, 'empty': empty, 'foreign': foreign}


@pytest.mark.parametrize(
    'bag, words',
    [
        ('killed', ('is incomplete', "run 'multiagent-ptc bag recover")),
        ('bare', ('is incomplete', "run 'multiagent-ptc bag recover")),
        ('empty', ('is empty (0 bytes), not an MCAP file',)),
        ('foreign', ('is not an MCAP file',)),
    ],
)
def test_analyze_and_rerun_of_a_broken_bag_say_what_is_wrong(
    capsys, tmp_path, broken_bags, bag, words
):
    path = broken_bags[bag]
    assert_one_line(*run_cli(capsys, 'analyze', path, '--out', tmp_path / 'out'), 'bag:', *words)
    assert_one_line(
        *run_cli(capsys, 'rerun', path, '--agent', '1', '--json', tmp_path / 'r.json'),
        'bag:',
        *words,
    )
    assert os.listdir(tmp_path) == []


# --------------------------------------------------------------------------- the scenario loader


def test_yaml_12_floats_are_numbers_and_integers_stay_integers():
    from multiagent_ptc.core.scenario import parse_yaml, PyLoader

    for loader in (None, PyLoader):
        data = parse_yaml(
            '[1e-3, 1E+7, -2e5, +3e2, 1.0e5, .5e1, 1.5, 7, -3, 1e, e5, 1.2.3, 0x1F]', loader
        )
        assert data == [1e-3, 1e7, -2e5, 300.0, 1e5, 5.0, 1.5, 7, -3, '1e', 'e5', '1.2.3', 31]
        assert [type(x) for x in data[:7]] == [float] * 7 and type(data[7]) is int


def test_a_scenario_file_with_dt_1e_3_loads(tmp_path, capsys):
    from multiagent_ptc.core import scenario

    text = open(PAPER, encoding='utf-8').read()
    data = yaml.safe_load(text)
    assert data['simulation']['dt'] == 0.001
    path = tmp_path / 's.yaml'
    path.write_text(
        text.replace('dt: 0.001', 'dt: 1e-3').replace('horizon: 10.0', 'horizon: 1E+1')
    )
    assert '1e-3' in path.read_text()
    sc = scenario.load(str(path))
    assert sc.simulation.dt == 1e-3 and sc.simulation.horizon == 10.0
    code, err = run_cli(capsys, 'validate', PAPER, '--set', 'simulation.dt=2e-3')
    assert code == 0 and err == []


@pytest.mark.parametrize(
    'text, where',
    [
        (
            'simulation:\n  dt: 0.001\n  horizon: 1.0\n  dt: 0.002\n',
            'simulation.dt: duplicate key (lines 2 and 4',
        ),
        ('graph: {}\ngraph: {}\n', 'graph: duplicate key (lines 1 and 2'),
        ('outages:\n  - {start: 1, end: 2, start: 3}\n', 'outages[0].start: duplicate key'),
    ],
)
def test_a_duplicate_key_is_refused_with_its_path(tmp_path, capsys, text, where):
    path = tmp_path / 'dup.yaml'
    path.write_text(text)
    assert_one_line(*run_cli(capsys, 'validate', path), where, str(path))


def test_duplicate_check_survives_aliases_and_merge_keys():
    from multiagent_ptc.core.scenario import parse_yaml

    assert (
        parse_yaml('a: &x [*x]\nb: *x\n')['b'][0][0] is not None
    )  # a list that holds itself: walked once
    assert parse_yaml('base: &b {x: 1, y: 2}\nc:\n  <<: *b\n  y: 3\n') == {
        'base': {'x': 1, 'y': 2},
        'c': {'x': 1, 'y': 3},
    }
    with pytest.raises(Exception, match='duplicate key'):
        parse_yaml('a: {k: 1}\nb:\n  c: {d: 1, d: 2}\n')


def test_duplicate_key_in_a_set_value_is_one_line(capsys):
    code, err = run_cli(
        capsys, 'validate', PAPER, '--set', 'outages=[{start: 1, start: 2, end: 3, links: all}]'
    )
    assert_one_line(code, err, '--set outages', 'duplicate key')


def test_the_c_and_the_python_loader_read_every_config_alike():
    from multiagent_ptc.core import scenario

    assert (
        yaml.__with_libyaml__ and scenario.Loader is not scenario.PyLoader
    )  # the C parser is the default here
    files = sorted(glob.glob(os.path.join(REPO, 'config', '*.yaml')))
    assert len(files) >= 3
    for path in files:
        text = open(path, encoding='utf-8').read()
        c, py = (
            scenario.parse_yaml(text, scenario.Loader),
            scenario.parse_yaml(text, scenario.PyLoader),
        )
        assert c == py == yaml.safe_load(text), path
    text = "a: [1e-3, 2E+4, 1.5, 7, yes, null, '1e3']\nb: {c: .inf}\n"
    assert scenario.parse_yaml(text, scenario.Loader) == scenario.parse_yaml(
        text, scenario.PyLoader
    )


def test_the_pinning_length_message_shows_the_value(capsys, tmp_path):
    path = tmp_path / 'pin.yaml'
    path.write_text(
        open(PAPER, encoding='utf-8').read().replace('pinning: [1, 0, 0]', 'pinning: [1, 0]')
    )
    assert 'pinning: [1, 0]' in path.read_text()
    assert_one_line(
        *run_cli(capsys, 'validate', path),
        'graph.pinning: must be a list of 3 weights',
        '(got [1.0, 0.0])',
    )


# --------------------------------------------------------------------------- the output folder


@pytest.mark.slow
def test_out_replaces_the_files_of_an_earlier_larger_run_and_keeps_the_rest(capsys, tmp_path):
    out = tmp_path / 'run'
    out.mkdir()
    for name in (
        'trajectory_agent7.png',
        'tau_agent12.png',
        'metrics.json',
        'notes.txt',
        'trajectory_agent7.txt',
    ):
        (out / name).write_text('old')
    code, err = run_cli(capsys, 'simulate', PAPER, *SHORT, '--out', out)
    assert code == 0, err
    names = set(os.listdir(out))
    assert 'trajectory_agent7.png' not in names and 'tau_agent12.png' not in names
    assert {
        'notes.txt',
        'trajectory_agent7.txt',
        'trajectory_agent3.png',
        'tau_agent1.png',
    } <= names
    assert (out / 'metrics.json').read_text() != 'old' and (out / 'notes.txt').read_text() == 'old'
    assert not [n for n in names if n.startswith('.')]


@pytest.mark.slow
@pytest.mark.parametrize('existing', [False, True])
def test_ctrl_c_while_writing_leaves_no_partial_folder(capsys, monkeypatch, tmp_path, existing):
    from multiagent_ptc import plots

    real = plots.run_figures

    def interrupted(out_dir, *a, **k):
        real(out_dir, *a, **k)
        raise KeyboardInterrupt

    monkeypatch.setattr(plots, 'run_figures', interrupted)
    out = tmp_path / 'a' / 'b' / 'run'
    if existing:
        out.mkdir(parents=True)
        (out / 'metrics.json').write_text('old')
    code, err = run_cli(capsys, 'simulate', PAPER, *SHORT, '--out', out)
    assert code == 130 and err[-1] == 'interrupted'
    if existing:
        assert os.listdir(out) == ['metrics.json'] and (out / 'metrics.json').read_text() == 'old'
        assert sorted(os.listdir(out.parent)) == ['run']
    else:
        assert os.listdir(tmp_path) == []  # not even the folders made for it


def test_a_diverging_run_writes_no_output(capsys, tmp_path):
    out = tmp_path / 'run'
    code, err = run_cli(
        capsys,
        'simulate',
        PAPER,
        '--set',
        'simulation.dt=0.5',
        '--set',
        'simulation.horizon=50',
        '--out',
        out,
    )
    assert code == 3 and len(err) == 1 and 'diverged' in err[0]
    assert os.listdir(tmp_path) == []


def test_out_folder_commit_in_a_new_folder(tmp_path):
    from multiagent_ptc.cli.common import OutFolder

    with OutFolder(str(tmp_path / 'new')) as out:
        with open(out.file('x.json'), 'w') as f:
            f.write('{}')
        assert os.path.dirname(out.path) == str(tmp_path)
    assert os.listdir(tmp_path) == ['new'] and os.listdir(tmp_path / 'new') == ['x.json']
