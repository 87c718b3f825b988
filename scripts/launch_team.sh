#!/usr/bin/env bash
# Start a whole team from one scenario as separate processes: the recorder, one follower per agent
# and the leader; wait for the run to end; stop everything on Ctrl-C; print the bag and the metrics.
#
# usage: scripts/launch_team.sh SCENARIO [--mode lockstep|realtime] [--name RUN] [--bags DIR]
#                               [--no-record] [--window STEPS] [--timeout SECONDS] [--no-analyze]
#                               [--out DIR]   (metrics.json and figures of the recorded run)
#                               [--grace SECONDS]  (after a stop: SIGKILL what still runs, default 20)
#                               [--fastdds-profile FILE]  (Fast DDS XML for every node, e.g.
#                                config/fastdds_fast_recovery.xml: quick reliable repair on lossy links)
#                               [--respawn N]  (restart a follower (or host) killed by a signal, up to N times
#                                each; it resumes from its checkpoint: see the follower's docstring)
#                               [--hosts H]  (run the followers in H follower_host processes, blocks
#                                of consecutive numbers, instead of one process per follower)
#
# Runs localhost-only (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) in a ROS domain of its own
# (ROS_DOMAIN_ID, random in 10..99) unless those variables are already set. Uses `ros2 run
# multiagent_ptc ...` when a ROS 2 install provides the package, the venv's entry points otherwise.
# Exit code: 0 if every node exited 0; 1 naming the node(s) that failed; 2 for bad arguments;
# 130 after Ctrl-C (SIGINT/SIGTERM), once every node has stopped cleanly and the bag is closed.
# A node still running --grace seconds after the stop is killed and reported (exit code 1).
set -uo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)

usage() { sed -n '2,21p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; }
scenario="" mode=lockstep name="" bags="$here/bags" record=true window=50 timeout=10 analyze=1 out="" grace=20 profile="" respawn=0 hosts=0
while [ $# -gt 0 ]; do
  case "$1" in
    --mode) mode=${2:-}; shift 2 ;;
    --name) name=${2:-}; shift 2 ;;
    --bags) bags=${2:-}; shift 2 ;;
    --no-record) record=false; shift ;;
    --window) window=${2:-}; shift 2 ;;
    --timeout) timeout=${2:-}; shift 2 ;;
    --no-analyze) analyze=0; shift ;;
    --out) out=${2:-}; shift 2 ;;
    --grace) grace=${2:-}; shift 2 ;;
    --fastdds-profile) profile=${2:-}; shift 2 ;;
    --respawn) respawn=${2:-}; shift 2 ;;
    --hosts) hosts=${2:-}; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    -*) echo "launch_team: unknown option $1" >&2; exit 2 ;;
    *) if [ -z "$scenario" ]; then scenario=$1; shift; else echo "launch_team: one scenario only" >&2; exit 2; fi ;;
  esac
done
[ -n "$scenario" ] || { usage >&2; exit 2; }
[ -f "$scenario" ] || { echo "launch_team: scenario file not found: $scenario" >&2; exit 2; }
case "$mode" in lockstep|realtime) ;; *) echo "launch_team: --mode must be lockstep or realtime" >&2; exit 2 ;; esac
case "$grace" in ''|*[!0-9]*) echo "launch_team: --grace must be a whole number of seconds" >&2; exit 2 ;; esac
case "$respawn" in ''|*[!0-9]*) echo "launch_team: --respawn must be a whole number (restarts per follower)" >&2; exit 2 ;; esac
case "$hosts" in ''|*[!0-9]*) echo "launch_team: --hosts must be a whole number (processes for the followers)" >&2; exit 2 ;; esac
scenario=$(cd "$(dirname "$scenario")" && pwd)/$(basename "$scenario")
if [ -n "$profile" ]; then
  [ -f "$profile" ] || { echo "launch_team: --fastdds-profile: file not found: $profile" >&2; exit 2; }
  profile=$(cd "$(dirname "$profile")" && pwd)/$(basename "$profile")
  # Fast DDS 2.x (Jazzy) reads the first, Fast DDS 3.x (Kilted on) the second
  export FASTRTPS_DEFAULT_PROFILES_FILE="$profile" FASTDDS_DEFAULT_PROFILES_FILE="$profile"
fi

export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( 10 + RANDOM % 90 ))}"

if command -v ros2 >/dev/null 2>&1 && ros2 pkg prefix multiagent_ptc >/dev/null 2>&1; then
  node_cmd() { echo ros2 run multiagent_ptc "$1"; }
  cli() { ros2 run multiagent_ptc multiagent-ptc "$@"; }
else
  bin="${VIRTUAL_ENV:-$here/.venv}/bin"
  if [ ! -x "$bin/follower" ]; then
    echo "launch_team: no ROS 2 install provides multiagent_ptc and there is no venv at $bin (run 'make venv')" >&2
    exit 2
  fi
  # the venv's ROS wheels bootstrap their own LD_LIBRARY_PATH (and a guard variable): hand on neither
  unset LD_LIBRARY_PATH _ROS_WHEELS_BOOTSTRAP_COMPLETE
  node_cmd() { echo "$bin/$1"; }
  cli() { "$bin/multiagent-ptc" "$@"; }
fi

N=$(cli validate --agents "$scenario") || exit 2
[ "$hosts" -le "$N" ] || { echo "launch_team: --hosts $hosts is more than the scenario's $N followers" >&2; exit 2; }
run_name=${name:-$(basename "$scenario" .yaml)_$(date +%Y%m%d_%H%M%S)}
bag="$bags/$run_name"
if [ "$record" = true ] && [ -e "$bag" ]; then echo "launch_team: $bag exists already (choose --name)" >&2; exit 2; fi
mkdir -p "$bags"
params=(-p "scenario:=$scenario" -p "mode:=$mode" -p "window:=$window" -p "timeout:=$timeout" -p "record:=$record")
if [ "$mode" = realtime ]; then
  params+=(-p "start_at:=$(( $(date +%s) + 5 )).0")  # everyone starts together once discovery is done
fi

ckpt_dir=""
if [ "$respawn" -gt 0 ]; then  # every follower keeps a checkpoint and resumes from it when restarted
  ckpt_dir=$(mktemp -d "${TMPDIR:-/tmp}/multiagent_ptc_${run_name}_XXXXXX")
  params+=(-p "checkpoint_dir:=$ckpt_dir" -p "resume:=true")
fi

pids=() names=() cmds=()
declare -A respawned=()
start() {  # start NAME CMD...: output prefixed with [NAME]
  local label=$1; shift
  # the prefix filters ignore Ctrl-C: they must outlive the nodes to carry their last lines
  "$@" > >(trap '' INT TERM; exec sed -u "s/^/[$label] /") 2> >(trap '' INT TERM; exec sed -u "s/^/[$label] /" >&2) &
  pids+=($!) names+=("$label") cmds+=("$(printf '%q ' "$@")")
}
interrupted=0 watchdog=""
stop_all() {
  trap - INT TERM
  echo "launch_team: stopping the team" >&2
  for p in "${pids[@]}"; do kill -INT "$p" 2>/dev/null; done
  # a node that hangs in shutdown (an rclpy process may ignore signals then) must not hang the script
  (
    trap - INT TERM
    sleep "$grace"
    for j in "${!pids[@]}"; do
      if kill -0 "${pids[$j]}" 2>/dev/null; then
        echo "launch_team: ${names[$j]} still running ${grace} s after the stop: killed" >&2
        kill -KILL "${pids[$j]}" 2>/dev/null
      fi
    done
  ) &
  watchdog=$!
}
on_signal() { interrupted=1; stop_all; }
trap on_signal INT TERM

echo "launch_team: $N followers, mode $mode, ROS_DOMAIN_ID=$ROS_DOMAIN_ID, discovery $ROS_AUTOMATIC_DISCOVERY_RANGE${profile:+, Fast DDS profile $profile}"
if [ "$record" = true ]; then
  start recorder $(node_cmd recorder) --ros-args -r __node:=recorder -p "bag:=$bag" "${params[@]}"
fi
if [ "$hosts" -gt 0 ]; then  # blocks of consecutive followers, sizes differing by at most one
  for g in $(seq 1 "$hosts"); do
    lo=$(( (g - 1) * N / hosts + 1 )) hi=$(( g * N / hosts ))
    start "host_$g" $(node_cmd follower_host) --ros-args -p "agents:=$lo-$hi" "${params[@]}"
  done
else
  for i in $(seq 1 "$N"); do
    start "follower_$i" $(node_cmd follower) --ros-args -r "__node:=follower_$i" -p "agent_id:=$i" "${params[@]}"
  done
fi
t0=$(date +%s.%N)
start leader $(node_cmd leader) --ros-args -r __node:=leader "${params[@]}"

failed=() remaining=${#pids[@]} stopping=0
declare -A rc_of=()
while [ "$remaining" -gt 0 ]; do
  wait -n -p done_pid "${pids[@]}" 2>/dev/null
  rc=$?
  [ -n "${done_pid:-}" ] || continue
  for j in "${!pids[@]}"; do
    if [ "${pids[$j]}" = "$done_pid" ]; then
      label=${names[$j]}
      if [ "$rc" -gt 128 ] && [[ "$label" == follower_* || "$label" == host_* ]] && [ "${respawned[$label]:-0}" -lt "$respawn" ] \
         && [ "$stopping" -eq 0 ] && [ "$interrupted" -eq 0 ]; then
        respawned[$label]=$(( ${respawned[$label]:-0} + 1 ))
        echo "launch_team: $label died (exit code $rc); restarting it (respawn ${respawned[$label]}/$respawn)" >&2
        eval "set -- ${cmds[$j]}"  # the same command line: it resumes from its checkpoint
        "$@" > >(trap '' INT TERM; exec sed -u "s/^/[$label] /") 2> >(trap '' INT TERM; exec sed -u "s/^/[$label] /" >&2) &
        pids[$j]=$!
        remaining=$((remaining + 1))
        continue
      fi
      rc_of[$label]=$rc
      if [ "$rc" -ne 0 ]; then
        failed+=("${names[$j]} (exit code $rc)")
        if [ "$stopping" -eq 0 ] && [ "$interrupted" -eq 0 ]; then stopping=1; stop_all; fi
      fi
    fi
  done
  remaining=$((remaining - 1)); done_pid=""
done
t1=$(date +%s.%N)
[ -n "$watchdog" ] && kill "$watchdog" 2>/dev/null
wait 2>/dev/null  # the output filters
[ -n "$ckpt_dir" ] && rm -rf "$ckpt_dir"
if [ ${#failed[@]} -gt 0 ]; then
  echo "launch_team: failed: ${failed[*]}" >&2
  exit 1
fi
if [ "$interrupted" -eq 1 ]; then
  echo "launch_team: interrupted; every node stopped cleanly (bag, if recording: $bag)" >&2
  exit 130
fi
echo "launch_team: all ${#pids[@]} nodes exited 0 in $(printf '%.1f' "$(echo "$t1 - $t0" | bc)") s"
if [ "$record" = true ]; then
  echo "launch_team: bag $bag"
  if [ "$analyze" -eq 1 ]; then
    if [ -n "$out" ]; then cli analyze "$bag" --out "$out" || exit 1; else cli analyze "$bag" || exit 1; fi
  fi
fi
exit 0
