#!/usr/bin/env python3
"""An operator's ground station for `lidarnav experiment sitl --mission-from-gcs`, with
pymavlink (the library MAVProxy is built on): heartbeat as a GCS at 1 Hz, the mission file
loaded with pymavlink's own waypoint loader (QGC WPL 110, as MAVProxy's `wp load`) and
uploaded as MISSION_ITEM_INT in the global frame, arm, GUIDED — the usual flow for a rover
with a companion computer. Optionally takes the rover back (MANUAL) while lidarnav drives
and hands it to lidarnav again (GUIDED) a few seconds later; optionally, S seconds after that,
drops the link (no heartbeat for a while: lidarnav must hold) and brings it back. Writes what
it saw as JSON.

usage: sitl_gcs.py LISTEN MISSION_FILE REPORT.json [--takeover-after S] [--takeover-for S]
                   [--silence-after S] [--silence-for S] [--timeout S]
  LISTEN: udpin:127.0.0.1:PORT (the autopilot's telemetry comes here, as to MAVProxy)
"""
import json
import os
import sys
import threading
import time

from pymavlink import mavutil, mavwp


def main():
    args = sys.argv[1:]
    opts = {"--takeover-after": None, "--takeover-for": 3.0, "--timeout": 150.0,
            "--silence-after": None, "--silence-for": 5.0}
    pos = []
    i = 0
    while i < len(args):
        if args[i] in opts:
            opts[args[i]] = float(args[i + 1])
            i += 2
        else:
            pos.append(args[i])
            i += 1
    listen, mission_file, report_path = pos
    deadline = time.time() + opts["--timeout"]
    report = {"modes": [], "lidarnav_texts": [], "events": [], "ok": False}

    def event(what):
        report["events"].append({"t": time.time(), "what": what})
        print(f"gcs: {what}", flush=True)

    def save():
        with open(report_path, "w") as f:
            json.dump(report, f, indent=1)

    m = mavutil.mavlink_connection(listen, source_system=255, source_component=190)
    stop = threading.Event()
    lock = threading.Lock()

    quiet = threading.Event()   # the ground-station link "drops": no heartbeat while set

    def heartbeats():
        while not stop.is_set():
            if not quiet.is_set():
                with lock:
                    m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                         mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                    report["last_heartbeat"] = time.time()
            time.sleep(1.0)

    state = {"mode": None, "armed": None, "lidarnav": False}

    def pump(timeout=0.2, types=None):
        """Reads one message, keeping track of modes and lidarnav's texts."""
        x = m.recv_match(blocking=True, timeout=timeout)
        if x is None:
            return None
        t = x.get_type()
        if t == "HEARTBEAT" and x.get_srcSystem() == 1:
            if x.get_srcComponent() == 1 and x.autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
                mode = mavutil.mode_string_v10(x)
                armed = bool(x.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                if (mode, armed) != (state["mode"], state["armed"]):
                    state["mode"], state["armed"] = mode, armed
                    report["modes"].append({"t": time.time(), "mode": mode, "armed": armed})
            elif x.type == mavutil.mavlink.MAV_TYPE_ONBOARD_CONTROLLER and x.get_srcComponent() == 191:
                state["lidarnav"] = True
        elif t == "STATUSTEXT" and x.get_srcComponent() == 191:
            report["lidarnav_texts"].append({"t": time.time(), "text": x.text})
        return x

    def wait(what, cond, timeout):
        t0 = time.time()
        while time.time() - t0 < timeout and time.time() < deadline:
            x = pump()
            if cond(x):
                return x
        raise SystemExit(f"FAIL: {what} (not within {timeout:.0f} s)")

    # the autopilot's telemetry arrives on our port; our heartbeat tells it where we are
    wait("the autopilot's heartbeat", lambda x: state["mode"] is not None, 60)
    threading.Thread(target=heartbeats, daemon=True).start()
    m.target_system, m.target_component = 1, 1
    event(f"autopilot up in {state['mode']}")
    wait("lidarnav's heartbeat through the autopilot", lambda x: state["lidarnav"], 60)
    event("lidarnav (onboard computer) seen")

    # the mission, the MAVProxy way
    t0 = time.time()
    while not os.path.exists(mission_file):
        if time.time() - t0 > 30:
            raise SystemExit(f"FAIL: no mission file {mission_file}")
        pump(0.1)
    wp = mavwp.MAVWPLoader()
    wp.load(mission_file)
    items = []
    for k in range(wp.count()):
        w = wp.wp(k)
        items.append(mavutil.mavlink.MAVLink_mission_item_int_message(
            1, 1, k, mavutil.mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, w.command, 0, 1,
            w.param1, w.param2, w.param3, w.param4,
            int(round(w.x * 1e7)), int(round(w.y * 1e7)), w.z))
    with lock:
        m.mav.mission_count_send(1, 1, len(items))
    while True:
        r = wait("the mission upload", lambda x: x is not None and x.get_type() in
                 ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), 10)
        if r.get_type() == "MISSION_ACK":
            if r.type != mavutil.mavlink.MAV_MISSION_ACCEPTED:
                raise SystemExit(f"FAIL: mission refused ({r.type})")
            break
        with lock:
            m.mav.send(items[r.seq])
    event(f"mission of {len(items) - 1} waypoints uploaded")

    def command(cmd, p1=0, p2=0, what=""):
        for _ in range(10):
            with lock:
                m.mav.command_long_send(1, 1, cmd, 0, p1, p2, 0, 0, 0, 0, 0)
            t0 = time.time()
            while time.time() - t0 < 1.0:
                x = pump(0.1)
                if x is not None and x.get_type() == "COMMAND_ACK" and x.command == cmd:
                    if x.result == mavutil.mavlink.MAV_RESULT_ACCEPTED:
                        return
                    break
            time.sleep(0.5)
        raise SystemExit(f"FAIL: {what} refused")

    def set_mode(name):
        command(mavutil.mavlink.MAV_CMD_DO_SET_MODE,
                mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                m.mode_mapping()[name], f"mode {name}")
        report.setdefault("mode_commands", []).append({"t": time.time(), "mode": name})
        event(f"mode {name} acknowledged")

    command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0, "arming")
    event("armed")
    set_mode("GUIDED")

    moving_since = None
    taken = False
    while time.time() < deadline:
        x = pump()
        if x is not None and x.get_type() == "GLOBAL_POSITION_INT":
            v = (x.vx ** 2 + x.vy ** 2) ** 0.5 / 100.0
            if v > 0.2 and moving_since is None:
                moving_since = time.time()
                event("the rover drives")
        after = opts["--takeover-after"]
        if after is not None and not taken and moving_since is not None \
                and time.time() - moving_since > after:
            taken = True
            set_mode("MANUAL")
            t_end = time.time() + opts["--takeover-for"]
            while time.time() < t_end:
                pump()
            set_mode("GUIDED")
            guided_again = time.time()
        silence = opts["--silence-after"]
        if silence is not None and taken and "silence" not in report \
                and time.time() - guided_again > silence:
            with lock:
                quiet.set()
                last = report["last_heartbeat"]
            event("the link drops: no more heartbeats")
            t_end = time.time() + opts["--silence-for"]
            while time.time() < t_end:
                pump()
            quiet.clear()
            report["silence"] = {"last_heartbeat": last, "back": time.time()}
            event("the link is back: heartbeats again")
        done = any("every waypoint reached" in t["text"] for t in report["lidarnav_texts"])
        if done and state["mode"] == "HOLD":
            event("lidarnav reports the mission done; the autopilot holds")
            report["ok"] = True
            break
    stop.set()
    save()
    if not report["ok"]:
        raise SystemExit("FAIL: the mission did not end in HOLD in time")


if __name__ == "__main__":
    main()
