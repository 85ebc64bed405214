#!/usr/bin/env python3
"""Independent PCD reader (numpy + python-lzf, no lidarnav code) that writes the reference
values lidarnav-cloudio's tests compare against: point count, bounds and sample points.

Usage: python3 scripts/pcd_reference.py test-data/clouds/room_scan.pcd > test-data/clouds/room_scan.reference.txt
Requires: pip install numpy python-lzf
"""
import struct
import sys

import lzf
import numpy as np

TYPES = {("F", 4): "<f4", ("F", 8): "<f8", ("U", 1): "u1", ("U", 2): "<u2", ("U", 4): "<u4",
         ("I", 1): "i1", ("I", 2): "<i2", ("I", 4): "<i4"}


def read(path):
    data = open(path, "rb").read()
    pos = 0
    hdr = {}
    while True:
        end = data.index(b"\n", pos)
        line = data[pos:end].decode().strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        k, *v = line.split()
        hdr[k] = v
        if k == "DATA":
            break
    names, sizes, types = hdr["FIELDS"], [int(s) for s in hdr["SIZE"]], hdr["TYPE"]
    counts = [int(c) for c in hdr.get("COUNT", ["1"] * len(names))]
    n = int(hdr["POINTS"][0])
    dtype = np.dtype([(nm, TYPES[(t, s)], (c,)) if c > 1 else (nm, TYPES[(t, s)])
                      for nm, s, t, c in zip(names, sizes, types, counts)])
    kind = hdr["DATA"][0]
    if kind == "binary":
        arr = np.frombuffer(data, dtype=dtype, count=n, offset=pos)
    elif kind == "binary_compressed":
        csize, usize = struct.unpack_from("<II", data, pos)
        raw = lzf.decompress(data[pos + 8:pos + 8 + csize], usize)
        arr = np.zeros(n, dtype=dtype)
        off = 0
        for nm, s, c in zip(names, sizes, counts):
            col = np.frombuffer(raw, dtype=dtype[nm].base, count=n * c, offset=off)
            arr[nm] = col.reshape(arr[nm].shape)
            off += n * s * c
    else:
        raise SystemExit("ascii not handled by this reference script")
    return hdr, arr


def main():
    path = sys.argv[1]
    hdr, arr = read(path)
    n = len(arr)
    print(f"# reference values of {path.split('/')[-1]}, computed by scripts/pcd_reference.py")
    print(f"# (numpy {np.__version__} + python-lzf; independent of lidarnav)")
    print(f"fields {' '.join(arr.dtype.names)}")
    print(f"points {n}")
    xyz = np.stack([arr["x"], arr["y"], arr["z"]], axis=1).astype(np.float32)
    finite = np.isfinite(xyz).all(axis=1)
    print(f"finite {int(finite.sum())}")
    lo, hi = xyz[finite].min(axis=0), xyz[finite].max(axis=0)
    print("min " + " ".join(repr(float(v)) for v in lo))
    print("max " + " ".join(repr(float(v)) for v in hi))
    extra = [f for f in ("intensity", "channel", "ring", "return_type", "time_stamp") if f in arr.dtype.names]
    for i in sorted(set([0, 1, 2, 3, 4, n // 3, n // 2, n - 1])):
        vals = [repr(float(arr[f][i])) for f in ("x", "y", "z")] + [repr(float(arr[f][i])) for f in extra]
        print(f"point {i} " + " ".join(vals))
    if extra:
        print("extra " + " ".join(extra))


if __name__ == "__main__":
    main()
