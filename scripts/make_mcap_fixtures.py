#!/usr/bin/env python3
"""Writes the MCAP fixtures of test-data/mcap/ with the official Python `mcap` writer (an
implementation independent of lidarnav), plus expected.json: the messages every fixture holds,
in log-time order, as the generator made them.

Usage: pip install mcap==1.6.0 zstandard lz4 && python3 scripts/make_mcap_fixtures.py test-data/mcap
"""
import json
import os
import sys

from mcap.writer import CompressionType, IndexType, Writer

T0 = 1_700_000_000_000_000_000  # ns since the Unix epoch


def payload(i, n):
    return bytes((i * 7 + k * 13) % 256 for k in range(n))


def messages():
    """(topic, encoding, log_time, data) in the order they are written."""
    out = []
    for i in range(40):
        out.append(("/vlp16/data", "application/octet-stream", T0 + i * 1_327_000, payload(i, 1206)))
        if i % 4 == 0:
            out.append(("/vlp16/position", "application/octet-stream", T0 + i * 1_327_000 + 500, payload(100 + i, 512)))
        if i % 3 == 0:
            out.append(("/gnss/sbp", "application/octet-stream", T0 + i * 1_327_000 + 900, payload(200 + i, 1 + (i * 37) % 90)))
        if i % 10 == 0:
            body = json.dumps({"i": i, "x": i * 0.5, "frame": "map"}).encode()
            out.append(("/sim/truth", "json", T0 + i * 1_327_000 + 1000, body))
    return out


def write(path, msgs, **kw):
    with open(path, "wb") as f:
        w = Writer(f, **kw)
        w.start(profile="", library="python mcap fixture generator")
        schema = w.register_schema("lidarnav.test.Truth", "jsonschema",
                                   json.dumps({"type": "object"}).encode())
        chans = {}
        seq = {}
        for topic, enc, t, data in msgs:
            if topic not in chans:
                chans[topic] = w.register_channel(topic, enc, schema if enc == "json" else 0)
                seq[topic] = 0
            w.add_message(chans[topic], log_time=t, data=data, publish_time=t, sequence=seq[topic])
            seq[topic] += 1
        w.finish()


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else "test-data/mcap"
    os.makedirs(out, exist_ok=True)
    msgs = messages()
    no_summary = dict(index_types=IndexType.NONE, use_statistics=False, use_summary_offsets=False,
                      repeat_channels=False, repeat_schemas=False)
    variants = {
        "py_chunked_zstd.mcap": dict(compression=CompressionType.ZSTD, chunk_size=8192),
        "py_chunked_lz4.mcap": dict(compression=CompressionType.LZ4, chunk_size=8192),
        "py_chunked_uncompressed.mcap": dict(compression=CompressionType.NONE, chunk_size=8192),
        "py_unchunked.mcap": dict(use_chunking=False),
        "py_chunked_zstd_no_summary.mcap": dict(compression=CompressionType.ZSTD, chunk_size=8192, **no_summary),
        "py_unchunked_no_summary.mcap": dict(use_chunking=False, **no_summary),
    }
    for name, kw in variants.items():
        write(os.path.join(out, name), msgs, **kw)
    # written out of log-time order (reversed in blocks of 7), one chunk per 16 KiB
    shuffled = []
    for k in range(0, len(msgs), 7):
        shuffled.extend(reversed(msgs[k:k + 7]))
    write(os.path.join(out, "py_out_of_order.mcap"), shuffled, compression=CompressionType.ZSTD,
          chunk_size=1 << 20)
    seqs = {}
    expected = []
    for topic, enc, t, data in msgs:
        expected.append({"topic": topic, "encoding": enc, "log_time": t, "sequence": seqs.get(topic, 0),
                         "data_hex": data.hex()})
        seqs[topic] = seqs.get(topic, 0) + 1
    expected.sort(key=lambda m: m["log_time"])
    with open(os.path.join(out, "expected.json"), "w") as f:
        json.dump({"generator": "scripts/make_mcap_fixtures.py", "messages": expected}, f, indent=0)
        f.write("\n")


if __name__ == "__main__":
    main()
