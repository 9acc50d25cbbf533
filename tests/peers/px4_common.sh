# Shared by the drivers that run the real PX4 SITL (px4_fly.sh, px4_fidelity.sh, faults_real.sh,
# run.sh with PEER_TARGET=px4-real): sourced, never run. On top of real_sitl_common.sh (strict
# mode, scratch folder, messages, children killed on exit, .venv, qavoid): finds PX4 beside the
# clone (../shared/px4/, relative to the repository root) or skips loudly; installs `bc`
# (run-px4 needs it to scale PX4's link-loss timeouts with -s) with apt when missing, and
# pymavlink, MAVSDK and pyulog into .venv/; picks a PX4 instance no other run holds; starts and
# stops PX4 and lidar-sim.
NAME=${NAME:-px4 peers}
source "$(dirname "${BASH_SOURCE[0]}")/real_sitl_common.sh"
PX4_DIR=../shared/px4
PX4_PID=""
LIDAR_PID=""

skip_unless_present "$PX4_DIR/run-px4" "PX4 SITL"
if ! command -v bc >/dev/null; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    say "installing bc (run-px4 scales PX4's link-loss timeouts with it)"
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq bc) >/dev/null \
      || fail "apt-get install bc failed"
  else
    fail "bc is not installed and cannot be installed here (not root, or no apt-get): install bc"
  fi
fi
python_peers pymavlink=pymavlink mavsdk=mavsdk pyulog=pyulog
find_qavoid

# PX4's module commands (`px4-param`, `px4-commander`, ...) are symlinks to `bin/px4` in a PX4
# build; a copy that turned them into small files holding the text `px4` fails at boot with
# "px4-param: Permission denied". Then a private tree in $WORK is used: the binary copied (PX4
# finds its commands beside its own executable), the links made again, `etc/` shared.
RUN_PX4="$PX4_DIR/run-px4"
if [ ! -x "$PX4_DIR/bin/px4-param" ]; then
  T="$WORK/px4-tree"
  mkdir -p "$T/bin"
  cp "$PX4_DIR/bin/px4" "$PX4_DIR/bin/px4-alias.sh" "$T/bin/"
  for f in "$PX4_DIR"/bin/px4-*; do
    b=$(basename "$f")
    [ "$b" != px4-alias.sh ] && [ "$(head -c 8 "$f")" = px4 ] && ln -s px4 "$T/bin/$b"
  done
  ln -s "$(cd "$PX4_DIR/etc" && pwd)" "$T/etc"
  cp "$PX4_DIR/run-px4" "$T/run-px4"
  RUN_PX4="$T/run-px4"
  say "PX4's module links are plain files in $PX4_DIR/bin: running a private copy with the links rebuilt"
fi

# A PX4 instance N (1..9) that no other run holds: no /tmp/px4_lock-N, and its UDP ports (offboard
# 14580+N and 14540+N, GCS 18570+N, camera 14280+N, gimbal 13030+N, SIH display 19450+N) free.
# Starts from this shell's pid so that parallel runs rarely meet.
free_instance() {
  "$PY" - "$$" <<'PY'
import os, socket, sys
def free(port):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind(("0.0.0.0", port)); return True
    except OSError:
        return False
    finally:
        s.close()
start = int(sys.argv[1]) % 9
for k in range(9):
    n = 1 + (start + k) % 9
    if os.path.exists(f"/tmp/px4_lock-{n}"):
        continue
    if all(free(b + n) for b in (14580, 14540, 18570, 14280, 13030, 19450)):
        print(n); break
PY
}

# start_px4: the real PX4 (SIH quad) at speed PX4_SPEED (default 5) writing its flight log
# under $WORK/px4-K (PX4_PARAMS: a file of `param set NAME VALUE` lines, run-px4 -P); sets
# PX4_INST, PX4_PID, PX4_RUN (its directory). Returns once PX4 has
# started its MAVLink links (its console says so).
PX4_RUNS=0
start_px4() {
  PX4_INST=$(free_instance)
  [ -n "$PX4_INST" ] || fail "no free PX4 instance (1-9 all locked or their ports taken)"
  PX4_RUNS=$((PX4_RUNS + 1))
  PX4_RUN="$WORK/px4-$PX4_RUNS"
  mkdir -p "$PX4_RUN"
  local params=()
  [ -z "${PX4_PARAMS:-}" ] || params=(-P "$PX4_PARAMS")
  "$RUN_PX4" -i "$PX4_INST" -s "${PX4_SPEED:-5}" -d "$PX4_RUN" "${params[@]}" >"$PX4_RUN.log" 2>&1 &
  PX4_PID=$!
  watch_child "$PX4_PID"
  for _ in $(seq 150); do
    grep -q "Startup script returned successfully" "$PX4_RUN.log" 2>/dev/null && {
      say "PX4 instance $PX4_INST (pid $PX4_PID${PX4_PARAMS:+, parameters from $PX4_PARAMS}): offboard udp 14580+$PX4_INST -> 14540+$PX4_INST, GCS 18570+$PX4_INST"
      return 0
    }
    kill -0 "$PX4_PID" 2>/dev/null || { tail -20 "$PX4_RUN.log" >&2; fail "PX4 exited at start"; }
    sleep 0.1
  done
  tail -20 "$PX4_RUN.log" >&2
  fail "PX4 did not finish its startup script within 15 s"
}

stop_px4() {
  stop_child "$PX4_PID"
  PX4_PID=""
}

# start_lidar WORLD SPAWN: `qavoid lidar-sim` on PX4's GCS link, PX4's local origin at SPAWN.
start_lidar() {
  "$BIN" lidar-sim --world "$1" --spawn "$2" --connect "udpout:127.0.0.1:$((18570 + PX4_INST))" \
    --speedup "${PX4_SPEED:-5}" >"$PX4_RUN-lidar.log" 2>&1 &
  LIDAR_PID=$!
  watch_child "$LIDAR_PID"
}

stop_lidar() {
  stop_child "$LIDAR_PID"
  LIDAR_PID=""
}

# newest_ulg: PX4's newest flight log of the current run.
newest_ulg() {
  find "$PX4_RUN" -name '*.ulg' -printf '%T@ %p\n' 2>/dev/null | sort -n | tail -1 | cut -d' ' -f2-
}
