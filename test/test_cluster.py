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
Sweeps on a Dask cluster: a real scheduler and two worker processes on this machine.

The runs are those of the local sweep with the same seed, bit for bit, also when a worker is
killed mid-sweep (its tasks run again on the other); a scheduler nobody runs is one line, exit 2.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys

from conftest import child_env, cli_process, PAPER, REPO
from launching import wait_until
import pytest

pytest.importorskip('distributed', reason='the cluster extra (pip install distributed)')
pytestmark = pytest.mark.slow  # a scheduler and workers, each a Python process

# a sweep of many small tasks (run by run), long enough that a worker dies with tasks to do
SWEEP = ['--runs', '16', '--large', '0', '--horizon', '3', '--torque-limit', '200', '--seed', '5']


def _dask(*args, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, '-m', 'dask', *args],
        cwd=REPO,
        env=child_env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.communicate()


@contextlib.contextmanager
def cluster(tmp_path, workers: int = 2):
    """Yield (scheduler address, worker processes) of a local cluster, stopped afterwards."""
    info = tmp_path / 'scheduler.json'
    procs = [
        _dask(
            'scheduler', '--host', '127.0.0.1', '--port', '0', '--no-dashboard',
            '--scheduler-file', str(info),
        )
    ]
    try:

        def written():  # where the scheduler listens, once its file is whole
            try:
                return json.loads(info.read_text())['address']
            except (OSError, ValueError, KeyError):
                return None

        address = wait_until(
            written,
            60,
            lambda: None if procs[0].poll() is None else procs[0].communicate()[1][-2000:],
        )
        for _ in range(workers):
            procs.append(
                _dask(
                    'worker', '--scheduler-file', str(info), '--host', '127.0.0.1',
                    '--nthreads', '1', '--no-nanny', '--no-dashboard',
                )
            )
        from distributed import Client

        with Client(address, timeout='30s') as client:
            client.wait_for_workers(workers, timeout=60)
        yield address, procs[1:]
    finally:
        for proc in procs:
            _stop(proc)


def _runs(out) -> list:
    with open(os.path.join(out, 'sweep.json'), encoding='utf-8') as f:
        return json.load(f)['runs']


def test_a_sweep_on_the_cluster_equals_the_local_one_though_a_worker_is_killed(tmp_path):
    local = tmp_path / 'local'
    res = cli_process('sweep', PAPER, *SWEEP, '--batch', '1', '--jobs', '2', '--out', local)
    assert res.returncode == 0, res.stderr
    remote = tmp_path / 'remote'
    with cluster(tmp_path) as (address, workers):
        proc = subprocess.Popen(
            [
                sys.executable, '-m', 'multiagent_ptc.cli', 'sweep', PAPER, *SWEEP,
                '--batch', '1', '--scheduler', address, '--out', str(remote),
            ],
            cwd=REPO,
            env=child_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            # the first progress line: some runs are done, the rest still to do
            line = proc.stderr.readline()
            assert 'sweep:' in line and '100.0%' not in line, line + proc.stderr.read()
            workers[0].send_signal(signal.SIGKILL)
            out, err = proc.communicate(timeout=300)
        finally:
            _stop(proc)
        assert workers[0].wait() == -signal.SIGKILL
    assert proc.returncode == 0, err
    assert '100.0%' in err  # the progress counted every run, wherever it ran
    assert _runs(remote) == _runs(local)  # every run's record, in the same order
    assert len(_runs(local)) == 16


def test_the_outage_study_on_the_cluster_equals_the_local_one(tmp_path):
    study = ['outage-study', PAPER, '--set', 'simulation.horizon=2.0', '--start', '0.5']
    study += ['--lengths', '0.1,0.3', '--links', 'all,1-2+1-3', '--out']
    local = tmp_path / 'local'
    res = cli_process(*study, local, '--jobs', '1')
    assert res.returncode == 0, res.stderr
    remote = tmp_path / 'remote'
    with cluster(tmp_path) as (address, _):
        res = cli_process(*study, remote, '--scheduler', address)
    assert res.returncode == 0, res.stderr

    def rows(out):
        with open(os.path.join(out, 'outage_study.json'), encoding='utf-8') as f:
            return json.load(f)['runs']

    assert rows(remote) == rows(local) and len(rows(local)) == 4


def test_a_scheduler_nobody_runs_is_one_line_and_exit_2(tmp_path):
    out = tmp_path / 'out'
    res = cli_process('sweep', PAPER, *SWEEP, '--scheduler', 'tcp://127.0.0.1:9', '--out', out)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2, res.stdout + res.stderr
    assert len(lines) == 1 and '--scheduler' in lines[0] and 'Traceback' not in res.stderr
    assert not out.exists()  # nothing written
    res = cli_process('outage-study', PAPER, '--scheduler', 'tcp://127.0.0.1:9', '--out', out)
    assert res.returncode == 2 and '--scheduler' in res.stderr and not out.exists()
