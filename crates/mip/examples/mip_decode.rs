//! Decodes a MIP file with lidarnav-mip.
//!
//! `mip_decode FILE` prints one JSON object per packet (offset, descriptor set, record).
//! `mip_decode --bench FILE [REPS]` parses the file repeated REPS times in memory (4 KiB
//! pushes) and prints the throughput (for scripts/bench-serial.sh).
use lidarnav_mip::MipParser;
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
                let mut p = MipParser::new();
                n = 0;
                for c in data.chunks(4096) {
                    p.push(c);
                    while let Some(m) = p.next_packet() {
                        std::hint::black_box(&m);
                        n += 1;
                    }
                }
                p.finish();
                while let Some(m) = p.next_packet() {
                    std::hint::black_box(&m);
                    n += 1;
                }
                best = best.min(t.elapsed().as_secs_f64());
            }
            let s = best;
            println!(
                "{}",
                json!({"decoder": "lidarnav-mip", "bytes": data.len(), "packets": n, "seconds": s,
                       "mb_per_s": data.len() as f64 / s / 1e6})
            );
        }
        [path] => {
            let data = std::fs::read(path)?;
            let mut p = MipParser::new();
            p.push(&data);
            p.finish();
            let out = std::io::stdout();
            let mut out = std::io::BufWriter::new(out.lock());
            while let Some(m) = p.next_packet() {
                writeln!(out, "{}", serde_json::to_string(&m)?)?;
            }
            out.flush()?;
            eprintln!("skips: {}", serde_json::to_string(&p.skips().counts)?);
        }
        _ => {
            eprintln!("usage: mip_decode FILE | mip_decode --bench FILE [REPS]");
            std::process::exit(2);
        }
    }
    Ok(())
}
