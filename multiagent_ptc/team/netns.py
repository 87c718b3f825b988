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
A private network of Linux network namespaces for tests.

"hosts" joined by a bridge, on this machine.

``PrivateNet(n)`` creates n host namespaces and one hub namespace that holds a bridge; each host
has one veth pair, ``eth0`` in the host (address 10.231.<subnet>.<k+1>/24) and ``p<k>`` on the
bridge in the hub. Everything lives inside namespaces created here: the machine's own interfaces,
addresses and routes are never touched, and no namespace has a route off the machine (no default
route, no NAT, no link to the host's network namespace), so whatever DDS sends inside stays inside.

Names are ``ptcmh-<pid>-<seq>-...`` (``ptcmh``: this project's many-hosts tests; other helpers use
other prefixes). :meth:`PrivateNet.close` kills what still runs in the namespaces and deletes them;
:func:`clean_leftovers` deletes the namespaces of an earlier run whose process is gone (a crashed
or killed pytest). ``unavailable()`` says why namespaces cannot be made here (not root, no
CAP_NET_ADMIN or CAP_SYS_ADMIN, no ``ip``, no veth or bridge support), or None. With
``multicast=False`` the hosts' links cannot send multicast at all (the flag off, no multicast
route).
"""

from __future__ import annotations

import itertools
import json
import os
import re
import shutil
import signal
import subprocess
import time

PREFIX = 'ptcmh'
_NAME = re.compile(rf'^{PREFIX}-(\d+)-')
_seq = itertools.count()


class NetnsError(RuntimeError):
    pass


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    res = subprocess.run(['ip', *args], capture_output=True, text=True, timeout=30)
    if check and res.returncode != 0:
        raise NetnsError(
            f'ip {" ".join(args)}: '
            f'{(res.stderr or res.stdout).strip() or f"exit {res.returncode}"}'
        )
    return res


def list_namespaces() -> list[str]:
    res = _ip('netns', 'list', check=False)
    return [line.split()[0] for line in res.stdout.splitlines() if line.strip()]


def _kill_and_delete(ns: str) -> None:
    """Kill every process still inside ``ns`` (processes a test started there) and delete it."""
    res = _ip('netns', 'pids', ns, check=False)
    pids = [int(p) for p in res.stdout.split() if p.isdigit()]
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    for pid in pids:  # until dead (a zombie has left the namespace; its parent reaps it, not us:
        deadline = time.monotonic() + 5  # a Popen must still get its exit status)
        while time.monotonic() < deadline and _running(pid):
            time.sleep(0.02)
    _ip('netns', 'delete', ns, check=False)  # its veth ends and the bridge go with it


def _running(pid: int) -> bool:
    try:
        with open(f'/proc/{pid}/stat', encoding='ascii', errors='replace') as f:
            return f.read().rpartition(')')[2].split()[0] != 'Z'
    except OSError:
        return False


def pid_alive(pid: int) -> bool:
    """Whether a process with this pid exists (also when it belongs to someone else)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_leftovers() -> list[str]:
    """Delete the ``ptcmh-`` namespaces of runs whose process is gone; returns their names."""
    gone = []
    for ns in list_namespaces():
        m = _NAME.match(ns)
        if m and int(m.group(1)) != os.getpid() and not pid_alive(int(m.group(1))):
            _kill_and_delete(ns)
            gone.append(ns)
    return gone


def _has_net_admin() -> str:
    try:
        with open('/proc/self/status', encoding='ascii') as f:
            eff = next(int(ln.split()[1], 16) for ln in f if ln.startswith('CapEff:'))
        return 'yes' if eff >> 12 & 1 else 'no'  # CAP_NET_ADMIN is capability 12
    except (OSError, StopIteration, ValueError):
        return 'unknown'


_unavailable: list[str | None] = []


def unavailable() -> str | None:
    """
    Why private namespaces cannot be made here, or None.

    The reason to skip with. Tried once.
    """
    if _unavailable:
        return _unavailable[0]
    reason = None
    if shutil.which('ip') is None:
        reason = "no 'ip' command (iproute2) on this machine"
    else:
        try:
            clean_leftovers()
            PrivateNet(
                1, subnet=254
            ).close()  # netns, a bridge, a veth pair: all that the tests need
        except (NetnsError, OSError, subprocess.TimeoutExpired) as exc:
            who = 'root' if os.geteuid() == 0 else f'uid {os.geteuid()}, not root'
            reason = (
                f'cannot create network namespaces here ({who}, CAP_NET_ADMIN {_has_net_admin()}; '
                f'needs CAP_NET_ADMIN and CAP_SYS_ADMIN, veth and bridge support): {exc}'
            )
    _unavailable.append(reason)
    return reason


class PrivateNet:
    """n host namespaces on one private bridge (see the module docstring)."""

    def __init__(self, n: int, subnet: int | None = None, multicast: bool = True):
        self.n = n
        self.tag = f'{PREFIX}-{os.getpid()}-{next(_seq)}'
        # any subnet would do (each network is sealed in its own namespaces); 10.231.x.0/24 avoids
        # confusion with the machine's networks in logs
        self.subnet = subnet if subnet is not None else 1 + os.getpid() % 250
        self.hub = f'{self.tag}-hub'
        self.hosts = [f'{self.tag}-h{k}' for k in range(n)]
        self.addresses = [f'10.231.{self.subnet}.{k + 1}' for k in range(n)]
        self.multicast = multicast
        self._made: list[str] = []
        try:
            self._build()
        except BaseException:
            self.close()
            raise

    def _build(self) -> None:
        for ns in (self.hub, *self.hosts):
            _ip('netns', 'add', ns)
            self._made.append(ns)
            _ip('-n', ns, 'link', 'set', 'lo', 'up')
        # the bridge: no address (the hub is no host), nothing attached but the hosts' ports;
        # snooping off so that multicast floods to every port as on a plain switch
        _ip('-n', self.hub, 'link', 'add', 'br0', 'type', 'bridge', 'mcast_snooping', '0')
        _ip('-n', self.hub, 'link', 'set', 'br0', 'up')
        for k, ns in enumerate(self.hosts):
            port = f'p{k}'
            # created inside the hub with its peer moved straight into the host: nothing ever
            # appears in the machine's own namespace
            _ip(
                '-n',
                self.hub,
                'link',
                'add',
                port,
                'type',
                'veth',
                'peer',
                'name',
                'eth0',
                'netns',
                ns,
            )
            _ip('-n', self.hub, 'link', 'set', port, 'master', 'br0')
            _ip('-n', self.hub, 'link', 'set', port, 'up')
            _ip('-n', ns, 'addr', 'add', f'{self.addresses[k]}/24', 'dev', 'eth0')
            _ip('-n', ns, 'link', 'set', 'eth0', 'multicast', 'on' if self.multicast else 'off')
            _ip('-n', ns, 'link', 'set', 'eth0', 'up')
            if self.multicast:
                # multicast (DDS discovery: 239.255.0.1) goes out on the bridge; still no default
                # route
                _ip('-n', ns, 'route', 'add', '224.0.0.0/4', 'dev', 'eth0')

    def routes(self, k: int) -> list[str]:
        return [
            r
            for r in _ip('-n', self.hosts[k], 'route', 'show', 'table', 'all').stdout.splitlines()
            if r.strip()
        ]

    def links(self, k: int) -> list[str]:
        return [
            ln['ifname']
            for ln in json.loads(_ip('-j', '-n', self.hosts[k], 'link', 'show').stdout)
        ]

    def counters(self, k: int) -> dict[str, int]:
        """
        Counters of host k's port on the bridge.

        ``rx_*`` what host k sent into the bridge, ``tx_*`` what the bridge delivered to host k.
        """
        info = json.loads(_ip('-j', '-s', '-n', self.hub, 'link', 'show', f'p{k}').stdout)[0][
            'stats64'
        ]
        return {
            'rx_packets': info['rx']['packets'],
            'rx_bytes': info['rx']['bytes'],
            'tx_packets': info['tx']['packets'],
            'tx_bytes': info['tx']['bytes'],
        }

    def exec_argv(self, k: int, argv: list[str], env: dict) -> list[str]:
        """
        Return the argv that runs ``argv`` in host k.

        With exactly ``env``: nothing inherited.
        """
        return [
            'ip',
            'netns',
            'exec',
            self.hosts[k],
            'env',
            '-i',
            *[f'{a}={b}' for a, b in env.items()],
            *argv,
        ]

    def close(self) -> None:
        for ns in reversed(self._made):
            _kill_and_delete(ns)
        self._made.clear()

    def __enter__(self) -> 'PrivateNet':
        return self

    def __exit__(self, *exc) -> None:
        self.close()
