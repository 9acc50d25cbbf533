#!/usr/bin/env python3
"""The fidelity probe: one scripted pymavlink client flown against real ArduCopter SITL and
against `qavoid sitl --profile ardupilot`, so a difference between them is seen the way a user's
script would see it.

`observe` connects over TCP, walks one fixed script (boot, commands before and after the EKF is
ready, stream requests, parameters, DISTANCE_SENSOR, every flight mode, the mission protocol, arm,
take-off, GUIDED setpoints in each frame and type mask, land, disarm) and writes what it saw as a
flat JSON record {key: value}. Only what a client can rely on is recorded: timestamps, noise and
measured positions are normalised into classes (result names, bit names, "toward"/"held", rates
bucketed against what was asked) so that runs of the same autopilot agree.

`diff` compares two records key by key and checks each difference against the known list
(tests/peers/fidelity_known.toml: key pattern + status + reason). Exit 1 on any difference the
list does not explain. Entries that no longer match anything are reported (the SITL was fixed:
delete them).

Usage:
  fidelity_probe.py observe --connect tcp:127.0.0.1:PORT --out A.json [--params-from B.json]
  fidelity_probe.py diff REFERENCE.json CANDIDATE.json --known fidelity_known.toml [--out D.txt]
"""
import argparse
import fnmatch
import json
import math
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink

# ArduCopter flight mode numbers (ArduCopter/mode.h, enum class Mode::Number).
COPTER_MODES = {
    "STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
    "CIRCLE": 7, "LAND": 9, "DRIFT": 11, "SPORT": 13, "POSHOLD": 16, "BRAKE": 17,
    "SMART_RTL": 21,
}
# Messages a client asks for (name: message id), all at STREAM_HZ; their rates are measured over
# RATE_WINDOW_S seconds of the autopilot's own time.
STREAMS = {
    "SYS_STATUS": 1, "EXTENDED_SYS_STATE": 245, "GPS_RAW_INT": 24, "ATTITUDE": 30,
    "ATTITUDE_QUATERNION": 31, "LOCAL_POSITION_NED": 32, "GLOBAL_POSITION_INT": 33,
    "POSITION_TARGET_LOCAL_NED": 85, "DISTANCE_SENSOR": 132, "ALTITUDE": 141,
    "EKF_STATUS_REPORT": 193, "HOME_POSITION": 242, "OBSTACLE_DISTANCE": 330,
    "BATTERY_STATUS": 147, "VFR_HUD": 74, "SYSTEM_TIME": 2,
}
STREAM_HZ = 4.0
RATE_WINDOW_S = 4.0
# A message id no autopilot streams (a dialect's unknown id): SET_MESSAGE_INTERVAL must say no.
BOGUS_MSG_ID = 60000
# Messages an autopilot sends on events (or on its own schedule, like ArduPilot's TIMESYNC
# requests), not as telemetry streams: whether one falls into a short window depends on timing,
# so the windows leave them out; TIMESYNC is recorded once for the whole run instead.
EVENT_MESSAGES = {"HEARTBEAT", "STATUSTEXT", "PARAM_VALUE", "TIMESYNC", "COMMAND_ACK",
                  "GPS_GLOBAL_ORIGIN", "HOME_POSITION"}
# Parameters the probe never changes (a new system id would cut the link; ArduPilot 4.7 applies
# MAV_SYSID at once).
NO_SET = {"SYSID_THISMAV", "MAV_SYS_ID", "MAV_SYSID"}
# Read on every autopilot besides the ones our SITL lists: ArduPilot 4.7 renamed SYSID_THISMAV.
EXTRA_PARAMS = ["MAV_SYSID"]
EKF_POS_HORIZ_ABS = 16
NAN = float("nan")
MASK_POS = 0x0DF8        # position only (velocity, acceleration, yaw, yaw rate ignored)
MASK_POS_YAW = 0x09F8    # position + yaw (MAVSDK's set_position_ned)
MASK_POS_YAWRATE = 0x05F8
MASK_VEL = 0x0DC7        # velocity only
MASK_ACC = 0x0C3F        # acceleration only
FORCE_SET = 0x0200


def fail(msg):
    print(f"fidelity probe: FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def enum_name(enum, value):
    e = M.enums.get(enum, {})
    return e[value].name if value in e else f"{enum}_{value}"


def result_name(r):
    return "NO_ACK" if r is None else enum_name("MAV_RESULT", r).replace("MAV_RESULT_", "")


def bits(value, enum):
    """{bit name: bool} for the flags of `enum` (END values left out)."""
    out = {}
    for v, e in M.enums[enum].items():
        if v and v & (v - 1) == 0 and not e.name.endswith("ENUM_END"):
            out[e.name] = bool(value & v)
    return out


def wrap_deg(a):
    return (a + 180.0) % 360.0 - 180.0


class Gone(Exception):
    """The autopilot closed the link or sent no HEARTBEAT for 5 s (it exited or crashed)."""


class Probe:
    def __init__(self, connect, wall_limit_s):
        self.obs = {}
        self.meta = {}
        self.t_end = time.time() + wall_limit_s
        # pymavlink retries a TCP connect itself: 20 tries 0.5 s apart (the autopilot may still
        # be starting), then gives up with the socket's error.
        try:
            self.conn = mavutil.mavlink_connection(
                connect, source_system=245, source_component=190, dialect="ardupilotmega",
                autoreconnect=False, retries=20, reconnect_delay=0.5)
        except OSError as e:
            fail(f"could not connect to {connect} within 10 s ({e}): is the autopilot running?")

        def gone():
            raise Gone()
        # pymavlink would print and reconnect on every read of a closed TCP link: a closed link
        # means the autopilot is gone.
        if hasattr(self.conn, "handle_eof"):
            self.conn.handle_eof = self.conn.handle_disconnect = gone
        self.sysid = None
        self.last_gcs_hb = 0.0
        self.sim_ms = None          # the autopilot's own clock (max time_boot_ms seen)
        self.hb = None
        self.modes = []             # distinct custom_mode values in order
        self.landed_states = []
        self.latest = {}
        self.counts = None          # per-type counts while a window is open
        self.ds_counts = None
        self.ds_fields = {}
        self.ds_max_seen = {}
        self.texts = []
        self.sources = set()
        self.last_hb_wall = time.time()

    # --- receiving -------------------------------------------------------------------------
    def pump(self, timeout=0.05):
        """Receives one message (or none within `timeout`), keeping every tracker up to date and
        sending our own 1 Hz GCS HEARTBEAT as a ground station does."""
        now = time.time()
        if now > self.t_end:
            fail("the probe ran over its wall-clock limit")
        if now - self.last_hb_wall > 5.0:
            raise Gone()
        if now - self.last_gcs_hb >= 1.0:
            self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                         M.MAV_STATE_ACTIVE)
            self.last_gcs_hb = now
        m = self.conn.recv_match(blocking=True, timeout=timeout)
        if m is None or m.get_type() == "BAD_DATA":
            return None
        if self.sysid is not None and m.get_srcSystem() != self.sysid:
            return None
        t = m.get_type()
        self.sources.add((m.get_srcSystem(), m.get_srcComponent()))
        if m.get_srcComponent() != 1:
            return m
        tb = getattr(m, "time_boot_ms", None)
        if isinstance(tb, int) and tb > 0:
            self.sim_ms = tb if self.sim_ms is None else max(self.sim_ms, tb)
        self.latest[t] = m
        if self.counts is not None:
            self.counts[t] = self.counts.get(t, 0) + 1
        if t == "HEARTBEAT" and m.type != M.MAV_TYPE_GCS:
            self.hb = m
            self.last_hb_wall = now
            if not self.modes or self.modes[-1] != m.custom_mode:
                self.modes.append(m.custom_mode)
        elif t == "EXTENDED_SYS_STATE":
            ls = enum_name("MAV_LANDED_STATE", m.landed_state).replace("MAV_LANDED_STATE_", "")
            if not self.landed_states or self.landed_states[-1] != ls:
                self.landed_states.append(ls)
        elif t == "DISTANCE_SENSOR":
            if self.ds_counts is not None:
                self.ds_counts[m.id] = self.ds_counts.get(m.id, 0) + 1
            f = {k: getattr(m, k) for k in ("min_distance", "max_distance", "type",
                                             "orientation", "covariance", "horizontal_fov",
                                             "vertical_fov", "signal_quality")}
            f["quaternion"] = ",".join(f"{q:g}" for q in m.quaternion)
            self.ds_fields[m.id] = f
            self.ds_max_seen[m.id] = max(self.ds_max_seen.get(m.id, 0), m.current_distance)
        elif t == "STATUSTEXT":
            self.texts.append(m.text)
        elif t == "TIMESYNC" and m.tc1 == 0:
            self.obs["timesync.autopilot_asks"] = True
        return m

    def wait(self, types, timeout, cond=lambda m: True):
        end = time.time() + timeout
        types = [types] if isinstance(types, str) else types
        while time.time() < end:
            m = self.pump()
            if m is not None and m.get_type() in types and m.get_srcComponent() == 1 and cond(m):
                return m
        return None

    def sim_wait(self, sim_s, wall_cap_s, each=None):
        """Lets `sim_s` seconds of the autopilot's own time pass (speed-up independent), calling
        `each()` every 50 ms of wall time meanwhile."""
        start = self.sim_ms
        end = time.time() + wall_cap_s
        last = 0.0
        while time.time() < end:
            if each is not None and time.time() - last >= 0.05:
                each()
                last = time.time()
            self.pump(0.02)
            if start is None:
                start = self.sim_ms
            elif self.sim_ms is not None and self.sim_ms - start >= sim_s * 1000:
                return True
        return False

    # --- commands --------------------------------------------------------------------------
    def command(self, cmd, *params, timeout=1.5):
        p = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(self.sysid, 1, cmd, 0, *p)
        ack = self.wait("COMMAND_ACK", timeout, lambda m: m.command == cmd)
        return None if ack is None else ack.result

    def record_cmd(self, key, cmd, *params):
        r = self.command(cmd, *params)
        self.obs[f"ack.{key}"] = result_name(r)
        return r

    def armed(self):
        return bool(self.hb and self.hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    def wait_armed(self, want, timeout):
        return self.wait("HEARTBEAT", timeout,
                         lambda m: bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED) == want)

    def set_mode(self, number):
        return self.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)

    def record_heartbeat(self, key):
        hb = self.wait("HEARTBEAT", 3)
        if hb is None:
            self.obs[f"{key}.heartbeat"] = "none"
            return
        for f in ("type", "autopilot", "base_mode", "custom_mode", "mavlink_version"):
            self.obs[f"{key}.heartbeat.{f}"] = getattr(hb, f)
        self.obs[f"{key}.heartbeat.system_status"] = enum_name("MAV_STATE", hb.system_status)

    def record_sys_status(self, key):
        self.latest.pop("SYS_STATUS", None)
        m = self.wait("SYS_STATUS", 3)
        if m is None:
            self.obs[f"{key}.sys_status"] = "none"
            return
        for field in ("present", "enabled", "health"):
            v = getattr(m, f"onboard_control_sensors_{field}")
            for name, on in bits(v, "MAV_SYS_STATUS_SENSOR").items():
                self.obs[f"{key}.sys_status.{field}.{name}"] = on

    def position(self):
        p = self.latest.get("LOCAL_POSITION_NED")
        a = self.latest.get("ATTITUDE")
        if p is None or a is None:
            return None
        return (p.x, p.y, p.z, math.degrees(a.yaw))

    # --- the script ------------------------------------------------------------------------
    def run(self, param_names):
        hb = self.wait("HEARTBEAT", 10, lambda m: m.type != M.MAV_TYPE_GCS)
        if hb is None:
            fail("no autopilot HEARTBEAT within 10 s")
        self.sysid = hb.get_srcSystem()
        t0 = time.time()
        for phase in (self.boot, self.request_streams, lambda: self.params(param_names),
                      self.wait_ekf, self.measure_streams, self.distance_sensors,
                      self.after_ekf, self.mission, self.flight, self.nan_setpoint):
            try:
                phase()
            except Gone:
                fail(f"the autopilot stopped sending HEARTBEAT (exited?) in {phase.__name__}")
            self.meta.setdefault("phase_wall_s", []).append(round(time.time() - t0, 1))
        self.obs.setdefault("timesync.autopilot_asks", False)
        self.obs["sources"] = ",".join(f"{s}/{c}" for s, c in sorted(self.sources))

    def boot(self):
        """What a client sees before it asks for anything, and the answers before the EKF is
        ready (the vehicle has just booted)."""
        self.record_heartbeat("boot")
        # The boot mode is left out: ArduCopter boots STABILIZE and its RC initialisation moves
        # it to the mode-switch position a moment later, so it depends on when we connected
        # (the mode is compared once the EKF is ready, "ready.heartbeat").
        del self.obs["boot.heartbeat.base_mode"], self.obs["boot.heartbeat.custom_mode"]
        self.counts = {}
        self.wait("NEVER", 0.5)
        for t in self.counts:
            if t not in EVENT_MESSAGES:
                self.obs[f"boot.unsolicited.{t}"] = True
        self.counts = None
        self.record_cmd("pre_ekf.disarm_when_disarmed", M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        self.record_cmd("pre_ekf.takeoff_disarmed", M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, 0, 0, 3)
        self.record_cmd("pre_ekf.mode_LOITER", M.MAV_CMD_DO_SET_MODE, 1, COPTER_MODES["LOITER"])
        self.record_cmd("pre_ekf.mode_GUIDED", M.MAV_CMD_DO_SET_MODE, 1, COPTER_MODES["GUIDED"])
        r = self.record_cmd("pre_ekf.arm", M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        if r == M.MAV_RESULT_ACCEPTED:
            self.wait_armed(True, 2)
            self.record_cmd("pre_ekf.takeoff_armed", M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, 0, 0, 3)
            self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
            self.wait_armed(False, 3)
        self.record_cmd("unknown_command_31000", 31000)
        self.record_cmd("pre_ekf.request_AUTOPILOT_VERSION", M.MAV_CMD_REQUEST_MESSAGE, 148)
        av = self.wait("AUTOPILOT_VERSION", 2)
        self.obs["autopilot_version.sent"] = av is not None
        if av is not None:
            for name, on in bits(av.capabilities, "MAV_PROTOCOL_CAPABILITY").items():
                self.obs[f"autopilot_version.capability.{name}"] = on

    def request_streams(self):
        """SET_MESSAGE_INTERVAL for each message a client asks for, right after boot."""
        us = int(1e6 / STREAM_HZ)
        for name, mid in STREAMS.items():
            self.record_cmd(f"set_message_interval.{name}", M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, us)
        self.record_cmd("set_message_interval.bogus_id", M.MAV_CMD_SET_MESSAGE_INTERVAL,
                        BOGUS_MSG_ID, us)

    def measure_streams(self):
        """Which messages arrive, and at what rate in the autopilot's own (simulated) time, once
        the EKF is ready (ArduPilot sends no LOCAL_POSITION_NED before it has an origin)."""
        self.counts, self.ds_counts = {}, {}
        t0 = self.sim_ms
        self.sim_wait(RATE_WINDOW_S, 15)
        t1 = self.sim_ms
        counts, ds_counts = self.counts, self.ds_counts
        self.counts = self.ds_counts = None
        if t0 is None or t1 is None or t1 <= t0:
            fail("no message carried time_boot_ms: cannot measure rates")
        span_s = (t1 - t0) / 1000.0
        for t, n in counts.items():
            key = f"streams.rate.{t}"
            if t in STREAMS:
                self.obs[key] = self.rate_class(n / span_s)
            elif t not in EVENT_MESSAGES:
                self.obs[f"streams.unrequested.{t}"] = True
        for t in STREAMS:
            self.obs.setdefault(f"streams.rate.{t}", "none")
        for i, n in ds_counts.items():
            self.obs[f"streams.distance_sensor_rate.id{i}"] = self.rate_class(n / span_s)
        self.meta["rates_hz"] = {t: round(n / span_s, 2) for t, n in counts.items()}

    @staticmethod
    def rate_class(hz):
        if abs(hz - STREAM_HZ) <= 0.25 * STREAM_HZ:
            return "as_requested"
        return f"{round(hz * 2) / 2:g}Hz"

    def distance_sensors(self):
        self.wait("NEVER", 0.5)
        self.obs["distance_sensor.ids"] = ",".join(str(i) for i in sorted(self.ds_fields))
        for i, f in self.ds_fields.items():
            for k, v in f.items():
                self.obs[f"distance_sensor.id{i}.{k}"] = v
            top = self.ds_max_seen[i]
            mx = f["max_distance"]
            self.obs[f"distance_sensor.id{i}.largest_reading"] = (
                "max+1" if top == mx + 1 else "max" if top == mx else
                "below_max" if top < mx else "above_max+1")

    def params(self, names):
        """PARAM_REQUEST_READ / PARAM_SET of each parameter our SITL models: exists, type,
        default, the echo of a set, the read-back; every set is undone."""
        self.meta["param_names"] = names
        for name in list(dict.fromkeys(names + EXTRA_PARAMS)):
            v = self.read_param(name)
            key = f"param.{name}"
            if v is None:
                self.obs[f"{key}.exists"] = False
                continue
            self.obs[f"{key}.exists"] = True
            self.obs[f"{key}.type"] = enum_name("MAV_PARAM_TYPE", v.param_type)
            self.obs[f"{key}.default"] = round(v.param_value, 4)
            if name in NO_SET:
                continue
            old = v.param_value
            new = old + 1.0 if old == int(old) else old * 1.5
            echo = self.set_param(name, new, v.param_type)
            self.obs[f"{key}.set_echo"] = "none" if echo is None else (
                "new_value" if abs(echo.param_value - new) < 1e-3 else "other_value")
            back = self.read_param(name)
            self.obs[f"{key}.read_back"] = "none" if back is None else (
                "new_value" if abs(back.param_value - new) < 1e-3 else "old_value"
                if abs(back.param_value - v.param_value) < 1e-3 else "other_value")
            self.set_param(name, v.param_value, v.param_type)
        unknown = self.read_param("QAVOID_NO_SUCH")
        self.obs["param.unknown.read_reply"] = unknown is not None

    def read_param(self, name):
        for _ in range(2):
            self.conn.mav.param_request_read_send(self.sysid, 1, name.encode(), -1)
            m = self.wait("PARAM_VALUE", 1.0, lambda m: m.param_id == name)
            if m is not None:
                return m
        return None

    def set_param(self, name, value, ptype):
        self.conn.mav.param_set_send(self.sysid, 1, name.encode(), value, ptype)
        return self.wait("PARAM_VALUE", 1.5, lambda m: m.param_id == name)

    def wait_ekf(self):
        m = self.wait("EKF_STATUS_REPORT", 60, lambda m: m.flags & EKF_POS_HORIZ_ABS)
        self.obs["ekf.pos_horiz_abs_reached"] = m is not None
        if m is None:
            fail("the EKF never reported POS_HORIZ_ABS within 60 s")
        # Let the estimator settle as a user would (ArduPilot arms only once GPS is in use).
        self.sim_wait(15, 10)

    def after_ekf(self):
        self.record_heartbeat("ready")
        self.record_sys_status("ready")
        self.record_cmd("ready.takeoff_disarmed", M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, 0, 0, 3)
        for name, number in COPTER_MODES.items():
            r = self.set_mode(number)
            self.obs[f"ack.ready.mode_{name}"] = result_name(r)
            hb = self.wait("HEARTBEAT", 2)
            self.obs[f"mode.ready.{name}.entered"] = bool(hb and hb.custom_mode == number)
        self.set_mode(COPTER_MODES["GUIDED"])
        # The legacy SET_MODE message (MAVProxy's "mode" before MAV_CMD_DO_SET_MODE).
        self.conn.mav.set_mode_send(self.sysid, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                    COPTER_MODES["LOITER"])
        hb = self.wait("HEARTBEAT", 2, lambda m: m.custom_mode == COPTER_MODES["LOITER"])
        self.obs["mode.set_mode_message.LOITER.entered"] = hb is not None
        self.set_mode(COPTER_MODES["GUIDED"])
        self.record_cmd("ready.request_HOME_POSITION", M.MAV_CMD_REQUEST_MESSAGE, 242)
        self.obs["home_position.sent_on_request"] = self.wait("HOME_POSITION", 2) is not None

    def mission(self):
        """MISSION_COUNT -> MISSION_REQUEST_INT -> MISSION_ITEM_INT ... -> MISSION_ACK with three
        waypoints, then MISSION_REQUEST_LIST, then MISSION_CLEAR_ALL."""
        gp = self.latest.get("GLOBAL_POSITION_INT")
        lat, lon = (gp.lat, gp.lon) if gp else (0, 0)
        items = [(lat + 100 * k, lon + 100 * k, 5.0 + k) for k in range(3)]
        self.conn.mav.mission_count_send(self.sysid, 1, len(items), M.MAV_MISSION_TYPE_MISSION)
        requests, ack = [], None
        end = time.time() + 8
        while time.time() < end and ack is None:
            m = self.wait(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 1.5)
            if m is None:
                break
            if m.get_type() == "MISSION_ACK":
                ack = m
                break
            requests.append(f"{m.get_type()}:{m.seq}")
            if 0 <= m.seq < len(items):
                la, lo, alt = items[m.seq]
                self.conn.mav.mission_item_int_send(
                    self.sysid, 1, m.seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                    M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 2.0, 0, NAN, la, lo, alt,
                    M.MAV_MISSION_TYPE_MISSION)
        self.obs["mission.upload.requests"] = ",".join(dict.fromkeys(requests)) or "none"
        self.obs["mission.upload.ack"] = "none" if ack is None else enum_name(
            "MAV_MISSION_RESULT", ack.type)
        self.conn.mav.mission_request_list_send(self.sysid, 1, M.MAV_MISSION_TYPE_MISSION)
        cnt = self.wait("MISSION_COUNT", 1.5)
        self.obs["mission.download.count"] = "none" if cnt is None else cnt.count
        if cnt is not None:
            for seq in range(min(cnt.count, 6)):
                self.conn.mav.mission_request_int_send(self.sysid, 1, seq,
                                                       M.MAV_MISSION_TYPE_MISSION)
                it = self.wait("MISSION_ITEM_INT", 1.5, lambda m, s=seq: m.seq == s)
                key = f"mission.download.item{seq}"
                if it is None:
                    self.obs[key] = "none"
                    continue
                self.obs[f"{key}.frame"] = enum_name("MAV_FRAME", it.frame)
                self.obs[f"{key}.command"] = enum_name("MAV_CMD", it.command)
                self.obs[f"{key}.matches_upload"] = any(
                    (it.x, it.y) == (la, lo) and abs(it.z - alt) < 1e-3 for la, lo, alt in items)
            self.conn.mav.mission_ack_send(self.sysid, 1, M.MAV_MISSION_ACCEPTED,
                                           M.MAV_MISSION_TYPE_MISSION)
        self.conn.mav.mission_clear_all_send(self.sysid, 1, M.MAV_MISSION_TYPE_MISSION)
        ack = self.wait("MISSION_ACK", 1.5)
        self.obs["mission.clear_all.ack"] = "none" if ack is None else enum_name(
            "MAV_MISSION_RESULT", ack.type)

    def flight(self):
        self.modes = self.modes[-1:]
        self.landed_states = []
        if self.record_cmd("ready.arm", M.MAV_CMD_COMPONENT_ARM_DISARM, 1) != M.MAV_RESULT_ACCEPTED:
            fail(f"arming refused after the EKF was ready; texts: {self.texts[-5:]}")
        self.wait_armed(True, 3)
        self.record_heartbeat("armed")
        self.record_cmd("armed.arm_again", M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        # Armed on the ground with no take-off: both disarm by themselves (DISARM_DELAY 10 s).
        self.sim_wait(13, 10)
        self.obs["armed.auto_disarm_after_13s"] = not self.armed()
        if self.armed():
            self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        self.wait_armed(False, 3)
        self.set_mode(COPTER_MODES["GUIDED"])
        self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        if self.wait_armed(True, 3) is None:
            fail("could not re-arm for the take-off")
        self.record_cmd("armed.takeoff", M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, 0, 0, 3)
        up = self.wait("GLOBAL_POSITION_INT", 30, lambda m: m.relative_alt > 2700)
        self.obs["takeoff.reached_3m"] = up is not None
        if up is None:
            fail(f"take-off to 3 m not reached; texts: {self.texts[-5:]}")
        self.sim_wait(3, 5)
        self.record_heartbeat("air")
        self.record_sys_status("air")
        self.record_cmd("air.takeoff_again", M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, 0, 0, 3)
        self.record_cmd("air.mode_GUIDED_again", M.MAV_CMD_DO_SET_MODE, 1, COPTER_MODES["GUIDED"])
        self.setpoints()
        r = self.record_cmd("air.disarm_unforced", M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        if r == M.MAV_RESULT_ACCEPTED:
            self.obs["land.skipped_fell"] = True
        else:
            self.record_cmd("air.land", M.MAV_CMD_NAV_LAND)
            self.sim_wait(1.5, 3)
            self.record_heartbeat("landing")
            down = self.wait_armed(False, 60)
            self.obs["land.disarmed"] = down is not None
            self.record_heartbeat("landed")
        # Modes only: the system_status of each phase is in its heartbeat record, and the
        # moment between touchdown and disarm is too short to be seen every time.
        self.obs["flight.modes"] = " > ".join(str(c) for c in self.modes)
        self.obs["flight.landed_states"] = " > ".join(self.landed_states) or "none"

    def nan_setpoint(self):
        """Last, because it may end the autopilot: a position setpoint with NaN in a used field
        (x), in the air in GUIDED. Does the autopilot ignore it and live on?"""
        self.set_mode(COPTER_MODES["GUIDED"])
        self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        if self.wait_armed(True, 3) is None:
            fail("could not re-arm for the NaN setpoint")
        self.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, 0, 0, 2)
        if self.wait("GLOBAL_POSITION_INT", 30, lambda m: m.relative_alt > 1700) is None:
            fail("second take-off (to 2 m) not reached")
        pos = self.position()
        for _ in range(5):
            self.conn.mav.set_position_target_local_ned_send(
                0, self.sysid, 1, M.MAV_FRAME_LOCAL_NED, MASK_POS, NAN, pos[1], pos[2],
                0, 0, 0, 0, 0, 0, 0, 0)
        try:
            alive = self.sim_wait(3, 8)
        except Gone:
            alive = False
        self.obs["guided.local_pos_nan_x.autopilot_alive"] = alive
        if alive:
            self.command(M.MAV_CMD_NAV_LAND)
            self.wait_armed(False, 60)

    # --- GUIDED setpoints ------------------------------------------------------------------
    def setpoints(self):
        """Each case streams one setpoint at 20 Hz (wall) for 3 s of the autopilot's time and
        classifies what the vehicle did: toward the target, held, or elsewhere; yaw kept,
        turned to the asked yaw, or turned otherwise. A position hold settles between cases."""
        cases = [
            # name, frame, mask, (x, y, z or None for "keep altitude"), (vx, vy, vz),
            # (ax, ay, az), yaw_deg, yaw_rate, expected direction ("N", "E", "W", "fwd")
            ("local_pos", M.MAV_FRAME_LOCAL_NED, MASK_POS, (3, 0), None, None, None, None, "N"),
            ("local_pos_yaw90", M.MAV_FRAME_LOCAL_NED, MASK_POS_YAW, (0, 3), None, None, 90, None,
             "E"),
            ("local_vel", M.MAV_FRAME_LOCAL_NED, MASK_VEL, None, (0, -1, 0), None, None, None, "W"),
            ("body_vel", M.MAV_FRAME_BODY_NED, MASK_VEL, None, (1, 0, 0), None, None, None, "fwd"),
            ("local_offset_pos", M.MAV_FRAME_LOCAL_OFFSET_NED, MASK_POS, (0, -3), None, None,
             None, None, "W"),
            ("body_offset_pos", M.MAV_FRAME_BODY_OFFSET_NED, MASK_POS, (3, 0), None, None, None,
             None, "fwd"),
            ("local_pos_yawrate", M.MAV_FRAME_LOCAL_NED, MASK_POS_YAWRATE, (0, 0), None, None,
             None, 0.5, "none"),
            ("local_acc", M.MAV_FRAME_LOCAL_NED, MASK_ACC, None, None, (1, 0, 0), None, None, "N"),
            ("local_pos_force_set", M.MAV_FRAME_LOCAL_NED, MASK_POS | FORCE_SET, (3, 0), None,
             None, None, None, "N"),
            ("global_frame_in_local_msg", M.MAV_FRAME_GLOBAL_RELATIVE_ALT, MASK_POS, (3, 0), None,
             None, None, None, "N"),
            ("global_int_pos", "global", MASK_POS, (3, 0), None, None, None, None, "N"),
        ]
        for case in cases:
            self.setpoint_case(*case)

    def setpoint_case(self, name, frame, mask, pos, vel, acc, yaw_deg, yaw_rate, expect):
        start = self.position()
        gp = self.latest.get("GLOBAL_POSITION_INT")
        if start is None or gp is None:
            self.obs[f"guided.{name}"] = "no_position"
            return
        n0, e0, d0, yaw0 = start
        relative = frame in (M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_OFFSET_NED)
        px, py = pos if pos else (0, 0)
        if pos and not relative and frame != M.MAV_FRAME_GLOBAL_RELATIVE_ALT:
            px, py = (n0 + px if not math.isnan(px) else NAN), e0 + py
        pz = d0 if not relative else 0.0
        v = vel or (0, 0, 0)
        a = acc or (0, 0, 0)
        yaw = math.radians(yaw_deg) if yaw_deg is not None else 0.0
        rate = yaw_rate or 0.0
        lat = gp.lat + int(round(px / 111_319.5 * 1e7)) if frame == "global" else 0
        lon = gp.lon

        def send():
            if frame == "global":
                self.conn.mav.set_position_target_global_int_send(
                    0, self.sysid, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mask, lat, lon,
                    gp.relative_alt / 1000.0, 0, 0, 0, 0, 0, 0, yaw, rate)
            else:
                self.conn.mav.set_position_target_local_ned_send(
                    0, self.sysid, 1, frame, mask, px, py, pz, *v, *a, yaw, rate)

        self.sim_wait(3, 4, send)
        end = self.position()
        dn, de, dd = end[0] - n0, end[1] - e0, end[2] - d0
        h = math.hypot(dn, de)
        heading = math.radians(yaw0)
        unit = {"N": (1, 0), "E": (0, 1), "W": (0, -1),
                "fwd": (math.cos(heading), math.sin(heading))}.get(expect)
        if unit is None:
            move = "held" if h < 0.5 else "moved"
        else:
            along = dn * unit[0] + de * unit[1]
            move = "toward" if along >= 1.0 else "held" if h < 0.5 else "away" if along <= -1.0 \
                else "elsewhere"
        dyaw = wrap_deg(end[3] - yaw0)
        if yaw_deg is not None and abs(wrap_deg(end[3] - yaw_deg)) < 10:
            turn = "to_asked_yaw"
        else:
            turn = "kept" if abs(dyaw) < 10 else "turned"
        self.obs[f"guided.{name}.move"] = move
        self.obs[f"guided.{name}.vertical"] = "level" if abs(dd) < 0.5 else "changed"
        self.obs[f"guided.{name}.yaw"] = turn
        self.meta.setdefault("guided", {})[name] = [round(dn, 2), round(de, 2), round(dd, 2),
                                                    round(dyaw, 1)]
        # Settle: back to where the case started, nose north, for 6 s (keeps the vehicle near
        # the spawn point whatever the cases did).
        hold = (n0, e0, d0)
        self.sim_wait(6, 6, lambda: self.conn.mav.set_position_target_local_ned_send(
            0, self.sysid, 1, M.MAV_FRAME_LOCAL_NED, MASK_POS_YAW, *hold, 0, 0, 0, 0, 0, 0, 0, 0))


def load_record(path):
    """A record written by `observe`, or a clear failure naming the file."""
    try:
        with open(path) as f:
            record = json.load(f)
        if not isinstance(record["observations"], dict) or not isinstance(record["meta"], dict):
            raise TypeError("observations and meta must be objects")
        return record
    except (OSError, ValueError, KeyError, TypeError) as e:
        fail(f"{path}: not a fidelity probe record ({type(e).__name__}: {e}); "
             "write one with `fidelity_probe.py observe`")


def observe(args):
    names = []
    if args.params_from:
        names = load_record(args.params_from)["meta"].get("param_names")
        if not isinstance(names, list):
            fail(f"{args.params_from}: meta.param_names missing: observe our SITL first")
    probe = Probe(args.connect, args.limit)
    if not args.params_from:
        names = list_params(probe)
    probe.run(names)
    record = {"observations": probe.obs, "meta": probe.meta}
    with open(args.out, "w") as f:
        json.dump(record, f, indent=1, sort_keys=True)
    print(f"fidelity probe: {len(probe.obs)} observations written to {args.out}")


def list_params(probe):
    """Every parameter name the autopilot lists (used on our SITL: the ones it models)."""
    hb = probe.wait("HEARTBEAT", 10, lambda m: m.type != M.MAV_TYPE_GCS)
    if hb is None:
        fail("no autopilot HEARTBEAT within 10 s")
    probe.conn.mav.param_request_list_send(hb.get_srcSystem(), 1)
    names, total = set(), None
    end = time.time() + 10
    while time.time() < end and (total is None or len(names) < total):
        m = probe.wait("PARAM_VALUE", 1.0)
        if m is None:
            break
        names.add(m.param_id)
        total = m.param_count
    if not names:
        fail("PARAM_REQUEST_LIST: no PARAM_VALUE")
    if total is not None and len(names) < total:
        fail(f"PARAM_REQUEST_LIST: {len(names)} of {total} parameters arrived")
    return sorted(names)


def load_known(path):
    import tomllib
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as e:
        fail(f"{path}: cannot read the known differences ({e})")
    known = data.get("difference", [])
    if not isinstance(known, list):
        fail(f"{path}: 'difference' must be an array of tables ([[difference]])")
    for i, k in enumerate(known):
        if not isinstance(k, dict):
            fail(f"{path}: [[difference]] #{i + 1} is not a table")
        for field in ("key", "status", "reason"):
            if not isinstance(k.get(field), str) or not k[field].strip():
                fail(f"{path}: [[difference]] #{i + 1} needs a non-empty string '{field}'")
        if k["status"] not in ("stays", "to fix"):
            fail(f"{path}: [[difference]] #{i + 1} ({k['key']}): status must be 'stays' or "
                 f"'to fix', not '{k['status']}'")
    return known


def diff(args):
    ref = load_record(args.reference)["observations"]
    cand = load_record(args.candidate)["observations"]
    known = load_known(args.known)
    used = [0] * len(known)
    lines, new = [], []
    for key in sorted(set(ref) | set(cand)):
        a, b = ref.get(key, "<absent>"), cand.get(key, "<absent>")
        if a == b:
            continue
        hit = next((i for i, k in enumerate(known) if fnmatch.fnmatchcase(key, k["key"])), None)
        line = f"{key}: reference {a!r}, candidate {b!r}"
        if hit is None:
            new.append(line)
            lines.append(f"NEW      {line}")
        else:
            used[hit] += 1
            lines.append(f"{known[hit]['status']:<8} {line}")
    stale = [k["key"] for k, n in zip(known, used) if n == 0]
    same = len(set(ref) & set(cand)) - sum(1 for k in set(ref) & set(cand) if ref[k] != cand[k])
    text = "\n".join(lines + [f"STALE    known entry matches nothing now: {s}" for s in stale])
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")
    print(text)
    print(f"fidelity probe: {same} observations agree, {len(lines)} differ "
          f"({len(lines) - len(new)} known, {len(new)} new); {len(stale)} stale known entries")
    if new:
        print("fidelity probe: FAIL: new differences (fix the SITL, or list them with a reason "
              f"in {args.known}):", file=sys.stderr)
        for line in new:
            print(f"  {line}", file=sys.stderr)
        sys.exit(1)
    print("fidelity probe: PASS")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    o = sub.add_parser("observe", help="run the script against one autopilot")
    o.add_argument("--connect", required=True, help="pymavlink address, e.g. tcp:127.0.0.1:5760")
    o.add_argument("--out", required=True, help="the observation record (JSON)")
    o.add_argument("--params-from", help="take the parameter names from this record")
    o.add_argument("--limit", type=float, default=150, help="wall-clock limit, seconds")
    d = sub.add_parser("diff", help="compare two records against the known differences")
    d.add_argument("reference", help="the real autopilot's record")
    d.add_argument("candidate", help="our SITL's record")
    d.add_argument("--known", required=True, help="the known differences (TOML)")
    d.add_argument("--out", help="also write the difference list here")
    args = ap.parse_args()
    observe(args) if args.cmd == "observe" else diff(args)


if __name__ == "__main__":
    main()
