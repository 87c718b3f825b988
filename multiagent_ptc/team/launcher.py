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
Start a team's real node processes from one scenario, watch them, stop them.

A :class:`Team` starts the recorder, the followers (one process each, or blocks of them in
follower_host processes) and the leader as separate processes, in one ROS domain (the policy:
:mod:`multiagent_ptc.team.domain`); waits until every node is visible in the ROS graph (ready) or
stepping; supervises the run (:meth:`Team.supervise`: respawn of killed followers, stop of the
team when a node fails, SIGKILL of what still runs ``grace`` seconds after a stop); and keeps the
exit codes, the logs and the bag.

Every node process dies with its launcher: it gets SIGTERM (a clean stop: the bag is closed) when
the thread that started it ends, even by SIGKILL (Linux ``PR_SET_PDEATHSIG``). So start a team from
a thread that lives as long as the team, the main thread as a rule.

The launcher is the only source of a node's stop signal: each node runs in a process group of its
own (a terminal's Ctrl-C reaches the launcher alone, which stops the team) and gets SIGINT once,
never twice: Python restores the default action (death) as it exits, so a second SIGINT during a
clean exit would turn exit code 0 into 130. A node starts with SIGINT ignored, as a shell's
background job does, until it installs its own handler; the launcher sends its SIGINT only once
the node no longer ignores it (:func:`ignores`), so a stop in the first seconds of a node's
start-up (interpreter, imports) is heard too.

No ROS library is loaded here; only the ready checks (:meth:`Team.start_ready`,
:meth:`Team.start_stepping`) use rclpy, through :mod:`multiagent_ptc.nodes.graph_probe`.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import threading
import time

from .domain import DISCOVERY_RANGE, fresh_domain, node_env
from ..core.timekeeping import EXIT_LATE

# node module (multiagent_ptc.nodes.<module>) -> its console script (setup.py)
NODE_EXECUTABLES = {
    'leader': 'leader',
    'follower': 'follower',
    'host': 'follower_host',
    'recorder': 'recorder',
}

# the directory that holds this copy of the package: first on the nodes' PYTHONPATH (unless it is
# the interpreter's own site-packages), so that the nodes run the launcher's code
PACKAGE_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

PR_SET_PDEATHSIG = 1  # linux/prctl.h
POLL = 0.05  # seconds between two looks at the processes


def own_pythonpath() -> str | None:
    return (
        None
        if os.path.basename(PACKAGE_ROOT) in ('site-packages', 'dist-packages')
        else PACKAGE_ROOT
    )


def wait_stepping(
    domain: int, agents: int, sim_time: float = 0.2, timeout: float = 120.0, namespace: str = '/'
) -> None:
    """
    Wait until each of ``agents`` followers in ``domain`` published a state of ``sim_time``.

    Start-up is then over (every node up, discovery and matching done), however loaded the
    machine; TimeoutError after ``timeout`` seconds for one follower.
    """
    from ..nodes.common import in_namespace, state_topic
    from ..nodes.graph_probe import GraphProbe

    probe = GraphProbe(domain)
    try:
        for i in range(1, agents + 1):
            probe.wait_for_stamp(in_namespace(state_topic(i), namespace), sim_time, timeout)
    finally:
        probe.close()


def failure_kind(returncode: int) -> str:
    """Return what a node's exit code says beyond failing (``': did not keep time'`` for 4)."""
    return ': did not keep time' if returncode == EXIT_LATE else ''


def exit_code(returncode: int) -> int:
    """Return a Popen return code as a shell shows it: 128 + N for a death by signal N."""
    return 128 - returncode if returncode < 0 else returncode


def die_with_parent(sig: int = signal.SIGTERM, node: bool = False):
    """
    Return a ``preexec_fn`` that makes the child receive ``sig`` when its starter ends.

    The starter: the thread that started it (Linux; None elsewhere); for a ``node`` also a process
    group of its own and SIGINT ignored (see the module docstring). libc's functions are looked up
    here, before the fork: the child only calls them.
    """
    if not sys.platform.startswith('linux'):
        return None
    libc = ctypes.CDLL(None, use_errno=True)
    prctl, set_handler, setpgid = libc.prctl, libc.signal, libc.setpgid
    set_handler.restype, set_handler.argtypes = ctypes.c_void_p, (ctypes.c_int, ctypes.c_void_p)
    parent = os.getpid()

    def hook():
        if node:
            setpgid(0, 0)
            set_handler(int(signal.SIGINT), int(signal.SIG_IGN))
        prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
        if os.getppid() != parent:  # the parent died before the prctl took effect
            os._exit(128 + int(sig))

    return hook


def ignores(pid: int, sig: int) -> bool:
    """Whether process ``pid`` ignores ``sig`` now (Linux: /proc; False where unknown)."""
    try:
        with open(f'/proc/{pid}/status', encoding='ascii') as f:
            for line in f:
                if line.startswith('SigIgn:'):
                    return bool(int(line.split()[1], 16) >> (int(sig) - 1) & 1)
    except (OSError, ValueError):
        pass
    return False


def find_executables() -> str | None:
    """
    Return the directory of the package's node console scripts that belong to this launcher.

    Next to the running ``team`` script (an install space's lib/multiagent_ptc, a venv's bin) or in
    the running venv's bin. None: run the nodes as modules of this interpreter.
    """
    candidates = []
    if sys.argv and sys.argv[0]:
        candidates.append(os.path.dirname(os.path.abspath(sys.argv[0])))
    if sys.prefix != sys.base_prefix:
        candidates.append(os.path.join(sys.prefix, 'bin'))
    for d in candidates:
        if all(os.access(os.path.join(d, exe), os.X_OK) for exe in NODE_EXECUTABLES.values()):
            return d
    return None


def host_blocks(agents: int, hosts: int) -> list[list[int]]:
    """
    Split followers 1..agents into ``hosts`` blocks of consecutive numbers.

    The sizes differ by at most one.
    """
    return [
        list(range((g - 1) * agents // hosts + 1, g * agents // hosts + 1))
        for g in range(1, hosts + 1)
    ]


def agents_parameter(group: list[int]) -> str:
    """
    Return a follower_host's ``agents`` parameter for ``group``.

    ``lo-hi`` for consecutive numbers.
    """
    if len(group) > 1 and group == list(range(group[0], group[-1] + 1)):
        return f'{group[0]}-{group[-1]}'
    return ','.join(map(str, group))


class _Prefixer:
    """Copies a node's output to ours line by line, each line prefixed with ``[name] ``."""

    lock = threading.Lock()

    def __init__(self, name: str, stream, sink):
        self.prefix = f'[{name}] '.encode()
        self.thread = threading.Thread(target=self._pump, args=(stream, sink), daemon=True)
        self.thread.start()

    def _pump(self, stream, sink) -> None:
        with stream:
            for line in iter(stream.readline, b''):
                with self.lock:
                    sink.write(self.prefix + line)
                    sink.flush()


class Team:
    """
    One team of node processes from ``scenario``.

    ``workdir``: where the logs (``<name>.log``) and, unless ``bag`` is given, the bag (``bag``)
    go. ``output``: ``"logs"`` (each node's stdout and stderr to its log) or ``"prefix"`` (to ours,
    each line prefixed with ``[name] ``). ``hosts``: run the followers in follower_host processes,
    one per group of follower numbers (``host_<g>``, g = 1, 2, ...), instead of one process each.
    ``params``: ROS parameters of every node. ``executables``: the directory of the node console
    scripts (:func:`find_executables`); None runs ``python -m multiagent_ptc.nodes.<module>``.
    ``discovery``: the ROS discovery range; ``env``: more environment variables for every node.
    ``namespace``: the ROS namespace of every node (``-r __ns:=``), hence of every topic of the
    team (``nodes.common.check_namespace``: ``team_a`` is ``/team_a``; None: the root, today's
    names).
    """

    def __init__(
        self,
        scenario: str,
        workdir: str | None = None,
        mode: str = 'lockstep',
        record: bool = True,
        domain: int | None = None,
        params: dict | None = None,
        hosts: list[list[int]] | None = None,
        bag: str | None = None,
        output: str = 'logs',
        executables: str | None = None,
        discovery: str = DISCOVERY_RANGE,
        env: dict | None = None,
        namespace: str | None = None,
    ):
        from multiagent_ptc.core import scenario as scenario_mod
        from multiagent_ptc.nodes.common import check_namespace

        if output not in ('logs', 'prefix') or (output == 'logs' and workdir is None):
            raise ValueError("output must be 'prefix', or 'logs' with a workdir")
        self.scenario = scenario
        self.workdir = workdir
        self.mode = mode
        self.record = record
        self.domain = domain or fresh_domain()
        self.params = dict(params or {})
        self.bag = bag or os.path.join(workdir, 'bag')
        self.hosts = hosts
        self.output = output
        self.executables = executables
        self.discovery = discovery
        self.extra_env = dict(env or {})
        self.procs: dict[str, subprocess.Popen] = {}
        self.codes: dict[str, int] = {}
        self.launches: dict[
            str, tuple[list[str], dict]
        ] = {}  # name -> (argv, env), to start it again
        self._prefixers: list[_Prefixer] = []
        self.stop_requested = False
        self._signalled: set[tuple[int, int]] = set()  # (pid, signal) delivered
        self.sc = scenario_mod.load(scenario)
        self.namespace = check_namespace(namespace, self.sc.agents)

    # -- what a node process runs -------------------------------------------------------------

    def env(self) -> dict:
        """Return the environment of every node (the domain policy's, plus ``env``)."""
        return node_env(
            self.domain, discovery=self.discovery, pythonpath=own_pythonpath(), **self.extra_env
        )

    def node_env(self, name: str) -> dict:
        """Return the environment of node process ``name`` (subclasses: per node)."""
        return self.env()

    def wrap(self, name: str, argv: list[str], env: dict) -> list[str]:
        """
        Return the command line that runs ``argv`` for node process ``name`` (subclasses.

        In a namespace).
        """
        return argv

    def _args(self, module: str, extra: dict) -> list[str]:
        p = {
            **extra,
            'scenario': self.scenario,
            'mode': self.mode,
            **self.params,
            'record': 'true' if self.record else 'false',
        }
        out = ['--ros-args']
        if self.namespace != '/':  # global: every node of the process, a host's followers too
            out += ['-r', f'__ns:={self.namespace}']
        if module != 'host':  # one node: its name on the command line (a host's are follower_<i>)
            out += [
                '-r',
                '__node:=' + (f'follower_{extra["agent_id"]}' if module == 'follower' else module),
            ]
        for k, v in p.items():
            out += ['-p', f'{k}:={v}']
        return out

    def command(self, module: str, extra: dict) -> list[str]:
        if self.executables:
            return [
                os.path.join(self.executables, NODE_EXECUTABLES[module]),
                *self._args(module, extra),
            ]
        return [sys.executable, '-m', f'multiagent_ptc.nodes.{module}', *self._args(module, extra)]

    # -- starting -------------------------------------------------------------------------------

    def start_node(self, name: str, module: str, extra: dict | None = None) -> subprocess.Popen:
        env = self.node_env(name)
        self.launches[name] = (self.wrap(name, self.command(module, extra or {}), env), env)
        return self._spawn(name)

    def _spawn(self, name: str, again: bool = False) -> subprocess.Popen:
        argv, env = self.launches[name]
        common = {
            'env': env,
            'stdin': subprocess.DEVNULL,
            'preexec_fn': die_with_parent(node=True),
        }
        if self.output == 'logs':
            with open(os.path.join(self.workdir, f'{name}.log'), 'ab' if again else 'wb') as log:
                proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, **common)
        else:
            proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, **common)
            self._prefixers += [
                _Prefixer(name, proc.stdout, sys.stdout.buffer),
                _Prefixer(name, proc.stderr, sys.stderr.buffer),
            ]
        self.procs[name] = proc
        return proc

    def start_recorder(self) -> None:
        if self.record:
            self.start_node('recorder', 'recorder', {'bag': self.bag})

    def start_followers(self) -> None:
        if self.hosts:
            for g, group in enumerate(self.hosts, 1):
                self.start_node(f'host_{g}', 'host', {'agents': agents_parameter(group)})
        else:
            for i in range(1, self.sc.agents + 1):
                self.start_node(f'follower_{i}', 'follower', {'agent_id': i})

    def start_leader(self) -> None:
        self.start_node('leader', 'leader')

    def start(self) -> 'Team':
        self.start_recorder()
        self.start_followers()
        self.start_leader()
        return self

    def node_names(self) -> list[str]:
        """Return the ROS node names of the team (a host's followers are nodes follower_<i>)."""
        if not self.hosts:
            return list(self.procs)
        return [n for n in self.procs if not n.startswith('host_')] + [
            f'follower_{i}' for g in self.hosts for i in g
        ]

    # -- ready checks (rclpy) -----------------------------------------------------------------

    def start_ready(self, inspect=None, timeout: float = 60.0):
        """
        Start the team and wait until every node is visible in the ROS graph (ready).

        ``inspect(probe)`` runs while the team runs and the probe is open (active checks); its
        result is returned. It runs twice: first while the followers wait for the leader (started
        only then), so that a short run cannot end before the probe has seen them whole, and
        again with the leader; :meth:`GraphProbe.observe` keeps what the first look saw.
        """
        from ..nodes.graph_probe import GraphProbe

        self.start_recorder()
        self.start_followers()
        probe = GraphProbe(self.domain)
        try:
            probe.wait_for_nodes(self.node_names(), timeout=timeout, namespace=self.namespace)
            if inspect is not None:
                inspect(probe)
            self.start_leader()
            probe.wait_for_nodes(self.node_names(), timeout=timeout, namespace=self.namespace)
            return inspect(probe) if inspect is not None else None
        finally:
            probe.close()

    def start_stepping(self, sim_time: float = 0.2, timeout: float = 120.0) -> None:
        """
        Start the team and wait until it runs.

        Every follower has published a state of simulated time >= ``sim_time`` (discovery and
        matching are over; on a loaded machine that takes a while).
        """
        self.start()
        try:
            wait_stepping(self.domain, self.sc.agents, sim_time, timeout, self.namespace)
        except TimeoutError as exc:  # say what the nodes said
            codes = {n: p.poll() for n, p in self.procs.items()}
            raise TimeoutError(f'{exc}; the nodes: {self.logs(codes=codes)}') from None

    # -- watching and stopping ----------------------------------------------------------------

    def log(self, name: str) -> str:
        with open(
            os.path.join(self.workdir, f'{name}.log'), encoding='utf-8', errors='replace'
        ) as f:
            return f.read()

    def logs(self, names=None, tail: int = 1500, codes: dict[str, int] | None = None) -> str:
        """
        Return the end of each node's log (of ``names``, default every node), a section each.

        A string, not a dict: an assertion message shows it whole (pytest cuts a dict's repr).
        """
        codes = codes or {}
        return ''.join(
            f'\n--- {n}' + (f' (exit code {codes[n]})' if n in codes else '') + ':\n'
            + self.log(n)[-tail:]
            for n in (self.procs if names is None else names)
        )

    def failures(self, codes: dict[str, int], tail: int = 1500) -> str:
        """Each node of ``codes`` that did not exit 0: its exit code and the end of its log."""
        return self.logs([n for n, c in codes.items() if c], tail, codes)

    def wait(self, timeout: float) -> dict[str, int]:
        """
        Wait for every process to exit by itself.

        Kill the rest after ``timeout``; return exit codes.
        """
        deadline = time.monotonic() + timeout
        for name, proc in self.procs.items():
            try:
                self.codes[name] = proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        hung = [n for n in self.procs if n not in self.codes]
        if hung:
            self.stop()
        return self.codes

    def signal_all(self, sig=signal.SIGINT) -> None:
        """
        Send ``sig`` to every live process that has not had it and does not ignore it now.

        A node still starting up ignores it (see the module docstring); call again for the others.
        """
        for proc in self.procs.values():
            if (
                proc.poll() is None
                and (proc.pid, sig) not in self._signalled
                and not ignores(proc.pid, sig)
            ):
                proc.send_signal(sig)
                self._signalled.add((proc.pid, sig))

    def stop(self, sig=signal.SIGINT, grace: float = 15.0) -> dict[str, int]:
        """
        Send ``sig`` to every live process (:meth:`signal_all`), wait, then SIGKILL the rest.

        What still hangs after ``grace`` seconds gets SIGKILL (exit code -9 recorded).
        """
        deadline = time.monotonic() + grace
        while time.monotonic() < deadline and any(p.poll() is None for p in self.procs.values()):
            self.signal_all(sig)
            time.sleep(POLL)
        for name, proc in self.procs.items():
            if proc.poll() is None:
                proc.kill()
            self.codes[name] = proc.wait()
        return self.codes

    def request_stop(self) -> None:
        """
        Ask :meth:`supervise` to stop the team.

        Safe in a signal handler: it only sets a flag.
        """
        self.stop_requested = True

    def supervise(self, respawn: int = 0, grace: float = 20.0, report=None) -> list[str]:
        """
        Watch the started team until every process has exited.

        Return the failures (``"<name> (exit code <c>)"``).

        A follower or host killed by a signal is started again with the same command line, up to
        ``respawn`` times each (it resumes from its checkpoint), unless the team is stopping. The
        first failure (an exit code other than 0) and :meth:`request_stop` stop the team: SIGINT to
        every live process (:meth:`signal_all`), and SIGKILL to what still runs ``grace`` seconds
        later. ``report(text)``
        hears of every restart, stop and kill.
        """
        say = report or (lambda text: None)
        respawned: dict[str, int] = {}
        failed: list[str] = []
        kill_at = None

        def stop_all():
            nonlocal kill_at
            say('stopping the team')
            kill_at = time.monotonic() + grace

        while True:
            if self.stop_requested and kill_at is None:
                stop_all()
            live = 0
            for name, proc in list(self.procs.items()):
                rc = proc.poll()
                if rc is None:
                    live += 1
                    continue
                if name in self.codes:
                    continue
                if (
                    rc < 0
                    and name.startswith(('follower_', 'host_'))
                    and respawned.get(name, 0) < respawn
                    and kill_at is None
                    and not self.stop_requested
                ):
                    respawned[name] = respawned.get(name, 0) + 1
                    say(
                        f'{name} died (exit code {exit_code(rc)}); '
                        f'restarting it (respawn {respawned[name]}/{respawn})'
                    )
                    self._spawn(
                        name, again=True
                    )  # the same command line: it resumes from its checkpoint
                    live += 1
                    continue
                self.codes[name] = rc
                if rc != 0:
                    failed.append(f'{name} (exit code {exit_code(rc)}{failure_kind(rc)})')
                    if kill_at is None and rc != EXIT_LATE:  # a late follower ran to its end
                        stop_all()
            if not live:
                break
            if kill_at is not None:
                self.signal_all(signal.SIGINT)
            if kill_at is not None and time.monotonic() > kill_at:
                for name, proc in self.procs.items():
                    if proc.poll() is None:
                        say(f'{name} still running {grace:g} s after the stop: killed')
                        proc.kill()
                kill_at = float('inf')
            time.sleep(POLL)
        self.close()
        return failed

    def close(self, timeout: float = 5.0) -> None:
        """Wait until the prefixed output of the exited nodes is copied (their last lines)."""
        deadline = time.monotonic() + timeout
        for p in self._prefixers:
            p.thread.join(max(0.0, deadline - time.monotonic()))
