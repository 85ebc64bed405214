#!/usr/bin/env python3
"""Runs Patchwork++ (pypatchworkpp) on the labelled scenes written by
`cargo run -p lidarnav-filters --example ground_scenes -- --out DIR` and scores it the same way
as lidarnav_filters::scene::score: obstacle-point recall, ground precision and recall, and the
share of obstacles >= 10 cm tall (with a return >= 5 cm above the terrain) that keep at least
min(2, returns) non-ground points. Prints one JSON line per scene.

usage: patchwork_score.py DIR
"""
import glob
import json
import os
import sys
import time

import numpy as np
import pypatchworkpp


def read_ascii_pcd(path):
    with open(path) as f:
        for line in f:
            if line.startswith("DATA"):
                break
        return np.loadtxt(f, dtype=np.float64).reshape(-1, 3)


def main():
    d = sys.argv[1]
    for pcd in sorted(glob.glob(os.path.join(d, "*.pcd"))):
        name = os.path.basename(pcd)[:-4]
        pts = read_ascii_pcd(pcd)
        labels = np.loadtxt(os.path.join(d, name + ".labels"), dtype=np.int64).reshape(-1)
        heights = np.loadtxt(os.path.join(d, name + ".heights"), dtype=np.float64).reshape(-1)
        meta = json.load(open(os.path.join(d, name + ".obstacles.json")))
        origin = np.array(meta["origin"])
        params = pypatchworkpp.Parameters()
        params.verbose = False
        params.sensor_height = float(meta["sensor_height"])
        params.min_range = 0.5
        params.max_range = 100.0
        pw = pypatchworkpp.patchworkpp(params)
        # Patchwork++ works in the sensor frame: x y z intensity.
        cloud = np.zeros((len(pts), 4), dtype=np.float64)
        cloud[:, :3] = pts - origin
        t0 = time.perf_counter()
        pw.estimateGround(cloud)
        ms = (time.perf_counter() - t0) * 1e3
        gidx = np.asarray(pw.getGroundIndices(), dtype=np.int64)
        is_ground = np.zeros(len(pts), dtype=bool)
        is_ground[gidx] = True
        gt_ground = labels == 0
        obs = ~gt_ground
        pred_g = is_ground.sum()
        prec = float((is_ground & gt_ground).sum() / pred_g) if pred_g else 1.0
        rec_g = float((is_ground & gt_ground).sum() / max(gt_ground.sum(), 1))
        rec_o = float((obs & ~is_ground).sum() / max(obs.sum(), 1))
        seen = kept = 0
        for k, o in enumerate(meta["obstacles"]):
            m = labels == k + 1
            if o["height"] < 0.1 or not (heights[m] >= 0.05).any():
                continue
            seen += 1
            if (m & ~is_ground).sum() >= min(2, m.sum()):
                kept += 1
        print(json.dumps({
            "scene": name, "method": "patchworkpp", "ms": ms, "points": int(len(pts)),
            "obstacle_recall": rec_o, "ground_precision": prec, "ground_recall": rec_g,
            "obstacles_seen": seen, "obstacles_kept": kept,
            "obstacles_kept_share": kept / seen if seen else 1.0,
        }))


if __name__ == "__main__":
    main()
