//! Writes a deterministic sample cloud as LAS, LAZ, PCD and PLY into a directory, for the
//! cross-checks of scripts/check-files.sh, and prints what a reader must find as JSON.
//!
//! `cargo run -p lidarnav-cloudio --example write_cloud_sample -- DIR`
use lidarnav_cloudio::{create_writer, Fields, LasOptions, WriteOptions};
use lidarnav_core::{CloudPoint, ReturnType};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args()
        .nth(1)
        .ok_or("usage: write_cloud_sample DIR")?;
    let n = 5000u32;
    let points: Vec<CloudPoint> = (0..n)
        .map(|i| CloudPoint {
            x: 100.0 + (i % 100) as f32 * 0.05,
            y: -20.0 + (i / 100) as f32 * 0.1,
            z: 2.0 + ((i * 7) % 13) as f32 * 0.01,
            intensity: (i % 256) as u8,
            ring: (i % 16) as u8,
            return_type: if i % 3 == 0 {
                ReturnType::Last
            } else {
                ReturnType::Strongest
            },
            time: 1.5e8 + i as f64 * 1e-3,
        })
        .collect();
    let wkt = r#"GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563]],PRIMEM["Greenwich",0],UNIT["degree",0.0174532925199433]]"#;
    for ext in ["las", "laz", "pcd", "ply"] {
        let opts = WriteOptions {
            fields: Fields::ALL,
            las: LasOptions {
                wkt: Some(wkt.into()),
                ..Default::default()
            },
            ..Default::default()
        };
        let mut w = create_writer(format!("{dir}/sample.{ext}"), &opts)?;
        for chunk in points.chunks(777) {
            w.write_points(chunk)?;
        }
        w.finish()?;
    }
    let (mut lo, mut hi) = ([f64::MAX; 3], [f64::MIN; 3]);
    for p in &points {
        for (k, v) in [p.x, p.y, p.z].into_iter().enumerate() {
            lo[k] = lo[k].min(v as f64);
            hi[k] = hi[k].max(v as f64);
        }
    }
    println!(
        "{{\"count\": {n}, \"min\": {lo:?}, \"max\": {hi:?}, \"gps_time_first\": {:?}, \"gps_time_last\": {:?}, \"ring_max\": 15, \"wkt\": {wkt:?}}}",
        points[0].time,
        points[n as usize - 1].time
    );
    Ok(())
}
