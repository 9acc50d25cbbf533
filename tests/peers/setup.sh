#!/usr/bin/env bash
# Everything the suite installs, in one place, so that `scripts/test-all` can run it in the
# background while the Rust build takes the cores (it waits for it before the first stage that
# needs any of it): Chromium (the monitor's browser test) and `bc` (the real PX4's launcher) with
# apt where we are root, and pymavlink, MAVSDK-Python and pyulog into .venv/. Each driver still
# checks and installs what it needs itself, so every one of them also runs alone.
# Exit 0 when everything is there; otherwise 1, having said what is missing (Chromium missing is
# only a notice: the browser test then skips loudly).
set -uo pipefail
cd "$(dirname "$0")/../.."
rc=0
want_apt=""
if ! command -v chromium >/dev/null 2>&1 && ! command -v chromium-browser >/dev/null 2>&1; then
  want_apt="$want_apt chromium"
fi
command -v bc >/dev/null 2>&1 || want_apt="$want_apt bc"
if [ -n "$want_apt" ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "setup: installing$want_apt (apt)"
    # shellcheck disable=SC2086
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $want_apt) >/dev/null \
      || echo "setup: NOTICE: apt-get install$want_apt failed: the browser test will SKIP, the PX4 stages will fail"
  else
    echo "setup: NOTICE:$want_apt missing and no way to install it here (not root, or no apt-get)"
  fi
fi
VENV=.venv
if ! command -v python3 >/dev/null; then
  echo "setup: python3 not found: install Python 3.11 or newer" >&2
  exit 1
fi
[ -x "$VENV/bin/python" ] || python3 -m venv "$VENV" \
  || { echo "setup: python3 -m venv failed (Debian/Ubuntu: apt install python3-venv)" >&2; exit 1; }
if ! "$VENV/bin/python" -c "import pymavlink, mavsdk, pyulog" 2>/dev/null; then
  echo "setup: installing pymavlink, mavsdk and pyulog into $VENV"
  timeout 600 "$VENV/bin/pip" install --quiet --disable-pip-version-check pymavlink mavsdk pyulog \
    || { echo "setup: pip install pymavlink mavsdk pyulog failed (is the package registry reachable?)" >&2; rc=1; }
fi
exit "$rc"
