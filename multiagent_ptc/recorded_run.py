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
A recorded run as arrays: read a bag of the project's topics back into the samples the core scores.

Uses rclpy's deserializer through :func:`multiagent_ptc.nodes.common.deserialize` (the messages are
CDR as received). The layout of a run is described in :mod:`multiagent_ptc.nodes.common`; the
recorder stores the run's constants (``Scenario.summary`` and the team's namespace, under which its
topics are) in the bag's custom data (``multiagent_ptc.*`` keys), so a bag is enough to score it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
import os

import numpy as np

from .bag import read_bag
from .bag.metadata import BagError, read_metadata

CUSTOM_KEY = 'multiagent_ptc.run'


def check_files(bag_dir: str) -> list[str]:
    """
    Return the bag's MCAP files, each checked to be a whole MCAP.

    An empty file, one that is no MCAP, and one a killed recorder left without its summary are each
    a one-line BagError (the last: run ``bag recover``, which keeps the original and rebuilds the
    summary from the complete chunks).
    """
    from .bag.reader import _recover_hint, bag_files
    from .bag.scan import MAGIC, mcap_is_complete

    directory, files = bag_files(bag_dir)
    for path in files:
        try:
            with open(path, 'rb') as f:
                head = f.read(len(MAGIC))
        except OSError as exc:
            raise BagError(f'{path}: cannot read ({exc.strerror})') from None
        if not head:
            raise BagError(f'{path} is empty (0 bytes), not an MCAP file')
        if head != MAGIC[: len(head)]:
            raise BagError(f'{path} is not an MCAP file (no MCAP magic at its start)')
        if not mcap_is_complete(path):
            raise BagError(
                f'{path} is incomplete (no summary: its writer did not close it); '
                f'{_recover_hint(directory)}'
            )
    return files


def run_constants_of(bag_dir: str) -> dict:
    """
    Return the run constants.

    From metadata.yaml's custom data, or from the MCAP's metadata record.
    """
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    if not os.path.isdir(bag_dir):
        raise BagError(f'{bag_dir}: no such bag folder')
    files = check_files(bag_dir)
    meta = read_metadata(bag_dir)
    custom = (meta or {}).get('custom_data') or {}
    if CUSTOM_KEY in custom:
        return json.loads(custom[CUSTOM_KEY])
    for path in files:
        try:
            with open(path, 'rb') as f:
                for record in make_reader(f).iter_metadata():
                    if record.name == CUSTOM_KEY and CUSTOM_KEY in record.metadata:
                        return json.loads(record.metadata[CUSTOM_KEY])
        except (McapError, ValueError, EOFError) as exc:
            raise BagError(
                f'{path}: cannot read the MCAP summary ({type(exc).__name__})'
            ) from None
    raise BagError(
        f"{bag_dir}: not a multiagent_ptc run (no {CUSTOM_KEY} in the bag's custom data)"
    )


def namespace_of(bag_dir: str) -> str:
    """
    Return the namespace a run's topics were recorded under.

    The root for a bag recorded before namespaces, and for one that is no multiagent_ptc run
    (nothing to say).
    """
    from .nodes.common import ROOT_NAMESPACE

    try:
        return run_constants_of(bag_dir).get('namespace', ROOT_NAMESPACE)
    except (BagError, OSError, ValueError):
        return ROOT_NAMESPACE


@dataclass
class RecordedRun:
    """Samples of a recorded run on the grid t_k = k dt (NaN where a sample is missing)."""

    constants: dict
    times: np.ndarray  # (K+1,)
    q: np.ndarray  # (K+1, N, n)
    dq: np.ndarray  # (K+1, N, n)
    yd: np.ndarray  # (K+1, n)
    yd_rate: np.ndarray  # (K+1, n)
    applied: np.ndarray  # (K, N, n): effort of joint state k+1 (tau applied over [t_k, t_k+1))
    tau: np.ndarray  # (K, N, n): held input, from the event messages
    events: np.ndarray  # (K, N) bool
    theta: np.ndarray  # (K+1, N): from diagnostics, held between samples
    theta_samples: list = field(default_factory=list)  # per agent: [(step, theta_hat)]
    diagnostics: list = field(default_factory=list)  # per agent: last diagnostics as a dict
    counts: dict = field(default_factory=dict)  # messages per topic
    missing: dict = field(default_factory=dict)  # per topic: steps with no message
    wall_span_s: float = 0.0  # receive time of the last state message minus that of the first

    @property
    def complete(self) -> bool:
        return not any(self.missing.values())


def load_run(bag_dir: str) -> RecordedRun:
    """Read a bag recorded by the project's recorder into a :class:`RecordedRun`."""
    from .core.stamps import step_of
    from .nodes import common

    c = run_constants_of(bag_dir)
    namespace = c.get('namespace', common.ROOT_NAMESPACE)  # as namespace_of

    def absolute(name: str) -> str:
        return common.in_namespace(name, namespace)

    message_class, ns_of = common.message_class, common.ns_of
    leader_topic = absolute(common.LEADER_TOPIC)
    K, N, n, dt = c['steps'], c['agents'], c['dof'], c['dt']
    nan = np.nan
    q = np.full((K + 1, N, n), nan)
    dq = np.full((K + 1, N, n), nan)
    effort = np.full((K + 1, N, n), nan)
    yd = np.full((K + 1, n), nan)
    ydr = np.full((K + 1, n), nan)
    events = np.zeros((K, N), dtype=bool)
    event_tau = {}
    theta_samples = [[] for _ in range(N)]
    diagnostics = [{} for _ in range(N)]
    state_idx = {absolute(common.state_topic(i + 1)): i for i in range(N)}
    tau_idx = {absolute(common.tau_topic(i + 1)): i for i in range(N)}
    diag_idx = {absolute(common.diagnostics_topic(i + 1)): i for i in range(N)}
    counts: dict = {}
    classes: dict = {}
    first_rx = last_rx = None

    def step(msg) -> int:
        """
        Return the message's step.

        -1 (outside every range below) for a stamp off the step grid.
        """
        k = step_of(ns_of(msg.header.stamp), dt)
        return -1 if k is None else k

    for topic, type_name, log_time, data in read_bag(bag_dir):
        counts[topic] = counts.get(topic, 0) + 1
        cls = classes.get(type_name) or classes.setdefault(type_name, message_class(type_name))
        msg = common.deserialize(data, cls)
        if topic in state_idx:
            k, i = step(msg), state_idx[topic]
            if 0 <= k <= K:
                q[k, i], dq[k, i], effort[k, i] = msg.position, msg.velocity, msg.effort
                first_rx = log_time if first_rx is None else min(first_rx, log_time)
                last_rx = log_time if last_rx is None else max(last_rx, log_time)
        elif topic == leader_topic:
            k = step(msg)
            if 0 <= k <= K:
                yd[k], ydr[k] = msg.position, msg.velocity
        elif topic in tau_idx:
            k, i = step(msg), tau_idx[topic]
            if 0 <= k < K:
                events[k, i] = True
                event_tau[(k, i)] = np.array(msg.effort)
        elif topic in diag_idx:
            i = diag_idx[topic]
            for st in msg.status:
                values = {kv.key: kv.value for kv in st.values}
                diagnostics[i] = values
                if 'theta_hat' in values and 'step' in values:
                    theta_samples[i].append((int(values['step']), float(values['theta_hat'])))
    tau = np.full((K, N, n), nan)
    for i in range(N):
        held = None
        for k in range(K):
            if (k, i) in event_tau:
                held = event_tau[(k, i)]
            if held is not None:
                tau[k, i] = held
    theta = np.full((K + 1, N), float(c.get('theta0', 0.0)))
    for i in range(N):
        for step, value in sorted(theta_samples[i]):
            theta[step:, i] = value
    missing = {
        absolute(common.state_topic(i + 1)): int(np.isnan(q[:, i, 0]).sum()) for i in range(N)
    }
    missing[leader_topic] = int(np.isnan(yd[:, 0]).sum())
    return RecordedRun(
        c,
        np.arange(K + 1) * dt,
        q,
        dq,
        yd,
        ydr,
        effort[1:],
        tau,
        events,
        theta,
        theta_samples,
        diagnostics,
        counts,
        missing,
        (last_rx - first_rx) * 1e-9 if first_rx is not None else 0.0,
    )
