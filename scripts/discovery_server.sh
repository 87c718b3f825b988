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

# Run a Fast DDS discovery server, for a team across machines without multicast
# (docs/multi-machine.md). Arguments go to the server; without any: server id 0 on every interface, UDP
# port 11811. Examples:
#   scripts/discovery_server.sh                               # clients: ROS_DISCOVERY_SERVER=<this host>:11811
#   scripts/discovery_server.sh -i 0 -l 192.168.1.10 -p 11811
# Uses the venv's fast-discovery-server (the ROS wheels ship it, but not on its library path: set
# here), or `fastdds discovery` of a ROS 2 install when there is no venv.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
[ $# -gt 0 ] || set -- -i 0
venv="${VIRTUAL_ENV:-$here/.venv}"
if [ -x "$venv/bin/fast-discovery-server" ]; then
  libs="$venv/lib"
  for d in "$venv"/lib/python3*/site-packages/ros_*.libs; do [ -d "$d" ] && libs="$libs:$d"; done
  LD_LIBRARY_PATH="$libs${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" exec "$venv/bin/fast-discovery-server" "$@"
elif command -v fastdds >/dev/null 2>&1; then
  exec fastdds discovery "$@"
else
  echo "discovery_server: no fast-discovery-server in $venv and no fastdds command (run 'make venv')" >&2
  exit 2
fi
