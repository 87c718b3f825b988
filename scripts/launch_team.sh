#!/usr/bin/env bash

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

# Start a whole team from one scenario as separate processes: the recorder, one follower per agent
# and the leader; wait for the run to end; stop everything on Ctrl-C; print the bag and the metrics.
# The launcher is the package's `team` command (multiagent_ptc/team/command.py); this script runs it
# with the package's ROS 2 install if there is one, else with the venv ($VIRTUAL_ENV, else .venv).
#
# usage: scripts/launch_team.sh SCENARIO [--set SECTION.KEY=VALUE ...]  (scenario values changed)
#                               [--mode lockstep|realtime] [--name RUN] [--bags DIR]
#                               [--no-record] [--window STEPS] [--timeout SECONDS] [--no-analyze]
#                               [--out DIR]   (metrics.json and figures of the recorded run)
#                               [--grace SECONDS]  (after a stop: SIGKILL what still runs, default 20)
#                               [--fastdds-profile FILE]  (Fast DDS XML for every node, e.g.
#                                config/fastdds_fast_recovery.xml: quick reliable repair on lossy links)
#                               [--respawn N]  (restart a follower (or host) killed by a signal, up to N times
#                                each; it resumes from its checkpoint: see the follower's docstring)
#                               [--hosts H]  (run the followers in H follower_host processes, blocks
#                                of consecutive numbers, instead of one process per follower)
#                               [--namespace NS]  (the whole team under the ROS namespace NS: its
#                                topics /NS/leader/reference, ...; two teams can then share a domain)
#
# The bags go to bags/ of this source tree unless --bags says otherwise. Runs localhost-only
# (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) in a free ROS domain of its own unless those variables
# are already set (multiagent_ptc/team/domain.py). Exit code: 0 if every node exited 0; 1 naming
# the node(s) that failed; 2 for bad arguments; 4 when every failure is a realtime follower that did
# not keep time (docs/nodes.md); 130 after Ctrl-C (SIGINT/SIGTERM), once every node
# has stopped cleanly and the bag is closed. A node still running --grace seconds after the stop is
# killed and reported (exit code 1).
set -uo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)

if command -v ros2 >/dev/null 2>&1 && prefix=$(ros2 pkg prefix multiagent_ptc 2>/dev/null) \
   && [ -x "$prefix/lib/multiagent_ptc/team" ]; then
  exec "$prefix/lib/multiagent_ptc/team" --bags "$here/bags" "$@"
fi
bin="${VIRTUAL_ENV:-$here/.venv}/bin"
if [ ! -x "$bin/python" ]; then
  echo "launch_team: no ROS 2 install provides multiagent_ptc and there is no venv at $bin (run 'make venv')" >&2
  exit 2
fi
# the venv's ROS wheels bootstrap their own LD_LIBRARY_PATH (and a guard variable): hand on neither
unset LD_LIBRARY_PATH _ROS_WHEELS_BOOTSTRAP_COMPLETE
exec "$bin/python" -m multiagent_ptc.team --bags "$here/bags" "$@"
