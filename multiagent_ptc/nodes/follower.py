"""Follower node: one arm (Pinocchio) and its controller, stepped by the core's AgentBatch.

Subscribes only to its in-neighbours' joint states (a_ij > 0) and, if b_i > 0, to the leader;
publishes its own joint states every step, its control input tau_i only at trigger instants
(one message per event), and diagnostics at a low rate.

  ros2 run multiagent_ptc follower --ros-args -p scenario:=paper.yaml -p agent_id:=2

Parameters: scenario (path or name under config/), agent_id (1..N), mode (lockstep | realtime),
window (steps the leader may run ahead of the slowest follower; sets queue depths), record (a
recorder will subscribe: wait for it), startup_timeout and timeout (seconds), diagnostics_period
(simulated seconds), start_at (realtime: wall-clock epoch seconds to start, 0 = when matched),
stamp_horizon (realtime: seconds an input's stamp may be behind or ahead of this follower's clock),
stale_after (realtime: seconds without a new sample before an input is reported stale),
checkpoint_dir / checkpoint_every / resume (crash and restart, below), and for tests and fault
injection drop_rate / drop_seed (below).

Crash and restart: with ``checkpoint_dir`` set, the follower keeps its state (arm, theta_hat,
trigger, event count; :mod:`multiagent_ptc.core.checkpoint`) in ``<checkpoint_dir>/follower_<i>.ckpt``:
a snapshot every ``checkpoint_every`` steps (default 1, at most ``window``); the file holds the
newest snapshot (realtime) or the newest one at least window + agents + 2 steps old (lockstep:
published is not delivered, the last messages of a killed process may never have left it; see
``save_checkpoint``). A follower started with ``resume:=true`` restores the file if it exists (and
starts at step 0 if there is none yet), so the same command line serves the first start and every
restart.
- lockstep: the team waits for a silent follower up to ``timeout`` seconds (each node: no input for
  that long), then stops with an error naming it. A follower restarted within that time restores
  its checkpoint of step c and recomputes (and sends again) steps c, c+1, ... from its
  in-neighbours' and the leader's history (the topics are transient local with a history of
  max(1000, 4 window) samples, more than the steps a node may run ahead), so the run goes on
  exactly as if nothing had happened: the bag equals the in-process simulation
  (test/test_restart.py). States it sends again for steps its out-neighbours have already used are
  recognised by value and counted (``repeated_inputs``), not rejected; history from before its
  checkpoint is skipped (``history_skipped``).
- realtime: an input with no new sample for ``stale_after`` seconds is reported stale (a WARN line,
  diagnostics ``stale_inputs`` and ``stale_events``); its last sample is held; when samples arrive
  again the follower says so and uses them. A restarted follower restores its checkpoint (and the
  team's start time from it) and steps on from the current wall-clock step: this process simulates
  the arm, so the arm's state is the checkpoint's (as if it had stood still while the process was
  down).

Outages (the scenario's ``outages`` section, :mod:`multiagent_ptc.core.outage`): a message on a link
that is cut at its step is dropped on arrival and counted (``cut_inputs``); lockstep does not wait
for it and uses the link's last received sample (the hold rule of the in-process simulator, so the
run equals it); realtime holds the newest sample it has (and reports the link stale after
``stale_after``).

Lossy links (fault injection, realtime only): with ``drop_rate`` p in (0, 1) each received neighbour
state and leader reference is dropped with probability p, independently per link and seeded by
``drop_seed`` (:class:`multiagent_ptc.core.loss.Dropper`), before anything else sees it: as if it
never arrived. Drops are counted in the diagnostics (``dropped_inputs``). Lockstep waits for every
message, so there it is refused (exit code 2); for loss that reliable DDS repairs, drop packets in a
network namespace instead (test/lossy_net.py).

Bad input: every received message goes through :class:`multiagent_ptc.core.inputs.InputCheck`
(its docstring has the rules). A rejected message is dropped, counted per reason in the diagnostics
(``rejected_non_finite``, ``rejected_joint_count``, ``rejected_joint_names``, ``rejected_stale_stamp``,
``rejected_future_stamp``, ``rejected_sender``; the status level turns WARN) and logged with a WARN
line the first time each reason occurs. The follower keeps its last good value and goes on: in
realtime the newest good sample of step <= k is used anyway; in lockstep, when the message of
neighbour j (or the leader) for step k was rejected for its content (wrong joint count or names,
NaN/inf) and no good one for step k has arrived by the time step k is computed, the follower uses
j's last good sample (the one it used at step k - 1; the initial state or y_d(0) at step 0) for
step k and counts it in ``held_inputs``. Rejections for the sender or the stamp do not name a step
of the real sender, so the follower waits for that as usual. Rejected messages do not count as
"heard from" for ``timeout``. A run without bad messages is unchanged (bit for bit).
"""

from __future__ import annotations

import collections
import os
import sys
import time

import numpy as np

from ..core import checkpoint
from ..core.inputs import newest_step
from .common import (LEADER_TOPIC, LIVELINESS_LEASE, NodeFailure, ProcessNode, declare, declare_run_parameters,
                     diagnostics_topic, history_depth, ns_of, peek_int_parameter, qos_profile, resolve_scenario,
                     set_stamp, stamp_ns, state_topic, tau_topic)


class Follower(ProcessNode):
    """The rclpy side of one follower; every control computation is ``AgentBatch.step``."""

    process_name = "follower"

    def __init__(self, stop, node=None, executor=None):
        """``node``, ``executor``: a node made by a host for this follower and the host's executor
        (several followers in one process, nodes/host.py); by default its own."""
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState

        from ..core import scenario as scenario_mod
        from ..core.agent import AgentBatch
        from ..core.errors import ScenarioError
        from ..core.inputs import REASONS, InputCheck
        from ..core.loss import Dropper, check_drop_parameters
        from ..core.outage import LEADER, HeldLink, initial_sample

        ident = peek_int_parameter(sys.argv, "agent_id") if node is None else None
        super().__init__(stop, f"follower_{ident}" if ident and ident > 0 else "follower", node, executor)
        node = self.node
        path = declare_run_parameters(self, "seconds to wait for a neighbour before failing")
        agent_id = declare(node, "agent_id", 0, "this follower's number, 1..N")
        diag_period = declare(node, "diagnostics_period", 0.1, "simulated seconds between diagnostics")
        horizon = declare(node, "stamp_horizon", 5.0, "realtime: seconds an input's stamp may be behind or ahead "
                          "of this follower's clock")
        drop_rate = declare(node, "drop_rate", 0.0, "fault injection (realtime): share of received neighbour and "
                            "leader messages to drop, in [0, 1)")
        drop_seed = declare(node, "drop_seed", 0, "fault injection: seed of the drops (an integer >= 0)")
        check_drop_parameters(drop_rate, drop_seed)
        stale_after = declare(node, "stale_after", 0.5, "realtime: seconds without a new sample before an input is "
                              "reported stale")
        ckpt_dir = declare(node, "checkpoint_dir", "", "directory of the crash-restart checkpoints (empty: none)")
        ckpt_every = declare(node, "checkpoint_every", 1, "steps between checkpoints (1..window)")
        resume = declare(node, "resume", False, "start from this follower's checkpoint if there is one")
        if drop_rate > 0 and self.mode != "realtime":
            raise ScenarioError("drop_rate", "is for realtime mode only (lockstep waits for every message; drop "
                                "packets in a network namespace instead)", drop_rate)
        self.scenario = sc = scenario_mod.load(resolve_scenario(path))
        if not isinstance(agent_id, int) or not 1 <= agent_id <= sc.agents:
            raise ScenarioError("agent_id", f"must be an integer in 1..{sc.agents} (the scenario's followers)", agent_id)
        if not horizon > 0:
            raise ScenarioError("stamp_horizon", "must be > 0 (seconds)", horizon)
        if not stale_after > 0:
            raise ScenarioError("stale_after", "must be > 0 (seconds)", stale_after)
        if not 1 <= ckpt_every <= self.window:
            raise ScenarioError("checkpoint_every", f"must be in 1..window ({self.window}): a restarted follower "
                                "recomputes from its in-neighbours' history, which covers a few windows", ckpt_every)
        if resume and not ckpt_dir:
            raise ScenarioError("resume", "needs checkpoint_dir (where the checkpoint to resume from is)", resume)
        if ckpt_dir and not os.path.isdir(ckpt_dir):
            raise ScenarioError("checkpoint_dir", "must be an existing directory", ckpt_dir)
        self.i = agent_id
        self.index = agent_id - 1
        self.batch = AgentBatch(sc, [self.index])
        self.batch.warm_up()  # the compiled control law is loaded now, not at the first (timed) step
        self.stale_after = stale_after
        self.ckpt_every = ckpt_every
        # see save_checkpoint; realtime does not recompute (the wall clock went on): the newest snapshot
        self.ckpt_lag = self.window + sc.agents + 2 if self.mode == "lockstep" else 0
        self._snaps = collections.deque()
        self._ckpt_file = None
        self.ckpt_path = os.path.join(ckpt_dir, f"follower_{agent_id}.ckpt") if ckpt_dir else ""
        self.digest = checkpoint.file_digest(resolve_scenario(path)) if ckpt_dir else ""
        self.start_step = 0  # the first step this process computes (> 0 when resumed)
        self.effort0 = np.zeros(self.batch.dof)  # the effort of the first state it publishes
        self.resumed = None  # the step restored from a checkpoint
        self.events = 0
        self.last_event_step = None
        self.last_gap = 0.0
        self.ckpt_start = None  # realtime: the team's start (epoch seconds) from the checkpoint
        if resume:
            self._resume()
        self.dt = sc.simulation.dt
        self.K = sc.steps
        self.diag_every = max(1, int(round(diag_period / sc.simulation.dt)))
        self.joint_names = list(sc.joint_names)
        self.neighbours = sc.graph.in_neighbours[self.index]  # 0-based ids
        self.pinned = sc.graph.pinning[self.index] > 0
        self.JointState = JointState
        self.DiagnosticArray = DiagnosticArray
        depth = history_depth(self.window)
        qos = qos_profile(depth)
        self.buffers = {j: {} for j in self.neighbours}
        self.leader_buf = {}
        # input validation (core.inputs): one check per stream; steps whose message was rejected for its
        # content (lockstep: hold the last good sample there); the last good sample of each stream
        checks = dict(dt=sc.simulation.dt, window=self.window, mode=self.mode, agents=sc.agents, horizon=horizon,
                      limit=sc.simulation.max_state)
        self.checks = {j: InputCheck(self.joint_names, sender=f"follower_{j + 1}", **checks) for j in self.neighbours}
        self.leader_check = InputCheck(self.joint_names, sender="leader", **checks)
        self.bad_steps = {j: set() for j in self.neighbours}
        self.leader_bad = set()
        self.last_good = {j: (np.array(sc.initial.q[j], dtype=float), np.array(sc.initial.dq[j], dtype=float))
                          for j in self.neighbours}
        self.last_good_leader = np.array([sc.leader.value(0.0), sc.leader.rate(0.0)], dtype=float)
        self.rejected = dict.fromkeys(REASONS, 0)
        # injected loss (drop_rate): one seeded stream per link, applied before the checks
        self.droppers = {j: Dropper(drop_rate, drop_seed, f"follower_{agent_id}<-follower_{j + 1}")
                         for j in self.neighbours}
        self.leader_dropper = Dropper(drop_rate, drop_seed, f"follower_{agent_id}<-leader")
        self.dropped_inputs = 0
        if drop_rate > 0:
            node.get_logger().warning(f"fault injection: dropping {100 * drop_rate:g} % of the received neighbour and "
                                      f"leader messages (drop_rate {drop_rate:g}, drop_seed {drop_seed}; "
                                      "diagnostics dropped_inputs)")
        # the scenario's outages (core.outage): a cut link carries nothing; the follower holds its last sample
        self.links = {j: HeldLink(sc.outages, self.index, j, tuple(initial_sample(sc, j))) for j in self.neighbours}
        self.leader_link = HeldLink(sc.outages, self.index, LEADER, initial_sample(sc, LEADER))
        self.cut_inputs = 0
        self.held_inputs = 0
        self._refused_seen = 0  # trigger refusals (non-finite tau) already reported
        self.now = self.start_step  # lockstep: the step being waited for / computed
        self.rt_start = self.start_at if self.mode == "realtime" and self.start_at > 0 else None
        if self.ckpt_start is not None:
            self.rt_start = self.ckpt_start
        # lockstep: the samples used at the last steps, to recognise a restarted neighbour's repeats
        self.consumed = {j: {} for j in self.neighbours}
        self.repeated_inputs = 0
        self.history_skipped = 0
        # realtime: newest accepted step per input, and the inputs reported stale (with the step they went stale)
        self.newest = {j: -1 for j in self.neighbours}
        if self.pinned:
            self.newest["leader"] = -1
        self.stale: dict = {}
        self.stale_events = 0
        self.subs = []
        for j in self.neighbours:
            self.subs.append(node.create_subscription(JointState, state_topic(j + 1), self._on_state(j), qos))
        if self.pinned:
            self.subs.append(node.create_subscription(JointState, LEADER_TOPIC, self._on_leader, qos))
        # the state offers a liveliness lease: the leader tells a dead follower from a blocked one by it
        self.state_pub = node.create_publisher(JointState, state_topic(self.i), qos_profile(depth, LIVELINESS_LEASE))
        self.tau_pub = node.create_publisher(JointState, tau_topic(self.i), qos)
        self.diag_pub = node.create_publisher(DiagnosticArray, diagnostics_topic(self.i), qos)
        out = len(sc.graph.out_neighbours(self.index))
        self.expect_state_subs = out + (1 if self.mode == "lockstep" else 0) + (1 if self.record else 0)
        self.expect_tau_subs = 1 if self.record else 0
        self.start_executor()
        self.late_inputs = 0
        self.overruns = 0
        self._last_rx = time.monotonic()

    # -- crash and restart
    def _resume(self) -> None:
        log = self.node.get_logger()
        if not os.path.exists(self.ckpt_path):
            log.info(f"resume: no checkpoint at {self.ckpt_path} yet; starting at step 0")
            return
        snap = checkpoint.load(self.ckpt_path, self.digest, self.i)
        self.start_step = self.resumed = checkpoint.restore(self.batch, snap)
        extra = snap["extra"]
        self.events = int(extra.get("events", 0))
        self.last_event_step = extra.get("last_event_step")
        self.last_gap = float(extra.get("last_gap", 0.0))
        self.effort0 = np.array(extra.get("effort", self.effort0), dtype=float)
        if extra.get("start") is not None:
            self.ckpt_start = float(extra["start"])
        log.info(f"resumed from {self.ckpt_path}: step {self.start_step}, {self.events} events so far")

    def save_checkpoint(self, step: int, effort) -> None:
        """Take a snapshot of step ``step``; the file holds the newest one that is at least ``ckpt_lag``
        steps old. Published is not delivered: Fast DDS sends asynchronously, and the last messages of a
        killed process may never have left it. A follower can be at most window + agents steps ahead of
        any out-neighbour (the leader's run-ahead bound), so everything older than that was delivered,
        and a restart that recomputes from there sends again whatever may have been lost."""
        extra = {"events": self.events, "last_event_step": self.last_event_step, "last_gap": self.last_gap,
                 "effort": [float(e) for e in effort], "start": self.rt_start}
        snaps = self._snaps
        snaps.append(checkpoint.snapshot(self.batch, step, self.digest, self.i, extra))
        changed = len(snaps) == 1
        while len(snaps) > 1 and snaps[1]["step"] <= step - self.ckpt_lag:
            snaps.popleft()
            changed = True
        if changed:
            if self._ckpt_file is None:
                self._ckpt_file = checkpoint.CheckpointFile(self.ckpt_path)
            self._ckpt_file.write(snaps[0])

    def _repeat(self, j, check, r, msg) -> bool:
        """Whether a message rejected as stale is a harmless old one (counted, not rejected): history from
        before this process's first step (a resumed follower), or a restarted neighbour sending again a
        sample this follower has already used (lockstep; recognised by its values)."""
        if r.reason != "stale_stamp":
            return False
        k = check.step_of(ns_of(msg.header.stamp))
        if k is None:
            return False
        if k < self.start_step:
            self.history_skipped += 1
            return True
        seen = self.consumed[j].get(k) if j is not None else None
        if seen is not None and np.array_equal(seen[0], msg.position) and np.array_equal(seen[1], msg.velocity):
            self.repeated_inputs += 1
            return True
        return False

    # -- receiving
    def _step_now(self) -> int:
        """The step this follower is at: lockstep, the one it waits for; realtime, its wall-clock step."""
        if self.mode == "lockstep":
            return self.now
        if self.rt_start is None:
            return 0
        return max(0, int((time.time() - self.rt_start) / self.dt))

    def _check(self, check, msg):
        return check.check(ns_of(msg.header.stamp), msg.header.frame_id, msg.name, msg.position,
                           msg.velocity, self._step_now())

    def _reject(self, r, topic: str, bad_steps: set) -> None:
        self.rejected[r.reason] += 1
        if self.rejected[r.reason] == 1:
            self.node.get_logger().warning(f"rejected a message on {topic} ({r.reason}: {r.detail}); further "
                                           f"{r.reason} rejections are only counted (diagnostics rejected_{r.reason})")
        if r.step is not None and self.mode == "lockstep":
            bad_steps.add(r.step)  # that step's input will not come: hold the last good one there
            self._last_rx = time.monotonic()

    def _on_state(self, j):
        check, topic, buf, bad = self.checks[j], state_topic(j + 1), self.buffers[j], self.bad_steps[j]
        dropper, newest, link = self.droppers[j], self.newest, self.links[j]

        def cb(msg):
            if dropper.drop():  # injected loss: as if it never arrived
                self.dropped_inputs += 1
                return
            if link.spans and self._cut(link, check, msg):
                return
            r = self._check(check, msg)
            if r.ok:
                buf[r.k] = (r.q, r.v)
                self._last_rx = time.monotonic()
                if r.k > newest[j]:
                    newest[j] = r.k
            elif not self._repeat(j, check, r, msg):
                self._reject(r, topic, bad)
        return cb

    def _on_leader(self, msg):
        if self.leader_dropper.drop():  # injected loss: as if it never arrived
            self.dropped_inputs += 1
            return
        if self.leader_link.spans and self._cut(self.leader_link, self.leader_check, msg):
            return
        r = self._check(self.leader_check, msg)
        if r.ok:
            self.leader_buf[r.k] = np.array((r.q, r.v), dtype=float)
            self._last_rx = time.monotonic()
            if r.k > self.newest["leader"]:
                self.newest["leader"] = r.k
        elif not self._repeat(None, self.leader_check, r, msg):
            self._reject(r, LEADER_TOPIC, self.leader_bad)

    def _cut(self, link, check, msg) -> bool:
        """Whether a message belongs to a step its link is cut at (scenario outages): then it is dropped
        on arrival, counted (``cut_inputs``), as if the link had carried nothing."""
        k = check.step_of(ns_of(msg.header.stamp))
        if k is not None and link.cut(k):
            self.cut_inputs += 1
            return True
        return False

    def _take(self, buf: dict, bad: set, k: int, last, who: str):
        """Lockstep: the input of step k, or (its message rejected) the last good one, counted."""
        bad.discard(k)
        if k in buf:
            return buf.pop(k)
        self.held_inputs += 1
        if self.held_inputs == 1:
            self.node.get_logger().warning(f"step {k}: the message of {who} for this step was rejected; using its "
                                           "last good value (further held inputs are only counted: diagnostics "
                                           "held_inputs)")
        return last

    # -- publishing
    def _joint_state(self, k: int, q=None, v=None, effort=None):
        msg = self.JointState()
        set_stamp(msg.header.stamp, stamp_ns(k, self.dt))
        msg.header.frame_id = f"follower_{self.i}"
        msg.name = self.joint_names
        if q is not None:
            msg.position = q
            msg.velocity = v
        msg.effort = effort
        return msg

    def publish_state(self, k: int, effort) -> None:
        self.state_pub.publish(self._joint_state(k, self.batch.q, self.batch.v, effort))

    def publish_diagnostics(self, k: int) -> None:
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

        msg = self.DiagnosticArray()
        set_stamp(msg.header.stamp, stamp_ns(k, self.dt))
        n_bad = sum(self.rejected.values())
        refused = self.batch.trigger.refused[0]
        warn = n_bad or self.held_inputs or refused or self.stale
        st = DiagnosticStatus(level=DiagnosticStatus.WARN if warn else DiagnosticStatus.OK,
                              name=f"follower_{self.i}", hardware_id=f"arm_{self.i}",
                              message=f"step {k}/{self.K}" + (f", {n_bad} inputs rejected" if n_bad else ""))
        st.values = [KeyValue(key="step", value=str(k)), KeyValue(key="theta_hat", value=repr(float(self.batch.theta[0]))),
                     KeyValue(key="events", value=str(self.events)),
                     KeyValue(key="last_inter_event_s", value=repr(self.last_gap)),
                     KeyValue(key="late_inputs", value=str(self.late_inputs)),
                     KeyValue(key="overruns", value=str(self.overruns)), KeyValue(key="mode", value=self.mode)]
        st.values += [KeyValue(key=f"rejected_{reason}", value=str(n)) for reason, n in self.rejected.items()]
        st.values += [KeyValue(key="held_inputs", value=str(self.held_inputs)),
                      KeyValue(key="refused_tau", value=str(refused)),
                      KeyValue(key="dropped_inputs", value=str(self.dropped_inputs)),
                      KeyValue(key="cut_inputs", value=str(self.cut_inputs)),
                      KeyValue(key="stale_inputs", value=",".join("leader" if key == "leader" else f"follower_{key + 1}"
                                                                  for key in self.stale)),
                      KeyValue(key="stale_events", value=str(self.stale_events)),
                      KeyValue(key="repeated_inputs", value=str(self.repeated_inputs)),
                      KeyValue(key="history_skipped", value=str(self.history_skipped)),
                      KeyValue(key="resumed_from", value=str(-1 if self.resumed is None else self.start_step))]
        msg.status = [st]
        self.diag_pub.publish(msg)

    def after_step(self, k: int, r) -> None:
        refused = self.batch.trigger.refused[0]
        if refused != self._refused_seen:
            if self._refused_seen == 0:
                self.node.get_logger().warning(
                    f"step {k}: the control law gave a non-finite tau; not sent, the last finite tau is held "
                    "(further refusals are only counted: diagnostics refused_tau)")
            self._refused_seen = refused
        if r.events[0]:
            self.events += 1
            if self.last_event_step is not None:
                self.last_gap = (k - self.last_event_step) * self.dt
            self.last_event_step = k
            self.tau_pub.publish(self._joint_state(k, effort=r.tau[0]))
        bad = self.batch.check()
        if bad is not None:
            raise NodeFailure(f"follower_{self.i}: diverged at step {k + 1} (t = {(k + 1) * self.dt:.4f} s): {bad[1]}; "
                              "hint: use a smaller simulation.dt or set simulation.torque_limit")
        if self.ckpt_path and (k + 1) % self.ckpt_every == 0:
            self.save_checkpoint(k + 1, r.applied[0])  # before the state goes out: a restart never skips a step
        self.publish_state(k + 1, r.applied[0])
        if (k + 1) % self.diag_every == 0:
            self.publish_diagnostics(k + 1)

    # -- the two time modes, each as begin / ready / step so that a host can run several followers
    #    cooperatively in one process (nodes/host.py); run_lockstep and run_realtime run one
    def lockstep_begin(self) -> None:
        """Publish the first state (and the first checkpoint); ``self.now`` is the step to compute."""
        k0 = self.now = self.start_step
        if self.ckpt_path and self.resumed is None:
            self.save_checkpoint(k0, self.effort0)  # a crash before the first step resumes from here
        self.publish_state(k0, self.effort0)
        self._no_leader = np.zeros((2, self.batch.dof))
        self._cuts = any(link.spans for link in self.links.values()) or bool(self.pinned and self.leader_link.spans)
        # steps of used samples kept to recognise a restarted neighbour's repeats (it recomputes from a
        # checkpoint up to ckpt_lag + checkpoint_every <= 2 window + agents + 2 steps back)
        self._keep = 2 * self.window + self.scenario.agents + 4
        self._last_rx = time.monotonic()

    def lockstep_ready(self) -> bool:
        """Whether every input of step ``self.now`` is here (or known not to come: rejected or cut)."""
        k, buffers, bad, cuts, links = self.now, self.buffers, self.bad_steps, self._cuts, self.links
        return (all(k in buffers[j] or k in bad[j] or (cuts and links[j].cut(k)) for j in self.neighbours)
                and (not self.pinned or k in self.leader_buf or k in self.leader_bad
                     or (cuts and self.leader_link.cut(k))))

    def lockstep_check_timeout(self) -> None:
        """Fail (NodeFailure naming who is missing) after ``timeout`` seconds without an input."""
        if time.monotonic() - self._last_rx <= self.timeout:
            return
        k, buffers, bad = self.now, self.buffers, self.bad_steps
        missing = [f"follower_{j + 1}" for j in self.neighbours if k not in buffers[j] and k not in bad[j]]
        if self.pinned and k not in self.leader_buf and k not in self.leader_bad:
            missing.append("leader")
        n_bad = sum(self.rejected.values())
        raise NodeFailure(f"follower_{self.i}: no input for step {k} from {', '.join(missing)} "
                          f"within {self.timeout:g} s (node gone?)"
                          + (f"; {n_bad} messages rejected: {self._rejected_summary()}" if n_bad else ""))

    def lockstep_step(self) -> None:
        """Compute step ``self.now`` from its inputs (lockstep_ready must be true), publish, go to the next."""
        k, cuts, links, llink = self.now, self._cuts, self.links, self.leader_link
        buffers, bad, consumed, keep = self.buffers, self.bad_steps, self.consumed, self._keep
        states = {}
        for j in self.neighbours:
            if cuts and links[j].cut(k):  # an outage: the last sample received on the link
                states[j] = self.last_good[j] = links[j].use(k, None)
            else:
                states[j] = self.last_good[j] = self._take(buffers[j], bad[j], k, self.last_good[j], f"follower_{j + 1}")
                if cuts:
                    links[j].use(k, states[j])
            used = consumed[j]
            used[k] = states[j]
            used.pop(k - keep, None)
        if self.pinned and cuts and llink.cut(k):
            leader = self.last_good_leader = llink.use(k, None)
        elif self.pinned:
            leader = self.last_good_leader = self._take(self.leader_buf, self.leader_bad, k, self.last_good_leader,
                                                        "leader")
            if cuts:
                llink.use(k, leader)
        else:
            leader = self._no_leader
        self.after_step(k, self.batch.step(k, self.batch.neighbour_array(states), leader))
        self.now = k + 1
        self._last_rx = time.monotonic()

    def run_lockstep(self) -> None:
        self.lockstep_begin()
        while self.now < self.K:
            while not self.lockstep_ready():
                self.spin()
                self.lockstep_check_timeout()
            self.lockstep_step()

    def _newest(self, buf: dict, k: int, default):
        """The newest sample of step <= k (what existed at t_k); counts it late if it is not step k.
        Older samples are dropped (bounded memory), but the newest is always kept: a silent input holds it."""
        if k in buf:
            item = buf[k]
        else:
            self.late_inputs += 1
            s = newest_step(buf, k)
            item = default if s is None else buf[s]
        if len(buf) > 2 * self.window:
            newest = max(buf)
            for s in [s for s in buf if s < k - 2 * self.window and s != newest]:
                del buf[s]
        return item

    def _watch(self, k: int) -> None:
        """Realtime: report an input stale when it has had no new sample for ``stale_after`` seconds, and
        back when it has one again (the held last sample is used meanwhile)."""
        for key, newest in self.newest.items():
            name = "leader" if key == "leader" else f"follower_{key + 1}"
            if (k - newest) * self.dt > self.stale_after:
                if key not in self.stale:
                    self.stale[key] = k
                    self.stale_events += 1
                    held = "its last sample (step %d)" % newest if newest >= 0 else "the initial value"
                    self.node.get_logger().warning(f"step {k}: {name} is stale (no new sample for "
                                                   f"{self.stale_after:g} s); holding {held}")
            elif key in self.stale:
                since = self.stale.pop(key)
                self.node.get_logger().info(f"step {k}: {name} is back after {(k - since) * self.dt + self.stale_after:.2f} s "
                                            f"without samples")

    def realtime_begin(self) -> float:
        """Fix the team's start time and this follower's first step (later when resumed: the wall clock
        went on meanwhile); publish the first state. Returns the wall-clock start (epoch seconds)."""
        sc = self.scenario
        self._no_leader = np.zeros((2, self.batch.dof))
        self._lead0 = np.array([sc.leader.value(0.0), sc.leader.rate(0.0)])
        start = self.rt_start if self.rt_start is not None else time.time()
        self.rt_start = start
        k0 = self.start_step
        if self.resumed is not None:  # the wall clock went on while this follower was down
            late = int((time.time() - start) / self.dt) + 1
            if late > k0:
                self.node.get_logger().info(f"resuming at step {late} (checkpoint of step {k0}; the arm's state is "
                                            "the checkpoint's)")
                k0 = self.start_step = late
        elif self.ckpt_path:
            self.save_checkpoint(k0, self.effort0)
        for key in self.newest:  # an input is stale after stale_after seconds of this process's run, not before
            self.newest[key] = max(self.newest[key], k0)
        self.publish_state(k0, self.effort0)
        return start

    def realtime_step(self, k: int, now: float) -> None:
        """Step k at wall-clock time ``now`` (>= its target), with the newest inputs of step <= k."""
        sc = self.scenario
        if now > self.rt_start + (k + 1) * self.dt:
            self.overruns += 1
        for _ in range(len(self.neighbours) + 2):  # take what has just arrived, without blocking
            self.executor.spin_once(timeout_sec=0)
        self._watch(k)
        states = {j: self._newest(self.buffers[j], k, (sc.initial.q[j], sc.initial.dq[j])) for j in self.neighbours}
        leader = self._newest(self.leader_buf, k, self._lead0) if self.pinned else self._no_leader
        self.after_step(k, self.batch.step(k, self.batch.neighbour_array(states), leader))

    def run_realtime(self) -> None:
        """Step on the wall clock at dt from ``start_at``, with the newest inputs of step <= k."""
        start = self.realtime_begin()
        for k in range(self.start_step, self.K):
            target = start + k * self.dt
            while (now := time.time()) < target:
                self.spin(min(0.05, target - now))
            self.realtime_step(k, now)

    def prepare(self) -> None:
        """Wait until every subscription and publisher of this follower has matched its peers."""
        # the recorder's diagnostics subscription too: a follower that finished before the recorder had
        # matched it would take its diagnostics with it (seen under 20 % packet loss, where discovery is slow)
        self.wait_matched(self.subs, [(self.state_pub, self.expect_state_subs), (self.tau_pub, self.expect_tau_subs),
                                      (self.diag_pub, self.expect_tau_subs)], self.startup_timeout)

    def finish(self) -> None:
        """The last diagnostics, every message acknowledged, the summary line."""
        self.publish_diagnostics(self.K)
        self.wait_acked((self.state_pub, self.tau_pub, self.diag_pub))
        n_bad = sum(self.rejected.values())
        self.node.get_logger().info(f"done: {self.K} steps, {self.events} events"
                                    + (f"; {n_bad} inputs rejected ({self._rejected_summary()}), "
                                       f"{self.held_inputs} held" if n_bad else "")
                                    + (f"; {self.dropped_inputs} inputs dropped (drop_rate)"
                                       if self.dropped_inputs else ""))

    def run(self) -> None:
        self.prepare()
        (self.run_lockstep if self.mode == "lockstep" else self.run_realtime)()
        self.finish()

    def _rejected_summary(self) -> str:
        return ", ".join(f"{reason} {n}" for reason, n in self.rejected.items() if n)


main = Follower.main


if __name__ == "__main__":
    sys.exit(main())
