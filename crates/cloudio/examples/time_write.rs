//! Times writing N points (default 1 000 000) as LAS, LAZ and PCD into DIR, for
//! scripts/bench-files.sh (which times laspy on the same points). The points are a function of
//! their index that the script's Python side computes identically.
//!
//! `cargo run --release -p lidarnav-cloudio --example time_write -- DIR [N]`
use lidarnav_cloudio::{create_writer, Fields, WriteOptions};
use lidarnav_core::{CloudPoint, ReturnType};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let dir = args.next().ok_or("usage: time_write DIR [N]")?;
    let n: usize = args
        .next()
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(1_000_000);
    let points: Vec<CloudPoint> = (0..n)
        .map(|i| CloudPoint {
            x: (i % 1000) as f32 * 0.01,
            y: (i / 1000) as f32 * 0.01,
            z: (i % 16) as f32 * 0.1,
            intensity: (i % 256) as u8,
            ring: (i % 16) as u8,
            return_type: ReturnType::Strongest,
            time: 1.5e8 + i as f64 * 1e-6,
        })
        .collect();
    for ext in ["las", "laz", "pcd"] {
        let t = Instant::now();
        let opts = WriteOptions {
            fields: Fields {
                return_type: false,
                ..Fields::ALL
            },
            ..Default::default()
        };
        let mut w = create_writer(format!("{dir}/ours.{ext}"), &opts)?;
        for c in points.chunks(10_000) {
            w.write_points(c)?;
        }
        w.finish()?;
        println!("{ext} {:.3}", t.elapsed().as_secs_f64());
    }
    Ok(())
}
