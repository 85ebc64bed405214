#!/usr/bin/env python3
"""The ground-station side of the test autopilot, with pymavlink (what MAVProxy is built on):
heartbeat and mode names, AUTOPILOT_VERSION, mission upload with pymavlink's own waypoint
loader and download back, arming, GUIDED with a velocity + yaw-rate target, the 3 s target
time-out, AUTO through the mission with MISSION_ITEM_REACHED. Exits non-zero on the first
disagreement.

usage: gcs_pymavlink.py udpout:127.0.0.1:PORT
"""
import math
import sys
import time

from pymavlink import mavutil, mavwp

EARTH = 6378137.0


def fail(msg):
    print(f"FAIL: {msg}")
    sys.exit(1)


def wait(m, types, timeout, cond=lambda x: True):
    t0 = time.time()
    while time.time() - t0 < timeout:
        x = m.recv_match(type=types, blocking=True, timeout=0.2)
        if x is not None and cond(x):
            return x
    return None


def latest(m, kind):
    """The newest message of a kind: drains what is queued first (recv_match reads in order)."""
    while m.recv_match(blocking=False) is not None:
        pass
    time.sleep(0.15)
    while m.recv_match(blocking=False) is not None:
        pass
    return m.messages.get(kind)


def main():
    m = mavutil.mavlink_connection(sys.argv[1], source_system=255, source_component=190)
    # udpout: the autopilot learns our address from our first datagram
    m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    hb = wait(m, "HEARTBEAT", 5, lambda h: h.get_srcComponent() == 1)
    if hb is None:
        fail("no heartbeat")
    if hb.type != mavutil.mavlink.MAV_TYPE_GROUND_ROVER or hb.autopilot != mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        fail(f"not an ArduPilot rover: type {hb.type} autopilot {hb.autopilot}")
    m.target_system, m.target_component = 1, 1
    pos = wait(m, "GLOBAL_POSITION_INT", 5)
    if pos is None:
        fail("no GLOBAL_POSITION_INT")
    print(f"heartbeat: mode {m.flightmode}, position {pos.lat / 1e7:.7f} {pos.lon / 1e7:.7f}")
    if m.flightmode != "MANUAL":
        fail(f"pymavlink reads mode {m.flightmode}, expected MANUAL")

    m.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    v = wait(m, "AUTOPILOT_VERSION", 3)
    if v is None or v.flight_sw_version >> 8 != 0x040600:
        fail(f"AUTOPILOT_VERSION {v}")

    # mission: home + 2 waypoints (4 m north, then 3 m east of it), uploaded the MAVProxy way
    lat0, lon0 = pos.lat / 1e7, pos.lon / 1e7
    def ll(n, e):
        return lat0 + math.degrees(n / EARTH), lon0 + math.degrees(e / (EARTH * math.cos(math.radians(lat0))))
    wp = mavwp.MAVWPLoader()
    frame = mavutil.mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    for seq, (la, lo) in enumerate([(lat0, lon0), ll(4, 0), ll(4, 3)]):
        wp.add(mavutil.mavlink.MAVLink_mission_item_int_message(
            1, 1, seq, frame, mavutil.mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
            int(round(la * 1e7)), int(round(lo * 1e7)), 0))
    m.mav.mission_count_send(1, 1, wp.count())
    while True:
        r = wait(m, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 3)
        if r is None:
            fail("mission upload stalled")
        if r.get_type() == "MISSION_ACK":
            if r.type != mavutil.mavlink.MAV_MISSION_ACCEPTED:
                fail(f"mission refused: {r.type}")
            break
        m.mav.send(wp.wp(r.seq))
    # download it back
    m.mav.mission_request_list_send(1, 1)
    c = wait(m, "MISSION_COUNT", 3)
    if c is None or c.count != 3:
        fail(f"MISSION_COUNT {c}")
    for seq in range(c.count):
        m.mav.mission_request_int_send(1, 1, seq)
        it = wait(m, "MISSION_ITEM_INT", 3, lambda x: x.seq == seq)
        if it is None:
            fail(f"item {seq} not sent")
        if seq > 0 and (it.x, it.y) != (wp.wp(seq).x, wp.wp(seq).y):
            fail(f"item {seq} differs")
    m.mav.mission_ack_send(1, 1, mavutil.mavlink.MAV_MISSION_ACCEPTED)
    print("mission: uploaded and read back, 3 items")

    m.arducopter_arm()
    if not wait(m, "HEARTBEAT", 3, lambda h: h.get_srcComponent() == 1 and h.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED):
        fail("not armed")
    m.set_mode("GUIDED")
    if not wait(m, "HEARTBEAT", 3, lambda h: h.get_srcComponent() == 1 and h.custom_mode == 15):
        fail("not in GUIDED")
    # 1 s of velocity + yaw-rate targets (mask 1511, body frame): the rover moves
    start = latest(m, "LOCAL_POSITION_NED")
    for _ in range(10):
        m.mav.set_position_target_local_ned_send(0, 1, 1, mavutil.mavlink.MAV_FRAME_BODY_NED, 1511,
                                                 0, 0, 0, 0.8, 0, 0, 0, 0, 0, 0, 0)
        time.sleep(0.1)
    moved = latest(m, "LOCAL_POSITION_NED")
    d = math.hypot(moved.x - start.x, moved.y - start.y)
    if d < 0.3:
        fail(f"GUIDED target moved the rover {d:.2f} m")
    # no more targets: it stops by itself after 3 s and says so
    t = wait(m, "STATUSTEXT", 5, lambda s: "3 s" in s.text)
    if t is None:
        fail("no time-out STATUSTEXT")
    time.sleep(1.0)
    v = latest(m, "LOCAL_POSITION_NED")
    if math.hypot(v.vx, v.vy) > 0.05:
        fail(f"still moving {math.hypot(v.vx, v.vy):.2f} m/s after the time-out")
    print(f"guided: moved {d:.2f} m, stopped after the 3 s time-out ({t.text!r})")

    # AUTO drives the mission; both waypoints are reported reached
    m.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 0, 1, 0, 0, 0, 0, 0, 0)
    m.set_mode("AUTO")
    got = set()
    t0 = time.time()
    while time.time() - t0 < 25 and got != {1, 2}:
        r = wait(m, "MISSION_ITEM_REACHED", 1)
        if r is not None:
            got.add(r.seq)
    if got != {1, 2}:
        fail(f"AUTO reached {sorted(got)}")
    if not wait(m, "HEARTBEAT", 3, lambda h: h.get_srcComponent() == 1 and h.custom_mode == 4):
        fail("not in HOLD after the mission")
    print("auto: waypoints 1 and 2 reached, HOLD at the end")
    print("OK")


if __name__ == "__main__":
    main()
