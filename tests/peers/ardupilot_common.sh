# Shared by the drivers that run real ArduCopter SITL (ardupilot_fly.sh, fidelity.sh,
# faults_real.sh): sourced, never run. On top of real_sitl_common.sh (strict mode, scratch folder,
# messages, children killed on exit, .venv, qavoid): finds ArduPilot beside the clone
# (../shared/ardupilot/, relative to the repository root) or skips loudly, picks an ArduPilot
# instance whose ports are free, and starts / stops it.
NAME=${NAME:-ardupilot peers}
source "$(dirname "${BASH_SOURCE[0]}")/real_sitl_common.sh"
AP_DIR=../shared/ardupilot
AP_PID=""
SITL_PID=""

skip_unless_present "$AP_DIR/run-arducopter" "ArduCopter SITL"
python_peers pymavlink=pymavlink
find_qavoid

# An ArduPilot instance N whose TCP 5760+10N, 5762+10N, 5763+10N and UDP 5501+10N are all free on
# every interface (ArduPilot binds 0.0.0.0). Starts at a random N so parallel runs rarely meet.
free_instance() {
  "$PY" - <<'PY'
import random, socket
def free(port, kind):
    s = socket.socket(socket.AF_INET, kind)
    try:
        s.bind(("0.0.0.0", port)); return True
    except OSError:
        return False
    finally:
        s.close()
start = random.randrange(3, 60)
for k in range(57):
    n = 3 + (start - 3 + k) % 57
    tcp = [5760 + 10 * n, 5762 + 10 * n, 5763 + 10 * n]
    if all(free(p, socket.SOCK_STREAM) for p in tcp) and free(5501 + 10 * n, socket.SOCK_DGRAM):
        print(n); break
PY
}

listening() { # listening PORT: is a TCP server listening on PORT (any interface)?
  "$PY" - "$1" <<'PY'
import sys
port = int(sys.argv[1])
for path in ("/proc/net/tcp", "/proc/net/tcp6"):
    try:
        rows = open(path).read().splitlines()[1:]
    except OSError:
        continue
    for r in rows:
        f = r.split()
        if f[3] == "0A" and int(f[1].split(":")[1], 16) == port:
            sys.exit(0)
sys.exit(1)
PY
}

# start_arducopter [PARAMS]: real ArduCopter at speed-up AP_SPEEDUP (default 10) with its posts,
# PARAMS extra parameter files (comma separated, as run-arducopter -P); sets AP_INST, AP_PORT,
# AP_PID.
start_arducopter() {
  local extra=()
  [ -z "${1:-}" ] || extra=(-P "$1")
  AP_INST=$(free_instance)
  [ -n "$AP_INST" ] || fail "no free ArduPilot instance (ports 5790-6360 all taken)"
  AP_PORT=$((5760 + 10 * AP_INST))
  mkdir -p "$WORK/arducopter"
  if [ -n "${AP_UDP_PORT:-}" ]; then
    # MAVLink over UDP as well: ArduPilot SITL's own `--serial1 udpclient:HOST:PORT` (SERIAL1
    # sends to the companion's udpin socket). run-arducopter takes no extra arguments, so its
    # command line for `-p posts` is spelled out here (keep it in step with run-arducopter).
    [ -z "${1:-}" ] || fail "AP_UDP_PORT with extra parameter files is not supported here"
    local ap; ap=$(cd "$AP_DIR" && pwd)
    (cd "$WORK/arducopter" && exec "$ap/arducopter" --model + --speedup "${AP_SPEEDUP:-10}" -I "$AP_INST" \
      --sysid 1 -w --serial0 tcp:0 --serial5 sim:rplidara2: --serial1 "udpclient:127.0.0.1:$AP_UDP_PORT" \
      --home 51.8752066,14.6487840,54.15,0 \
      --defaults "$ap/params/copter.parm,$ap/params/guided_default.parm,$ap/params/prx_posts.parm") \
      >"$WORK/arducopter.log" 2>&1 &
  else
    "$AP_DIR/run-arducopter" -I "$AP_INST" -s "${AP_SPEEDUP:-10}" -p posts "${extra[@]}" -d "$WORK/arducopter" >"$WORK/arducopter.log" 2>&1 &
  fi
  AP_PID=$!
  watch_child "$AP_PID"
  for _ in $(seq 100); do
    listening "$AP_PORT" && { say "ArduCopter instance $AP_INST on tcp 127.0.0.1:$AP_PORT (pid $AP_PID)"; return 0; }
    kill -0 "$AP_PID" 2>/dev/null || { tail -20 "$WORK/arducopter.log" >&2; fail "ArduCopter exited at start"; }
    sleep 0.1
  done
  tail -20 "$WORK/arducopter.log" >&2
  fail "ArduCopter did not listen on tcp $AP_PORT within 10 s"
}

stop_arducopter() {
  stop_child "$AP_PID"
  AP_PID=""
}
