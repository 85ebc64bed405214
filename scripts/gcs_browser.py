#!/usr/bin/env python3
"""Browser test of the ground station page (scripts/check-gcs.sh, scripts/bench-gcs.sh).

Drives Debian's headless Chromium with Playwright (the system browser: never `playwright
install`).

  gcs_browser.py demo  URL OUTDIR   against `lidarnav demo --gcs`: the page loads, the rover
                                    moves and the map grows on screen, pause holds, resume
                                    continues, a waypoint added by a click reaches the agent
                                    and the rover drives to it, stop stops it.
  gcs_browser.py bench URL OUTDIR SECONDS
                                    frame time (while panning) and stream bandwidth, printed
                                    as JSON.

Screenshots go to OUTDIR. Exits non-zero on a failed check.
"""
import json
import math
import os
import sys
import time

from playwright.sync_api import sync_playwright

ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]


class Check:
    def __init__(self, page, out):
        self.page, self.out, self.n = page, out, 0

    def shot(self, name):
        self.n += 1
        path = os.path.join(self.out, f"{self.n:02d}-{name}.png")
        self.page.screenshot(path=path)
        print(f"  screenshot {path}")
        return path

    def state(self):
        return self.page.evaluate("() => window.gcsDebug.state()")

    def wait(self, what, pred, timeout=60.0, step=0.1):
        t0 = time.time()
        while True:
            s = self.state()
            if pred(s):
                return s, time.time() - t0
            if time.time() - t0 > timeout:
                self.shot("failed")
                raise SystemExit(f"FAIL: {what} (not within {timeout:.0f} s); state: "
                                 f"{json.dumps({k: s.get(k) for k in ('state', 'reason', 'pose', 'speed', 'waypoints', 'current')})}")
            time.sleep(step)

    def ok(self, msg):
        print(f"  ok: {msg}")


def wait_sim(c, seconds, what):
    """Waits until the run's clock (simulated time, which may run slower than the wall
    clock on a loaded machine) has advanced by `seconds`."""
    t0 = c.state()["t"]
    return c.wait(what, lambda s: s["t"] >= t0 + seconds, timeout=30 + 20 * seconds)[0]


def dist(a, b):
    return math.hypot(a[0] - b[0], a[1] - b[1])


def pose_xy(s):
    p = s.get("pose")
    return None if p is None else (p["x"], p["y"])


def true_xy(s):
    """The simulator's true position (the estimate jitters by centimetres while standing)."""
    p = s.get("truePose")
    if p is None:
        raise SystemExit("FAIL: no true pose in the stream of a simulated run")
    return (p["x"], p["y"])


def click_world(c, x, y):
    """Clicks the map canvas at world point (x, y)."""
    box = c.page.get_by_test_id("map-canvas").bounding_box()
    sx, sy = c.page.evaluate("([x, y]) => window.gcsDebug.toScreen(x, y)", [x, y])
    if not (0 < sx < box["width"] and 0 < sy < box["height"]):
        raise SystemExit(f"FAIL: waypoint ({x:.2f}, {y:.2f}) is outside the visible map")
    c.page.mouse.click(box["x"] + sx, box["y"] + sy)


def set_follow(c, on):
    if c.page.evaluate("() => window.gcsDebug.view().follow") != on:
        c.page.click("#follow")


def trail_point_behind(s, min_d, max_d):
    """A point the rover has driven over, between min_d and max_d behind it (known free)."""
    here = pose_xy(s)
    for p in reversed(s["trail"]):
        d = dist(p, here)
        if min_d <= d <= max_d:
            return p
    return None


def send_waypoint(c, target):
    set_follow(c, False)
    c.page.click("[data-testid=clear-draft]")
    click_world(c, *target)
    items = c.page.locator("[data-testid=waypoint-list] li")
    if items.count() != 1:
        raise SystemExit(f"FAIL: a click on the map added {items.count()} waypoints, expected 1")
    draft = c.page.evaluate("() => window.gcsDebug.draft()")
    if dist(draft[0], target) > 0.1:
        raise SystemExit(f"FAIL: clicked waypoint {draft[0]} is not where the click was {target}")
    c.page.click("[data-testid=upload-mission]")
    s, dt = c.wait("the uploaded mission reaches the agent",
                   lambda s: len(s["waypoints"]) == 1 and dist(s["waypoints"][0], draft[0]) < 0.01,
                   timeout=10)
    c.ok(f"waypoint ({draft[0][0]:.2f}, {draft[0][1]:.2f}) clicked, uploaded, adopted by the agent after {dt:.2f} s")
    set_follow(c, True)
    return draft[0]


def demo(url, out):
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
        page = b.new_page(viewport={"width": 1400, "height": 850})
        errors = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        c = Check(page, out)
        page.goto(url)
        for tid in ("map-canvas", "stop", "pause", "resume", "waypoint-list", "status-panel"):
            if not page.get_by_test_id(tid).is_visible():
                raise SystemExit(f"FAIL: [data-testid={tid}] not visible")
        c.wait("the page connects and gets a snapshot",
               lambda s: page.evaluate("() => window.gcsStats.snapshots") >= 1, timeout=30)
        c.ok("page loaded, stream connected")
        # the rover moves and the map grows
        s0, _ = c.wait("a pose", lambda s: s["pose"] is not None, timeout=60)
        start, cols0 = pose_xy(s0), page.evaluate("() => window.gcsDebug.columns()")
        s, dt = c.wait("the rover moves 1.5 m", lambda s: dist(pose_xy(s), start) > 1.5, timeout=90)
        cols1 = page.evaluate("() => window.gcsDebug.columns()")
        c.ok(f"rover moved {dist(pose_xy(s), start):.2f} m in {dt:.1f} s; map columns on screen {cols0} -> {cols1}")
        if cols1 <= cols0 or cols1 == 0:
            raise SystemExit("FAIL: the map did not grow on screen")
        c.shot("driving")
        # pause holds, resume continues
        c.wait("driving before the pause", lambda s: s["state"] == "driving" and s["command"] > 0.1, timeout=60)
        page.get_by_test_id("pause").click()
        s, dt = c.wait("paused", lambda s: s["state"] == "paused", timeout=5)
        c.ok(f"pause shown after {dt:.2f} s")
        held = true_xy(wait_sim(c, 1.0, "1 s of simulated time (braking)"))
        s = wait_sim(c, 2.0, "2 s of simulated time")
        if dist(true_xy(s), held) > 0.01 or s["state"] != "paused" or s["command"] != 0:
            raise SystemExit(f"FAIL: the rover moved {dist(true_xy(s), held):.3f} m while paused")
        c.ok("paused rover held its pose for 2 s")
        c.shot("paused")
        page.get_by_test_id("resume").click()
        s, dt = c.wait("moving again after resume", lambda s: dist(true_xy(s), held) > 0.3, timeout=30)
        c.ok(f"resumed: moved 0.3 m {dt:.1f} s after the click")
        # a waypoint added by a click reaches the agent, the rover drives to it
        s = wait_sim(c, 2.0, "2 s of driving after the resume")
        target = trail_point_behind(s, 2.0, 4.0)
        if target is None:
            raise SystemExit("FAIL: no trail point 2-4 m behind the rover to send it back to")
        wp = send_waypoint(c, target)
        c.shot("waypoint-uploaded")
        s, dt = c.wait("the rover reaches the clicked waypoint",
                       lambda s: dist(pose_xy(s), wp) < 0.5 or s["current"] >= 1, timeout=90)
        c.ok(f"rover reached the clicked waypoint in {dt:.1f} s (at {dist(pose_xy(s), wp):.2f} m, state {s['state']})")
        c.shot("waypoint-reached")
        # stop: while driving to a second clicked waypoint
        s = c.state()
        target = trail_point_behind(s, 2.5, 5.0)
        if target is None:
            raise SystemExit("FAIL: no trail point 2.5-5 m from the rover")
        wp2 = send_waypoint(c, target)
        c.wait("driving to the second waypoint", lambda s: s["state"] == "driving" and s["command"] > 0.15, timeout=60)
        page.get_by_test_id("stop").click()
        t_click = time.time()
        s, dt = c.wait("stopped by the operator",
                       lambda s: s["state"] == "stopped" and "operator" in (s["reason"] or ""),
                       timeout=5, step=0.02)
        ev = [e for e in s["events"] if e["kind"] == "operator" and "stop" in e["detail"]]
        if not ev:
            raise SystemExit("FAIL: no operator stop event")
        # the loop applies the order in the control cycle it takes it: that cycle's command
        # to the vehicle is already zero
        if "(command 0.00 m/s)" not in ev[-1]["detail"]:
            raise SystemExit(f"FAIL: the stop's control cycle still commanded motion: {ev[-1]['detail']}")
        c.ok(f"stop shown {time.time() - t_click:.2f} s after the click: {ev[-1]['detail']}")
        held = true_xy(wait_sim(c, 1.0, "1 s of simulated time (braking)"))
        s = wait_sim(c, 2.0, "2 s of simulated time")
        if dist(true_xy(s), held) > 0.01 or s["state"] != "stopped" or s["command"] != 0:
            raise SystemExit(f"FAIL: the rover moved {dist(true_xy(s), held):.3f} m after stop")
        c.ok(f"stopped rover stays put ({dist(pose_xy(s), wp2):.2f} m short of its waypoint)")
        c.shot("stopped")
        if errors:
            raise SystemExit(f"FAIL: page errors: {errors}")
        st = page.evaluate("() => { const s = window.gcsStats; return { bytes: s.bytes,"
                           " seconds: (performance.now() - s.t0) / 1000, voxels: s.voxels }; }")
        print(f"  stream: {st['bytes'] / st['seconds'] / 1000:.1f} kB/s on average over "
              f"{st['seconds']:.0f} s (snapshot included), {st['voxels']} voxels on the page")
        b.close()
    print("check-gcs: all browser checks passed")


def bench(url, out, seconds):
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
        page = b.new_page(viewport={"width": 1400, "height": 850})
        page.goto(url)
        c = Check(page, out)
        c.wait("snapshot", lambda s: page.evaluate("() => window.gcsStats.voxels") > 0, timeout=60)
        time.sleep(2.0)
        page.click("#fit")
        page.evaluate("() => { const s = window.gcsStats; s.drawMs.length = 0; s.rafGaps.length = 0;"
                      " s.bench0 = { t: performance.now(), bytes: s.bytes }; }")
        box = page.get_by_test_id("map-canvas").bounding_box()
        cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        t0 = time.time()
        k = 0
        while time.time() - t0 < seconds:
            # pan back and forth: every frame redraws the whole map
            page.mouse.move(cx, cy)
            page.mouse.down()
            for i in range(30):
                page.mouse.move(cx + 8 * i * (1 if k % 2 else -1), cy + 3 * i)
            page.mouse.up()
            k += 1
        r = page.evaluate("""() => {
            const s = window.gcsStats, d = s.drawMs.slice().sort((a, b) => a - b);
            const g = s.rafGaps.slice().sort((a, b) => a - b);
            const q = (a, f) => a.length ? a[Math.min(a.length - 1, Math.floor(a.length * f))] : null;
            const el = (performance.now() - s.bench0.t) / 1000;
            return { voxels: s.voxels, columns: window.gcsDebug.columns(), frames: d.length,
                     draw_ms_p50: q(d, 0.5), draw_ms_p95: q(d, 0.95), draw_ms_max: d[d.length - 1],
                     raf_gap_ms_p50: q(g, 0.5), raf_gap_ms_p95: q(g, 0.95),
                     seconds: el, stream_kB_per_s: (s.bytes - s.bench0.bytes) / el / 1000,
                     total_kB_per_s_incl_snapshot: s.bytes / ((performance.now() - s.t0) / 1000) / 1000 };
        }""")
        c.shot("bench")
        print(json.dumps(r))
        b.close()


if __name__ == "__main__":
    if len(sys.argv) < 4 or sys.argv[1] not in ("demo", "bench"):
        raise SystemExit(__doc__)
    os.makedirs(sys.argv[3], exist_ok=True)
    if sys.argv[1] == "demo":
        demo(sys.argv[2], sys.argv[3])
    else:
        bench(sys.argv[2], sys.argv[3], float(sys.argv[4]) if len(sys.argv) > 4 else 20.0)
