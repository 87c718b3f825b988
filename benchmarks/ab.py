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
One ``multiagent-ptc`` command, this tree against an earlier commit, in turn in one run.

This VM's speed drifts ~1.5x between runs, so a change's effect on speed is a ratio measured in one
invocation: the command runs alternately in this working tree and in a detached worktree of
``--base`` (made for the run and removed after), ``--repeat`` times each after one untimed run per
tree (numba compiles and caches on first use), with the same interpreter and environment; each
tree's package is imported from the tree itself. Prints the wall and CPU time of every run, the
medians and this/base, and writes benchmarks/results/ab_<name>.json.

Usage: python benchmarks/ab.py --base REV [--repeat N] [--name NAME] -- COMMAND ARGS...
  e.g. python benchmarks/ab.py --base HEAD~2 --name sweep -- sweep config/paper.yaml --runs 1000 \
--horizon 3 --torque-limit 200
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

from _common import REPO, write_result
from multiagent_ptc.team.domain import fresh_domain, node_env


def _run(tree: str, command: list[str], out: str) -> tuple[float, float]:
    """Run ``multiagent-ptc COMMAND --out OUT`` from ``tree``; return (wall, CPU) seconds."""
    env = node_env(fresh_domain(), pythonpath=tree)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, '-m', 'multiagent_ptc.cli', *command, '--out', out],
        cwd=tree,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        sys.exit(
            f'ab: the command failed in {tree} (exit {proc.returncode}):\n{proc.stderr[-2000:]}'
        )
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--base', required=True, help='the commit to compare with (any git revision)')
    ap.add_argument('--repeat', type=int, default=3, help='timed runs per tree (default 3)')
    ap.add_argument('--name', default='command', help='result name: results/ab_<name>.json')
    ap.add_argument('command', nargs=argparse.REMAINDER, help='-- then the multiagent-ptc command')
    args = ap.parse_args()
    command = args.command[1:] if args.command[:1] == ['--'] else args.command
    if not command:
        ap.error('give the command after --, e.g. -- simulate config/paper.yaml')
    if args.repeat < 1:
        ap.error('--repeat must be >= 1')
    rev = subprocess.run(
        ['git', 'rev-parse', '--verify', '--quiet', args.base + '^{commit}'],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    if rev.returncode != 0:
        ap.error(f'--base {args.base!r} is not a commit of this repository')
    base_sha = rev.stdout.strip()
    head = subprocess.run(
        ['git', 'describe', '--always', '--dirty'], cwd=REPO, capture_output=True, text=True
    ).stdout.strip()
    work = tempfile.mkdtemp(prefix='ab_')
    base_tree = os.path.join(work, 'base')
    subprocess.run(
        ['git', 'worktree', 'add', '--detach', '-q', base_tree, base_sha], cwd=REPO, check=True
    )
    trees = {'this': REPO, 'base': base_tree}
    rows = []
    try:
        for label, tree in trees.items():  # untimed: numba compiles and caches on first use
            print(f'ab: warm-up run in {label} ...', flush=True)
            _run(tree, command, os.path.join(work, f'out_{label}'))
        for r in range(args.repeat):
            order = list(trees.items()) if r % 2 == 0 else list(trees.items())[::-1]
            for label, tree in order:
                wall, cpu = _run(tree, command, os.path.join(work, f'out_{label}'))
                rows.append({'tree': label, 'repeat': r, 'wall_s': wall, 'cpu_s': cpu})
                print(f'ab: run {r + 1}/{args.repeat} {label}: {wall:.2f} s wall, {cpu:.2f} s CPU')
    finally:
        subprocess.run(['git', 'worktree', 'remove', '--force', base_tree], cwd=REPO)
        shutil.rmtree(work, ignore_errors=True)
    med = {
        label: {
            key: statistics.median(x[key] for x in rows if x['tree'] == label)
            for key in ('wall_s', 'cpu_s')
        }
        for label in trees
    }
    ratio = {key: med['this'][key] / med['base'][key] for key in ('wall_s', 'cpu_s')}
    print(f'\nmultiagent-ptc {" ".join(command)}')
    print(f'{"tree":28s}  {"wall [s]":>9s}  {"CPU [s]":>9s}')
    for label, name in (('this', head), ('base', base_sha[:9])):
        m = med[label]
        print(f'{label + " (" + name + ")":28s}  {m["wall_s"]:9.2f}  {m["cpu_s"]:9.2f}')
    print(f'{"this / base":28s}  {ratio["wall_s"]:9.3f}  {ratio["cpu_s"]:9.3f}')
    path = write_result(
        f'ab_{args.name}',
        {
            'command': ['multiagent-ptc', *command],
            'this': head,
            'base': base_sha,
            'repeat': args.repeat,
            'runs': rows,
            'median': med,
            'this_over_base': ratio,
        },
    )
    print(f'wrote {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
