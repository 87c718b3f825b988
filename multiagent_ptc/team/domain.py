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
The ROS-domain policy of everything this package starts.

Which domain, which discovery range, which environment a node process gets.

- Discovery stays on this machine: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, unless the user set
  a range explicitly (:func:`discovery_range`).
- The domain is the user's ``ROS_DOMAIN_ID`` if given (:func:`resolve_domain`), else a free one
  from :data:`SAFE_DOMAINS` (:func:`fresh_domain`).
- A node's environment (:func:`node_env`) has neither ``LD_LIBRARY_PATH`` nor
  ``_ROS_WHEELS_BOOTSTRAP_COMPLETE``: the ROS wheels' ``.pth`` re-execs Python with its own library
  path and sets the guard variable, so a child handed both would skip its own bootstrap and load
  the parent's libraries (wrong ones if it belongs to another venv).

No rclpy here: the launcher and the tests use this before any ROS library is loaded.
"""

from __future__ import annotations

import os
import random
import re
import sys
import time

DISCOVERY_RANGE = 'LOCALHOST'

# Fast DDS's (and the RTPS standard's) port mapping: domain d owns the UDP ports PORT_BASE +
# DOMAIN_GAIN * d ... + DOMAIN_GAIN - 1 (discovery and user traffic of its participants)
PORT_BASE, DOMAIN_GAIN = 7400, 250
# Fast DDS's shared-memory transport: a port's segment is the file fastrtps_port<port> here, which
# starts with boost.interprocess's state word (2: initialised)
SHM_DIR = '/dev/shm'
SHM_PORT_PREFIX = 'fastrtps_port'
SHM_PORT_FILE = re.compile(re.escape(SHM_PORT_PREFIX) + r'(\d+)')
SEGMENT_INITIALISED = 2

# Only 1..101 and 215..232: the ports of domains 102..214 fall in Linux's ephemeral port range
# (32768..60999), where another program's socket can take a discovery port and discovery fails
# (seen with domains 120..230). Not 0: the domain of every ROS process started without one.
SAFE_DOMAINS = tuple(range(1, 102)) + tuple(range(215, 233))

# the variables a child must not inherit (see the module docstring)
BOOTSTRAP_VARIABLES = ('LD_LIBRARY_PATH', '_ROS_WHEELS_BOOTSTRAP_COMPLETE')

#: ``i/n`` (0 <= i < n): this process and its children take their fresh domains from share i of n
#: of :data:`SAFE_DOMAINS` only (every n-th, from the i-th). Parallel test workers each get one
#: share, so two of them choosing at the same moment, before either has bound a port, never pick
#: the same domain.
DOMAIN_SHARE = 'MULTIAGENT_PTC_DOMAIN_SHARE'

_used: set[int] = set()


def domain_share(environ=None) -> tuple[int, ...]:
    """Return the domains :func:`fresh_domain` chooses from (:data:`DOMAIN_SHARE`, else all)."""
    text = (os.environ if environ is None else environ).get(DOMAIN_SHARE, '').strip()
    if not text:
        return SAFE_DOMAINS
    i, sep, n = text.partition('/')
    if not (sep and i.isdigit() and n.isdigit() and 0 <= int(i) < int(n) <= len(SAFE_DOMAINS)):
        from ..core.errors import ConfigError

        raise ConfigError(
            DOMAIN_SHARE, f'must be i/n with 0 <= i < n <= {len(SAFE_DOMAINS)}', text
        )
    return SAFE_DOMAINS[int(i)::int(n)]


def bound_udp_ports() -> set[int]:
    """Return the local UDP ports with a socket bound on this machine (this network namespace)."""
    ports = set()
    for table in ('/proc/net/udp', '/proc/net/udp6'):
        try:
            with open(table, encoding='ascii') as f:
                next(f, None)
                for line in f:
                    fields = line.split()
                    if len(fields) > 1 and ':' in fields[1]:
                        ports.add(int(fields[1].rsplit(':', 1)[1], 16))
        except OSError:
            continue
    return ports


def unready_shm_ports(directory: str = SHM_DIR) -> set[int]:
    """
    Return the ports whose Fast DDS shared-memory segment here was never initialised.

    A process killed while it created its port (a test's SIGKILL, a launcher's after its grace)
    leaves the file without its segment: boost.interprocess, under Fast DDS, then spins for ever in
    every later participant that opens that port (seen: a graph probe of domain 51 at
    ``fastrtps_port20161``, 0 bytes). Its domain is never handed out again on this machine (until
    the file is removed: ``fastdds shm clean``, or a reboot). A segment being created right now
    counts too; its domain is in use anyway.
    """
    ports = set()
    try:
        names = os.listdir(directory)
    except OSError:  # no /dev/shm: no shared-memory transport either
        return ports
    for name in names:
        match = SHM_PORT_FILE.fullmatch(name)
        if match is None:
            continue
        try:
            with open(os.path.join(directory, name), 'rb') as f:
                head = f.read(4)
        except OSError:
            continue
        if len(head) < 4 or int.from_bytes(head, sys.byteorder) != SEGMENT_INITIALISED:
            ports.add(int(match.group(1)))
    return ports


def domain_ports(domain: int) -> range:
    """Return the ports of ``domain`` (its participants' discovery and user traffic)."""
    low = PORT_BASE + DOMAIN_GAIN * domain
    return range(low, low + DOMAIN_GAIN)


def shm_port_file(port: int) -> str:
    """Return the path of the shared-memory segment of Fast DDS's ``port`` here."""
    return os.path.join(SHM_DIR, SHM_PORT_PREFIX + str(port))


def domain_in_use(domain: int, ports: set[int] | None = None) -> bool:
    """Whether a DDS participant (or anything else) holds one of ``domain``'s ports here."""
    ports = bound_udp_ports() if ports is None else ports
    return any(p in domain_ports(domain) for p in ports)


def fresh_domain() -> int:
    """
    Return a free domain of :data:`SAFE_DOMAINS` (of this process's :func:`domain_share`).

    Not the session's ``ROS_DOMAIN_ID``, no socket on its ports, no shared-memory port left
    uninitialised (:func:`unready_shm_ports`), and one this process has not handed out before
    while there is such a one (then the free ones again: a domain whose ports are free has no
    participant left); random among those (so that processes choosing at the same moment rarely
    collide).
    """
    rng = random.Random(os.getpid() * 1000 + time.time_ns() % 1000)
    session = os.environ.get('ROS_DOMAIN_ID', '').strip()
    pool = [d for d in domain_share() if not (session.isdigit() and d == int(session))]
    ports = bound_udp_ports() | unready_shm_ports()
    free = [d for d in pool if not domain_in_use(d, ports)]
    d = rng.choice([d for d in free if d not in _used] or free or pool)
    _used.add(d)
    return d


def resolve_domain(environ=None) -> int:
    """
    Return the user's ``ROS_DOMAIN_ID`` if set, else :func:`fresh_domain`.

    A ConfigError if it is no domain.
    """
    text = (os.environ if environ is None else environ).get('ROS_DOMAIN_ID', '').strip()
    if not text:
        return fresh_domain()
    if not text.isdigit() or not 0 <= int(text) <= SAFE_DOMAINS[-1]:
        from ..core.errors import ConfigError

        raise ConfigError(
            'ROS_DOMAIN_ID', f'must be a whole number in 0..{SAFE_DOMAINS[-1]}', text
        )
    return int(text)


def discovery_range(environ=None) -> str:
    """Return the user's ``ROS_AUTOMATIC_DISCOVERY_RANGE`` if set, else LOCALHOST."""
    return (os.environ if environ is None else environ).get(
        'ROS_AUTOMATIC_DISCOVERY_RANGE'
    ) or DISCOVERY_RANGE


def node_env(
    domain: int | None = None,
    base: dict | None = None,
    discovery: str = DISCOVERY_RANGE,
    pythonpath: str | None = None,
    **extra,
) -> dict:
    """
    Return the environment of a process started here.

    ``base`` (default: ours) without the bootstrap variables, in ``domain`` (default: as in
    ``base``) with the ``discovery`` range, ``pythonpath`` (a directory holding this package) first
    on PYTHONPATH, then ``extra``.
    """
    env = dict(os.environ if base is None else base)
    for var in BOOTSTRAP_VARIABLES:
        env.pop(var, None)
    if pythonpath:
        env['PYTHONPATH'] = pythonpath + os.pathsep + env.get('PYTHONPATH', '')
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = discovery
    if domain is not None:
        env['ROS_DOMAIN_ID'] = str(domain)
    env.update({k: str(v) for k, v in extra.items()})
    return env


def main() -> int:
    """``python -m multiagent_ptc.team.domain``: print the domain a run started now would use."""
    from ..core.errors import ConfigError

    try:
        print(resolve_domain())
    except ConfigError as exc:
        print(f'ros domain: {exc}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
