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
//! let out = sim.step(DriveCommand { steer_rad: 0.1, speed_mps: 1.0 });
//! assert!(out.iter().all(|o| o.log_time.0 > 0));
//! ```
pub mod builtin;
pub mod error;
pub mod lidar;
pub mod rover;
pub mod scenario;
pub mod sim;
pub mod terrain;
pub mod wire;
pub mod world;

pub use error::{Result, SimError};
pub use lidar::{LidarModel, Vlp16Calibration};
pub use rover::{DriveCommand, RoverState, Trajectory, WaypointFollower};
pub use scenario::Scenario;
pub use sim::{
    Channel, Driver, LabelledPoint, Payload, SensorOutput, Sim, SimOptions, SimStats,
};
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
        let text = std::fs::read_to_string(name_or_path)?;
        return Scenario::from_toml(&text, name_or_path);
    }
    builtin::builtin(name_or_path, seed)
}

/// Runs a simulation with the built-in driver for `duration_s` (or until the driver is done
/// when `None`, at most `max_s`), writing every output into `sink`. `progress` is called with
/// the simulation time after each step.
pub fn run(
    sim: &mut Sim,
    duration_s: Option<f64>,
    max_s: f64,
    sink: &mut dyn Sink,
    progress: &mut dyn FnMut(f64),
) -> Result<SimStats> {
    let end = duration_s.unwrap_or(max_s);
    while sim.time() < end - 1e-9 {
        if duration_s.is_none() && sim.driver_done() {
            break;
        }
        for o in sim.step_auto() {
            sink.write(&o)?;
        }
        progress(sim.time());
    }
    for o in sim.finish() {
        sink.write(&o)?;
    }
    Ok(sim.stats().clone())
}
