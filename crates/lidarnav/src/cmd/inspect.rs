//! `lidarnav inspect`: what is in a recording, capture or raw serial log.
use crate::acquire::{decode_file, AcquireOptions, FormatArg, Item, SourceStats};
use crate::ui::Ctx;
use lidarnav_sbp::SbpRecord;
use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Files to inspect: MCAP recordings, pcap/pcapng captures, raw SBP or MIP serial logs
    /// (recognised by their content; the extension is only a hint).
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Read every input as this format, whatever its content or name says.
    #[arg(long, value_enum)]
    format: Option<FormatArg>,
    /// Decode VLP-16 packets even when their model byte is not the VLP-16's.
    #[arg(long)]
    allow_model_mismatch: bool,
}

/// What the decoders found, per file.
#[derive(Default, Debug, serde::Serialize)]
struct Content {
    lidar_packets: u64,
    lidar_points: u64,
    /// Packets by return mode and model byte.
    lidar_modes: BTreeMap<String, u64>,
    position_packets: u64,
    position_with_valid_gprmc: u64,
    pps: BTreeMap<String, u64>,
    mip_packets_by_set: BTreeMap<String, u64>,
    imu_samples: u64,
    attitude_samples: u64,
    sbp_by_type: BTreeMap<String, u64>,
    fix_modes: BTreeMap<String, u64>,
    /// GPS time of week span seen in SBP records, ms.
    sbp_tow_ms: Option<(u32, u32)>,
}

#[derive(serde::Serialize)]
struct Report {
    #[serde(flatten)]
    source: SourceStats,
    content: Content,
}

pub fn run(ctx: &Ctx, args: Args) -> anyhow::Result<()> {
    let mut reports = Vec::new();
    for path in &args.files {
        let mut c = Content::default();
        let mut opts = AcquireOptions::default();
        opts.decoder.allow_model_mismatch = args.allow_model_mismatch;
        opts.format = args.format.map(FormatArg::kind);
        let stats = decode_file(path, &opts, &mut |item| {
            match item {
                Item::Lidar { info, points, .. } => {
                    c.lidar_packets += 1;
                    c.lidar_points += points.len() as u64;
                    *c.lidar_modes
                        .entry(format!(
                            "{:?}, model 0x{:02X}",
                            info.return_mode, info.model
                        ))
                        .or_default() += 1;
                }
                Item::Position { packet, .. } => {
                    c.position_packets += 1;
                    if packet.gprmc().map(|g| g.valid).unwrap_or(false) {
                        c.position_with_valid_gprmc += 1;
                    }
                    *c.pps.entry(format!("{:?}", packet.pps)).or_default() += 1;
                }
                Item::Mip { packet, .. } => {
                    *c.mip_packets_by_set
                        .entry(format!("0x{:02X}", packet.descriptor_set))
                        .or_default() += 1;
                    match packet.record {
                        lidarnav_mip::MipRecord::Imu(_) => c.imu_samples += 1,
                        lidarnav_mip::MipRecord::Attitude(_) => c.attitude_samples += 1,
                        lidarnav_mip::MipRecord::Other { .. } => {}
                    }
                }
                Item::Sbp { message, .. } => {
                    let (name, fix, tow) = match &message.record {
                        SbpRecord::PosLlh(p) => (
                            format!("MSG_POS_LLH{}", gen(&p.generation)),
                            Some(p.fix),
                            Some(p.tow_ms),
                        ),
                        SbpRecord::BaselineNed(b) => (
                            format!("MSG_BASELINE_NED{}", gen(&b.generation)),
                            Some(b.fix),
                            Some(b.tow_ms),
                        ),
                        SbpRecord::GpsTime(g) => (
                            format!("MSG_GPS_TIME{}", gen(&g.generation)),
                            None,
                            Some(g.tow_ms),
                        ),
                        SbpRecord::UtcTime(u) => ("MSG_UTC_TIME".to_string(), None, Some(u.tow_ms)),
                        SbpRecord::Other { msg_type, .. } => {
                            (format!("type 0x{msg_type:04X}"), None, None)
                        }
                    };
                    *c.sbp_by_type.entry(name).or_default() += 1;
                    if let Some(f) = fix {
                        *c.fix_modes.entry(f.name().to_string()).or_default() += 1;
                    }
                    if let Some(t) = tow {
                        c.sbp_tow_ms = Some(match c.sbp_tow_ms {
                            None => (t, t),
                            Some((a, b)) => (a.min(t), b.max(t)),
                        });
                    }
                }
            }
            Ok(())
        })?;
        reports.push(Report {
            source: stats,
            content: c,
        });
    }
    ctx.summary(&reports, || human(&reports));
    Ok(())
}

fn gen(g: &lidarnav_sbp::Generation) -> &'static str {
    match g {
        lidarnav_sbp::Generation::Current => "",
        _ => "_DEP_A",
    }
}

fn human(reports: &[Report]) -> String {
    let mut o = String::new();
    for r in reports {
        let s = &r.source;
        let c = &r.content;
        let _ = writeln!(
            o,
            "{}: {}{}",
            s.path,
            s.detection
                .as_ref()
                .map_or_else(|| s.kind.clone(), |d| d.describe()),
            if s.host_times { "" } else { "; no host times" }
        );

        for (topic, st) in &s.streams {
            let span = match (st.first_s, st.last_s) {
                (Some(a), Some(b)) => format!(
                    ", {:.3} s span, {:.1} msg/s, largest gap {:.3} s, {} gaps > 5× median",
                    b - a,
                    st.rate_hz().unwrap_or(0.0),
                    st.max_gap_s,
                    st.gaps
                ),
                _ => String::new(),
            };
            let _ = writeln!(
                o,
                "  {topic}: {} messages, {} bytes{span}",
                st.messages, st.bytes
            );
            for (k, n) in &st.skips.counts {
                let _ = writeln!(o, "    skipped {n} × {k}");
            }
            for e in st.skips.examples.iter().take(5) {
                let _ = writeln!(o, "      e.g. at {}: {}", e.position, e.detail);
            }
        }
        if c.lidar_packets > 0 {
            let _ = writeln!(
                o,
                "  VLP-16: {} data packets, {} points",
                c.lidar_packets, c.lidar_points
            );
            for (m, n) in &c.lidar_modes {
                let _ = writeln!(o, "    {n} × {m}");
            }
        }
        if c.position_packets > 0 {
            let _ = writeln!(
                o,
                "  VLP-16 position packets: {} ({} with a valid GPRMC), PPS {:?}",
                c.position_packets, c.position_with_valid_gprmc, c.pps
            );
        }
        if !c.mip_packets_by_set.is_empty() {
            let _ = writeln!(
                o,
                "  MIP: packets by descriptor set {:?}; {} IMU samples, {} attitude samples",
                c.mip_packets_by_set, c.imu_samples, c.attitude_samples
            );
        }
        if !c.sbp_by_type.is_empty() {
            let _ = writeln!(o, "  SBP: {:?}", c.sbp_by_type);
            if !c.fix_modes.is_empty() {
                let _ = writeln!(o, "    fix modes: {:?}", c.fix_modes);
            }
            if let Some((a, b)) = c.sbp_tow_ms {
                let _ = writeln!(
                    o,
                    "    GPS time of week {:.3}–{:.3} s",
                    a as f64 / 1e3,
                    b as f64 / 1e3
                );
            }
        }
        for (k, n) in &s.container_skips.counts {
            let _ = writeln!(o, "  container: skipped {n} × {k}");
        }
        if let Some(t) = &s.truncated {
            let _ = writeln!(o, "  TRUNCATED: {t}");
        }
    }
    o.trim_end().to_string()
}
