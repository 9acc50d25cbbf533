#!/usr/bin/env python3
"""The PX4 fidelity probe: one scripted pymavlink client against the real PX4 SITL
(../shared/px4, SIH) and against `qavoid sitl --profile px4`, on the offboard link (where MAVSDK
and the companion talk), so a difference is seen the way a user's script would see it.

`observe` walks one fixed script: boot to armable (HEARTBEAT fields, the first arm attempts),
the streams PX4 sends unasked and their rates (bucketed, on the autopilot's own clock),
SET_MESSAGE_INTERVAL / REQUEST_MESSAGE answers, HOME_POSITION, COMMAND_ACK results for
commands PX4 refuses (OFFBOARD without a setpoint, NAV_GUIDED_ENABLE, an unknown command), the
modes in HEARTBEAT after each DO_SET_MODE, the mission protocol (clear, upload, download),
OFFBOARD entry and flight, OFFBOARD loss (the setpoint stream stops), landing and disarm. It
writes a flat JSON record {key: value} of classes, not raw numbers, so runs of the same autopilot
agree. `diff` is tests/peers/fidelity_probe.py's: every difference must be listed with its reason
in tests/peers/px4_fidelity_known.toml, or it fails.

Usage:
  px4_fidelity_probe.py observe --connect udpin:127.0.0.1:PORT --out A.json
  px4_fidelity_probe.py diff REAL.json OURS.json --known tests/peers/px4_fidelity_known.toml
"""
import argparse
import json
import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
sys.dont_write_bytecode = True
import fidelity_probe as fp  # noqa: E402

M = fp.M
NAN = float("nan")
# PX4 custom_mode = main << 16 | sub << 24 (commander/px4_custom_mode.h)
MAIN = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD",
        7: "STABILIZED", 8: "RATTITUDE"}
AUTO_SUB = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND",
            8: "FOLLOW_TARGET", 9: "PRECLAND"}
# Streams a client may see unasked on the offboard link (HEARTBEAT and events left out).
STREAMS = ["SYS_STATUS", "EXTENDED_SYS_STATE", "LOCAL_POSITION_NED", "ATTITUDE",
           "ATTITUDE_QUATERNION", "GLOBAL_POSITION_INT", "GPS_RAW_INT", "ALTITUDE",
           "BATTERY_STATUS", "VFR_HUD", "SYSTEM_TIME", "POSITION_TARGET_LOCAL_NED",
           "OBSTACLE_DISTANCE", "DISTANCE_SENSOR", "MISSION_CURRENT", "EKF_STATUS_REPORT",
           "ESTIMATOR_STATUS", "ATTITUDE_TARGET", "SERVO_OUTPUT_RAW", "RC_CHANNELS"]
MASK_POS = 0x0DF8
EARTH_M = 6378137.0


def mode_name(custom_mode):
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    name = MAIN.get(main, f"MAIN_{main}")
    return f"AUTO.{AUTO_SUB.get(sub, sub)}" if main == 4 else name


def rate_class(hz):
    """A rate in simulated Hz, bucketed: what a client can rely on, not the exact number."""
    # Wide classes: on a busy 2-core machine PX4's SIH keeps lockstep but its MAVLink thread
    # drops stream samples (50 Hz streams measured 15-40 Hz, 5 Hz ones below 3 Hz while a
    # build ran), so finer classes would compare the machine's load, not the autopilots.
    if hz < 0.2:
        return "none"
    return "<15" if hz < 15 else ">=15"


class Px4Probe(fp.Probe):
    def run(self):
        hb = self.wait("HEARTBEAT", 15, lambda m: m.type != M.MAV_TYPE_GCS)
        if hb is None:
            fp.fail("no autopilot HEARTBEAT within 15 s")
        self.sysid = hb.get_srcSystem()
        self.setpoint = None
        t0 = time.time()
        for phase in (self.boot, self.streams, self.requests, self.refusals, self.modes_on_ground,
                      self.mission, self.offboard, self.offboard_loss, self.landing):
            try:
                phase()
            except fp.Gone:
                fp.fail(f"the autopilot stopped sending HEARTBEAT (exited?) in {phase.__name__}")
            self.meta.setdefault("phase_wall_s", []).append(round(time.time() - t0, 1))

    # --- helpers ---------------------------------------------------------------------------
    def command(self, cmd, *params, timeout=1.5):
        """COMMAND_LONG with MAVSDK's retries (3 sends, confirmation counting up): a loaded
        machine delays an ack past one timeout; what is recorded is the answer, not the delay."""
        p = list(params) + [0.0] * (7 - len(params))
        for confirmation in range(3):
            self.conn.mav.command_long_send(self.sysid, 1, cmd, confirmation, *p)
            ack = self.wait("COMMAND_ACK", timeout, lambda m: m.command == cmd)
            if ack is not None:
                return ack.result
        return None

    def stream_setpoint(self):
        if self.setpoint is not None:
            x, y, z = self.setpoint
            self.conn.mav.set_position_target_local_ned_send(
                0, self.sysid, 1, M.MAV_FRAME_LOCAL_NED, MASK_POS, x, y, z, 0, 0, 0, 0, 0, 0, 0, 0)

    def pump_for(self, sim_s, wall_cap_s):
        return self.sim_wait(sim_s, wall_cap_s, each=self.stream_setpoint)

    def mode_now(self, sim_s=1.0):
        """The mode in the first HEARTBEAT after `sim_s` of the autopilot's time (a fresh one:
        the last one seen may predate the command)."""
        self.pump_for(sim_s, 10)
        hb = self.wait("HEARTBEAT", 3, lambda m: m.type != M.MAV_TYPE_GCS)
        return mode_name(hb.custom_mode) if hb else "none"

    def px4_mode(self, main, sub=0):
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (128 if self.armed() else 0)
        return self.command(M.MAV_CMD_DO_SET_MODE, base, main, sub)

    def heartbeat_fields(self, key):
        hb = self.wait("HEARTBEAT", 3, lambda m: m.type != M.MAV_TYPE_GCS)
        if hb is None:
            self.obs[f"{key}.heartbeat"] = "none"
            return
        self.obs[f"{key}.heartbeat.type"] = hb.type
        self.obs[f"{key}.heartbeat.autopilot"] = hb.autopilot
        self.obs[f"{key}.heartbeat.mode"] = mode_name(hb.custom_mode)
        self.obs[f"{key}.heartbeat.custom_mode_low16"] = hb.custom_mode & 0xFFFF
        for name, on in fp.bits(hb.base_mode, "MAV_MODE_FLAG").items():
            self.obs[f"{key}.heartbeat.base_mode.{name}"] = on
        self.obs[f"{key}.heartbeat.system_status"] = fp.enum_name("MAV_STATE", hb.system_status)

    # --- the script ------------------------------------------------------------------------
    def boot(self):
        """HEARTBEAT as booted, and the first arm attempts in Hold (AUTO.LOITER): PX4 refuses
        until its heading estimate is stable, then accepts; disarm on the ground is accepted."""
        self.heartbeat_fields("boot")
        self.px4_mode(4, 3)
        results = []
        for _ in range(40):
            r = self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            results.append(fp.result_name(r))
            if r == M.MAV_RESULT_ACCEPTED:
                break
            self.pump_for(0.5, 5)
        self.obs["boot.arm_in_hold.eventually"] = results[-1]
        self.obs["boot.arm_in_hold.answers"] = ",".join(sorted(set(results)))
        self.wait_armed(True, 3)
        self.heartbeat_fields("armed_hold")
        self.obs["ack.disarm_on_ground"] = fp.result_name(
            self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0))
        self.wait_armed(False, 3)
        self.obs["ack.disarm_when_disarmed"] = fp.result_name(
            self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0))

    def streams(self):
        """What arrives unasked over 3 s of the autopilot's time, at which rate class."""
        self.pump_for(0.5, 5)
        start_ms = self.sim_ms
        self.counts = {}
        self.pump_for(3.0, 15)
        counts, self.counts = self.counts, None
        span_s = max(1e-3, ((self.sim_ms or 0) - (start_ms or 0)) / 1000.0)
        for name in STREAMS:
            self.obs[f"stream.{name}"] = rate_class(counts.get(name, 0) / span_s)
        self.obs["stream.HOME_POSITION.seen"] = "HOME_POSITION" in counts or \
            "HOME_POSITION" in self.latest

    def requests(self):
        """SET_MESSAGE_INTERVAL and REQUEST_MESSAGE: their acks and whether the message comes."""
        r = self.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 141, 250000)  # ALTITUDE at 4 Hz
        self.obs["ack.set_message_interval.ALTITUDE"] = fp.result_name(r)
        r = self.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, fp.BOGUS_MSG_ID, 250000)
        self.obs["ack.set_message_interval.bogus_id"] = fp.result_name(r)
        self.latest.pop("HOME_POSITION", None)
        r = self.command(M.MAV_CMD_REQUEST_MESSAGE, 242)
        self.obs["ack.request_message.HOME_POSITION"] = fp.result_name(r)
        home = self.latest.get("HOME_POSITION") or self.wait("HOME_POSITION", 3)
        self.obs["request_message.HOME_POSITION.arrives"] = home is not None
        if home is not None:
            self.home = (home.latitude * 1e-7, home.longitude * 1e-7)
            self.obs["home.local_xy_within_1m"] = math.hypot(home.x, home.y) < 1.0
        self.latest.pop("AUTOPILOT_VERSION", None)
        r = self.command(M.MAV_CMD_REQUEST_MESSAGE, 148)
        self.obs["ack.request_message.AUTOPILOT_VERSION"] = fp.result_name(r)
        self.obs["request_message.AUTOPILOT_VERSION.arrives"] = \
            "AUTOPILOT_VERSION" in self.latest or self.wait("AUTOPILOT_VERSION", 3) is not None

    def refusals(self):
        """Commands PX4 refuses on the ground, and what it answers."""
        # PX4 accepts the switch and then falls back at once (no setpoint within COM_OF_LOSS_T)
        self.obs["ack.offboard_without_setpoints"] = fp.result_name(self.px4_mode(6))
        self.obs["mode.after_offboard_without_setpoints"] = self.mode_now(0.5)
        self.obs["ack.nav_guided_enable"] = fp.result_name(
            self.command(M.MAV_CMD_NAV_GUIDED_ENABLE, 1))
        self.obs["ack.unknown_command_31010"] = fp.result_name(self.command(31010))
        self.obs["ack.takeoff_disarmed_nan"] = fp.result_name(
            self.command(M.MAV_CMD_NAV_TAKEOFF, NAN, 0, 0, NAN, NAN, NAN, NAN))
        self.mode_now(1.0)
        self.obs["armed.after_takeoff_disarmed"] = self.armed()
        if self.armed():
            self.command(M.MAV_CMD_NAV_LAND)
            self.wait_armed(False, 30)

    def modes_on_ground(self):
        """DO_SET_MODE to each main mode, disarmed: the ack and the HEARTBEAT mode after."""
        for main, sub, name in ((3, 0, "POSCTL"), (2, 0, "ALTCTL"), (7, 0, "STABILIZED"),
                                (1, 0, "MANUAL"), (4, 3, "AUTO.LOITER"), (4, 5, "AUTO.RTL"),
                                (4, 4, "AUTO.MISSION")):
            self.obs[f"ack.mode.{name}"] = fp.result_name(self.px4_mode(main, sub))
            self.obs[f"mode.{name}.heartbeat"] = self.mode_now(0.5)
        self.px4_mode(4, 3)

    def mission(self):
        """MISSION_CLEAR_ALL, an upload of two waypoints with MISSION_INT, a download."""
        c = self.conn.mav
        for _ in range(3):  # a lost datagram on a loaded machine: a client sends again
            c.mission_clear_all_send(self.sysid, 1, 0)
            ack = self.wait("MISSION_ACK", 2)
            if ack is not None:
                break
        self.obs["mission.clear.ack"] = "none" if ack is None else \
            fp.enum_name("MAV_MISSION_RESULT", ack.type)
        lat0, lon0 = getattr(self, "home", (47.397742, 8.545594))
        items = [(lat0 + math.degrees(n / EARTH_M), lon0) for n in (3.0, 6.0)]
        c.mission_count_send(self.sysid, 1, len(items), 0)
        asked = []
        end = time.time() + 10
        final = None
        while time.time() < end:
            m = self.wait(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 2)
            if m is None:
                break
            if m.get_type() == "MISSION_ACK":
                final = fp.enum_name("MAV_MISSION_RESULT", m.type)
                break
            # an autopilot asks again when an item is late: a client sees each request once
            if not asked or asked[-1] != f"{m.get_type()}:{m.seq}":
                asked.append(f"{m.get_type()}:{m.seq}")
            lat, lon = items[m.seq]
            c.mission_item_int_send(self.sysid, 1, m.seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                    M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 1.0, 0, NAN,
                                    int(lat * 1e7), int(lon * 1e7), 2.0, 0)
        self.obs["mission.upload.requests"] = ",".join(asked)
        self.obs["mission.upload.ack"] = final or "none"
        for _ in range(3):
            c.mission_request_list_send(self.sysid, 1, 0)
            cnt = self.wait("MISSION_COUNT", 2)
            if cnt is not None:
                break
        self.obs["mission.download.count"] = None if cnt is None else cnt.count
        if cnt is not None and cnt.count:
            for _ in range(3):
                c.mission_request_int_send(self.sysid, 1, 0, 0)
                it = self.wait("MISSION_ITEM_INT", 2)
                if it is not None:
                    break
            if it is not None:
                self.obs["mission.download.item0.frame"] = fp.enum_name("MAV_FRAME", it.frame)
                self.obs["mission.download.item0.command"] = fp.enum_name("MAV_CMD", it.command)
            c.mission_ack_send(self.sysid, 1, 0, 0)
        cur = self.wait("MISSION_CURRENT", 3)
        self.obs["mission.current.seen"] = cur is not None

    def offboard(self):
        """A setpoint stream at 20 Hz 3 m above, then OFFBOARD, then arm: the acks, the mode and
        base mode in HEARTBEAT, and the climb."""
        p = self.latest.get("LOCAL_POSITION_NED")
        x, y, z = (p.x, p.y, p.z) if p else (0.0, 0.0, 0.0)
        self.setpoint = (x, y, z - 3.0)
        self.pump_for(0.5, 5)
        self.obs["ack.offboard_with_setpoints"] = fp.result_name(self.px4_mode(6))
        self.obs["ack.arm_in_offboard"] = fp.result_name(
            self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1))
        self.pump_for(8.0, 20)
        self.heartbeat_fields("offboard")
        p = self.latest.get("LOCAL_POSITION_NED")
        self.obs["offboard.climbed_to_setpoint"] = p is not None and abs(p.z - (z - 3.0)) < 0.5
        ls = self.latest.get("EXTENDED_SYS_STATE")
        self.obs["offboard.landed_state"] = "none" if ls is None else fp.enum_name(
            "MAV_LANDED_STATE", ls.landed_state).replace("MAV_LANDED_STATE_", "")

    def offboard_loss(self):
        """The setpoint stream stops: after COM_OF_LOSS_T the mode PX4 falls back to."""
        self.setpoint = None
        # COM_OF_LOSS_T is 1 s at speed 1 (PX4's rcS scales it with the speed factor; ours
        # checks the link on the wall clock): the first mode other than OFFBOARD within 20 s of
        # the autopilot's time, taken at once (a Return at home would land before long).
        hb = None
        start = self.sim_ms
        while self.sim_ms is not None and start is not None and self.sim_ms - start < 20000:
            hb = self.wait("HEARTBEAT", 3, lambda m: m.type != M.MAV_TYPE_GCS)
            if hb is None or (hb.custom_mode >> 16) & 0xFF != 6:
                break
        self.obs["offboard_loss.mode"] = mode_name(hb.custom_mode) if hb else "none"
        self.obs["offboard_loss.armed"] = self.armed()
        self.obs["offboard_loss.system_status"] = fp.enum_name("MAV_STATE", self.hb.system_status)

    def landing(self):
        """NAV_LAND: the ack, the mode, the landed states in order, and the auto-disarm."""
        self.obs["ack.nav_land"] = fp.result_name(self.command(M.MAV_CMD_NAV_LAND))
        # from the ack on (an EXTENDED_SYS_STATE sent before the command was taken says IN_AIR)
        self.landed_states = []
        self.obs["landing.mode"] = self.mode_now(1.0)
        self.wait_armed(False, 40)
        self.obs["landing.disarmed_by_itself"] = not self.armed()
        self.pump_for(1.0, 5)
        # LANDING shows or not depending on when the first EXTENDED_SYS_STATE after the ack
        # comes (a fast touchdown at speed 5): the end state is what a client relies on.
        self.obs["landing.landed_state_at_end"] = self.landed_states[-1] if self.landed_states \
            else "none"
        hb = self.wait("HEARTBEAT", 3, lambda m: m.type != M.MAV_TYPE_GCS)
        self.obs["after_landing.armed"] = bool(hb and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)


def observe(args):
    probe = Px4Probe(args.connect, args.limit)
    probe.run()
    with open(args.out, "w") as f:
        json.dump({"observations": probe.obs, "meta": probe.meta}, f, indent=1, sort_keys=True)
    print(f"px4 fidelity probe: {len(probe.obs)} observations written to {args.out}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    o = sub.add_parser("observe", help="run the script against one autopilot")
    o.add_argument("--connect", required=True, help="pymavlink address, e.g. udpin:127.0.0.1:14543")
    o.add_argument("--out", required=True)
    o.add_argument("--limit", type=float, default=150, help="wall-clock limit, seconds")
    d = sub.add_parser("diff", help="compare two records against the known differences")
    d.add_argument("reference", help="the real PX4's record")
    d.add_argument("candidate", help="our SITL's record")
    d.add_argument("--known", required=True)
    d.add_argument("--out")
    args = ap.parse_args()
    observe(args) if args.cmd == "observe" else fp.diff(args)


if __name__ == "__main__":
    main()
