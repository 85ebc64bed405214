//! The command line as a user meets it, through the built binary: every command's help, its
//! main success path on the repository's test data, its typical mistakes (missing file, wrong
//! format, bad option values) with exit codes and messages; inputs recognised by content;
//! `filter` running exactly the named stage (PCL's result); `decode` of every real capture.
//!
//! Every captured output is checked to carry no ANSI escape and every error message to say
//! each cause once ([`assert_clean`]). Real captures of the shared data folder (`../shared`
//! beside the clone, or `$LIDARNAV_SHARED_DATA`) are used when present; the tests that need
//! them say SKIP and pass when they are missing.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use serde_json::Value;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const TEST_DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../test-data/");

fn data(rel: &str) -> PathBuf {
    PathBuf::from(TEST_DATA).join(rel)
}

/// The shared reference data folder, if it is there.
fn shared_dir() -> Option<PathBuf> {
    let root = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
    let candidates = [
        std::env::var_os("LIDARNAV_SHARED_DATA").map(PathBuf::from),
        Some(root.join("../shared/data")),
        Some(root.join("../shared")),
    ];
    candidates
        .into_iter()
        .flatten()
        .find(|d| d.join("mip").is_dir() || d.join("sbp").is_dir())
}

/// A file of the shared data folder, or `None` after saying SKIP.
fn shared(rel: &str) -> Option<PathBuf> {
    match shared_dir().map(|d| d.join(rel)).filter(|p| p.is_file()) {
        Some(p) => Some(p),
        None => {
            eprintln!(
                "SKIP: shared data file {rel} not found (../shared or $LIDARNAV_SHARED_DATA)"
            );
            None
        }
    }
}

/// A gzip-compressed test file, decompressed into `dir` under `name`.
fn gunzip(rel: &str, dir: &Path, name: &str) -> PathBuf {
    let mut bytes = Vec::new();
    flate2::read::GzDecoder::new(std::fs::File::open(data(rel)).unwrap())
        .read_to_end(&mut bytes)
        .unwrap();
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn run(args: &[&dyn AsRef<std::ffi::OsStr>]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_lidarnav"));
    c.env_remove("RUST_LOG").env_remove("NO_COLOR");
    for a in args {
        c.arg(a);
    }
    let out = c.output().unwrap();
    assert_clean(&out);
    out
}

fn stdout(o: &Output) -> String {
    String::from_utf8(o.stdout.clone()).unwrap()
}
fn stderr(o: &Output) -> String {
    String::from_utf8(o.stderr.clone()).unwrap()
}

/// No colour codes anywhere; at most one error line, whose causes (the `": "`-separated
/// parts) each appear once.
fn assert_clean(o: &Output) {
    for (name, bytes) in [("stdout", &o.stdout), ("stderr", &o.stderr)] {
        assert!(
            !bytes.contains(&0x1b),
            "ANSI escape in {name}: {}",
            String::from_utf8_lossy(bytes)
        );
    }
    let err = String::from_utf8_lossy(&o.stderr);
    let errors: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
    assert!(errors.len() <= 1, "more than one error line: {err}");
    if let Some(line) = errors.first() {
        let parts: Vec<&str> = line["error:".len()..]
            .split(": ")
            .map(str::trim)
            .filter(|p| p.len() > 3)
            .collect();
        for (i, p) in parts.iter().enumerate() {
            assert!(
                !parts[i + 1..].contains(p),
                "the error repeats {p:?}: {line}"
            );
        }
    }
}

fn assert_fails(o: &Output, code: i32, expect: &[&str]) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(code), "exit code; stderr: {e}");
    for want in expect {
        assert!(e.contains(want), "stderr lacks {want:?}: {e}");
    }
}

fn json(o: &Output) -> Value {
    assert!(o.status.success(), "{}", stderr(o));
    serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("stdout is not one JSON document ({e}): {}", stdout(o)))
}

fn lines(p: &Path) -> Vec<Value> {
    BufReader::new(std::fs::File::open(p).unwrap())
        .lines()
        .map(|l| serde_json::from_str(&l.unwrap()).unwrap())
        .collect()
}

fn gz_lines(p: &Path) -> Vec<Value> {
    BufReader::new(flate2::read::GzDecoder::new(
        std::fs::File::open(p).unwrap(),
    ))
    .lines()
    .map(|l| serde_json::from_str(&l.unwrap()).unwrap())
    .collect()
}

#[test]
fn help_of_every_command() {
    let o = run(&[&"--help"]);
    assert!(o.status.success());
    let top = stdout(&o);
    for cmd in [
        "demo",
        "decode",
        "inspect",
        "map",
        "map-info",
        "convert",
        "simulate",
        "scenario",
        "cloud",
        "filter",
        "collide",
        "plan",
        "experiment",
    ] {
        assert!(top.contains(cmd), "{cmd} missing from the command list");
        let o = run(&[&cmd, &"--help"]);
        assert!(o.status.success(), "{cmd} --help: {}", stderr(&o));
        assert!(
            stdout(&o).contains(&format!("Usage: lidarnav {cmd}")),
            "{cmd}: {}",
            stdout(&o)
        );
    }
    for cmd in ["decode", "inspect", "cloud"] {
        let h = stdout(&run(&[&cmd, &"--help"]));
        assert!(h.contains("--format <FORMAT>"), "{cmd}: {h}");
    }
    let o = run(&[&"--version"]);
    assert!(o.status.success() && stdout(&o).starts_with("lidarnav "));
}

/// The real 3DM-GX4-45 capture: mip_sdk counts 8 384 packets; every one becomes a record,
/// as JSON lines and as CSV rows. (This panicked in the output path before.)
#[test]
fn decode_writes_every_packet_of_the_real_mip_capture() {
    let dir = tempfile::tempdir().unwrap();
    let reference = gz_lines(&data("mip/mip_data.mipsdk_decoded.jsonl.gz"));
    assert_eq!(reference.len(), 8384);
    let out = dir.path().join("out.jsonl");
    let s = json(&run(&[
        &"--json",
        &"decode",
        &data("mip/mip_data.bin"),
        &"-o",
        &out,
    ]));
    let n = |k: &str| s[k].as_u64().unwrap();
    assert_eq!(n("imu") + n("attitude") + n("mip_other"), 8384, "{s:#}");
    assert_eq!(n("skipped"), 0);
    assert_eq!(s["inputs"][0]["format"], "mip");
    let recs = lines(&out);
    assert_eq!(recs.len(), 8384);
    // the records are the reference's packets, in order: same descriptor set at the same offset
    let mut offset = 0u64;
    for (r, want) in recs.iter().zip(&reference) {
        let set = match r["type"].as_str().unwrap() {
            "imu" => 0x80,
            "attitude" => 0x82,
            "mip" => r["descriptor_set"].as_u64().unwrap(),
            t => panic!("unexpected record type {t}"),
        };
        assert_eq!(set, want["desc_set"].as_u64().unwrap(), "{r}");
        assert_eq!(r["offset"].as_u64().unwrap(), offset, "{r}");
        offset += want["raw_hex"].as_str().unwrap().len() as u64 / 2;
        assert!(
            r["host_time_s"].is_null(),
            "a serial log has no host time: {r}"
        );
    }
    // CSV: one file per kind, the same counts
    let csv = dir.path().join("out.csv");
    let s2 = json(&run(&[
        &"--json",
        &"decode",
        &data("mip/mip_data.bin"),
        &"-o",
        &csv,
    ]));
    let rows = |suffix: &str| {
        let t = std::fs::read_to_string(dir.path().join(format!("out.{suffix}.csv"))).unwrap();
        t.lines().count() as u64 - 1
    };
    assert_eq!(rows("imu"), s2["imu"].as_u64().unwrap());
    assert_eq!(rows("attitude"), s2["attitude"].as_u64().unwrap());
    assert_eq!(rows("mip"), s2["mip_other"].as_u64().unwrap());
    assert_eq!(rows("imu") + rows("attitude") + rows("mip"), 8384);
}

/// The GNSS records of `decode` against the Python `sbp` package's decode, frame by frame.
fn assert_matches_sbp_reference(recs: &[Value], reference: &[Value]) {
    assert_eq!(recs.len(), reference.len());
    let close = |a: &Value, b: f64, what: &str| {
        let a = a.as_f64().unwrap_or_else(|| panic!("{what} missing"));
        assert!(
            (a - b).abs() <= 1e-9 * b.abs().max(1.0),
            "{what}: {a} vs {b}"
        );
    };
    for (r, want) in recs.iter().zip(reference) {
        assert_eq!(r["type"], "gnss");
        for k in ["offset", "msg_type", "sender"] {
            assert_eq!(r[k], want[k], "{k}: {r} vs {want}");
        }
        let rec = &r["record"];
        let f = &want["fields"];
        match want["name"].as_str().unwrap() {
            "MsgPosLLH" | "MsgPosLLHDepA" => {
                assert_eq!(rec["kind"], "pos_llh");
                assert_eq!(rec["tow_ms"], f["tow"]);
                close(&rec["lat_deg"], f["lat"].as_f64().unwrap(), "lat");
                close(&rec["lon_deg"], f["lon"].as_f64().unwrap(), "lon");
                close(&rec["height_m"], f["height"].as_f64().unwrap(), "height");
                assert_eq!(rec["n_sats"], f["n_sats"]);
            }
            "MsgBaselineNED" | "MsgBaselineNEDDepA" => {
                assert_eq!(rec["kind"], "baseline_ned");
                assert_eq!(rec["tow_ms"], f["tow"]);
                for (ours, theirs) in [("n_m", "n"), ("e_m", "e"), ("d_m", "d")] {
                    close(&rec[ours], f[theirs].as_f64().unwrap() * 1e-3, ours);
                }
            }
            "MsgGPSTime" | "MsgGPSTimeDepA" => {
                assert_eq!(rec["kind"], "gps_time");
                assert_eq!(rec["week"], f["wn"]);
                assert_eq!(rec["tow_ms"], f["tow"]);
            }
            "MsgUtcTime" => {
                assert_eq!(rec["kind"], "utc_time");
                assert_eq!(rec["tow_ms"], f["tow"]);
            }
            _ => assert_eq!(rec["kind"], "other", "{want}"),
        }
    }
}

/// A real Piksi log named `.bin` (a MIP extension), `.sbp` and with no extension: the same
/// records, those of the `sbp` PyPI package; the `.bin` name is said to disagree.
#[test]
fn sbp_logs_decode_by_content_whatever_their_name() {
    let dir = tempfile::tempdir().unwrap();
    for log in ["piksi_v2_20150423-154336", "roundtrip"] {
        let reference = gz_lines(&data(&format!("sbp/{log}.decoded.jsonl.gz")));
        let bytes = std::fs::read(data(&format!("sbp/{log}.sbp"))).unwrap();
        let mut outputs = Vec::new();
        for name in [format!("{log}.bin"), format!("{log}.sbp"), log.to_string()] {
            let p = dir.path().join(&name);
            std::fs::write(&p, &bytes).unwrap();
            let o = run(&[&"decode", &p]);
            assert!(o.status.success(), "{name}: {}", stderr(&o));
            let e = stderr(&o);
            if name.ends_with(".bin") {
                assert!(
                    e.contains("MIP serial log")
                        && e.contains("SBP serial log")
                        && e.contains(".bin"),
                    "{name}: the disagreement is not said: {e}"
                );
            } else {
                assert!(e.is_empty(), "{name}: {e}");
            }
            let recs: Vec<Value> = stdout(&o)
                .lines()
                .map(|l| serde_json::from_str(l).unwrap())
                .collect();
            assert_matches_sbp_reference(&recs, &reference);
            outputs.push(o.stdout);
        }
        assert_eq!(outputs[0], outputs[1], "{log}: .bin and .sbp differ");
        assert_eq!(
            outputs[1], outputs[2],
            "{log}: .sbp and no extension differ"
        );
    }
}

/// A MIP log named `.sbp` is read as MIP, and that is said; `--format` overrides.
#[test]
fn mip_log_named_sbp_is_recognised_and_said_to_be() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("imu.sbp");
    std::fs::copy(data("mip/mip_data.bin"), &p).unwrap();
    let o = run(&[&"inspect", &p]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (out, err) = (stdout(&o), stderr(&o));
    assert!(
        out.contains("MIP serial log, recognised by its content"),
        "{out}"
    );
    assert!(out.contains("IMU samples"), "{out}");
    assert!(
        err.contains("WARN")
            && err.contains(".sbp")
            && err.contains("an SBP serial log")
            && err.contains("reading it as a MIP serial log"),
        "{err}"
    );
    let r = json(&run(&[&"--json", &"inspect", &p]));
    assert_eq!(r[0]["format"], "mip");
    assert_eq!(r[0]["detection"]["basis"], "content");
    assert_eq!(r[0]["detection"]["extension_kind"], "sbp");
    // forced: read as SBP, the content's disagreement said
    let o = run(&[&"--json", &"inspect", &"--format", &"sbp", &p]);
    let r = json(&o);
    assert_eq!(r[0]["format"], "sbp");
    assert!(stderr(&o).contains("as --format says"), "{}", stderr(&o));
}

/// `inspect` names the format of each file; `--json` keeps standard output one JSON document
/// (logs go to standard error).
#[test]
fn inspect_names_the_format_of_each_file() {
    let dir = tempfile::tempdir().unwrap();
    let pcap = gunzip(
        "velodyne/sample_velodyne_vlp16_gps.pcap.gz",
        dir.path(),
        "lidar.dat",
    );
    let sbp = dir.path().join("gnss.bin");
    std::fs::copy(data("sbp/piksi_v2_20150423-154336.sbp"), &sbp).unwrap();
    let mcap = data("mcap/py_chunked_zstd.mcap");
    let mip = data("mip/mip_data.bin");
    let o = run(&[&"inspect", &pcap, &sbp, &mcap, &mip]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    for want in [
        "lidar.dat: pcap/pcapng capture, recognised by its content",
        "gnss.bin: SBP serial log, recognised by its content",
        "py_chunked_zstd.mcap: MCAP recording, recognised by its content",
        "mip_data.bin: MIP serial log, recognised by its content",
        "VLP-16: 293 data packets",
    ] {
        assert!(out.contains(want), "{want:?} not in:\n{out}");
    }
    let o = run(&[&"--json", &"inspect", &pcap, &sbp, &mcap, &mip]);
    let r = json(&o);
    let formats: Vec<&str> = r
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["format"].as_str().unwrap())
        .collect();
    assert_eq!(formats, ["pcap", "sbp", "mcap", "mip"]);
    assert!(
        stderr(&o).contains("WARN"),
        "the .bin disagreement goes to stderr"
    );
}

/// VLP-16 captures: the points velodyne-decoder counts, and the position packets.
#[test]
fn decode_vlp16_captures() {
    let dir = tempfile::tempdir().unwrap();
    let pcap = gunzip(
        "velodyne/sample_velodyne_vlp16_gps.pcap.gz",
        dir.path(),
        "mrpt.pcap",
    );
    let summary: Value = serde_json::from_str(
        &std::fs::read_to_string(data("velodyne/sample_velodyne_vlp16_gps.vd_summary.json"))
            .unwrap(),
    )
    .unwrap();
    let out = dir.path().join("points.jsonl");
    let s = json(&run(&[&"--json", &"decode", &pcap, &"-o", &out]));
    assert_eq!(s["points"], summary["per_packet_points"], "{s:#}");
    assert_eq!(s["position_packets"], summary["position_packets"]);
    let recs = lines(&out);
    let positions: Vec<&Value> = recs.iter().filter(|r| r["type"] == "position").collect();
    assert_eq!(
        positions.len() as u64,
        summary["position_packets"].as_u64().unwrap()
    );
    assert!(positions[0]["nmea"].as_str().unwrap().starts_with("$GPRMC"));
    assert!(recs[0]["host_time_s"].as_f64().unwrap() > 1.4e9);
    // CSV: points in OUT.csv, position packets (NMEA quoted) in OUT.position.csv
    let csv = dir.path().join("points.csv");
    let s = json(&run(&[&"--json", &"decode", &pcap, &"-o", &csv]));
    let pts = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(
        pts.lines().count() as u64 - 1,
        s["points"].as_u64().unwrap()
    );
    let pos = std::fs::read_to_string(dir.path().join("points.position.csv")).unwrap();
    assert_eq!(
        pos.lines().count() as u64 - 1,
        s["position_packets"].as_u64().unwrap()
    );
    assert!(pos.lines().nth(1).unwrap().contains(",\"$GPRMC,"), "{pos}");
}

/// Every real capture of the shared data folder decodes, all its records written, exit 0.
#[test]
fn decode_every_real_capture_of_the_shared_data() {
    let Some(root) = shared_dir() else {
        eprintln!("SKIP: the shared data folder (../shared or $LIDARNAV_SHARED_DATA) is missing");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mut seen = 0;
    if let Some(p) = shared("mip/mip_data.bin") {
        let out = dir.path().join("mip.jsonl");
        let s = json(&run(&[&"--json", &"decode", &p, &"-o", &out]));
        let n = |k: &str| s[k].as_u64().unwrap();
        assert_eq!(n("imu") + n("attitude") + n("mip_other"), 8384);
        assert_eq!(lines(&out).len(), 8384);
        seen += 1;
    }
    for log in ["piksi_v2_20150423-154336", "roundtrip"] {
        let (Some(p), Some(r)) = (
            shared(&format!("sbp/{log}.sbp")),
            shared(&format!("sbp/{log}.decoded.jsonl.gz")),
        ) else {
            continue;
        };
        let out = dir.path().join(format!("{log}.jsonl"));
        let s = json(&run(&[&"--json", &"decode", &p, &"-o", &out]));
        let reference = gz_lines(&r);
        assert_eq!(s["gnss"].as_u64().unwrap() as usize, reference.len());
        assert_matches_sbp_reference(&lines(&out), &reference);
        seen += 1;
    }
    for (pcap, summary, extra) in [
        (
            "velodyne/mrpt/sample_velodyne_vlp16_gps.pcap",
            "velodyne/mrpt/sample_velodyne_vlp16_gps.vd_summary.json",
            None,
        ),
        (
            "velodyne/nebula_vlp16/nebula_vlp16_dual.pcap",
            "velodyne/nebula_vlp16/nebula_vlp16_dual.vd_summary.json",
            None,
        ),
        // an HDL-32E capture: not a VLP-16, so decoded only with --allow-model-mismatch; without
        // it every packet is a counted skip, not an error
        (
            "velodyne/mrpt/sample_velodyne_hdl32.pcap",
            "velodyne/mrpt/sample_velodyne_hdl32.vd_summary.json",
            Some("hdl32"),
        ),
    ] {
        let (Some(p), Some(sp)) = (shared(pcap), shared(summary)) else {
            continue;
        };
        let sum: Value = serde_json::from_str(&std::fs::read_to_string(sp).unwrap()).unwrap();
        let out = dir.path().join(format!("{seen}.csv"));
        let s = json(&run(&[&"--json", &"decode", &p, &"-o", &out]));
        let rows = std::fs::read_to_string(&out).map_or(0, |t| t.lines().count().saturating_sub(1));
        assert_eq!(rows as u64, s["points"].as_u64().unwrap());
        assert_eq!(s["position_packets"], sum["position_packets"]);
        match extra {
            None => {
                assert!(s["points"].as_u64().unwrap() > 0);
                assert_eq!(s["skipped"], 0, "{s:#}");
                if pcap.contains("vlp16_gps") {
                    assert_eq!(s["points"], sum["per_packet_points"]);
                }
            }
            Some(_) => {
                assert_eq!(s["points"], 0);
                assert_eq!(s["skipped"], sum["data_packets"], "{s:#}");
            }
        }
        seen += 1;
    }
    eprintln!("decoded {seen} real captures of {}", root.display());
}

fn read_pcd(p: &Path) -> Vec<[f32; 3]> {
    lidarnav_cloudio::read_cloud(p).unwrap().positions()
}

fn read_pcd_gz(rel: &str) -> Vec<[f32; 3]> {
    let f = std::fs::File::open(data(rel)).unwrap();
    lidarnav_cloudio::pcd::read_pcd(
        BufReader::new(flate2::read::GzDecoder::new(f)),
        &Default::default(),
    )
    .unwrap()
    .cloud
    .positions()
}

fn read_idx(rel: &str) -> Vec<usize> {
    let mut s = String::new();
    flate2::read::GzDecoder::new(std::fs::File::open(data(rel)).unwrap())
        .read_to_string(&mut s)
        .unwrap();
    s.split_whitespace().map(|t| t.parse().unwrap()).collect()
}

fn stages(s: &Value) -> Vec<String> {
    s["stages_run"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["stage"].as_str().unwrap().to_string())
        .collect()
}

/// One stage option runs that one stage, and gives PCL 1.13's result for it on the real
/// room scan (test-data/pcl: PCL's own outputs).
#[test]
fn filter_runs_exactly_the_named_stage_with_pcls_result() {
    let dir = tempfile::tempdir().unwrap();
    let input = data("pcl/room_scan.pcd");
    let room = read_pcd(&input);
    let out = dir.path().join("out.pcd");

    // --voxel 0.05 alone: PCL VoxelGrid (count, order, centroids to 1e-5 m)
    let s = json(&run(&[
        &"--json", &"filter", &input, &"-o", &out, &"--voxel", &"0.05",
    ]));
    assert_eq!(stages(&s), ["voxel"]);
    assert_eq!(s["chain"], "command_line");
    let ours = read_pcd(&out);
    let pcl = read_pcd_gz("pcl/room_scan__voxel_0.05.pcd.gz");
    assert_eq!(ours.len(), pcl.len());
    for (a, b) in ours.iter().zip(&pcl) {
        for k in 0..3 {
            assert!((a[k] - b[k]).abs() <= 1e-5, "ours {a:?} PCL {b:?}");
        }
    }
    assert_eq!(
        s["stages_run"][0]["removed"].as_u64().unwrap() as usize,
        room.len() - pcl.len()
    );

    // --sor 50 0.55 alone: PCL StatisticalOutlierRemoval, exactly its kept points
    let s = json(&run(&[
        &"--json", &"filter", &input, &"-o", &out, &"--sor", &"50", &"0.55",
    ]));
    assert_eq!(stages(&s), ["outliers"]);
    let kept: Vec<[f32; 3]> = read_idx("pcl/room_scan__sor_k50_s0.55.idx.txt.gz")
        .into_iter()
        .map(|i| room[i])
        .collect();
    assert_eq!(read_pcd(&out), kept);

    // --ground ransac alone: PCL SACSegmentation (perpendicular plane, 0.3 m, 0.05 rad)
    let ground = dir.path().join("ground.pcd");
    let s = json(&run(&[
        &"--json",
        &"filter",
        &input,
        &"-o",
        &out,
        &"--ground",
        &"ransac",
        &"--ground-dist",
        &"0.3",
        &"--ground-max-tilt",
        &"0.05",
        &"--ground-out",
        &ground,
    ]));
    assert_eq!(stages(&s), ["ground"]);
    let idx = read_idx("pcl/room_scan__sacperp_d0.3_e0.05.idx.txt.gz");
    let inliers: Vec<[f32; 3]> = idx.iter().map(|&i| room[i]).collect();
    assert_eq!(read_pcd(&ground), inliers);
    assert_eq!(read_pcd(&out).len(), room.len() - idx.len());
    assert_eq!(
        s["stages_run"][0]["removed"].as_u64().unwrap() as usize,
        idx.len()
    );

    // no stage option: the default chain, every stage, and the human summary says so
    let o = run(&[&"filter", &input, &"-o", &out]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    assert!(
        text.contains("ran the default chain: crop, voxel, outliers, ground"),
        "{text}"
    );
    assert!(text.contains("removed"), "{text}");
}

/// Typical mistakes: exit code 1 (2 for command-line syntax), the file and what was expected
/// in the message, each cause once.
#[test]
fn typical_mistakes_are_reported_once_and_actionably() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let garbage = d.join("garbage.pcap");
    std::fs::write(&garbage, b"garbage garbage garbage\n").unwrap();
    let noext = d.join("notes");
    std::fs::write(&noext, b"just some text\n").unwrap();
    let gz = d.join("capture.pcap");
    std::fs::copy(data("velodyne/sample_velodyne_vlp16_gps.pcap.gz"), &gz).unwrap();
    let missing = d.join("missing.pcap");
    let room = data("pcl/room_scan.pcd");
    let out = d.join("o.pcd");

    // missing files, for every command that reads one
    let o = run(&[&"decode", &missing]);
    assert_fails(&o, 1, &["missing.pcap", "No such file or directory"]);
    assert_eq!(
        stderr(&o).matches("No such file").count(),
        1,
        "{}",
        stderr(&o)
    );
    for (args, name) in [
        (vec!["inspect", "MISSING.mcap"], "MISSING.mcap"),
        (
            vec!["cloud", "MISSING.mcap", "-o", "OUT.las"],
            "MISSING.mcap",
        ),
        (
            vec!["filter", "MISSING.pcd", "-o", "OUT.pcd"],
            "MISSING.pcd",
        ),
        (vec!["map-info", "MISSING.bt"], "MISSING.bt"),
        (vec!["convert", "MISSING.bt", "OUT.ot"], "MISSING.bt"),
        (
            vec!["map", "--graph", "MISSING.graph", "-o", "OUT.bt"],
            "MISSING.graph",
        ),
        (
            vec![
                "plan",
                "MISSING.bt",
                "--start",
                "0",
                "0",
                "0",
                "--goal",
                "1",
                "1",
            ],
            "MISSING.bt",
        ),
        (
            vec!["simulate", "MISSING.toml", "-o", "OUT.mcap"],
            "MISSING.toml",
        ),
    ] {
        let args: Vec<PathBuf> = args
            .iter()
            .map(|a| {
                if a.contains("MISSING") || a.contains("OUT") {
                    d.join(a)
                } else {
                    PathBuf::from(a)
                }
            })
            .collect();
        let refs: Vec<&dyn AsRef<std::ffi::OsStr>> = args.iter().map(|a| a as _).collect();
        let o = run(&refs);
        assert_fails(&o, 1, &[name, "No such file or directory"]);
        assert_eq!(
            stderr(&o).matches(name).count(),
            1,
            "the path twice: {}",
            stderr(&o)
        );
    }

    // wrong formats: garbage named .pcap, unknown content without extension, a gzip file
    let o = run(&[&"decode", &garbage]);
    assert_fails(
        &o,
        1,
        &[
            "garbage.pcap",
            "not a pcap/pcapng capture",
            "67 61 72 62",
            "--format",
        ],
    );
    assert_eq!(
        stderr(&o).matches("pcap/pcapng capture").count(),
        1,
        "{}",
        stderr(&o)
    );
    let o = run(&[&"inspect", &noext]);
    assert_fails(&o, 1, &["notes", "unknown format", "--format"]);
    let o = run(&[&"decode", &gz]);
    assert_fails(&o, 1, &["capture.pcap", "gzip-compressed"]);
    let o = run(&[&"filter", &garbage, &"-o", &out]);
    assert_fails(&o, 1, &["reading the input cloud", "garbage.pcap"]);
    let o = run(&[
        &"cloud",
        &data("sbp/roundtrip.sbp"),
        &"-o",
        &d.join("x.las"),
    ]);
    assert_fails(
        &o,
        1,
        &[
            "roundtrip.sbp",
            "an SBP serial log carries no host receive times",
            "--pcap",
        ],
    );
    let o = run(&[
        &"cloud",
        &"--pcap",
        &data("mip/mip_data.bin"),
        &"--sbp",
        &data("sbp/roundtrip.sbp"),
        &"--mip",
        &data("mip/mip_data.bin"),
        &"-o",
        &d.join("x.las"),
    ]);
    assert_fails(
        &o,
        1,
        &[
            "mip_data.bin",
            "--pcap needs a pcap/pcapng capture",
            "a MIP serial log",
        ],
    );

    // bad option values
    let o = run(&[&"decode", &"--format", &"xyz", &garbage]);
    assert_fails(&o, 2, &["invalid value 'xyz'", "mcap, pcap, sbp, mip"]);
    let o = run(&[&"filter", &room, &"-o", &out, &"--voxel=-1"]);
    assert_fails(&o, 1, &["--voxel", "≥ 0", "-1"]);
    let o = run(&[&"filter", &room, &"-o", &out, &"--sor", &"1.5", &"1"]);
    assert_fails(&o, 1, &["--sor", "whole number", "1.5"]);
    let o = run(&[
        &"filter",
        &room,
        &"-o",
        &out,
        &"--voxel",
        &"0.1",
        &"--ground-dist",
        &"0.2",
    ]);
    assert_fails(
        &o,
        1,
        &["--ground-dist", "the ground stage does not run", "--ground"],
    );
    let o = run(&[
        &"filter",
        &room,
        &"-o",
        &d.join("o.xyz"),
        &"--voxel",
        &"0.1",
    ]);
    assert_fails(&o, 1, &["o.xyz", "unknown cloud file extension", ".pcd"]);
    let o = run(&[&"filter", &room]);
    assert_fails(&o, 2, &["--output"]);
    let o = run(&[&"decode"]);
    assert_fails(&o, 2, &["FILES"]);
}

/// Success paths of the map commands on the repository's maps (quick ones).
#[test]
fn map_commands_on_the_test_maps() {
    let dir = tempfile::tempdir().unwrap();
    let bt = data("octomap/park.bt");
    let s = json(&run(&[&"--json", &"map-info", &bt]));
    assert!(s.is_object(), "{s}");
    let ot = dir.path().join("park.ot");
    let o = run(&[&"convert", &bt, &ot]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(json(&run(&[&"--json", &"map-info", &ot])).is_object());
    let q = dir.path().join("q.txt");
    std::fs::write(&q, "0 0 0.3 0\n3.1 2.1 0.5 0\n").unwrap();
    let verdicts = dir.path().join("v.txt");
    let o = run(&[&"collide", &bt, &"--queries", &q, &"-o", &verdicts]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        std::fs::read_to_string(&verdicts)
            .unwrap()
            .lines()
            .filter(|l| !l.starts_with('#'))
            .count(),
        2
    );
    let o = run(&[&"scenario", &"list"]);
    assert!(
        o.status.success() && !stdout(&o).is_empty(),
        "{}",
        stderr(&o)
    );
}

/// `--json` output is one JSON document even when there are warnings, and `-v` logs carry no
/// colour off a terminal, with or without NO_COLOR.
#[test]
fn json_stays_clean_and_logs_have_no_colour() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("gnss.bin");
    std::fs::copy(data("sbp/piksi_v2_20150423-154336.sbp"), &p).unwrap();
    let o = run(&[&"-vv", &"--json", &"inspect", &p]);
    let r = json(&o);
    assert_eq!(r[0]["format"], "sbp");
    assert!(stderr(&o).contains("WARN"), "{}", stderr(&o));
    let o = Command::new(env!("CARGO_BIN_EXE_lidarnav"))
        .env("NO_COLOR", "1")
        .args(["-vv", "inspect"])
        .arg(&p)
        .output()
        .unwrap();
    assert_clean(&o);
    assert!(o.status.success());
}

/// The recording path: `simulate` writes an MCAP, `inspect` and `decode` read it (by content,
/// whatever its name), `cloud` georeferences it, `scenario show` draws the world.
#[test]
fn simulate_then_inspect_decode_and_cloud_the_recording() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("drive.mcap");
    let s = json(&run(&[
        &"--json",
        &"simulate",
        &"square",
        &"--duration",
        &"2",
        &"-o",
        &rec,
    ]));
    assert!(s["mcap_messages"].as_u64().unwrap() > 0, "{s:#}");
    // the same bytes under a serial-log name are still an MCAP recording
    let renamed = dir.path().join("drive.bin");
    std::fs::copy(&rec, &renamed).unwrap();
    let o = run(&[&"--json", &"inspect", &renamed]);
    let r = json(&o);
    assert_eq!(r[0]["format"], "mcap");
    assert!(
        r[0]["content"]["lidar_packets"].as_u64().unwrap() > 0,
        "{r:#}"
    );
    assert!(stderr(&o).contains("an MCAP recording"), "{}", stderr(&o));
    let out = dir.path().join("drive.jsonl");
    let s = json(&run(&[
        &"--json",
        &"decode",
        &rec,
        &"-o",
        &out,
        &"--no-points",
    ]));
    assert_eq!(s["points"], 0);
    assert!(
        s["imu"].as_u64().unwrap() > 0 && s["gnss"].as_u64().unwrap() > 0,
        "{s:#}"
    );
    assert_eq!(
        lines(&out).len() as u64,
        ["position_packets", "imu", "attitude", "mip_other", "gnss"]
            .iter()
            .map(|k| s[*k].as_u64().unwrap())
            .sum::<u64>()
    );
    assert!(lines(&out)
        .iter()
        .all(|r| r["host_time_s"].as_f64().is_some()));
    // cloud: the first 2 s have float RTK only, hence --allow-float; the heading offset given
    let cfg = dir.path().join("rover.toml");
    std::fs::write(&cfg, "[georef.misalignment]\nheading_deg = 0.0\n").unwrap();
    let cloud = dir.path().join("cloud.pcd");
    let s = json(&run(&[
        &"--json",
        &"cloud",
        &rec,
        &"-o",
        &cloud,
        &"--config",
        &cfg,
        &"--allow-float",
    ]));
    let n = s["points_written"].as_u64().unwrap();
    assert!(n > 0, "{s:#}");
    assert_eq!(read_pcd(&cloud).len() as u64, n);
    let png = dir.path().join("world.png");
    let o = run(&[&"scenario", &"show", &"square", &"--png", &png]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
}

/// `plan --car reeds-shepp`: a goal 2 m behind the rover and 0.3 m to the side is reached by
/// backing (a forward car needs a loop of at least 2π·0.55 m).
#[test]
fn plan_with_a_car_that_reverses() {
    let d = tempfile::tempdir().unwrap();
    let vox = d.path().join("vox.txt");
    std::fs::write(&vox, "5 0 0\n5 1 0\n5 -1 0\n").unwrap();
    let plan = |car: &str| {
        json(&run(&[
            &"--json",
            &"plan",
            &vox,
            &"--start",
            &"0",
            &"0",
            &"0",
            &"--goal",
            &"-2",
            &"0.3",
            &"--car",
            &car,
            &"--iterations",
            &"300",
            &"--bounds",
            &"-5",
            &"5",
            &"-5",
            &"5",
        ]))
    };
    let rs = plan("reeds-shepp")["length_xy"].as_f64().unwrap();
    let du = plan("dubins")["length_xy"].as_f64().unwrap();
    assert!(rs > 1.5 && rs < 3.0, "reeds-shepp {rs} m");
    assert!(du > 3.0, "dubins {du} m");
}
