# The part every driver of a real autopilot SITL shares (px4_common.sh, ardupilot_common.sh,
# faults_real.sh): sourced, never run. Strict mode and the repository root as the working
# directory, a scratch folder, messages, the children killed on exit (also on failure, KEEP_DIR
# keeps the scratch folder), the Python peer ready in .venv/, qavoid found or built.
# The sourcing script sets NAME first; then it calls, in order:
#   skip_unless_present DIR/LAUNCHER WHAT   exit 0 with a loud SKIPPED line when it is missing
#   python_peers MODULE=PACKAGE...          import each MODULE, pip-install the missing PACKAGEs
#   find_qavoid                             BIN: QAVOID_BIN, or target/debug/qavoid built now
# and registers every child it starts with `watch_child PID` (stop_child PID stops one early).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
# Sourced once even when a driver sources both px4_common.sh and ardupilot_common.sh.
if [ -z "${REAL_SITL_COMMON:-}" ]; then
REAL_SITL_COMMON=1
NAME=${NAME:-real sitl peers}
VENV=.venv
PY="$VENV/bin/python"
WORK=$(mktemp -d)
CHILDREN=""

say() { echo "== $NAME: $*"; }
fail() { echo "$NAME: FAILED: $*" >&2; exit 1; }
stop_child() { # stop_child PID: TERM, then KILL after 5 s
  local pid=$1
  [ -n "$pid" ] || return 0
  kill -0 "$pid" 2>/dev/null || return 0
  kill -TERM "$pid" 2>/dev/null || true
  for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
  kill -KILL "$pid" 2>/dev/null || true
  wait "$pid" 2>/dev/null || true
}
watch_child() { CHILDREN="$1 $CHILDREN"; }
cleanup() {
  local pid
  for pid in $CHILDREN; do stop_child "$pid"; done
  if [ -n "${KEEP_DIR:-}" ]; then mkdir -p "$KEEP_DIR" && cp -r "$WORK"/. "$KEEP_DIR"/; fi
  rm -rf "$WORK"
}
trap cleanup EXIT

skip_unless_present() { # skip_unless_present LAUNCHER WHAT
  if [ ! -x "$1" ]; then
    echo "$NAME: SKIPPED: no $2 at $1 (the shared folder beside the clone); nothing was tested"
    exit 0
  fi
}

python_peers() { # python_peers MODULE=PACKAGE...: Python >= 3.11 in .venv with those modules
  command -v python3 >/dev/null || fail "python3 not found: install Python 3.11 or newer"
  if [ ! -x "$PY" ]; then
    say "creating $VENV"
    python3 -m venv "$VENV" || fail "python3 -m venv failed (Debian/Ubuntu: apt install python3-venv)"
  fi
  "$PY" -c 'import sys; sys.exit(sys.version_info < (3, 11))' || fail "$PY is older than Python 3.11 (tomllib needed)"
  local want="" m
  for m in "$@"; do "$PY" -c "import ${m%%=*}" 2>/dev/null || want="$want ${m#*=}"; done
  [ -z "$want" ] && return 0
  say "installing$want into $VENV"
  # shellcheck disable=SC2086
  timeout 600 "$VENV/bin/pip" install --quiet --disable-pip-version-check $want \
    || fail "pip install$want failed (is the package registry reachable?)"
}

find_qavoid() {
  if [ -n "${QAVOID_BIN:-}" ]; then
    BIN=$QAVOID_BIN
    [ -x "$BIN" ] || fail "QAVOID_BIN=$BIN is not an executable"
  else
    BIN=target/debug/qavoid
    say "building qavoid"
    local rc=0
    timeout 1800 cargo build --quiet --bin qavoid || rc=$?
    [ "$rc" -ne 124 ] || fail "cargo build --bin qavoid did not finish within 30 min (a loaded machine? build first, or set QAVOID_BIN)"
    [ "$rc" -eq 0 ] || fail "cargo build --bin qavoid failed (exit $rc, messages above)"
  fi
}

free_udp_port() {
  "$PY" -c 'import socket; s=socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}
free_tcp_port() {
  "$PY" -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}
fi
