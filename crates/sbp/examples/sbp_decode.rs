//! Decodes an SBP file with lidarnav-sbp.
//!
//! `sbp_decode FILE` prints one JSON object per frame, in the field naming and wire units of
//! the Python `sbp` package (for scripts/check-sbp.sh). `sbp_decode --bench FILE [REPS]`
//! parses the file repeated REPS times in memory (4 KiB pushes) and prints the throughput
//! (for scripts/bench-serial.sh).
use lidarnav_sbp::{Generation, SbpParser, SbpRecord};
use serde_json::json;
use std::io::Write;
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.as_slice() {
        [flag, path, rest @ ..] if flag == "--bench" => {
            let reps: usize = rest.first().map_or(Ok(1), |s| s.parse())?;
            let data = std::fs::read(path)?.repeat(reps);
            // Best of 5 runs: the machine is shared.
            let mut best = f64::INFINITY;
            let mut n = 0u64;
            for _ in 0..5 {
                let t = Instant::now();
                let mut p = SbpParser::new();
                n = 0;
                for c in data.chunks(4096) {
                    p.push(c);
                    while let Some(m) = p.next_message() {
                        std::hint::black_box(&m);
                        n += 1;
                    }
                }
                p.finish();
                while let Some(m) = p.next_message() {
                    std::hint::black_box(&m);
                    n += 1;
                }
                best = best.min(t.elapsed().as_secs_f64());
            }
            let s = best;
            println!(
                "{}",
                json!({"decoder": "lidarnav-sbp", "bytes": data.len(), "frames": n, "seconds": s,
                       "mb_per_s": data.len() as f64 / s / 1e6})
            );
        }
        [path] => {
            let data = std::fs::read(path)?;
            let mut p = SbpParser::new();
            p.push(&data);
            p.finish();
            let out = std::io::stdout();
            let mut out = std::io::BufWriter::new(out.lock());
            let mut i = 0u64;
            while let Some(m) = p.next_message() {
                let mm = |m: f64| (m * 1000.0).round() as i64;
                let (name, fields) = match &m.record {
                    SbpRecord::PosLlh(r) => (
                        if r.generation == Generation::DepA {
                            "MsgPosLLHDepA"
                        } else {
                            "MsgPosLLH"
                        },
                        json!({"tow": r.tow_ms, "lat": r.lat_deg, "lon": r.lon_deg,
                               "height": r.height_m, "h_accuracy": mm(r.h_acc_m),
                               "v_accuracy": mm(r.v_acc_m), "n_sats": r.n_sats,
                               "flags": r.flags, "fix": r.fix.name()}),
                    ),
                    SbpRecord::BaselineNed(r) => (
                        if r.generation == Generation::DepA {
                            "MsgBaselineNEDDepA"
                        } else {
                            "MsgBaselineNED"
                        },
                        json!({"tow": r.tow_ms, "n": mm(r.n_m), "e": mm(r.e_m), "d": mm(r.d_m),
                               "h_accuracy": mm(r.h_acc_m), "v_accuracy": mm(r.v_acc_m),
                               "n_sats": r.n_sats, "flags": r.flags, "fix": r.fix.name()}),
                    ),
                    SbpRecord::GpsTime(r) => (
                        if r.generation == Generation::DepA {
                            "MsgGPSTimeDepA"
                        } else {
                            "MsgGPSTime"
                        },
                        json!({"wn": r.week, "tow": r.tow_ms, "ns_residual": r.ns_residual,
                               "flags": r.flags}),
                    ),
                    SbpRecord::UtcTime(r) => (
                        "MsgUtcTime",
                        json!({"flags": r.flags, "tow": r.tow_ms, "year": r.year,
                               "month": r.month, "day": r.day, "hours": r.hours,
                               "minutes": r.minutes, "seconds": r.seconds, "ns": r.ns}),
                    ),
                    SbpRecord::Other { .. } => ("", json!(null)),
                };
                writeln!(
                    out,
                    "{}",
                    json!({"i": i, "offset": m.offset, "msg_type": m.msg_type,
                           "sender": m.sender, "crc": m.crc, "name": name, "fields": fields})
                )?;
                i += 1;
            }
            out.flush()?;
            eprintln!("skips: {}", serde_json::to_string(&p.skips().counts)?);
        }
        _ => {
            eprintln!("usage: sbp_decode FILE | sbp_decode --bench FILE [REPS]");
            std::process::exit(2);
        }
    }
    Ok(())
}
