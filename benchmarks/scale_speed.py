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
Distributed lockstep at scale.

10 and 30 followers on a chain, a star and a random directed graph with a spanning tree, one
process per follower (``--hosts 0``) or the followers in H follower_host processes (``--hosts H``,
several followers per process), plus the leader and the recorder.

For each team it reports the stepping speed (simulated seconds per wall second, from the bag's
receive times, as ``multiagent-ptc analyze`` prints it), the start-up time (from launching the
processes to the leader's first reference sample in the bag: imports, discovery, matching), the
peak resident memory per follower (or host) process and of the whole team, and the CPU time per
follower step (median over the follower processes, a host's divided by its followers; start-up
excluded; sampled from /proc every 0.25 s).
Target: 30 followers at >= 0.5x real time; per-follower cost independent of team size.

Usage: python benchmarks/scale_speed.py [--sizes 10,30] [--horizon 2]
                                         [--graphs chain,star,random] [--hosts 0,2]
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

from _common import scale_scenario, team_env, write_result  # noqa: E402
from multiagent_ptc.core.metrics import format_table  # noqa: E402
from multiagent_ptc.team import fresh_domain  # noqa: E402
import numpy as np  # noqa: E402

TICK = os.sysconf('SC_CLK_TCK')


class Sampler(threading.Thread):
    """Peak RSS and last CPU time of every node process of one run (from /proc)."""

    def __init__(self, marker: str):
        super().__init__(daemon=True)
        self.marker = marker
        self.rss: dict[str, int] = {}
        self.cpu: dict[str, list[tuple[float, float]]] = {}  # (wall time, CPU seconds) samples
        self.stop = threading.Event()

    def run(self):
        while not self.stop.is_set():
            for pid in os.listdir('/proc'):
                if not pid.isdigit():
                    continue
                try:
                    cmd = open(f'/proc/{pid}/cmdline', 'rb').read().replace(b'\0', b' ').decode()
                    if self.marker not in cmd:
                        continue
                    m = re.search(r'__node:=(\w+)', cmd) or re.search(
                        r'follower_host.*agents:=([0-9-]+)', cmd
                    )
                    if not m:
                        continue
                    name = m.group(1) if '__node:=' in m.group(0) else f'host_{m.group(1)}'
                    st = open(f'/proc/{pid}/stat').read().rsplit(')', 1)[1].split()
                    self.cpu.setdefault(name, []).append(
                        (time.time(), (int(st[11]) + int(st[12])) / TICK)
                    )
                    self.rss[name] = max(
                        self.rss.get(name, 0), int(st[21]) * os.sysconf('SC_PAGE_SIZE')
                    )
                except (OSError, IndexError, ValueError):
                    continue
            time.sleep(0.25)


def run_team(kind: str, N: int, horizon: float, work: str, domain: int, hosts: int = 0) -> dict:
    scen = scale_scenario(kind, N, horizon, work)
    env = team_env(domain)
    name = f'scale_{kind}{N}_{int(time.time())}'
    sampler = Sampler(scen)
    sampler.start()
    t_launch = time.time()
    res = subprocess.run(
        [
            'bash',
            os.path.join(REPO, 'scripts', 'launch_team.sh'),
            scen,
            '--name',
            name,
            '--bags',
            work,
            '--timeout',
            '60',
            '--hosts',
            str(hosts),
        ],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=1800,
    )
    sampler.stop.set()
    sampler.join()
    if res.returncode != 0:
        raise RuntimeError(
            f'{kind}{N}: launch_team failed ({res.returncode}):\n{res.stderr[-2000:]}'
        )
    m = re.search(r'\(([0-9.]+)x real time over ([0-9.]+) s of wall time\)', res.stdout)
    from multiagent_ptc.bag import read_bag

    first_ref = (
        min(t for topic, _, t, _ in read_bag(os.path.join(work, name), ['/leader/reference']))
        / 1e9
    )
    followers = [n for n in sampler.rss if n.startswith(('follower_', 'host_'))]

    def hosted(name: str) -> int:  # followers in one process
        if not name.startswith('host_'):
            return 1
        lo, _, hi = name[5:].partition('-')
        return int(hi or lo) - int(lo) + 1

    from multiagent_ptc.core import scenario as scenario_mod

    steps = scenario_mod.load(scen).steps

    def stepping_cpu(
        name: str,
    ) -> float:  # CPU seconds after the first reference sample (start-up excluded)
        series = sampler.cpu[name]
        before = [c for t, c in series if t <= first_ref]
        return series[-1][1] - (before[-1] if before else 0.0)

    shutil.rmtree(os.path.join(work, name), ignore_errors=True)
    return {
        'team': f'{kind}, {N} followers',
        'hosts': hosts or '-',
        'processes': len(sampler.rss),
        'speed': float(m.group(1)) if m else None,
        'stepping_s': float(m.group(2)) if m else None,
        'startup_s': first_ref - t_launch,
        'rss_follower_mb': max(sampler.rss[n] for n in followers) / 2**20,
        'rss_team_mb': sum(sampler.rss.values()) / 2**20,
        'cpu_per_follower_step_us': 1e6
        * float(np.median([stepping_cpu(n) / hosted(n) for n in followers]))
        / steps,
    }


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('--sizes', default='10,30')
    ap.add_argument('--graphs', default='chain,star,random')
    ap.add_argument('--horizon', type=float, default=2.0)
    ap.add_argument(
        '--hosts',
        default='0',
        help='comma-separated: 0 = one process per follower, H = H follower_host processes',
    )
    args = ap.parse_args()
    work = tempfile.mkdtemp(prefix='scale_bench_')
    rows = []
    try:
        for i, N in enumerate(int(x) for x in args.sizes.split(',')):
            for j, kind in enumerate(args.graphs.split(',')):
                for h in (int(x) for x in args.hosts.split(',')):
                    how = f'{h} host processes' if h else 'one process per follower'
                    print(
                        f'running {kind} with {N} followers, {how} ...',
                        file=sys.stderr,
                        flush=True,
                    )
                    try:
                        rows.append(run_team(kind, N, args.horizon, work, fresh_domain(), h))
                    except (
                        RuntimeError,
                        subprocess.TimeoutExpired,
                    ) as exc:  # report it, go on with the others
                        print(str(exc).splitlines()[0], file=sys.stderr)
                        rows.append(
                            {'team': f'{kind}, {N} followers', 'hosts': h or '-', 'note': 'failed'}
                        )
                    print(f'  {rows[-1]}', file=sys.stderr, flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(
        f'distributed lockstep at scale: {args.horizon:g} s simulated at dt = 1 ms, followers in '
        'one process each (hosts -) or in H follower_host processes, + leader + recorder, this '
        '2-core machine'
    )
    print(
        format_table(
            rows,
            [
                ('team', 'team', 's'),
                ('hosts', 'hosts', 's'),
                ('processes', 'processes', 'd'),
                ('sim s / wall s', 'speed', '.3f'),
                ('stepping [s]', 'stepping_s', '.1f'),
                ('start-up [s]', 'startup_s', '.1f'),
                ('RSS / follower process [MB]', 'rss_follower_mb', '.0f'),
                ('RSS team [MB]', 'rss_team_mb', '.0f'),
                ('CPU / follower-step [us]', 'cpu_per_follower_step_us', '.0f'),
            ],
        )
    )
    print('target: 30 followers >= 0.5x real time')
    write_result('scale_speed', {'horizon_s': args.horizon, 'hosts': args.hosts, 'rows': rows})
    return 0


if __name__ == '__main__':
    sys.exit(main())
