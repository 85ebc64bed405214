//! Writes a deterministic sample recording for the cross-checks of scripts/check-files.sh and
//! prints what a reader must find as JSON.
//!
//! `cargo run -p lidarnav-record --example write_mcap_sample -- FILE.mcap`
use lidarnav_core::{CloudPoint, HostTime, Pose3};
use lidarnav_record::{RecordWriter, Stream};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .ok_or("usage: write_mcap_sample FILE.mcap")?;
    let mut w = RecordWriter::create(&path)?;
    let t0 = 1_700_000_000_000_000_000i64;
    let mut raw = 0;
    for i in 0..500i64 {
        let t = HostTime(t0 + i * 1_327_000);
        let data: Vec<u8> = (0..1206).map(|k| ((i * 3 + k) % 251) as u8).collect();
        w.write_raw(&Stream::VlpData, t, &data)?;
        raw += 1;
        if i % 50 == 0 {
            w.write_raw(&Stream::Sbp, t, &data[..40])?;
            w.write_raw(&Stream::Mip, t, &data[..60])?;
            raw += 2;
            w.write_pose("/pose", t, "map", &Pose3::IDENTITY)?;
            w.write_frame_transform("/tf", t, "map", "base_link", &Pose3::IDENTITY)?;
            let pts: Vec<CloudPoint> = (0..10)
                .map(|k| CloudPoint::xyz(k as f32, 0.0, 1.0))
                .collect();
            w.write_point_cloud("/cloud", t, "map", &Pose3::IDENTITY, &pts)?;
        }
    }
    let total = w.finish()?;
    println!(
        "{{\"messages\": {total}, \"raw\": {raw}, \"first_log_time\": {t0}, \"last_log_time\": {}}}",
        t0 + 499 * 1_327_000
    );
    Ok(())
}
