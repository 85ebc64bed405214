//! `lidarnav decode`: decoded measurements as CSV (the way users export from VeloView) or JSON
//! lines.
//!
//! - `-o OUT.jsonl`: one JSON object per record, `{"type": "point" | "position" | "imu" |
//!   "attitude" | "mip" | "gnss", "host_time_s": …, …}`;
//! - `-o OUT.csv`: one CSV per kind of record next to OUT: `OUT.csv` holds the points
//!   (`host_time_s,time_s,x,y,z,intensity,ring,laser_id,azimuth_deg,distance_m,return_type`),
//!   `OUT.imu.csv`, `OUT.attitude.csv` and `OUT.gnss.csv` the rest (written only when present);
//! - without `-o`: JSON lines on standard output.
use crate::acquire::{decode_file, AcquireOptions, Item};
use crate::ui::Ctx;
use anyhow::Context;
use lidarnav_mip::MipRecord;
use lidarnav_sbp::SbpRecord;
use serde_json::json;
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Files to decode: .mcap, .pcap/.pcapng, .sbp, .bin/.mip.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Output: .csv or .jsonl (default: JSON lines on standard output).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Decode VLP-16 packets even when their model byte is not the VLP-16's.
    #[arg(long)]
    allow_model_mismatch: bool,
    /// Leave out the LiDAR points (GNSS and IMU records only).
    #[arg(long)]
    no_points: bool,
}

type Out = Box<dyn Write>;

struct CsvSet {
    base: PathBuf,
    points: Option<Out>,
    imu: Option<Out>,
    attitude: Option<Out>,
    gnss: Option<Out>,
}

impl CsvSet {
    fn file(&self, suffix: &str) -> PathBuf {
        if suffix.is_empty() {
            return self.base.clone();
        }
        let stem = self.base.with_extension("");
        PathBuf::from(format!("{}.{suffix}.csv", stem.display()))
    }
}

fn open(path: &Path, header: &str) -> anyhow::Result<Out> {
    let f = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w: Out = Box::new(std::io::BufWriter::new(f));
    writeln!(w, "{header}")?;
    Ok(w)
}

#[derive(Default, serde::Serialize)]
struct Counts {
    points: u64,
    position_packets: u64,
    imu: u64,
    attitude: u64,
    gnss: u64,
    skipped: u64,
}

pub fn run(ctx: &Ctx, args: Args) -> anyhow::Result<()> {
    let csv = args
        .output
        .as_ref()
        .is_some_and(|p| p.extension().and_then(|e| e.to_str()) == Some("csv"));
    let mut json_out: Option<Out> = None;
    let mut set = None;
    match &args.output {
        Some(p) if csv => {
            set = Some(CsvSet {
                base: p.clone(),
                points: None,
                imu: None,
                attitude: None,
                gnss: None,
            })
        }
        Some(p) => {
            let f =
                std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?;
            json_out = Some(Box::new(std::io::BufWriter::new(f)));
        }
        None => json_out = Some(Box::new(std::io::BufWriter::new(std::io::stdout().lock()))),
    }
    let mut counts = Counts::default();
    let mut opts = AcquireOptions::default();
    opts.decoder.allow_model_mismatch = args.allow_model_mismatch;
    for path in &args.files {
        let stats = decode_file(path, &opts, &mut |item| {
            let h = |t: lidarnav_core::HostTime| t.as_secs_f64();
            match item {
                Item::Lidar { host, points, .. } => {
                    if args.no_points {
                        return Ok(());
                    }
                    counts.points += points.len() as u64;
                    if let Some(s) = set.as_mut() {
                        if s.points.is_none() {
                            s.points = Some(open(&s.file(""), "host_time_s,time_s,x,y,z,intensity,ring,laser_id,azimuth_deg,distance_m,return_type")?);
                        }
                        if let Some(w) = s.points.as_mut() {
                            for p in points {
                                writeln!(
                                    w,
                                    "{:.9},{:.6},{},{},{},{},{},{},{},{},{}",
                                    h(host),
                                    p.time,
                                    p.x,
                                    p.y,
                                    p.z,
                                    p.intensity,
                                    p.ring,
                                    p.laser_id,
                                    p.azimuth,
                                    p.distance,
                                    p.return_type.code()
                                )?;
                            }
                        }
                    } else if let Some(w) = json_out.as_mut() {
                        for p in points {
                            writeln!(
                                w,
                                "{}",
                                json!({"type": "point", "host_time_s": h(host), "time_s": p.time, "x": p.x, "y": p.y, "z": p.z, "intensity": p.intensity, "ring": p.ring, "laser_id": p.laser_id, "azimuth_deg": p.azimuth, "distance_m": p.distance, "return_type": p.return_type.code()})
                            )?;
                        }
                    }
                }
                Item::Position { host, packet } => {
                    counts.position_packets += 1;
                    if let Some(w) = json_out.as_mut() {
                        writeln!(
                            w,
                            "{}",
                            json!({"type": "position", "host_time_s": h(host), "toh_us": packet.toh_us, "pps": format!("{:?}", packet.pps), "nmea": packet.nmea})
                        )?;
                    }
                }
                Item::Mip { host, packet } => match &packet.record {
                    MipRecord::Imu(s) => {
                        counts.imu += 1;
                        if let Some(set) = set.as_mut() {
                            if set.imu.is_none() {
                                set.imu = Some(open(&set.file("imu"), "host_time_s,gps_time_s,accel_x_g,accel_y_g,accel_z_g,gyro_x_rad_s,gyro_y_rad_s,gyro_z_rad_s,mag_x_gauss,mag_y_gauss,mag_z_gauss")?);
                            }
                            if let Some(w) = set.imu.as_mut() {
                                let a = s.accel_g.map(|v| v.map(|x| x.to_string()));
                                let g = s.gyro_rad_s.map(|v| v.map(|x| x.to_string()));
                                let m = s.mag_gauss.map(|v| v.map(|x| x.to_string()));
                                let e = || [String::new(), String::new(), String::new()];
                                let (a, g, m) = (
                                    a.unwrap_or_else(e),
                                    g.unwrap_or_else(e),
                                    m.unwrap_or_else(e),
                                );
                                let gt = s
                                    .gps_time
                                    .or(s.shared_gps_time)
                                    .map(|t| lidarnav_mip::gps_seconds(t.week, t.tow_s).to_string())
                                    .unwrap_or_default();
                                writeln!(
                                    w,
                                    "{:.9},{gt},{},{},{},{},{},{},{},{},{}",
                                    h(host),
                                    a[0],
                                    a[1],
                                    a[2],
                                    g[0],
                                    g[1],
                                    g[2],
                                    m[0],
                                    m[1],
                                    m[2]
                                )?;
                            }
                        } else if let Some(w) = json_out.as_mut() {
                            writeln!(
                                w,
                                "{}",
                                json!({"type": "imu", "host_time_s": h(host), "offset": packet.offset, "sample": s})
                            )?;
                        }
                    }
                    MipRecord::Attitude(s) => {
                        counts.attitude += 1;
                        if let Some(set) = set.as_mut() {
                            if set.attitude.is_none() {
                                set.attitude = Some(open(
                                    &set.file("attitude"),
                                    "host_time_s,gps_time_s,roll_rad,pitch_rad,yaw_rad,valid",
                                )?);
                            }
                            if let Some(w) = set.attitude.as_mut() {
                                let gt = s
                                    .gps_time
                                    .or(s.shared_gps_time)
                                    .map(|t| lidarnav_mip::gps_seconds(t.week, t.tow_s).to_string())
                                    .unwrap_or_default();
                                match s.euler {
                                    Some(e) => writeln!(
                                        w,
                                        "{:.9},{gt},{},{},{},{}",
                                        h(host),
                                        e.roll,
                                        e.pitch,
                                        e.yaw,
                                        e.valid
                                    )?,
                                    None => writeln!(w, "{:.9},{gt},,,,", h(host))?,
                                }
                            }
                        } else if let Some(w) = json_out.as_mut() {
                            writeln!(
                                w,
                                "{}",
                                json!({"type": "attitude", "host_time_s": h(host), "offset": packet.offset, "sample": s})
                            )?;
                        }
                    }
                    MipRecord::Other {
                        descriptor_set,
                        fields,
                    } => {
                        if let Some(w) = json_out.as_mut() {
                            writeln!(
                                w,
                                "{}",
                                json!({"type": "mip", "host_time_s": h(host), "offset": packet.offset, "descriptor_set": descriptor_set, "fields": fields})
                            )?;
                        }
                    }
                },
                Item::Sbp { host, message } => {
                    counts.gnss += 1;
                    if let Some(set) = set.as_mut() {
                        if set.gnss.is_none() {
                            set.gnss = Some(open(&set.file("gnss"), "host_time_s,offset,msg_type,sender,tow_ms,kind,lat_deg,lon_deg,height_m,n_m,e_m,d_m,n_sats,fix")?);
                        }
                        if let Some(w) = set.gnss.as_mut() {
                            let m = &message;
                            match &m.record {
                                SbpRecord::PosLlh(p) => writeln!(
                                    w,
                                    "{:.9},{},{},{},{},pos_llh,{},{},{},,,,{},{}",
                                    h(host),
                                    m.offset,
                                    m.msg_type,
                                    m.sender,
                                    p.tow_ms,
                                    p.lat_deg,
                                    p.lon_deg,
                                    p.height_m,
                                    p.n_sats,
                                    p.fix.name()
                                )?,
                                SbpRecord::BaselineNed(b) => writeln!(
                                    w,
                                    "{:.9},{},{},{},{},baseline_ned,,,,{},{},{},{},{}",
                                    h(host),
                                    m.offset,
                                    m.msg_type,
                                    m.sender,
                                    b.tow_ms,
                                    b.n_m,
                                    b.e_m,
                                    b.d_m,
                                    b.n_sats,
                                    b.fix.name()
                                )?,
                                SbpRecord::GpsTime(g) => writeln!(
                                    w,
                                    "{:.9},{},{},{},{},gps_time,,,,,,,,",
                                    h(host),
                                    m.offset,
                                    m.msg_type,
                                    m.sender,
                                    g.tow_ms
                                )?,
                                SbpRecord::UtcTime(u) => writeln!(
                                    w,
                                    "{:.9},{},{},{},{},utc_time,,,,,,,,",
                                    h(host),
                                    m.offset,
                                    m.msg_type,
                                    m.sender,
                                    u.tow_ms
                                )?,
                                SbpRecord::Other { .. } => writeln!(
                                    w,
                                    "{:.9},{},{},{},,other,,,,,,,,",
                                    h(host),
                                    m.offset,
                                    m.msg_type,
                                    m.sender
                                )?,
                            }
                        }
                    } else if let Some(w) = json_out.as_mut() {
                        writeln!(
                            w,
                            "{}",
                            json!({"type": "gnss", "host_time_s": h(host), "offset": message.offset, "msg_type": message.msg_type, "sender": message.sender, "record": message.record})
                        )?;
                    }
                }
            }
            Ok(())
        })?;
        for st in stats.streams.values() {
            counts.skipped += st.skips.total();
            for (k, n) in &st.skips.counts {
                tracing::warn!(file = %path.display(), kind = %k, count = n, "skipped input");
            }
        }
        counts.skipped += stats.container_skips.total();
        if let Some(t) = &stats.truncated {
            tracing::warn!(file = %path.display(), "input ended early: {t}");
        }
    }
    if let Some(mut w) = json_out {
        w.flush()?;
    }
    if let Some(s) = set {
        for mut w in [s.points, s.imu, s.attitude, s.gnss].into_iter().flatten() {
            w.flush()?;
        }
    }
    if args.output.is_some() {
        ctx.summary(&counts, || {
            format!(
                "decoded {} points, {} position packets, {} IMU and {} attitude records, {} GNSS messages; {} items skipped (see inspect)",
                counts.points, counts.position_packets, counts.imu, counts.attitude, counts.gnss, counts.skipped
            )
        });
    }
    Ok(())
}
