//! Simulator: worlds, a rover, sensors that emit the real wire bytes.
//!
//! A [`Scenario`] (TOML, or a built-in from [`builtin`]) describes the world, the mission, the
//! rover and its sensors. A [`Sim`] advances the rover step by step (driven by
//! [`DriveCommand`]s or by its built-in driver) and returns [`SensorOutput`]s: VLP-16 UDP
//! payloads, MIP and SBP serial reads at host receive times, and ground-truth JSON records.
//! [`run`] drives a whole simulation into a [`Sink`] (an MCAP writer in the binary).
//!
//! ```
//! use lidarnav_sim::{builtin, Sim, SimOptions, DriveCommand};
//! let sc = builtin::builtin("square", 1).unwrap();
//! let mut sim = Sim::new(&sc, SimOptions::default()).unwrap();
//! let out = sim.step(DriveCommand { steer_rad: 0.1, speed_mps: 1.0 }).unwrap();
//! assert!(out.iter().all(|o| o.log_time.0 > 0));
//! ```
pub mod builtin;
pub mod error;
pub mod lidar;
pub mod picture;
pub mod rover;
pub mod scenario;
pub mod sim;
pub mod terrain;
pub mod truth;
pub mod wire;
pub mod world;

pub use error::{Result, SimError};
pub use lidar::{LidarModel, Vlp16Calibration};
pub use rover::{DriveCommand, RoverState, Trajectory, WaypointFollower};
pub use scenario::Scenario;
pub use sim::{Channel, Driver, LabelledPoint, Payload, SensorOutput, Sim, SimOptions, SimStats};
pub use world::{Hit, World, GROUND_ID};

/// Where a run's outputs go (an MCAP writer, a pcap, a test's vector).
pub trait Sink {
    /// Takes one output, in host-time order.
    fn write(&mut self, out: &SensorOutput) -> Result<()>;
}

impl Sink for Vec<SensorOutput> {
    fn write(&mut self, out: &SensorOutput) -> Result<()> {
        self.push(out.clone());
        Ok(())
    }
}

/// Loads a scenario: a built-in name (`square`, `random:7`, …) or a path to a TOML file.
pub fn load_scenario(name_or_path: &str, seed: u64) -> Result<Scenario> {
    if name_or_path.ends_with(".toml") || std::path::Path::new(name_or_path).is_file() {
        let text = std::fs::read_to_string(name_or_path).map_err(|source| SimError::Read {
            path: name_or_path.into(),
            source,
        })?;
        return Scenario::from_toml(&text, name_or_path);
    }
    builtin::builtin(name_or_path, seed)
}

/// Runs a simulation with the built-in driver for `duration_s` (or until the driver is done
/// when `None`, at most `max_s`), writing every output into `sink`. `after_step` is called
/// after each step (for progress bars, or to take the labelled points).
pub fn run(
    sim: &mut Sim,
    duration_s: Option<f64>,
    max_s: f64,
    sink: &mut dyn Sink,
    after_step: &mut dyn FnMut(&mut Sim) -> Result<()>,
) -> Result<SimStats> {
    let end = duration_s.unwrap_or(max_s);
    while sim.time() < end - 1e-9 {
        if duration_s.is_none() && sim.driver_done() {
            break;
        }
        for o in sim.step_auto()? {
            sink.write(&o)?;
        }
        after_step(sim)?;
    }
    for o in sim.finish() {
        sink.write(&o)?;
    }
    Ok(sim.stats().clone())
}

/// A [`Sink`] writing a lidarnav MCAP recording: wire bytes on the raw topics
/// (`/vlp16/data`, `/vlp16/position`, `/imu/mip`, `/gnss/sbp`), truth as JSON on `/truth/*`.
pub struct McapSink<W: std::io::Write + std::io::Seek> {
    pub writer: lidarnav_record::RecordWriter<W>,
}

impl<W: std::io::Write + std::io::Seek> Sink for McapSink<W> {
    fn write(&mut self, out: &SensorOutput) -> Result<()> {
        use lidarnav_record::Stream;
        let e = |e: lidarnav_record::RecordError| SimError::Output(lidarnav_core::error_chain(&e));
        match &out.payload {
            Payload::Raw(b) => {
                let stream = match out.channel {
                    Channel::LidarData => Stream::VlpData,
                    Channel::LidarPosition => Stream::VlpPosition,
                    Channel::ImuSerial => Stream::Mip,
                    Channel::GnssSerial => Stream::Sbp,
                    c => Stream::Other(c.topic().to_string()),
                };
                self.writer.write_raw(&stream, out.log_time, b).map_err(e)
            }
            Payload::Json(v) => {
                let topic = out.channel.topic();
                let schema = format!("lidarnav.sim.{}", topic.trim_start_matches("/truth/"));
                self.writer
                    .write_json(topic, &schema, out.log_time, v)
                    .map_err(e)
            }
        }
    }
}

/// A [`Sink`] writing the LiDAR stream as a pcap (for Velodyne tools) and the serial streams
/// as raw byte files (what a serial logger would have saved); truth is dropped.
pub struct RawFilesSink<W: std::io::Write> {
    pub pcap: Option<wire::PcapWriter<W>>,
    pub mip: Option<W>,
    pub sbp: Option<W>,
}

impl<W: std::io::Write> Sink for RawFilesSink<W> {
    fn write(&mut self, out: &SensorOutput) -> Result<()> {
        let Payload::Raw(b) = &out.payload else {
            return Ok(());
        };
        match out.channel {
            Channel::LidarData | Channel::LidarPosition => {
                if let Some(p) = &mut self.pcap {
                    let port = if out.channel == Channel::LidarData {
                        2368
                    } else {
                        8308
                    };
                    p.write_udp(out.log_time.0, port, b)?;
                }
            }
            Channel::ImuSerial => {
                if let Some(w) = &mut self.mip {
                    w.write_all(b)?;
                }
            }
            Channel::GnssSerial => {
                if let Some(w) = &mut self.sbp {
                    w.write_all(b)?;
                }
            }
            _ => {}
        }
        Ok(())
    }
}

/// Several sinks at once.
impl Sink for Vec<&mut dyn Sink> {
    fn write(&mut self, out: &SensorOutput) -> Result<()> {
        for s in self.iter_mut() {
            s.write(out)?;
        }
        Ok(())
    }
}

/// Runs `sc` with its mission (or `driver`) into an MCAP file at `path`; `duration_s = None`
/// runs until the mission is done (at most `max_s`).
pub fn simulate_to_mcap(
    sc: &Scenario,
    opts: SimOptions,
    driver: Option<Driver>,
    duration_s: Option<f64>,
    max_s: f64,
    path: &std::path::Path,
) -> Result<SimStats> {
    let mut sim = Sim::new(sc, opts)?;
    if let Some(d) = driver {
        sim.set_driver(d);
    }
    let writer = lidarnav_record::RecordWriter::create(path)
        .map_err(|e| SimError::Output(lidarnav_core::error_chain(&e)))?;
    let mut sink = McapSink { writer };
    let stats = run(&mut sim, duration_s, max_s, &mut sink, &mut |_| Ok(()))?;
    sink.writer.finish().map_err(|e| {
        SimError::Output(format!(
            "{}: {}",
            path.display(),
            lidarnav_core::error_chain(&e)
        ))
    })?;
    Ok(stats)
}
