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
A lossy network for real DDS traffic: a network namespace of our own, with nftables dropping UDP.

netem is not in this kernel, so the loss is an nftables rule, ``numgen random mod 100 < P drop``,
on the output hook of a network namespace that has nothing but its loopback interface. Every
process of the run is started inside it (``ip netns exec``) with Fast DDS restricted to its UDPv4
transport (``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``; processes on one host otherwise exchange data
through shared memory, which no packet filter sees, and /dev/shm is common to all namespaces) and
SUBNET discovery (for LOCALHOST rmw_fastrtps installs shared memory itself; see
:meth:`LossyNamespace.env`). So every DDS packet between two processes — discovery, data,
heartbeats, acknacks — crosses the rule once, and nothing can leave the machine: the namespace has
no other interface and no route out.

Needs root (CAP_NET_ADMIN), ``ip`` (iproute2) and ``nft`` (Debian: ``apt-get install nftables``);
:func:`unavailable` says why not, for a clean skip. :class:`NamespacedTeam` is the launcher's Team
with every process inside a namespace. Used by test/test_lossy_links.py,
benchmarks/lossy_latency.py and benchmarks/lossy_team.py; it touches only the namespaces it creates
(``mptc-lossy-<pid>-<n>``).
"""

from __future__ import annotations

import itertools
import os
import re
import shutil
import signal
import subprocess

from .launcher import Team
from .netns import pid_alive

PREFIX = 'mptc-lossy-'
_count = itertools.count()


def _run(args, check=True, stdin=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        args, check=check, capture_output=True, text=True, input=stdin, timeout=30
    )


def _remove_stale() -> None:
    """
    Remove the namespaces of this helper that a process left behind.

    The process died (SIGKILL) before its clean-up.
    """
    res = _run(['ip', 'netns', 'list'], check=False)
    for line in res.stdout.splitlines():
        name = line.split()[0] if line.split() else ''
        m = re.fullmatch(re.escape(PREFIX) + r'(\d+)-\d+', name)
        if m and not pid_alive(int(m.group(1))):
            _run(['ip', 'netns', 'del', name], check=False)


def unavailable() -> str | None:
    """None if a lossy namespace can be made here, else the reason (for pytest.skip)."""
    for tool, package in (('ip', 'iproute2'), ('nft', 'nftables')):
        if shutil.which(tool) is None:
            return f"'{tool}' is not installed (Debian: apt-get install {package})"
    try:
        with LossyNamespace(loss_percent=0):
            pass
    except (OSError, subprocess.SubprocessError) as exc:
        detail = getattr(exc, 'stderr', '') or str(exc)
        return (
            'cannot create a network namespace with an nftables rule here: '
            f'{detail.strip().splitlines()[-1:]}'
        )
    return None


RULESET = """
table inet mptc_lossy {{
    chain out {{
        type filter hook output priority 0; policy accept;
        meta l4proto udp counter
        meta l4proto udp numgen random mod 100 < {percent} counter drop
    }}
}}
"""


class LossyNamespace:
    """``with LossyNamespace(20) as ns: subprocess.Popen(ns.command([...]), env=ns.env(base))``."""

    def __init__(self, loss_percent: int = 20):
        if not 0 <= int(loss_percent) < 100:
            raise ValueError('loss_percent must be in 0..99')
        self.percent = int(loss_percent)
        self.name = f'{PREFIX}{os.getpid()}-{next(_count)}'
        self.created = False

    def __enter__(self) -> 'LossyNamespace':
        _remove_stale()
        _run(['ip', 'netns', 'add', self.name])
        self.created = True
        try:
            # loopback only, with multicast (SPDP) routed to it: SUBNET discovery never leaves the
            # namespace
            _run(['ip', '-n', self.name, 'link', 'set', 'lo', 'up', 'multicast', 'on'])
            _run(['ip', '-n', self.name, 'route', 'add', '224.0.0.0/4', 'dev', 'lo'])
            self._nft(['-f', '-'], stdin=RULESET.format(percent=self.percent))
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """
        Kill what still runs inside and delete the namespace.

        What runs inside: processes a test started there.
        """
        if self.created:
            res = _run(['ip', 'netns', 'pids', self.name], check=False)
            for pid in (int(p) for p in res.stdout.split() if p.isdigit()):
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            _run(['ip', 'netns', 'del', self.name], check=False)
            self.created = False

    def _nft(self, args, stdin=None) -> str:
        return _run(['ip', 'netns', 'exec', self.name, 'nft', *args], stdin=stdin).stdout

    def command(self, argv: list[str]) -> list[str]:
        """``argv`` run inside the namespace."""
        return ['ip', 'netns', 'exec', self.name, *argv]

    @staticmethod
    def env(base: dict, shm: bool = False) -> dict:
        """
        Return ``base`` with Fast DDS on UDPv4 only (unless ``shm``).

        Discovering the namespace's subnet.

        Not LOCALHOST: for that range rmw_fastrtps installs its own transports, UDPv4 on 127.0.0.1
        *and* shared memory, whatever FASTDDS_BUILTIN_TRANSPORTS says (measured: with LOCALHOST not
        one data packet crossed the filter). SUBNET inside this namespace is as confined: its only
        interface is the loopback.
        """
        env = dict(base)
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
        env.pop('ROS_STATIC_PEERS', None)
        if shm:
            env.pop('FASTDDS_BUILTIN_TRANSPORTS', None)
        else:
            env['FASTDDS_BUILTIN_TRANSPORTS'] = 'UDPv4'
        return env

    def counters(self) -> dict:
        """UDP packets seen on the output hook and how many the rule dropped, so far."""
        text = self._nft(['list', 'table', 'inet', 'mptc_lossy'])
        counts = [int(n) for n in re.findall(r'counter packets (\d+)', text)]
        return {'udp_packets': counts[0], 'dropped': counts[1]}


class NamespacedTeam(Team):
    """
    A Team with every process inside ``ns`` (a LossyNamespace), on UDP only.

    With the Fast DDS XML ``profile`` (None: Fast DDS's defaults).
    """

    def __init__(self, *args, ns: LossyNamespace, profile: str | None = None, **kwargs):
        super().__init__(*args, **kwargs)
        self.ns = ns
        self.profile = profile

    def env(self) -> dict:
        env = self.ns.env({**super().env(), 'SKIP_DEFAULT_XML_FILE': '1'})
        env.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
        if self.profile:
            env['FASTRTPS_DEFAULT_PROFILES_FILE'] = self.profile
        return env

    def wrap(self, name: str, argv: list[str], env: dict) -> list[str]:
        return self.ns.command(argv)
