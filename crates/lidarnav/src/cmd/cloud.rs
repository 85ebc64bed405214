//! `lidarnav cloud`: georeference a recording (or raw sensor files) into a point cloud file.
use crate::acquire::{open_input, FormatArg};
use crate::ui::Ctx;
use anyhow::{bail, Context};
use lidarnav_cloudio::{create_writer, CloudWriter, Fields, LasOptions, WriteOptions};
use lidarnav_core::{CloudPoint, HostTime, Mounts, VehicleParams};
use lidarnav_georef::{
    topocentric_wkt, AttitudeSample, BaseConfig, GeorefConfig, GeorefSummary, RtkPosition,
    RtkSample, Settings, WireGeoreferencer,
};
use lidarnav_record::{SourceKind, Stream};
use lidarnav_sync::SyncConfig;
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Recording to georeference (MCAP, or any input with host receive times; recognised by
    /// its content). Or give the raw files with --pcap, --sbp, --mip.
    pub input: Option<PathBuf>,
    /// Read the recording as this format, whatever its content or name says.
    #[arg(long, value_enum, requires = "input")]
    pub format: Option<FormatArg>,
    /// Output cloud: .las, .laz, .pcd (binary) or .ply.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Rover configuration (TOML; see docs/rover-config.md). Default: the reference rover.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Also use float-RTK positions (decimetre accuracy) instead of dropping their points.
    #[arg(long)]
    pub allow_float: bool,
    /// Estimate the IMU-to-RTK heading misalignment from the drive even if the configuration
    /// gives one (it is always estimated when the configuration gives none).
    #[arg(long)]
    pub estimate_misalignment: bool,
    /// VLP-16 capture (pcap/pcapng) instead of a recording.
    #[arg(long, requires_all = ["sbp", "mip"], conflicts_with = "input")]
    pub pcap: Option<PathBuf>,
    /// Raw SBP serial log of the RTK receiver (with --pcap).
    #[arg(long, requires = "pcap")]
    pub sbp: Option<PathBuf>,
    /// Raw MIP serial log of the IMU (with --pcap).
    #[arg(long, requires = "pcap")]
    pub mip: Option<PathBuf>,
}

/// The rover configuration file: the sections georeferencing reads, and the `[filters]` section
/// that `lidarnav filter` reads (kept opaque here). Unknown sections and keys are errors.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RoverFile {
    pub mounts: Mounts,
    pub vehicle: VehicleParams,
    pub base: BaseConfig,
    pub sync: SyncConfig,
    pub georef: GeorefConfig,
    pub filters: Option<toml::Table>,
    // the sections of the onboard process, read by `lidarnav run` (cmd/run.rs), opaque here
    pub map: Option<toml::Table>,
    pub planner: Option<toml::Table>,
    pub safety: Option<toml::Table>,
    pub follower: Option<toml::Table>,
    pub agent: Option<toml::Table>,
    pub lidar: Option<toml::Table>,
    pub imu: Option<toml::Table>,
    pub rtk: Option<toml::Table>,
    pub autopilot: Option<toml::Table>,
    pub gcs: Option<toml::Table>,
    pub startup: Option<toml::Table>,
    pub record: Option<toml::Table>,
}

impl RoverFile {
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading the rover configuration {}", path.display()))?;
        toml::from_str(&text)
            .with_context(|| format!("parsing the rover configuration {}", path.display()))
    }
}

/// Seconds between the LAS "adjusted standard GPS time" and GPS time.
const LAS_GPS_ADJUST_S: f64 = 1.0e9;

fn settings(args: &Args) -> anyhow::Result<Settings> {
    let file = match &args.config {
        Some(p) => RoverFile::load(p)?,
        None => RoverFile::default(),
    };
    let mut s = Settings {
        mounts: file.mounts,
        base: file.base,
        sync: file.sync,
        georef: file.georef,
    };
    if args.allow_float {
        s.georef.allow_float = true;
    }
    if args.estimate_misalignment {
        s.georef.misalignment.estimate = true;
    }
    s.validate().context("checking the rover configuration")?;
    Ok(s)
}

/// One input message in host-time order.
enum Input {
    Lidar(HostTime, Vec<u8>),
    Imu(HostTime, Vec<u8>),
    Gnss(HostTime, Vec<u8>),
    Attitude(HostTime, AttitudeSample),
    Rtk(HostTime, RtkSample),
}

/// Streams the inputs of a recording (or of raw files) through `f`.
fn for_each_input(
    args: &Args,
    settings: &Settings,
    lidar: bool,
    mut f: impl FnMut(Input) -> anyhow::Result<()>,
) -> anyhow::Result<u64> {
    let mut skipped_streams = 0u64;
    if let Some(path) = &args.input {
        let (src, d) = open_input(path, args.format.map(FormatArg::kind))?;
        if !src.info().host_times {
            bail!(
                "{}: {} carries no host receive times; give a recording (.mcap), or the raw \
                 files with --pcap, --sbp and --mip",
                path.display(),
                d.kind.with_article()
            );
        }
        for m in src {
            let m = m.with_context(|| format!("reading {}", path.display()))?;
            match m.stream {
                Stream::VlpData if lidar => f(Input::Lidar(m.log_time, m.data))?,
                Stream::VlpData => {}
                Stream::Mip => f(Input::Imu(m.log_time, m.data))?,
                Stream::Sbp => f(Input::Gnss(m.log_time, m.data))?,
                _ => skipped_streams += 1,
            }
        }
        return Ok(skipped_streams);
    }
    let (Some(pcap), Some(sbp), Some(mip)) = (&args.pcap, &args.sbp, &args.mip) else {
        bail!("give a recording, or all of --pcap, --sbp and --mip");
    };
    // Raw serial logs carry no host times: their records are placed at their own GPS time (as
    // Unix time) plus the line delay, i.e. the capture host's clock is taken to be UTC.
    let mut serial = raw_serial_records(mip, sbp, settings)?;
    serial.sort_by_key(|i| match i {
        Input::Attitude(h, _) | Input::Rtk(h, _) => *h,
        _ => HostTime(0),
    });
    let mut serial = serial.into_iter().peekable();
    let src = open_as(pcap, SourceKind::Pcap, "--pcap")?;
    for m in src {
        let m = m.with_context(|| format!("reading {}", pcap.display()))?;
        while let Some(i) = serial.next_if(|i| match i {
            Input::Attitude(h, _) | Input::Rtk(h, _) => *h <= m.log_time,
            _ => true,
        }) {
            f(i)?;
        }
        match m.stream {
            Stream::VlpData if lidar => f(Input::Lidar(m.log_time, m.data))?,
            _ => skipped_streams += 1,
        }
    }
    for i in serial {
        f(i)?;
    }
    Ok(skipped_streams)
}

/// GPS seconds → Unix seconds (18 leap seconds, valid since 2017).
fn gps_to_unix(gps: f64) -> f64 {
    gps + 315_964_800.0 - 18.0
}

/// Opens the file given to `flag`, which must be of `kind`: a file whose content is another
/// format is refused (a content that says nothing is read as `kind`, with a warning).
fn open_as(
    path: &Path,
    kind: SourceKind,
    flag: &str,
) -> anyhow::Result<Box<dyn lidarnav_record::Source>> {
    let d = lidarnav_record::detect(path, None).ok();
    if let Some(c) = d.as_ref().and_then(|d| d.content) {
        if c.kind() != kind {
            bail!(
                "{}: {flag} needs {}, but this file is {} ({c})",
                path.display(),
                kind.with_article(),
                c.kind().with_article()
            );
        }
    }
    Ok(open_input(path, Some(kind))?.0)
}

/// All bytes of a raw serial log given to `flag` (checked like [`open_as`]).
fn read_serial(path: &Path, kind: SourceKind, flag: &str) -> anyhow::Result<Vec<u8>> {
    let mut bytes = Vec::new();
    for m in open_as(path, kind, flag)? {
        bytes.extend(m?.data);
    }
    Ok(bytes)
}

fn raw_serial_records(mip: &Path, sbp: &Path, s: &Settings) -> anyhow::Result<Vec<Input>> {
    let mut out = Vec::new();
    let bytes = read_serial(mip, SourceKind::MipLog, "--mip")?;
    let mut p = lidarnav_mip::MipParser::new();
    p.push(&bytes);
    p.finish();
    let delay = s.sync.imu_line_delay_us * 1e-6;
    while let Some(pkt) = p.next_packet() {
        if let lidarnav_mip::MipRecord::Attitude(a) = &pkt.record {
            if let (Some(ts), Some([r, pc, y])) = (a.gps(), a.valid_rpy()) {
                let g = ts.gps_seconds();
                let h = HostTime::from_secs_f64(gps_to_unix(g) + delay);
                out.push(Input::Attitude(
                    h,
                    AttitudeSample::from_ned_euler(g, r, pc, y),
                ));
            }
        }
    }
    let bytes = read_serial(sbp, SourceKind::SbpLog, "--sbp")?;
    let mut p = lidarnav_sbp::SbpParser::new();
    p.push(&bytes);
    p.finish();
    let mut week = None;
    while let Some(m) = p.next_message() {
        let (tow, pos, fix) = match m.record {
            lidarnav_sbp::SbpRecord::GpsTime(t) if t.is_valid() => {
                week = Some(t.week);
                continue;
            }
            lidarnav_sbp::SbpRecord::BaselineNed(b) => (
                b.tow_ms,
                RtkPosition::BaselineNed([b.n_m, b.e_m, b.d_m]),
                b.fix,
            ),
            lidarnav_sbp::SbpRecord::PosLlh(l) if !l.fix.is_fixed_rtk() => (
                l.tow_ms,
                RtkPosition::Llh(lidarnav_core::Llh::new(l.lat_deg, l.lon_deg, l.height_m)),
                l.fix,
            ),
            _ => continue,
        };
        let Some(w) = week else { continue };
        let g = f64::from(w) * 604_800.0 + f64::from(tow) * 1e-3;
        out.push(Input::Rtk(
            HostTime::from_secs_f64(gps_to_unix(g) + 0.001),
            RtkSample {
                gps_time_s: g,
                position: pos,
                fix,
            },
        ));
    }
    Ok(out)
}

fn feed(g: &mut WireGeoreferencer, i: Input, out: &mut Vec<CloudPoint>) {
    match i {
        Input::Lidar(h, d) => g.push_lidar_packet(h, &d, out),
        Input::Imu(h, d) => g.push_imu_bytes(h, &d, out),
        Input::Gnss(h, d) => g.push_gnss_bytes(h, &d, out),
        Input::Attitude(h, a) => g.core_mut().push_attitude(h, &a, out),
        Input::Rtk(h, r) => g.core_mut().push_rtk(h, &r, out),
    }
}

pub fn run(ctx: &Ctx, args: Args) -> anyhow::Result<()> {
    let mut settings = settings(&args)?;
    let out_path = &args.output;
    let ext = out_path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    if !matches!(ext.as_str(), "las" | "laz" | "pcd" | "ply") {
        bail!(
            "{}: the output must end in .las, .laz, .pcd or .ply",
            out_path.display()
        );
    }
    let las = matches!(ext.as_str(), "las" | "laz");

    // Pass 1 (only when the misalignment is estimated): IMU and RTK only, cheap.
    let mut pass1 = None;
    if settings.georef.misalignment.estimating() {
        let sp = ctx.spinner("misalignment");
        let mut g = WireGeoreferencer::new(&settings)?;
        let mut sink = Vec::new();
        for_each_input(&args, &settings, false, |i| {
            feed(&mut g, i, &mut sink);
            Ok(())
        })?;
        g.finish(&mut sink);
        sp.finish_and_clear();
        let est = g.core().misalignment_estimate();
        match est {
            Some(e)
                if e.straight_m >= settings.georef.misalignment.min_straight_m
                    && e.sigma_deg <= settings.georef.misalignment.max_sigma_deg =>
            {
                tracing::info!(
                    "heading misalignment estimated: {:.3}° ± {:.3}° from {:.1} m of straight driving",
                    e.heading_deg,
                    e.sigma_deg,
                    e.straight_m
                );
                settings.georef.misalignment.heading_deg = Some(e.heading_deg);
                settings.georef.misalignment.estimate = false;
                pass1 = Some(e);
            }
            other => {
                bail!(
                    "cannot estimate the IMU heading misalignment: {} (need {} m of straight \
                     driving with σ ≤ {}°); configure georef.misalignment.heading_deg",
                    match other {
                        Some(e) => format!(
                            "{:.1} m of straight driving gave {:.2}° ± {:.2}°",
                            e.straight_m, e.heading_deg, e.sigma_deg
                        ),
                        None => "no straight driving with fixed RTK found".to_string(),
                    },
                    settings.georef.misalignment.min_straight_m,
                    settings.georef.misalignment.max_sigma_deg
                );
            }
        }
    }

    // Pass 2: georeference and write, streaming.
    let mut g = WireGeoreferencer::new(&settings)?;
    if let Some(e) = pass1 {
        g.core_mut().set_misalignment_deg(e.heading_deg);
    }
    // The origin is known up front when the base is configured; with `first_fix` it is only
    // known after the first fix, so the writer is created lazily.
    let mut writer: Option<Box<dyn CloudWriter>> = None;
    let mut buf: Vec<CloudPoint> = Vec::with_capacity(8192);
    let sp = ctx.spinner("georeferencing");
    let mut written = 0u64;
    let mut flush = |g: &WireGeoreferencer,
                     buf: &mut Vec<CloudPoint>,
                     writer: &mut Option<Box<dyn CloudWriter>>|
     -> anyhow::Result<()> {
        if buf.is_empty() {
            return Ok(());
        }
        if writer.is_none() {
            let opts = WriteOptions {
                fields: Fields::ALL,
                las: LasOptions {
                    wkt: g.core().origin().map(|o| topocentric_wkt(&o)),
                    software: format!("lidarnav {}", env!("CARGO_PKG_VERSION")),
                    ..Default::default()
                },
                ..Default::default()
            };
            *writer = Some(create_writer(out_path, &opts).context("creating the output cloud")?);
        }
        if las {
            for p in buf.iter_mut() {
                p.time -= LAS_GPS_ADJUST_S;
            }
        }
        if let Some(w) = writer.as_mut() {
            w.write_points(buf)
                .with_context(|| format!("writing {}", out_path.display()))?;
        }
        written += buf.len() as u64;
        sp.set_message(format!("{written} points"));
        buf.clear();
        Ok(())
    };
    let skipped_streams = for_each_input(&args, &settings, true, |i| {
        feed(&mut g, i, &mut buf);
        if buf.len() >= 4096 {
            flush(&g, &mut buf, &mut writer)?;
        }
        Ok(())
    })?;
    g.finish(&mut buf);
    flush(&g, &mut buf, &mut writer)?;
    sp.finish_and_clear();
    let n = match writer.as_mut() {
        Some(w) => w
            .finish()
            .with_context(|| format!("finishing {}", out_path.display()))?,
        None => {
            // no point at all: still write a valid, empty file
            let mut w = create_writer(out_path, &WriteOptions::default())
                .context("creating the output cloud")?;
            w.finish()?
        }
    };
    let summary = g.summary();
    #[derive(serde::Serialize)]
    struct Doc<'a> {
        output: &'a Path,
        points_written: u64,
        other_messages_skipped: u64,
        time_base: &'static str,
        summary: &'a GeorefSummary,
    }
    let doc = Doc {
        output: out_path,
        points_written: n,
        other_messages_skipped: skipped_streams,
        time_base: if las {
            "las adjusted standard gps time (gps − 1e9 s)"
        } else {
            "gps seconds"
        },
        summary: &summary,
    };
    ctx.summary(&doc, || human(&summary, out_path, n));
    if n == 0 {
        bail!("no point could be georeferenced (see the summary above)");
    }
    Ok(())
}

fn human(s: &GeorefSummary, out: &Path, n: u64) -> String {
    use std::fmt::Write;
    let mut t = String::new();
    let pct = |k: u64| {
        if s.points_in == 0 {
            0.0
        } else {
            100.0 * k as f64 / s.points_in as f64
        }
    };
    let _ = writeln!(t, "{}: {} points written", out.display(), n);
    let _ = writeln!(
        t,
        "points: {} in, {} kept ({:.1} %), {} dropped",
        s.points_in,
        s.points_out,
        pct(s.points_out),
        s.dropped.total()
    );
    for (k, v) in &s.dropped.counts {
        let _ = writeln!(t, "  dropped {k:<24} {v:>10} ({:.2} %)", pct(*v));
    }
    let _ = writeln!(t, "frame: {}", s.frame);
    if let Some((lo, hi)) = s.bounds {
        let _ = writeln!(
            t,
            "bounds: [{:.2}, {:.2}, {:.2}] – [{:.2}, {:.2}, {:.2}] m",
            lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]
        );
    }
    let _ = writeln!(
        t,
        "RTK epochs by mode: {}",
        s.rtk_by_mode
            .iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let m = &s.misalignment;
    let _ = writeln!(
        t,
        "heading misalignment: applied {} ({}){}",
        m.applied_deg
            .map_or("none".to_string(), |a| format!("{a:.3}°")),
        m.source,
        m.estimate.map_or(String::new(), |e| format!(
            "; estimate {:.3}° ± {:.3}° from {:.1} m in {} straight segments",
            e.heading_deg, e.sigma_deg, e.straight_m, e.segments
        ))
    );
    if m.disagrees {
        let _ = writeln!(
            t,
            "WARNING: the configured misalignment disagrees with the estimate from this drive"
        );
    }
    for c in &s.clocks {
        let _ = writeln!(
            t,
            "clock {}: {} samples, {}, offset {:.6} s, drift {:.1} ppm, {} jumps, {} outliers",
            c.clock, c.samples, c.state, c.offset_s, c.drift_ppm, c.jumps, c.outliers
        );
    }
    if !s.records_skipped.is_empty() {
        for (k, v) in &s.records_skipped.counts {
            let _ = writeln!(t, "  skipped record {k:<24} {v:>8}");
        }
    }
    t.trim_end().to_string()
}
