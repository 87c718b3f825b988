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
Delivery latency of a reliable topic under packet loss.

With Fast DDS's default timing and with config/fastdds_fast_recovery.xml.

A publisher and a subscriber process (rclpy, the team's QoS: reliable, transient local, keep-last
1000; sensor_msgs/JointState of a two-link arm) run inside a network namespace of their own where
nftables drops a share of all UDP packets (multiagent_ptc/team/lossy_net.py; Fast DDS on UDPv4
only, since shared memory would bypass the filter). The publisher sends ``--count`` messages at
``--rate`` Hz, each stamped with the wall clock just before publish; the subscriber notes the wall
clock on receipt.
Latency = receive - send time (one clock: same host). Every case reports how many messages arrived
(reliable: all of them), p50/p99/max latency, and the share of UDP packets the rule dropped.

Needs root, iproute2 and nftables (apt-get install nftables). Prints a table, writes
benchmarks/results/lossy_latency.json.

Usage: python benchmarks/lossy_latency.py [--loss 20] [--rate 100] [--count 1000] [--repeat 1]
                                          [--heartbeats 20,10] [--shm]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

from _common import write_result  # noqa: E402

PROFILE = os.path.join(REPO, 'config', 'fastdds_fast_recovery.xml')
TOPIC = '/bench/lossy'


def _qos():
    from multiagent_ptc.nodes.common import qos_profile

    return qos_profile(1000)


def role_pub(count: int, rate: float, ready: str) -> int:
    import rclpy
    from rclpy.duration import Duration
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node('bench_pub')
    pub = node.create_publisher(JointState, TOPIC, _qos())
    deadline = time.monotonic() + 60
    # both sides matched (the subscriber writes ``ready`` once it sees this publisher): no sample
    # of the measurement waits for discovery, which under loss can take seconds
    while pub.get_subscription_count() < 1 or not os.path.exists(ready):
        if time.monotonic() > deadline:
            print('pub: no subscriber after 60 s', file=sys.stderr)
            return 1
        time.sleep(0.01)
    time.sleep(0.5)
    msg = JointState()
    msg.name = ['joint1', 'joint2']
    msg.position = [0.0, 0.0]
    msg.velocity = [0.0, 0.0]
    msg.effort = [0.0, 0.0]
    period = 1.0 / rate
    t0 = time.monotonic()
    for k in range(count):
        while time.monotonic() < t0 + k * period:
            time.sleep(max(0.0, min(0.001, t0 + k * period - time.monotonic())))
        msg.header.frame_id = str(k)
        now = time.time_ns()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now, 1_000_000_000)
        pub.publish(msg)
    ok = pub.wait_for_all_acked(Duration(seconds=120))
    time.sleep(0.5)
    node.destroy_node()
    rclpy.shutdown()
    return 0 if ok else 1


def role_sub(count: int, out: str, ready: str) -> int:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node('bench_sub')
    lat = {}

    def cb(m):
        now = time.time_ns()
        lat[int(m.header.frame_id)] = (
            now - (m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)
        ) * 1e-9

    sub = node.create_subscription(JointState, TOPIC, cb, _qos())
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    deadline = time.monotonic() + 60 + count / 10 + 120
    while len(lat) < count and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
        if sub.get_publisher_count() > 0 and not os.path.exists(ready):
            open(ready, 'w').close()
    with open(out, 'w', encoding='utf-8') as f:
        json.dump({str(k): v for k, v in lat.items()}, f)
    node.destroy_node()
    rclpy.shutdown()
    return 0


def heartbeat_variant(ms: int) -> str:
    """
    Write the shipped profile with another heartbeat period to a temporary file named after it.

    Returns the file's path.
    """
    with open(PROFILE, encoding='utf-8') as f:
        text = f.read()
    old = '<heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>'
    assert old in text
    text = text.replace(
        old, f'<heartbeatPeriod><sec>0</sec><nanosec>{ms * 1_000_000}</nanosec></heartbeatPeriod>'
    )
    path = os.path.join(
        tempfile.mkdtemp(prefix='lossy_bench_'), f'fast_recovery_heartbeat_{ms}ms.xml'
    )
    with open(path, 'w', encoding='utf-8') as f:
        f.write(text)
    return path


def percentile(values, p):
    s = sorted(values)
    if not s:
        return float('nan')
    idx = min(len(s) - 1, max(0, int(round(p / 100 * (len(s) - 1)))))
    return s[idx]


def run_case(
    loss: int, profile: str | None, rate: float, count: int, domain: int, shm: bool = False
) -> dict:
    from multiagent_ptc.team.domain import node_env
    from multiagent_ptc.team.lossy_net import LossyNamespace

    env = node_env(domain, pythonpath=REPO, SKIP_DEFAULT_XML_FILE=1)
    env.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
    if profile:
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = profile
    work = tempfile.mkdtemp(prefix='lossy_bench_')
    out = os.path.join(work, 'lat.json')
    ready = os.path.join(work, 'ready')
    me = os.path.abspath(__file__)
    with LossyNamespace(loss) as ns:
        env = ns.env(env, shm=shm)
        sub = subprocess.Popen(
            ns.command(
                [
                    sys.executable,
                    me,
                    '--role',
                    'sub',
                    '--count',
                    str(count),
                    '--out',
                    out,
                    '--ready',
                    ready,
                ]
            ),
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
        )
        pub = subprocess.Popen(
            ns.command(
                [
                    sys.executable,
                    me,
                    '--role',
                    'pub',
                    '--count',
                    str(count),
                    '--rate',
                    str(rate),
                    '--ready',
                    ready,
                ]
            ),
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
        )
        t0 = time.monotonic()
        pub_out, _ = pub.communicate(timeout=600)
        sub_out, _ = sub.communicate(timeout=600)
        wall = time.monotonic() - t0
        counters = ns.counters()
    if pub.returncode or sub.returncode:
        raise RuntimeError(
            f'bench processes failed: pub {pub.returncode} {pub_out.decode()[-800:]} '
            f'sub {sub.returncode} {sub_out.decode()[-800:]}'
        )
    with open(out, encoding='utf-8') as f:
        by_index = {int(k): v for k, v in json.load(f).items()}
    lat = list(by_index.values())
    return {
        'loss_percent': loss,
        'profile': os.path.basename(profile) if profile else 'default',
        'transport': 'SHM+UDPv4' if shm else 'UDPv4',
        'rate_hz': rate,
        'sent': count,
        'received': len(lat),
        'p50_s': percentile(lat, 50),
        'p99_s': percentile(lat, 99),
        'max_s': max(lat) if lat else float('nan'),
        'udp_packets': counters['udp_packets'],
        'udp_dropped': counters['dropped'],
        'dropped_share': counters['dropped'] / max(1, counters['udp_packets']),
        'wall_s': wall,
        'over_100ms': sum(1 for v in lat if v > 0.1),
    }


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('--role', choices=('pub', 'sub'))
    ap.add_argument('--out')
    ap.add_argument('--ready')
    ap.add_argument('--loss', type=int, default=20)
    ap.add_argument('--rate', type=float, default=100.0)
    ap.add_argument('--count', type=int, default=1000)
    ap.add_argument('--repeat', type=int, default=1)
    ap.add_argument(
        '--profiles', default=f'default,{PROFILE}', help="comma-separated: 'default' or XML files"
    )
    ap.add_argument(
        '--heartbeats',
        default='',
        help='also the shipped profile with these heartbeat periods [ms], '
        'e.g. 20,10 (written to a temporary file)',
    )
    ap.add_argument(
        '--shm',
        action='store_true',
        help='also a case with shared memory left on (it bypasses the loss)',
    )
    args = ap.parse_args()
    if args.role == 'pub':
        return role_pub(args.count, args.rate, args.ready)
    if args.role == 'sub':
        return role_sub(args.count, args.out, args.ready)

    from multiagent_ptc.core.metrics import format_table
    from multiagent_ptc.team import fresh_domain
    from multiagent_ptc.team.lossy_net import unavailable

    why = unavailable()
    if why:
        print(f'lossy_latency: cannot run here: {why}', file=sys.stderr)
        return 2
    cases = [(0, None, False)]
    for p in args.profiles.split(','):
        cases.append((args.loss, None if p == 'default' else p, False))
    for ms in filter(None, args.heartbeats.split(',')):
        cases.append((args.loss, heartbeat_variant(int(ms)), False))
    if args.shm:
        cases.append((args.loss, None, True))
    rows = []
    for loss, profile, shm in cases:
        runs = []
        for _ in range(args.repeat):
            runs.append(run_case(loss, profile, args.rate, args.count, fresh_domain(), shm))
        row = dict(runs[0])
        for key in ('p50_s', 'p99_s', 'max_s', 'dropped_share', 'wall_s'):
            row[key] = statistics.median(r[key] for r in runs)
        row['received'] = min(r['received'] for r in runs)
        row['runs'] = runs
        rows.append(row)
    table = [
        {
            'profile': r['profile'],
            'transport': r['transport'],
            'rule': f'{r["loss_percent"]} %',
            'dropped': f'{r["dropped_share"] * 100:.1f} %',
            'received': f'{r["received"]}/{r["sent"]}',
            'p50': f'{r["p50_s"] * 1e3:.2f}',
            'p99': f'{r["p99_s"] * 1e3:.1f}',
            'max': f'{r["max_s"] * 1e3:.0f}',
        }
        for r in rows
    ]
    print(
        f'reliable topic, {args.count} JointState messages at {args.rate:g} Hz, '
        f'median of {args.repeat} run(s) per case'
    )
    print(
        format_table(
            table,
            [
                ('profile', 'profile', 's'),
                ('transport', 'transport', 's'),
                ('loss rule', 'rule', 's'),
                ('UDP dropped', 'dropped', 's'),
                ('received', 'received', 's'),
                ('p50 [ms]', 'p50', 's'),
                ('p99 [ms]', 'p99', 's'),
                ('max [ms]', 'max', 's'),
            ],
        )
    )
    write_result(
        'lossy_latency',
        {'rate_hz': args.rate, 'count': args.count, 'repeat': args.repeat, 'cases': rows},
    )
    return 0


if __name__ == '__main__':
    sys.exit(main())
