//! Times writing and reading N raw 1206-byte messages (default 20 000) as a zstd MCAP, for
//! scripts/bench-files.sh (which times the Python mcap package on the same payloads).
//!
//! `cargo run --release -p lidarnav-record --example time_mcap -- FILE.mcap [N]`
use lidarnav_core::HostTime;
use lidarnav_record::{McapReader, RecordWriter, Stream};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = args.next().ok_or("usage: time_mcap FILE.mcap [N]")?;
    let n: usize = args
        .next()
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(20_000);
    let payloads: Vec<Vec<u8>> = (0..n)
        .map(|i| {
            (0..1206)
                .map(|k| ((i * 7 + k * 13 + k / 100) % 256) as u8)
                .collect()
        })
        .collect();
    let t = Instant::now();
    let mut w = RecordWriter::create(&path)?;
    for (i, p) in payloads.iter().enumerate() {
        w.write_raw(
            &Stream::VlpData,
            HostTime(1_700_000_000_000_000_000 + i as i64 * 1_327_000),
            p,
        )?;
    }
    w.finish()?;
    let tw = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let mut bytes = 0usize;
    for m in McapReader::open(&path)? {
        bytes += m?.data.len();
    }
    let tr = t.elapsed().as_secs_f64();
    if bytes != n * 1206 {
        return Err(format!("read {bytes} bytes, wrote {}", n * 1206).into());
    }
    println!("write {tw:.3}\nread {tr:.3}");
    Ok(())
}
