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
The team's ceiling.

A bare probe of the team's shape (benchmarks/_probe.py) against the project's own team,
alternating, in one invocation.

For a scenario's graph the probe runs a leader process (reference and /clock every step, paced by
every follower's state with the window), one follower per graph node (a JointState with the
scenario's joints every step, tau at the steps a real run sends it, diagnostics every
diagnostics period, each waiting for its in-neighbours' step k) and a recorder taking every topic
raw, with the project's QoS, depths, executor, process wrapper and environment, but no control law
and no checks. Each shape variant (``VARIANTS``) runs once per repeat, and right after it the
project's team (``multiagent_ptc.team.Team``, lockstep, recorded) in the matching hosting: the
followers in one follower_host (``hosts=[[1..N]]``) or one process each.

Speed is steps per wall second over the stepping phase, the same way for both: the span between
the first and the last follower state the recorder received (the bag's, as ``multiagent-ptc
analyze`` reports it); a probe without a recorder uses the same span as its leader receives them.
The tau steps are each follower's event steps in an in-process simulation of the scenario
(``--tau-share`` replaces them by an even pattern of that share). Absolute speeds on a shared VM
drift between runs; the ratios within one run are the numbers to report.

``--sizes`` instead runs today's shape (hosted) for teams of those sizes on the graphs of
benchmarks/scale_speed.py (``--graphs``), probe and project alternating, and writes
benchmarks/results/ceiling_scale.json.

``--profile`` instead profiles the project's hosted team: ``py-spy record --native`` on the
follower_host process while the team steps, plus the CPU time of each of its threads from /proc;
the samples are sorted into where a follower step's CPU goes (``CATEGORIES``) and written to
benchmarks/results/follower_profile.md.

``--publish-cost`` times one follower's state publish and input read, the Python message path
against the CDR written and read in place that the follower uses (``publish_cost``), alternating
blocks in one process, and writes benchmarks/results/ceiling_publish.json.

Usage: python benchmarks/ceiling.py [--scenario config/paper.yaml] [--steps 5000] [--repeat 2]
                                    [--variants today,volatile,...] [--tau-share P]
       python benchmarks/ceiling.py --sizes 10,30 [--graphs chain,star,random] [--steps 2000]
       python benchmarks/ceiling.py --profile --steps 30000 [--profile-seconds 10] [--rate 100]
       python benchmarks/ceiling.py --publish-cost [--publishes 5000] [--repeat 2]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

from _common import scale_scenario, write_result  # noqa: E402
from multiagent_ptc.core.metrics import format_table  # noqa: E402
from multiagent_ptc.nodes.common import (  # noqa: E402
    DIAGNOSTICS_PERIOD,
    in_namespace,
    state_topic,
    WINDOW,
)
from multiagent_ptc.team import fresh_domain, node_env, Team  # noqa: E402
from multiagent_ptc.team.launcher import die_with_parent  # noqa: E402
import yaml  # noqa: E402

PROBE = os.path.join(REPO, 'benchmarks', '_probe.py')
TIMEOUT = 300.0  # seconds one team may take, start-up included

# name -> (what it is, shape); today's shape first, each other variant changes one thing
BASE = {
    'durability': 'transient_local',
    'recorder': 'process',
    'hosted': True,
    'publish': 'message',
    'take': 'raw',
}
VARIANTS = {
    'today': (
        "today's shape: transient local, recorder in its own process, followers in one process",
        {},
    ),
    'volatile': ('volatile durability', {'durability': 'volatile'}),
    'rec_in_host': ("recorder as a node in the followers' process", {'recorder': 'host'}),
    'no_recorder': ('no recorder', {'recorder': 'none'}),
    'one_each': ('one process per follower (the project: hosts none)', {'hosted': False}),
    'bytes': ('state published as CDR bytes serialised once, stamp patched', {'publish': 'bytes'}),
    'typed': ('inputs taken as Python messages (not raw)', {'take': 'message'}),
}


def loadavg() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def scenario_file(path: str, steps: int, work: str) -> str:
    """Return a copy of the scenario with the horizon of ``steps`` steps."""
    with open(path, encoding='utf-8') as f:
        data = yaml.safe_load(f)
    data['simulation']['horizon'] = steps * float(data['simulation']['dt'])
    out = os.path.join(work, os.path.basename(path))
    with open(out, 'w', encoding='utf-8') as f:
        yaml.safe_dump(data, f)
    return out


def probe_config(path: str, tau_share: float | None) -> dict:
    """
    Return the probe's view of the scenario.

    Graph, joints, steps, and each follower's tau steps (its events in an in-process simulation, or
    an even pattern of ``tau_share``).
    """
    from multiagent_ptc.core import scenario as scenario_mod

    sc = scenario_mod.load(path)
    K, N = sc.steps, sc.agents
    if tau_share is None:
        from multiagent_ptc.core.simulator import simulate

        events = [[int(k) for k in (simulate(sc).events[:, i]).nonzero()[0]] for i in range(N)]
    else:
        events = [
            [k for k in range(K) if int((k + 1) * tau_share) > int(k * tau_share)]
            for _ in range(N)
        ]
    return {
        'steps': K,
        'dt': sc.simulation.dt,
        'window': WINDOW,
        'agents': N,
        'in_neighbours': [list(sc.graph.in_neighbours[i]) for i in range(N)],
        'pinned': [bool(sc.graph.pinning[i] > 0) for i in range(N)],
        'out_degree': [len(sc.graph.out_neighbours(i)) for i in range(N)],
        'joint_names': list(sc.joint_names),
        'events': events,
        'diag_every': max(1, int(round(DIAGNOSTICS_PERIOD / sc.simulation.dt))),
        'tau_share': sum(map(len, events)) / (K * N),
    }


def run_probe(cfg: dict, shape: dict, work: str) -> dict:
    """One probe team of ``shape``; its steps/s and spans."""
    out = tempfile.mkdtemp(prefix='probe_', dir=work)
    conf = {**cfg, **shape, 'out': out}
    conf_path = os.path.join(out, 'config.json')
    with open(conf_path, 'w', encoding='utf-8') as f:
        json.dump(conf, f)
    env = node_env(fresh_domain(), pythonpath=REPO)
    N = cfg['agents']
    roles = []
    if shape['recorder'] == 'process':
        roles.append(('recorder', ['recorder']))
    extra = ['--recorder'] if shape['recorder'] == 'host' else []
    if shape['hosted']:
        roles.append(
            ('followers', ['followers', ','.join(str(i) for i in range(1, N + 1)), *extra])
        )
    else:
        roles += [(f'follower_{i}', ['followers', str(i)]) for i in range(1, N + 1)]
    roles.append(('leader', ['leader']))
    procs = {}
    t0 = time.perf_counter()
    for name, args in roles:
        with open(os.path.join(out, f'{name}.log'), 'wb') as log:
            procs[name] = subprocess.Popen(
                [sys.executable, PROBE, conf_path, *args],
                env=env,
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                preexec_fn=die_with_parent(node=True),
            )
    codes = {}
    for name, p in procs.items():
        try:
            codes[name] = p.wait(timeout=max(1.0, TIMEOUT - (time.perf_counter() - t0)))
        except subprocess.TimeoutExpired:
            p.kill()
            codes[name] = p.wait()
    wall = time.perf_counter() - t0
    if any(codes.values()):
        logs = {
            n: open(os.path.join(out, f'{n}.log'), errors='replace').read()[-800:]
            for n, c in codes.items()
            if c
        }
        raise RuntimeError(f'probe failed: {codes}\n{logs}')

    def span(role: str):
        with open(os.path.join(out, f'{role}.json'), encoding='utf-8') as f:
            r = json.load(f)
        return (r['last_rx_ns'] - r['first_rx_ns']) * 1e-9

    leader_span = span('leader')
    rec_span = span('recorder') if shape['recorder'] != 'none' else None
    used = rec_span if rec_span is not None else leader_span
    shutil.rmtree(out, ignore_errors=True)
    return {
        'steps_per_s': cfg['steps'] / used,
        'span_s': used,
        'span_from': 'recorder' if rec_span else 'leader',
        'leader_span_s': leader_span,
        'recorder_span_s': rec_span,
        'wall_total_s': wall,
    }


def state_times(bag: str, agents: int) -> list[int]:
    """
    Return the receive times (ns) of the follower states in the bag.

    First to last is the stepping span (recorded_run.RecordedRun.wall_span_s).
    """
    from multiagent_ptc.bag import read_bag

    topics = [in_namespace(state_topic(i)) for i in range(1, agents + 1)]  # as the bag names them
    return [t for _, _, t, _ in read_bag(bag, topics)]


def run_project(
    path: str, hosted: bool, work: str, steps: int, agents: int, on_start=None, keep: bool = False
) -> dict:
    """Run the project's team on ``path``, lockstep, recorded; return its steps/s from the bag."""
    out = tempfile.mkdtemp(prefix='team_', dir=work)
    team = Team(path, out, hosts=[list(range(1, agents + 1))] if hosted else None)
    t0 = time.perf_counter()
    team.start()
    if on_start is not None:
        on_start(team)
    codes = team.wait(timeout=TIMEOUT)
    wall = time.perf_counter() - t0
    if any(codes.values()):
        raise RuntimeError(
            f'team failed: {codes}\n'
            + '\n'.join(team.log(n)[-800:] for n, c in codes.items() if c)
        )
    times = state_times(team.bag, agents)
    s = (max(times) - min(times)) * 1e-9
    shutil.rmtree(out, ignore_errors=True)
    return {
        'steps_per_s': steps / s,
        'span_s': s,
        'wall_total_s': wall,
        **({'state_times': times} if keep else {}),
    }


def report(name: str, title: str, table, columns, load_start, fields: dict) -> None:
    """Print ``title`` (with the load) and the table; write benchmarks/results/<name>.json."""
    load_end = loadavg()
    print(f'\n{title}; load {load_start} -> {load_end}')
    print(format_table(table, columns))
    write_result(
        name,
        {
            'command': ' '.join([os.path.relpath(sys.argv[0], REPO), *sys.argv[1:]]),
            'window': WINDOW,
            'loadavg_start': load_start,
            'loadavg_end': load_end,
            'cpus': os.cpu_count(),
            **fields,
        },
    )


def bench(args) -> int:
    names = [v.strip() for v in args.variants.split(',') if v.strip()]
    bad = [v for v in names if v not in VARIANTS]
    if bad:
        print(
            f'ceiling: error: --variants: unknown {", ".join(bad)} (known: {", ".join(VARIANTS)})',
            file=sys.stderr,
        )
        return 2
    load_start = loadavg()
    work = tempfile.mkdtemp(prefix='ceiling_')
    try:
        path = scenario_file(args.scenario, args.steps, work)
        cfg = probe_config(path, args.tau_share)
        print(
            f'ceiling: {args.scenario}, {cfg["agents"]} followers, {cfg["steps"]} steps, tau on '
            f'{100 * cfg["tau_share"]:.1f} % of the steps, {len(names)} variants x {args.repeat}; '
            f'load {load_start}',
            flush=True,
        )
        runs = []
        total, done = len(names) * args.repeat, 0
        for r in range(args.repeat):
            for name in names:
                shape = {**BASE, **VARIANTS[name][1]}
                la = loadavg()
                probe = run_probe(cfg, shape, work)
                team = run_project(path, shape['hosted'], work, cfg['steps'], cfg['agents'])
                done += 1
                ratio = team['steps_per_s'] / probe['steps_per_s']
                print(
                    f'[{done}/{total}] {name:12s} probe {probe["steps_per_s"]:7.0f} steps/s, '
                    f'project {team["steps_per_s"]:6.0f} steps/s '
                    f'({"hosted" if shape["hosted"] else "one each"}): project/ceiling '
                    f'{ratio:.2f}; load {la[0]:.2f}',
                    flush=True,
                )
                runs.append(
                    {
                        'variant': name,
                        'repeat': r,
                        'shape': shape,
                        'load_before': la,
                        'probe': probe,
                        'project': team,
                        'ratio': ratio,
                    }
                )
    finally:
        shutil.rmtree(work, ignore_errors=True)
    rows = []
    base_probe = {r['repeat']: r['probe']['steps_per_s'] for r in runs if r['variant'] == 'today'}
    for name in names:
        mine = [r for r in runs if r['variant'] == name]
        row = {
            'variant': name,
            'what': VARIANTS[name][0],
            'probe': [round(r['probe']['steps_per_s']) for r in mine],
            'project': [round(r['project']['steps_per_s']) for r in mine],
            'ratio': statistics.median(r['ratio'] for r in mine),
        }
        if base_probe and name != 'today':
            row['vs_today'] = statistics.median(
                r['probe']['steps_per_s'] / base_probe[r['repeat']]
                for r in mine
                if r['repeat'] in base_probe
            )
        rows.append(row)
    table = [
        {
            **row,
            'probe_s': '-'.join(map(str, (min(row['probe']), max(row['probe'])))),
            'project_s': '-'.join(map(str, (min(row['project']), max(row['project'])))),
        }
        for row in rows
    ]
    report(
        'ceiling',
        f"ceiling of the team's shape, {cfg['steps']} steps, {args.repeat} runs each (min-max)",
        table,
        [
            ('variant', 'variant', 's'),
            ('shape', 'what', 's'),
            ('probe steps/s', 'probe_s', 's'),
            ("probe / today's probe", 'vs_today', '.2f'),
            ('project steps/s', 'project_s', 's'),
            ('project / ceiling (median)', 'ratio', '.2f'),
        ],
        load_start,
        {
            'scenario': args.scenario,
            'steps': cfg['steps'],
            'agents': cfg['agents'],
            'tau_share': cfg['tau_share'],
            'diag_every': cfg['diag_every'],
            'speed': 'steps / (last - first follower-state receive time at the recorder; the '
            "leader's when the probe has no recorder)",
            'rows': rows,
            'runs': runs,
        },
    )
    return 0


def scale(args) -> int:
    """Today's shape, hosted, for larger teams: project/ceiling per team."""
    kinds = [k.strip() for k in args.graphs.split(',') if k.strip()]
    try:
        sizes = [int(x) for x in args.sizes.split(',')]
    except ValueError:
        sizes = []
    if not sizes or min(sizes) < 1 or not kinds or set(kinds) - {'chain', 'star', 'random'}:
        print(
            'ceiling: error: --sizes must be follower counts >= 1 (10,30) and --graphs of chain, '
            'star, random',
            file=sys.stderr,
        )
        return 2
    shape = {**BASE}
    load_start = loadavg()
    work = tempfile.mkdtemp(prefix='ceiling_scale_')
    runs, rows = [], []
    total, done = len(sizes) * len(kinds) * args.repeat, 0
    try:
        for N in sizes:
            for kind in kinds:
                path = scenario_file(scale_scenario(kind, N, 1.0, work), args.steps, work)
                cfg = probe_config(path, args.tau_share)
                mine = []
                for r in range(args.repeat):
                    la = loadavg()
                    probe = run_probe(cfg, shape, work)
                    team = run_project(path, True, work, cfg['steps'], N)
                    done += 1
                    ratio = team['steps_per_s'] / probe['steps_per_s']
                    print(
                        f'[{done}/{total}] {kind} {N:3d}: probe {probe["steps_per_s"]:6.0f} '
                        f'steps/s, project {team["steps_per_s"]:6.0f} steps/s: project/ceiling '
                        f'{ratio:.2f}; load {la[0]:.2f}',
                        flush=True,
                    )
                    mine.append(
                        {
                            'team': f'{kind}, {N} followers',
                            'repeat': r,
                            'tau_share': cfg['tau_share'],
                            'load_before': la,
                            'probe': probe,
                            'project': team,
                            'ratio': ratio,
                        }
                    )
                runs += mine
                dt = cfg['dt']
                project = [m['project']['steps_per_s'] for m in mine]
                probe = [m['probe']['steps_per_s'] for m in mine]
                rows.append(
                    {
                        'team': f'{kind}, {N} followers',
                        'probe': [round(x) for x in probe],
                        'project': [round(x) for x in project],
                        'probe_s': f'{min(probe):.0f}-{max(probe):.0f}',
                        'project_s': f'{min(project):.0f}-{max(project):.0f}',
                        'realtime': statistics.median(project) * dt,
                        'ratio': statistics.median(m['ratio'] for m in mine),
                    }
                )
    finally:
        shutil.rmtree(work, ignore_errors=True)
    report(
        'ceiling_scale',
        f"ceiling of today's shape (followers in one follower_host), {args.steps} steps, "
        f'{args.repeat} runs each (min-max)',
        rows,
        [
            ('team', 'team', 's'),
            ('probe steps/s', 'probe_s', 's'),
            ('project steps/s', 'project_s', 's'),
            ('project sim s / wall s (median)', 'realtime', '.2f'),
            ('project / ceiling (median)', 'ratio', '.2f'),
        ],
        load_start,
        {
            'steps': args.steps,
            'shape': shape,
            'speed': 'steps / (last - first follower-state receive time at the recorder)',
            'rows': rows,
            'runs': runs,
        },
    )
    return 0


# -- the profile of the project's follower_host ---------------------------------------------------

# where a sample's CPU goes: the first category (in this order) one of whose patterns matches any
# frame of the sample's stack; so a publish inside publish_diagnostics is diagnostics, the DDS
# write inside publish_state is the write, an input check inside a subscription callback is the
# inbox, and the callback's own work (message to Python) is take/convert
CATEGORIES = [
    ('diagnostics', r'publish_diagnostics'),
    ('checkpoint', r'core/checkpoint\.py'),
    ('publish: rclpy/DDS write (message to C, serialise, hand to DDS)', r'Publisher\.publish '),
    (
        'publish: building the state (Python JointState or its CDR in place)',
        r'Follower\.publish_state|Follower\._joint_state|StateCdr\.state',
    ),
    ('inbox: receive (checks of each message)', r'Inbox\.receive'),
    (
        'inbox: ready, inputs (per step)',
        r'core/inbox\.py|core/inputs\.py|core/outage\.py|core/loss\.py',
    ),
    (
        'control step (AgentBatch.step, check)',
        r'core/agent\.py|core/controller\.py|core/triggers\.py|core/arm\.py|'
        r'core/rbf\.py|core/predefined_time\.py|pinocchio|numba',
    ),
    (
        'take/convert (message to Python or CDR read, callback)',
        r'_on_input|convert_to_py|rmw_take|take_serialized',
    ),
    (
        'follower bookkeeping (after_step, lockstep_step)',
        r'after_step|lockstep_step|lockstep_ready|'
        r'lockstep_check_timeout',
    ),
    (
        'executor (spin_once, wait, dispatch)',
        r'spin_once|FollowerHost\.spin|FollowerHost\.run_lockstep|'
        r'_rclpy_pybind11',
    ),
]


def categorise(stack: str) -> str:
    for name, pattern in CATEGORIES:
        if re.search(pattern, stack):
            return name
    return 'other (interpreter, threads)'


def thread_cpu(pid: int) -> dict[str, float]:
    """
    CPU seconds of each thread of ``pid`` by name.

    From /proc/<pid>/task; {} once the process is gone.
    """
    tick = os.sysconf('SC_CLK_TCK')
    out: dict[str, float] = {}
    try:
        tids = os.listdir(f'/proc/{pid}/task')
    except OSError:
        return out
    for tid in tids:
        try:
            with open(f'/proc/{pid}/task/{tid}/stat') as f:
                comm, rest = f.read().rsplit(')', 1)
            fields = rest.split()
            name = comm.split('(', 1)[1]
            out[name] = out.get(name, 0.0) + (int(fields[11]) + int(fields[12])) / tick
        except (OSError, IndexError, ValueError):
            continue
    return out


def profile(args) -> int:
    """
    py-spy on the project's follower_host while its team steps.

    First ``--profile-seconds`` of its threads' CPU unsampled (the clean CPU per follower-step),
    then as long sampled (where the main thread's CPU goes); follower_profile.md gets both.
    """
    spy = shutil.which('py-spy') or os.path.join(os.path.dirname(sys.executable), 'py-spy')
    if not os.access(spy, os.X_OK):
        print('ceiling: error: --profile needs py-spy (pip install py-spy)', file=sys.stderr)
        return 2
    load_start = loadavg()
    work = tempfile.mkdtemp(prefix='ceiling_prof_')
    raw = os.path.join(work, 'prof.txt')
    st = {}

    def on_start(team):  # once the host steps: its threads' CPU over a clean window, then py-spy
        pid = team.procs['host_1'].pid
        from multiagent_ptc.nodes.graph_probe import GraphProbe

        probe = GraphProbe(team.domain)
        try:
            probe.wait_for_stamp(state_topic(1), 0.5, 120.0)
        finally:
            probe.close()
        c0, st['t0'] = thread_cpu(pid), time.time_ns()
        time.sleep(args.profile_seconds)
        c1, st['t1'] = thread_cpu(pid), time.time_ns()
        st['command'] = [
            spy,
            'record',
            '--native',
            '-r',
            str(args.rate),
            '-d',
            str(args.profile_seconds),
            '-o',
            raw,
            '--format',
            'raw',
            '-p',
            str(pid),
        ]
        res = subprocess.run(st['command'], capture_output=True, text=True)
        c2, st['t2'] = thread_cpu(pid), time.time_ns()
        st['spy_rc'], st['spy_err'] = res.returncode, res.stderr[-1500:]
        st['clean'] = {n: c1[n] - c0.get(n, 0.0) for n in c1}
        st['sampled'] = {n: c2[n] - c1.get(n, 0.0) for n in c2}

    try:
        path = scenario_file(args.scenario, args.steps, work)
        from multiagent_ptc.core import scenario as scenario_mod

        agents = scenario_mod.load(path).agents
        team = run_project(path, True, work, args.steps, agents, on_start=on_start, keep=True)
        if st.get('spy_rc') or not os.path.exists(raw):
            print(
                f'ceiling: error: py-spy failed ({st.get("spy_rc")}): {st.get("spy_err")}',
                file=sys.stderr,
            )
            return 1
        counts: dict[str, int] = {}
        leaves: dict[str, int] = {}
        total = 0
        with open(raw, encoding='utf-8', errors='replace') as f:
            for line in f:
                stack, _, n = line.rstrip('\n').rpartition(' ')
                if not n.isdigit():
                    continue
                total += int(n)
                cat = categorise(stack)
                counts[cat] = counts.get(cat, 0) + int(n)
                leaf = stack.split(';')[-1]
                leaves[leaf] = leaves.get(leaf, 0) + int(n)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    load_end = loadavg()

    def steps_between(
        a: int, b: int
    ) -> int:  # follower-steps: the states the recorder received then
        return sum(a <= t <= b for t in team['state_times'])

    clean_steps, sampled_steps = (
        steps_between(st['t0'], st['t1']),
        steps_between(st['t1'], st['t2']),
    )
    clean_s, sampled_s = (st['t1'] - st['t0']) * 1e-9, (st['t2'] - st['t1']) * 1e-9
    threads = st['clean']
    main_thread = max(threads, key=threads.get)
    cpu_total = sum(threads.values())
    us = 1e6 / clean_steps
    shown = ' '.join(
        [
            os.path.basename(st['command'][0]),
            *st['command'][1:-5],
            'prof.txt',
            *st['command'][-4:-1],
            '<pid of host_1>',
        ]
    )
    lines = [
        "# Where a hosted follower's CPU goes",
        '',
        f'Measured {time.strftime("%Y-%m-%d %H:%M")} by `python benchmarks/ceiling.py --profile '
        f'--steps {args.steps} --profile-seconds {args.profile_seconds} --rate {args.rate}`: the '
        f"project's team on {args.scenario} (lockstep, recorded, {agents} followers in one "
        "follower_host). Once the team steps, the host's threads' CPU times are read from "
        f'/proc/<pid>/task over {clean_s:.1f} s without sampling, then the host is sampled for '
        f'{args.profile_seconds} s with',
        '',
        f'    {shown}',
        '',
        '(`--native` adds the C/C++ frames under each Python frame). The team ran '
        f'{team["steps_per_s"]:.0f} steps/s over its whole stepping span, '
        f'{clean_steps / agents / clean_s:.0f} in the unsampled window and '
        f'{sampled_steps / agents / sampled_s:.0f} while sampled (py-spy stops the process for '
        'each sample: the shares below are what the samples saw, the microseconds are the '
        f"unsampled window's). Load average {load_start} at the start, {load_end} at the end, on "
        f'{os.cpu_count()} cores shared with other work.',
        '',
        "## The host's threads (unsampled window)",
        '',
        '| thread | CPU s | share | per follower-step [us] |',
        '|---|---|---|---|',
    ]
    for n, c in sorted(threads.items(), key=lambda x: -x[1]):
        if c > 0:
            lines.append(f'| {n} | {c:.2f} | {100 * c / cpu_total:.0f} % | {c * us:.1f} |')
    lines += [
        '',
        f'{cpu_total:.2f} CPU s in {clean_s:.1f} s of wall time for {clean_steps} follower-steps '
        f'(the states the recorder received in the window): {cpu_total * us:.1f} us of CPU per '
        f'follower-step, all threads; `{main_thread}` is the main thread (every follower, the '
        "executor, the callbacks), `dds.*` are Fast DDS's (asynchronous publication, event, "
        'shared-memory and UDP receive).',
        '',
        '## The main thread, by what its samples were doing',
        '',
        'py-spy samples the Python (main) thread only; idle samples (blocked in a wait) are '
        'left out. Each sample goes to the first category (in this order) one of whose patterns '
        'matches a frame of its stack (`CATEGORIES` in benchmarks/ceiling.py): a publish inside '
        'the diagnostics is diagnostics, an input check inside a subscription callback is the '
        "inbox, the callback's own work and the message conversion is take/convert.",
        '',
        '| where | samples | share | per follower-step [us] |',
        '|---|---|---|---|',
    ]
    for cat, n in sorted(counts.items(), key=lambda x: -x[1]):
        lines.append(
            f'| {cat} | {n} | {100 * n / total:.1f} % | '
            f'{threads[main_thread] * us * n / total:.1f} |'
        )
    lines += [
        '',
        f"{total} samples; per follower-step = the share of the main thread's "
        f'{threads[main_thread] * us:.1f} us per follower-step (unsampled window).',
        '',
        '## The innermost frames with the most samples',
        '',
        '| frame | share |',
        '|---|---|',
    ]
    for fn, n in sorted(leaves.items(), key=lambda x: -x[1])[:25]:
        lines.append(f'| `{fn.replace("|", "/")}` | {100 * n / total:.1f} % |')
    text = '\n'.join(lines) + '\n'
    out = os.path.join(REPO, 'benchmarks', 'results', 'follower_profile.md')
    with open(out, 'w', encoding='utf-8') as f:
        f.write(text)
    print(text)
    print(f'wrote {out}')
    return 0


# -- the follower's state publish, message path against CDR written in place ---------------------


def publish_cost(args) -> int:
    """
    Time a follower's state publish and input read both ways, alternating blocks in one process.

    Publish, ``message``: the Python JointState that ``Follower._joint_state`` builds, published
    (the path before StateCdr); ``cdr``: ``Follower.publish_state``, the state's CDR written in
    place (nodes/common.py StateCdr) and published as bytes; each to a publisher with the state's
    QoS (transient local, the liveliness lease) and one matched raw subscription. Read, of a
    neighbour's state as rmw serialised it: ``message``: deserialised to a Python JointState and
    its fields taken (what a message subscription's take and callback did); ``cdr``:
    ``StateCdr.read``, what the follower's raw subscription does now. On the scenario's joints;
    reports the main thread's CPU (``time.thread_time``) and the wall time per call.
    """
    import types

    from multiagent_ptc.core import scenario as scenario_mod
    from multiagent_ptc.core.runahead import RunAhead
    from multiagent_ptc.nodes.common import LIVELINESS_LEASE, ns_of, qos_profile, StateCdr
    from multiagent_ptc.nodes.follower import Follower
    import numpy as np
    import rclpy
    from rclpy.qos import QoSProfile
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState

    sc = scenario_mod.load(args.scenario)
    os.environ.update(node_env(fresh_domain()))
    rclpy.init()
    node = rclpy.create_node('publish_cost')
    depth = RunAhead(WINDOW, sc.agents).topic_depth
    pub = node.create_publisher(JointState, state_topic(1), qos_profile(depth, LIVELINESS_LEASE))
    sub = node.create_subscription(
        JointState, state_topic(1), lambda data: None, QoSProfile(depth=depth), raw=True
    )
    dof = len(sc.joint_names)
    x = np.linspace(-1.0, 1.0, 2 * dof)  # q and v as AgentBatch holds them: views of one x
    me = types.SimpleNamespace(
        JointState=JointState,
        dt=sc.simulation.dt,
        number=1,
        joint_names=list(sc.joint_names),
        batch=types.SimpleNamespace(q=x[:dof], v=x[dof:]),
        state_pub=pub,
    )
    zeros = np.zeros(dof)
    me.state_cdr = StateCdr(Follower._joint_state(me, 0, zeros, zeros, zeros))
    effort = np.arange(dof, dtype=float)
    data = serialize_message(Follower._joint_state(me, 7, me.batch.q, me.batch.v, effort))

    def publish_message(k: int) -> None:
        pub.publish(Follower._joint_state(me, k, me.batch.q, me.batch.v, effort))

    def publish_cdr(k: int) -> None:
        Follower.publish_state(me, k, effort)

    def read_message(k: int) -> tuple:
        msg = deserialize_message(data, JointState)
        return ns_of(msg.header.stamp), msg.header.frame_id, msg.name, msg.position, msg.velocity

    def read_cdr(k: int) -> tuple:
        ns, q, v = me.state_cdr.read(data)
        return ns, me.state_cdr.frame_id, me.state_cdr.names, q, v

    pairs = {'publish': (publish_message, publish_cdr), 'read': (read_message, read_cdr)}
    times = {f'{op}: {way}': {'cpu': [], 'wall': []} for op in pairs for way in ('message', 'cdr')}
    n, k = args.publishes, 0
    for round_ in range(args.repeat + 1):  # the first round warms up, untimed
        for op, fns in pairs.items():
            for way, fn in zip(('message', 'cdr'), fns):
                c0, w0 = time.thread_time(), time.perf_counter()
                for _ in range(n if round_ else 200):
                    fn(k)
                    k += 1
                if round_:
                    times[f'{op}: {way}']['cpu'].append(1e6 * (time.thread_time() - c0) / n)
                    times[f'{op}: {way}']['wall'].append(1e6 * (time.perf_counter() - w0) / n)
    node.destroy_subscription(sub)
    node.destroy_node()
    rclpy.shutdown()
    ratios = {
        op: {
            what: [c / m for c, m in zip(times[f'{op}: cdr'][what], times[f'{op}: message'][what])]
            for what in ('cpu', 'wall')
        }
        for op in pairs
    }
    rows = [
        {
            'path': name,
            'cpu': statistics.median(t['cpu']),
            'wall': statistics.median(t['wall']),
            **(
                {
                    'cpu_ratio': statistics.median(ratios[name.split(':')[0]]['cpu']),
                    'wall_ratio': statistics.median(ratios[name.split(':')[0]]['wall']),
                }
                if name.endswith('cdr')
                else {'cpu_ratio': 1.0, 'wall_ratio': 1.0}
            ),
        }
        for name, t in times.items()
    ]
    print(
        format_table(
            rows,
            [
                ('path', 'path', 's'),
                ('main-thread CPU us/call (median)', 'cpu', '.2f'),
                ('wall us/call (median)', 'wall', '.2f'),
                ('CPU / message (median of pairs)', 'cpu_ratio', '.3f'),
                ('wall / message (median of pairs)', 'wall_ratio', '.3f'),
            ],
        )
    )
    path = write_result(
        'ceiling_publish',
        {
            'command': f'python benchmarks/ceiling.py --publish-cost --publishes {n} '
            f'--repeat {args.repeat} --scenario {args.scenario}',
            'joints': dof,
            'calls_per_block': n,
            'loadavg': loadavg(),
            'us_per_call': times,
            'cdr_over_message': ratios,
            'rows': rows,
        },
    )
    print(f'wrote {path}')
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument('--scenario', default=os.path.join('config', 'paper.yaml'))
    ap.add_argument('--steps', type=int, default=5000)
    ap.add_argument('--repeat', type=int, default=2)
    ap.add_argument(
        '--variants', default=','.join(VARIANTS), help=f'comma-separated, of {", ".join(VARIANTS)}'
    )
    ap.add_argument(
        '--tau-share',
        type=float,
        default=None,
        help='tau on this share of the steps (default: as in an in-process simulation of the '
        'scenario)',
    )
    ap.add_argument(
        '--profile',
        action='store_true',
        help="profile the project's follower_host instead (py-spy)",
    )
    ap.add_argument(
        '--sizes',
        default=None,
        help="teams of these follower counts (10,30) in today's shape, hosted, instead",
    )
    ap.add_argument('--graphs', default='chain,star,random', help='--sizes: the graphs')
    ap.add_argument('--profile-seconds', type=int, default=10)
    ap.add_argument('--rate', type=int, default=100, help='py-spy samples per second')
    ap.add_argument(
        '--publish-cost',
        action='store_true',
        help="time the follower's state publish and input read, message against CDR, instead",
    )
    ap.add_argument('--publishes', type=int, default=5000, help='--publish-cost: calls per block')
    args = ap.parse_args()
    if args.publish_cost:
        return publish_cost(args)
    if args.steps < 1 or args.repeat < 1:
        print('ceiling: error: --steps and --repeat must be >= 1', file=sys.stderr)
        return 2
    if args.tau_share is not None and not 0 <= args.tau_share <= 1:
        print('ceiling: error: --tau-share must be in [0, 1]', file=sys.stderr)
        return 2
    if args.sizes is not None:
        return scale(args)
    return profile(args) if args.profile else bench(args)


if __name__ == '__main__':
    sys.exit(main())
