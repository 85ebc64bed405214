#!/usr/bin/env python3
"""`lidarnav map` against liboctomap's `graph2tree`, as whole processes, side by side.

Each side is run as the user runs it (start-up, reading the .graph, inserting, writing the
.bt, exit), alternately, REPEATS times per resolution and input, with the reference sensor
model (hit 0.63, miss 0.4, clamping 0.12-0.97, max range 60 m). Per process: wall clock
(time.perf_counter around the child) and CPU (user + sys of the child from wait4, µs
resolution). The best and the median of each are printed, and the ratio graph2tree / ours;
the two .bt files of each pair are compared byte for byte.

usage: scripts/bench-map-process.py LIDARNAV_BIN [REPEATS] [GRAPH ...]
(graph2tree from Debian's octomap-tools; default graphs: the real scans in ../shared)
"""
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def run(cmd):
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        sys.exit(f"FAIL: {' '.join(cmd)} exited with {status}")
    return wall, ru.ru_utime + ru.ru_stime


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    ours = sys.argv[1]
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 10
    root = Path(__file__).resolve().parent.parent
    shared = next((d for d in (root.parent / "shared", root.parent.parent / "shared")
                   if d.is_dir()), root.parent / "shared")
    graphs = sys.argv[3:] or [
        str(shared / "data/octomap/scan_dat.graph"),
        str(shared / "data/octomap/spherical_scan.graph"),
    ]
    g2t = shutil.which("graph2tree")
    if g2t is None:
        print("SKIP: graph2tree not found (Debian package octomap-tools)")
        return
    with open("/proc/loadavg") as f:
        load = " ".join(f.read().split()[:3])
    print(f"load average {load} on {os.cpu_count()} cores; {repeats} runs per side, alternating")
    print(f"{'input':<22} {'res':>4} {'g2t wall best/med':>19} {'ours wall best/med':>19} "
          f"{'wall ratio':>10} {'g2t cpu best':>12} {'ours cpu best':>13} {'cpu ratio':>9} bytes")
    with tempfile.TemporaryDirectory() as work:
        for g in graphs:
            for res in ("0.2", "0.1"):
                ref = os.path.join(work, "ref.bt")
                mine = os.path.join(work, "ours.bt")
                a = [g2t, "-i", g, "-o", ref, "-res", res, "-m", "60",
                     "-sensor", "0.4", "0.63", "-clamping", "0.12", "0.97"]
                b = [ours, "map", "--graph", g, "-o", mine, "--res", res, "--max-range", "60",
                     "--prob-hit", "0.63", "--prob-miss", "0.4", "--clamp", "0.12", "0.97"]
                wa, ca, wb, cb = [], [], [], []
                for i in range(repeats):
                    # alternate which side goes first
                    first, second = (a, b) if i % 2 == 0 else (b, a)
                    for cmd in (first, second):
                        w, c = run(cmd)
                        if cmd is a:
                            wa.append(w)
                            ca.append(c)
                        else:
                            wb.append(w)
                            cb.append(c)
                same = "identical" if Path(ref).read_bytes() == Path(mine).read_bytes() else "DIFFER"
                print(f"{Path(g).name:<22} {res:>4} "
                      f"{min(wa)*1e3:8.1f}/{statistics.median(wa)*1e3:7.1f} ms "
                      f"{min(wb)*1e3:8.1f}/{statistics.median(wb)*1e3:7.1f} ms "
                      f"{min(wa)/min(wb):9.1f}x {min(ca)*1e3:9.1f} ms {min(cb)*1e3:10.1f} ms "
                      f"{min(ca)/max(min(cb), 1e-6):8.1f}x {same}")


if __name__ == "__main__":
    main()
