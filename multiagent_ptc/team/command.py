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
The ``team`` command: a whole team from one scenario as separate processes.

``ros2 run multiagent_ptc team``, ``python -m multiagent_ptc.team``, scripts/launch_team.sh: the
recorder, one follower per agent (or follower hosts) and the leader; wait for the run to end; stop
everything on Ctrl-C; print the bag and the metrics.

Runs in the domain and with the discovery range of :mod:`multiagent_ptc.team.domain`: the user's
ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE if set, else a free domain and LOCALHOST.
Exit code: 0 if every node exited 0; 1 naming the node(s) that failed; 2 for bad arguments (one
line, before any node starts) and when every node that failed refused to start with exit code 2
(a bad parameter, or another team in the domain and namespace: see ``--namespace``); 4 when every
node that failed is a realtime follower (or host) that ran to its end without keeping time (its
line says by how much; the bag is analysed as usual, the others were not stopped); 130 after
Ctrl-C (SIGINT/SIGTERM), once every node has stopped cleanly and the bag is closed. A node still
running --grace seconds after the stop is killed and reported (exit code 1).
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

from .domain import (
    discovery_range,
    domain_ports,
    node_env,
    resolve_domain,
    shm_port_file,
    unready_shm_ports,
)
from .launcher import find_executables, host_blocks, own_pythonpath, Team
from ..cli.common import (
    COUNT,
    EXIT_INPUT,
    flag_value,
    load_scenario,
    Parser,
    POSITIVE,
    POSITIVE_INT,
)
from ..core.errors import ConfigError
from ..core.modes import LOCKSTEP, RUN_MODES
from ..core.timekeeping import EXIT_LATE
from ..nodes.common import (
    REALTIME_PRIORITY,
    realtime_priority_ok,
    REALTIME_PRIORITY_RULE,
    TIMEOUT,
    WINDOW,
)

PROG = 'team'
EXIT_OK, EXIT_FAILED, EXIT_INTERRUPTED = (
    0,
    1,
    130,
)  # and EXIT_INPUT (2), as every command of the package


def build_parser() -> argparse.ArgumentParser:
    ap = Parser(
        prog=PROG,
        allow_abbrev=False,
        description='Start a whole team from one scenario as separate processes (recorder, '
        'followers, '
        'leader), wait for the run to end, print the bag and the metrics.',
    )
    ap.add_argument(
        'scenario', help="scenario YAML file (a path, or a name under the package's config/)"
    )
    ap.add_argument('--mode', choices=RUN_MODES, default=LOCKSTEP)
    ap.add_argument(
        '--set',
        action='append',
        default=[],
        metavar='SECTION.KEY=VALUE',
        help='override one scenario value for this run (repeatable, validated like the file), '
        'e.g. --set simulation.horizon=2; every node runs the scenario so changed, and the bag '
        'holds it',
    )
    ap.add_argument(
        '--name', help='run name: the bag is BAGS/NAME (default: <scenario>_<date>_<time>)'
    )
    ap.add_argument('--bags', help='directory of the bags (default: ./bags)')
    ap.add_argument('--no-record', dest='record', action='store_false', help='no recorder, no bag')
    ap.add_argument(
        '--window',
        type=POSITIVE_INT,
        default=WINDOW,
        help='steps the leader may run ahead (lockstep)',
    )
    ap.add_argument(
        '--timeout', type=POSITIVE, default=TIMEOUT, help='seconds a node waits for a peer'
    )
    ap.add_argument(
        '--no-analyze', dest='analyze', action='store_false', help='do not score the recorded run'
    )
    ap.add_argument('--out', help='directory of metrics.json and the figures of the recorded run')
    ap.add_argument(
        '--realtime-priority',
        type=flag_value(int, REALTIME_PRIORITY_RULE, realtime_priority_ok),
        default=REALTIME_PRIORITY,
        help="realtime: the SCHED_FIFO priority of the leader's and the followers' control loops "
        '(their realtime_priority parameter; 0: normal scheduling)',
    )
    ap.add_argument(
        '--grace',
        type=COUNT,
        default=20,
        help='after a stop: SIGKILL what still runs after this many seconds (default 20)',
    )
    ap.add_argument(
        '--fastdds-profile',
        metavar='FILE',
        help='Fast DDS XML for every node, e.g. config/fastdds_fast_recovery.xml',
    )
    ap.add_argument(
        '--respawn',
        type=COUNT,
        default=0,
        metavar='N',
        help='restart a follower (or host) killed by a signal, up to N times each; it resumes '
        'from its checkpoint',
    )
    ap.add_argument(
        '--namespace',
        metavar='NS',
        help='start the whole team under the ROS namespace NS (its topics '
        '/NS/leader/reference, ...), '
        'so that two teams can share a ROS domain',
    )
    ap.add_argument(
        '--hosts',
        type=COUNT,
        default=0,
        metavar='H',
        help='run the followers in H follower_host processes, blocks of consecutive numbers',
    )
    return ap


def _directory(option: str, path: str) -> str:
    """``path`` made (if missing) and writable, else ConfigError naming ``option``."""
    path = os.path.abspath(path)
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as exc:
        raise ConfigError(option, f'cannot create the directory {path}: {exc.strerror}') from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise ConfigError(option, f'the directory {path} is not writable')
    return path


def prepare(args) -> dict:
    """Everything checked and settled before any node starts (ConfigError otherwise)."""
    from multiagent_ptc.nodes.common import resolve_scenario

    # a path, or a name under the installed share/multiagent_ptc/config (as the nodes take it)
    scenario = os.path.abspath(resolve_scenario(args.scenario))
    env = {}
    if args.fastdds_profile:
        if not os.path.isfile(args.fastdds_profile):
            raise ConfigError('--fastdds-profile', 'file not found', args.fastdds_profile)
        profile = os.path.abspath(args.fastdds_profile)
        # Fast DDS 2.x (Jazzy) reads the first, Fast DDS 3.x (Kilted on) the second
        env = {'FASTRTPS_DEFAULT_PROFILES_FILE': profile, 'FASTDDS_DEFAULT_PROFILES_FILE': profile}
    domain = resolve_domain()
    sc = load_scenario(scenario, args.set)
    from multiagent_ptc.nodes.common import check_namespace

    try:
        namespace = check_namespace(args.namespace, sc.agents)
    except ConfigError as exc:
        raise ConfigError(f'--{exc.field}', exc.rule, exc.got) from None
    if args.hosts > sc.agents:
        raise ConfigError(
            '--hosts', f"must be at most the scenario's {sc.agents} followers", args.hosts
        )
    name = (
        args.name
        or f'{os.path.splitext(os.path.basename(scenario))[0]}_{time.strftime("%Y%m%d_%H%M%S")}'
    )
    if name in ('.', '..') or os.sep in name or (os.altsep and os.altsep in name):
        # the bag is BAGS/NAME: a path in NAME would put it elsewhere
        raise ConfigError('--name', 'must be a file name, without a directory', name)
    bags = _directory('--bags', args.bags or 'bags')
    bag = os.path.join(bags, name)
    if args.record and os.path.exists(bag):
        raise ConfigError('--name', f'{bag} exists already (choose another name)')
    out = _directory('--out', args.out) if args.out and args.record and args.analyze else None
    if args.set:  # every node reads the scenario so changed (and the recorder puts it in the bag)
        scenario = effective_scenario(sc, scenario)
    return {
        'scenario': scenario,
        'agents': sc.agents,
        'domain': domain,
        'env': env,
        'name': name,
        'bag': bag,
        'out': out,
        'profile': env.get('FASTRTPS_DEFAULT_PROFILES_FILE'),
        'namespace': namespace,
    }


def effective_scenario(sc, path: str) -> str:
    """
    Write the scenario ``sc`` (a file's with --set overrides) to a temporary file; its path.

    Its URDF path is made absolute when it was relative to the scenario's own folder. The file
    lives until the process ends: every node reads it at start, a respawned follower too.
    """
    import atexit

    import yaml

    from multiagent_ptc.core.arm import PACKAGE_URDF_DIR

    raw = dict(sc.raw)
    urdf = (raw.get('arm') or {}).get('urdf')
    if urdf and not os.path.isabs(urdf):
        beside = os.path.join(os.path.dirname(path), urdf)
        if os.path.isfile(beside) and not os.path.isfile(os.path.join(PACKAGE_URDF_DIR, urdf)):
            raw['arm'] = {**raw['arm'], 'urdf': os.path.abspath(beside)}
    folder = tempfile.mkdtemp(prefix='multiagent_ptc_scenario_')
    atexit.register(shutil.rmtree, folder, True)
    out = os.path.join(folder, os.path.basename(path))
    with open(out, 'w', encoding='utf-8') as f:
        yaml.safe_dump(raw, f, sort_keys=False)
    return out


def _say(text: str) -> None:
    sys.stdout.flush()
    print(f'{PROG}: {text}', file=sys.stderr, flush=True)


def analyze(bag: str, out: str | None, domain: int) -> int:
    """``multiagent-ptc analyze BAG [--out OUT]`` with this interpreter; its exit code."""
    sys.stdout.flush()
    argv = [
        sys.executable,
        '-m',
        'multiagent_ptc.cli',
        'analyze',
        bag,
        *(['--out', out] if out else []),
    ]
    return subprocess.run(argv, env=node_env(domain, pythonpath=own_pythonpath())).returncode


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        run = prepare(args)
    except ConfigError as exc:
        print(f'{PROG}: {exc}', file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:  # before any node started
        return EXIT_INTERRUPTED
    discovery = discovery_range()
    params = {
        'window': args.window,
        'timeout': args.timeout,
        'realtime_priority': args.realtime_priority,
    }
    # realtime: no start_at, so the leader starts the team once every follower is ready
    ckpt_dir = None
    if args.respawn > 0:  # every follower keeps a checkpoint and resumes from it when restarted
        ckpt_dir = tempfile.mkdtemp(prefix=f'multiagent_ptc_{run["name"]}_')
        params.update(checkpoint_dir=ckpt_dir, resume='true')
    team = Team(
        run['scenario'],
        mode=args.mode,
        record=args.record,
        domain=run['domain'],
        params=params,
        hosts=host_blocks(run['agents'], args.hosts) if args.hosts else None,
        bag=run['bag'],
        output='prefix',
        executables=find_executables(),
        discovery=discovery,
        env=run['env'],
        namespace=run['namespace'],
    )

    interrupted = []

    def on_signal(signum, frame):  # the first Ctrl-C stops the team cleanly, a second one ends us
        interrupted.append(signum)
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        team.request_stop()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    profile = f', Fast DDS profile {run["profile"]}' if run['profile'] else ''
    print(
        f'{PROG}: {run["agents"]} followers, mode {args.mode}, ROS_DOMAIN_ID={run["domain"]}, '
        f'namespace {run["namespace"]}, discovery {discovery}{profile}',
        flush=True,
    )
    stuck = sorted(unready_shm_ports() & set(domain_ports(run['domain'])))
    if stuck:  # only a domain the user chose: fresh_domain never hands one out
        files = ', '.join(shm_port_file(p) for p in stuck)
        print(
            f'{PROG}: warning: ROS_DOMAIN_ID={run["domain"]} has Fast DDS shared-memory ports '
            f'that were never initialised ({files}, left by a process killed as it created '
            'them): a node that opens one waits for ever; remove them, or choose another domain',
            file=sys.stderr,
            flush=True,
        )
    try:
        team.start_recorder()
        team.start_followers()
        t0 = time.monotonic()
        team.start_leader()
        failed = team.supervise(respawn=args.respawn, grace=args.grace, report=_say)
        t1 = time.monotonic()
    finally:
        if ckpt_dir:
            shutil.rmtree(ckpt_dir, ignore_errors=True)
    if failed:
        _say(f'failed: {" ".join(failed)}')
        # every failure a refusal at start-up (bad input, another node of the same identity): exit
        # 2; the nodes this launcher stopped after it (SIGINT/SIGTERM) are no failures of their own
        stopped = {-signal.SIGINT, -signal.SIGTERM, 128 + signal.SIGINT, 128 + signal.SIGTERM}
        codes = [code for code in team.codes.values() if code not in stopped]

        def only(kind: int) -> bool:  # every failure one of this exit code
            return kind in codes and all(code in (0, kind) for code in codes)

        # every failure a realtime follower that ran to its end without keeping time: exit 4
        if not only(EXIT_LATE) or interrupted:
            return EXIT_INPUT if only(EXIT_INPUT) else EXIT_FAILED
    elif interrupted:
        _say(f'interrupted; every node stopped cleanly (bag, if recording: {run["bag"]})')
        return EXIT_INTERRUPTED
    else:
        print(f'{PROG}: all {len(team.procs)} nodes exited 0 in {t1 - t0:.1f} s', flush=True)
    # a run that did not keep time ran to its end: its bag and metrics show how it went
    if args.record:
        print(f'{PROG}: bag {run["bag"]}', flush=True)
        if args.analyze and analyze(run['bag'], run['out'], run['domain']) != 0:
            return EXIT_FAILED
    return EXIT_LATE if failed else EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
