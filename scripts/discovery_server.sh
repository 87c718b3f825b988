#!/usr/bin/env bash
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
