//! `lidarnav decode`: decoded measurements as CSV (the way users export from VeloView) or JSON
//! lines.
//!
//! - `-o OUT.jsonl`: one JSON object per record, `{"type": "point" | "position" | "imu" |
//!   "attitude" | "mip" | "gnss", "host_time_s": …, …}` (see `crate::records`);
//! - `-o OUT.csv`: one CSV per kind of record next to OUT: `OUT.csv` holds the points
//!   (`host_time_s,time_s,x,y,z,intensity,ring,laser_id,azimuth_deg,distance_m,return_type`),
//!   `OUT.position.csv`, `OUT.imu.csv`, `OUT.attitude.csv`, `OUT.mip.csv` and `OUT.gnss.csv`
//!   the rest (written only when present);
//! - without `-o`: JSON lines on standard output.
//!
//! Inputs are recognised by content (`--format` overrides), see `crate::acquire`.
use crate::acquire::{decode_file, AcquireOptions, FormatArg};
use crate::records::{for_each_record, Kind, Record};
use crate::ui::Ctx;
use anyhow::Context;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Files to decode: MCAP recordings, pcap/pcapng captures, raw SBP or MIP serial logs
    /// (recognised by their content; the extension is only a hint).
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Output: .csv or .jsonl (default: JSON lines on standard output).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Read every input as this format, whatever its content or name says.
    #[arg(long, value_enum)]
    format: Option<FormatArg>,
    /// Decode VLP-16 packets even when their model byte is not the VLP-16's.
    #[arg(long)]
    allow_model_mismatch: bool,
    /// Leave out the LiDAR points (GNSS and IMU records only).
    #[arg(long)]
    no_points: bool,
}

type Out = Box<dyn Write>;

/// Where records go: one JSON-lines stream, or one CSV file per kind (opened on first use).
enum Sink {
    Json {
        path: Option<PathBuf>,
        w: Out,
    },
    Csv {
        base: PathBuf,
        files: BTreeMap<Kind, (PathBuf, Out)>,
    },
}

fn csv_path(base: &Path, kind: Kind) -> PathBuf {
    let suffix = kind.csv_suffix();
    if suffix.is_empty() {
        return base.to_path_buf();
    }
    let stem = base.with_extension("");
    PathBuf::from(format!("{}.{suffix}.csv", stem.display()))
}

fn create(path: &Path) -> anyhow::Result<Out> {
    let f = std::fs::File::create(path)
        .with_context(|| format!("cannot create the output file {}", path.display()))?;
    Ok(Box::new(std::io::BufWriter::new(f)))
}

impl Sink {
    fn write(&mut self, r: &Record<'_>) -> anyhow::Result<()> {
        match self {
            Sink::Json { path, w } => r.write_json(w).with_context(|| match path {
                Some(p) => format!("writing {}", p.display()),
                None => "writing to standard output".to_string(),
            }),
            Sink::Csv { base, files } => {
                let kind = r.kind();
                let (p, w) = match files.entry(kind) {
                    std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
                    std::collections::btree_map::Entry::Vacant(e) => {
                        let p = csv_path(base, kind);
                        let mut w = create(&p)?;
                        writeln!(w, "{}", kind.csv_header())
                            .with_context(|| format!("writing {}", p.display()))?;
                        e.insert((p, w))
                    }
                };
                r.write_csv(w)
                    .with_context(|| format!("writing {}", p.display()))
            }
        }
    }

    fn finish(self) -> anyhow::Result<Vec<PathBuf>> {
        match self {
            Sink::Json { path, mut w } => {
                w.flush().with_context(|| match &path {
                    Some(p) => format!("writing {}", p.display()),
                    None => "writing to standard output".to_string(),
                })?;
                Ok(path.into_iter().collect())
            }
            Sink::Csv { files, .. } => {
                let mut out = Vec::new();
                for (_, (p, mut w)) in files {
                    w.flush()
                        .with_context(|| format!("writing {}", p.display()))?;
                    out.push(p);
                }
                Ok(out)
            }
        }
    }
}

/// What one input was read as.
#[derive(serde::Serialize)]
struct InputSummary {
    path: String,
    format: Option<lidarnav_record::SourceKind>,
    detection: Option<lidarnav_record::Detection>,
    skipped: u64,
    truncated: Option<String>,
}

#[derive(Default, serde::Serialize)]
struct Counts {
    points: u64,
    position_packets: u64,
    imu: u64,
    attitude: u64,
    /// MIP packets of other descriptor sets (command replies, GNSS, system data).
    mip_other: u64,
    gnss: u64,
    skipped: u64,
    inputs: Vec<InputSummary>,
    outputs: Vec<PathBuf>,
}

pub fn run(ctx: &Ctx, args: Args) -> anyhow::Result<()> {
    let csv = args.output.as_ref().is_some_and(|p| {
        p.extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("csv"))
    });
    let mut sink = match &args.output {
        Some(p) if csv => Sink::Csv {
            base: p.clone(),
            files: BTreeMap::new(),
        },
        Some(p) => Sink::Json {
            path: Some(p.clone()),
            w: create(p)?,
        },
        None => Sink::Json {
            path: None,
            w: Box::new(std::io::BufWriter::new(std::io::stdout().lock())),
        },
    };
    let mut counts = Counts::default();
    let mut opts = AcquireOptions::default();
    opts.decoder.allow_model_mismatch = args.allow_model_mismatch;
    opts.format = args.format.map(FormatArg::kind);
    for path in &args.files {
        let stats = decode_file(path, &opts, &mut |item| {
            if args.no_points && matches!(item, crate::acquire::Item::Lidar { .. }) {
                return Ok(());
            }
            for_each_record(&item, &mut |r| {
                match &r {
                    Record::Point { .. } => counts.points += 1,
                    Record::Position { .. } => counts.position_packets += 1,
                    Record::Imu { .. } => counts.imu += 1,
                    Record::Attitude { .. } => counts.attitude += 1,
                    Record::Mip { .. } => counts.mip_other += 1,
                    Record::Gnss { .. } => counts.gnss += 1,
                }
                sink.write(&r)
            })
        })?;
        let mut skipped = stats.container_skips.total();
        for st in stats.streams.values() {
            skipped += st.skips.total();
            for (k, n) in &st.skips.counts {
                tracing::warn!(file = %path.display(), kind = %k, count = n, "skipped input");
            }
        }
        counts.skipped += skipped;
        if let Some(t) = &stats.truncated {
            tracing::warn!(file = %path.display(), "input ended early: {t}");
        }
        counts.inputs.push(InputSummary {
            path: stats.path,
            format: stats.format,
            detection: stats.detection,
            skipped,
            truncated: stats.truncated,
        });
    }
    counts.outputs = sink.finish()?;
    if args.output.is_some() {
        ctx.summary(&counts, || {
            let mut s = String::new();
            for i in &counts.inputs {
                let how = i
                    .detection
                    .as_ref()
                    .map_or(String::new(), |d| d.describe());
                s += &format!("{}: {how}\n", i.path);
            }
            s += &format!(
                "decoded {} points, {} position packets, {} IMU, {} attitude and {} other MIP records, {} GNSS messages; {} items skipped (see inspect)",
                counts.points,
                counts.position_packets,
                counts.imu,
                counts.attitude,
                counts.mip_other,
                counts.gnss,
                counts.skipped
            );
            s
        });
    }
    Ok(())
}
