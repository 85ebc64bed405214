//! Scenario files: the world (terrain, obstacles, moving objects), the mission, the rover and
//! its sensors, the transport faults. One TOML document; every section but `name`/`area` has
//! defaults, and `lidarnav scenario dump NAME` prints a built-in with all of them spelled out.
//!
//! Coordinates are metres in the local ENU frame whose origin is `origin` (x east, y north,
//! z up). Object heights are given relative to the terrain under the object (`bottom`), so the
//! same object list works on a slope.
use crate::error::{invalid, Result, SimError};
use lidarnav_core::{Llh, Mounts, VehicleParams};
use serde::{Deserialize, Serialize};

/// A whole simulation setup.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Geodetic position of the local ENU origin.
    #[serde(default = "default_origin")]
    pub origin: Llh,
    /// The RTK base station antenna in the local ENU frame, m.
    #[serde(default = "default_base")]
    pub base_station_enu: [f64; 3],
    /// The area of interest (terrain features live inside; pictures show it).
    pub area: Area,
    #[serde(default)]
    pub terrain: TerrainSpec,
    #[serde(default)]
    pub objects: Vec<Object>,
    #[serde(default)]
    pub movers: Vec<Mover>,
    #[serde(default)]
    pub mission: Mission,
    #[serde(default)]
    pub rover: RoverSpec,
    #[serde(default)]
    pub sensors: SensorSpec,
    #[serde(default)]
    pub transport: TransportSpec,
}

fn default_origin() -> Llh {
    // A park in Prague (the field experiments' neighbourhood), ellipsoidal height.
    Llh::new(50.0755, 14.4378, 280.0)
}
fn default_base() -> [f64; 3] {
    [0.0, 0.0, 1.5]
}

/// Axis-aligned rectangle in the ENU plane.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Area {
    pub min: [f64; 2],
    pub max: [f64; 2],
}

/// The ground: a plane plus bounded features inside the area.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerrainSpec {
    /// Height of the plane at the origin, m.
    #[serde(default)]
    pub height: f64,
    /// Slope of the plane: dz/dx, dz/dy.
    #[serde(default)]
    pub slope: [f64; 2],
    /// Amplitude of the rough-ground relief (±m, smooth value noise), 0 = none.
    #[serde(default)]
    pub roughness: f64,
    /// Wavelength of the relief, m.
    #[serde(default = "default_wavelength")]
    pub roughness_wavelength: f64,
    /// Seed of the relief.
    #[serde(default)]
    pub seed: u64,
    #[serde(default = "default_ground_refl")]
    pub reflectivity: u8,
    #[serde(default)]
    pub bumps: Vec<Bump>,
    #[serde(default)]
    pub kerbs: Vec<Kerb>,
}

fn default_wavelength() -> f64 {
    0.6
}
fn default_ground_refl() -> u8 {
    15
}

impl Default for TerrainSpec {
    fn default() -> Self {
        TerrainSpec {
            height: 0.0,
            slope: [0.0, 0.0],
            roughness: 0.0,
            roughness_wavelength: default_wavelength(),
            seed: 0,
            reflectivity: default_ground_refl(),
            bumps: Vec::new(),
            kerbs: Vec::new(),
        }
    }
}

/// A smooth (raised-cosine) bump; a negative height is a dip.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bump {
    pub center: [f64; 2],
    pub radius: f64,
    pub height: f64,
}

/// A kerb: a raised strip with vertical sides along a segment.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Kerb {
    pub from: [f64; 2],
    pub to: [f64; 2],
    pub width: f64,
    pub height: f64,
}

/// A static obstacle. Its object id (for labels) is its 1-based index in `objects`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Object {
    #[serde(default)]
    pub name: String,
    /// Calibrated reflectivity as the VLP-16 reports it (0–100 diffuse, 101–255 retro).
    #[serde(default = "default_obj_refl")]
    pub reflectivity: u8,
    pub shape: Shape,
}

fn default_obj_refl() -> u8 {
    40
}

/// Shapes. Positions are ENU x, y; `bottom` is the height of the shape's lowest point above the
/// terrain under its reference point (0 = standing on the ground).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Shape {
    /// A box: `size` = length along its yawed x, width, height.
    Box {
        center: [f64; 2],
        size: [f64; 3],
        #[serde(default)]
        yaw_deg: f64,
        #[serde(default)]
        bottom: f64,
    },
    /// A vertical cylinder.
    Cylinder {
        center: [f64; 2],
        radius: f64,
        height: f64,
        #[serde(default)]
        bottom: f64,
    },
    /// A sphere.
    Sphere {
        center: [f64; 2],
        radius: f64,
        #[serde(default)]
        bottom: f64,
    },
    /// A table: a top plate on four legs (an overhang the rover can pass under when high enough).
    Table {
        center: [f64; 2],
        size: [f64; 2],
        height: f64,
        #[serde(default)]
        yaw_deg: f64,
    },
    /// A tree: a trunk and a spherical canopy whose lowest point is `canopy_bottom` high.
    Tree {
        center: [f64; 2],
        trunk_radius: f64,
        canopy_radius: f64,
        canopy_bottom: f64,
    },
}

/// A moving object (a walking person): a vertical cylinder walking a polyline back and forth
/// (or once, then standing at its end), after standing at its first point until `start_s`,
/// standing `waits_s[i]` at point `i` each time it gets there.
/// Its object id is `objects.len() + 1 + index`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mover {
    #[serde(default)]
    pub name: String,
    pub path: Vec<[f64; 2]>,
    #[serde(default = "default_walk")]
    pub speed_mps: f64,
    #[serde(default = "default_person_r")]
    pub radius: f64,
    #[serde(default = "default_person_h")]
    pub height: f64,
    #[serde(default = "default_obj_refl")]
    pub reflectivity: u8,
    /// Simulation time at which it starts walking, s (it stands at `path[0]` until then).
    #[serde(default)]
    pub start_s: f64,
    /// Back and forth along the path for ever (`true`), or once and then standing at its end.
    #[serde(default = "default_true")]
    pub repeat: bool,
    /// How long it stands at each point of the path when it gets there, s (missing: 0).
    #[serde(default)]
    pub waits_s: Vec<f64>,
}
fn default_true() -> bool {
    true
}
fn default_walk() -> f64 {
    1.2
}
fn default_person_r() -> f64 {
    0.25
}
fn default_person_h() -> f64 {
    1.75
}

/// The default mission: where the rover starts and the waypoints it visits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mission {
    /// Start pose: x, y, yaw in degrees (counter-clockwise from east).
    pub start: [f64; 3],
    pub waypoints: Vec<[f64; 2]>,
    #[serde(default = "default_speed")]
    pub speed_mps: f64,
}
fn default_speed() -> f64 {
    1.0
}
impl Default for Mission {
    fn default() -> Self {
        Mission {
            start: [0.0, 0.0, 0.0],
            waypoints: Vec::new(),
            speed_mps: default_speed(),
        }
    }
}

/// The rover: mounts and vehicle parameters (the `[mounts]`/`[vehicle]` sections of a rover
/// configuration file).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoverSpec {
    #[serde(default)]
    pub mounts: Mounts,
    #[serde(default)]
    pub vehicle: VehicleParams,
}

/// VLP-16 return mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ReturnMode {
    #[default]
    Strongest,
    Last,
    Dual,
}

/// Sensor models.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorSpec {
    /// LiDAR rotation rate, Hz (5–20).
    #[serde(default = "d_rot")]
    pub lidar_rotation_hz: f64,
    #[serde(default)]
    pub lidar_return_mode: ReturnMode,
    /// Range noise σ, m.
    #[serde(default = "d_range_sigma")]
    pub lidar_range_sigma_m: f64,
    #[serde(default = "d_max_range")]
    pub lidar_max_range_m: f64,
    /// Seconds the LiDAR has been powered on at simulation start (its clock counts from 0).
    #[serde(default = "d_power_on")]
    pub lidar_powered_for_s: f64,
    /// Mean interval of position packets, s (the mrpt VLP-16 capture shows ≈ 6.9 ms).
    #[serde(default = "d_pos_interval")]
    pub lidar_position_interval_s: f64,
    /// IMU output rate, Hz.
    #[serde(default = "d_imu_rate")]
    pub imu_rate_hz: f64,
    /// Filter roll/pitch noise σ, degrees (datasheet 0.25°).
    #[serde(default = "d_rp_sigma")]
    pub imu_roll_pitch_sigma_deg: f64,
    /// Filter heading noise σ, degrees (datasheet 0.8°).
    #[serde(default = "d_yaw_sigma")]
    pub imu_heading_sigma_deg: f64,
    /// Heading misalignment of the IMU's north against the RTK (ENU) frame, degrees: the filter
    /// reports yaw_true + this.
    #[serde(default = "d_misalign")]
    pub imu_heading_misalignment_deg: f64,
    #[serde(default = "d_accel_sigma")]
    pub imu_accel_sigma_g: f64,
    #[serde(default = "d_gyro_sigma")]
    pub imu_gyro_sigma_rads: f64,
    /// RTK solution rate, Hz.
    #[serde(default = "d_rtk_rate")]
    pub rtk_rate_hz: f64,
    /// RTK solution modes over time; the last segment's mode holds to the end.
    #[serde(default = "d_schedule")]
    pub rtk_schedule: Vec<RtkSegment>,
    /// SBP sender id of the rover receiver.
    #[serde(default = "d_sender")]
    pub sbp_sender: u16,
}
fn d_rot() -> f64 {
    10.0
}
fn d_range_sigma() -> f64 {
    0.03
}
fn d_max_range() -> f64 {
    100.0
}
fn d_power_on() -> f64 {
    37.25
}
fn d_pos_interval() -> f64 {
    0.0069
}
fn d_imu_rate() -> f64 {
    100.0
}
fn d_rp_sigma() -> f64 {
    0.25
}
fn d_yaw_sigma() -> f64 {
    0.8
}
fn d_misalign() -> f64 {
    12.0
}
fn d_accel_sigma() -> f64 {
    0.002
}
fn d_gyro_sigma() -> f64 {
    0.002
}
fn d_rtk_rate() -> f64 {
    10.0
}
fn d_sender() -> u16 {
    0x0A2B
}
fn d_schedule() -> Vec<RtkSegment> {
    vec![
        RtkSegment {
            start_s: 0.0,
            mode: RtkMode::Spp,
        },
        RtkSegment {
            start_s: 1.0,
            mode: RtkMode::Float,
        },
        RtkSegment {
            start_s: 2.0,
            mode: RtkMode::Fixed,
        },
    ]
}
impl Default for SensorSpec {
    fn default() -> Self {
        // Parsing an empty table applies every field default in one place.
        SensorSpec {
            lidar_rotation_hz: d_rot(),
            lidar_return_mode: ReturnMode::Strongest,
            lidar_range_sigma_m: d_range_sigma(),
            lidar_max_range_m: d_max_range(),
            lidar_powered_for_s: d_power_on(),
            lidar_position_interval_s: d_pos_interval(),
            imu_rate_hz: d_imu_rate(),
            imu_roll_pitch_sigma_deg: d_rp_sigma(),
            imu_heading_sigma_deg: d_yaw_sigma(),
            imu_heading_misalignment_deg: d_misalign(),
            imu_accel_sigma_g: d_accel_sigma(),
            imu_gyro_sigma_rads: d_gyro_sigma(),
            rtk_rate_hz: d_rtk_rate(),
            rtk_schedule: d_schedule(),
            sbp_sender: d_sender(),
        }
    }
}

/// RTK solution quality.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RtkMode {
    /// Fixed RTK, ≈ 1–2 cm.
    Fixed,
    /// Float RTK, 5–22 cm, drifting.
    Float,
    /// Single point positioning, metres; no baseline is sent.
    Spp,
    /// No solution: nothing but time messages.
    None,
}

/// From `start_s` (simulation seconds) on, the receiver is in `mode`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RtkSegment {
    pub start_s: f64,
    pub mode: RtkMode,
}

/// Clocks, delays and faults between the sensors and the host.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransportSpec {
    /// UTC at simulation start, s since the Unix epoch.
    #[serde(default = "d_start")]
    pub start_unix_s: f64,
    /// Host clock minus true UTC at start, s.
    #[serde(default = "d_host_offset")]
    pub host_clock_offset_s: f64,
    /// Host clock rate error, parts per million.
    #[serde(default = "d_host_drift")]
    pub host_clock_drift_ppm: f64,
    /// LiDAR clock rate error, ppm.
    #[serde(default = "d_lidar_drift")]
    pub lidar_clock_drift_ppm: f64,
    /// Static delay of the LiDAR UDP link, s: from a data packet's stamp (its first firing)
    /// to the host receiving it, before jitter (the definition of
    /// `lidarnav_sync::SyncConfig::lidar_line_delay_us`).
    #[serde(default = "d_lidar_delay")]
    pub lidar_delay_s: f64,
    /// Mean of the exponential jitter added to each UDP packet, s.
    #[serde(default = "d_udp_jitter")]
    pub lidar_jitter_s: f64,
    /// Static delay of the IMU serial line, s: from an IMU sample's stamp to the host being
    /// able to read the last byte of the IMU packet carrying it (the definition of
    /// `lidarnav_sync::SyncConfig::imu_line_delay_us`). It includes that packet's transmission
    /// time at `imu_baud` (62 bytes: 0.67 ms at 921 600 baud); a shorter value is taken as that
    /// transmission time.
    #[serde(default = "d_imu_delay")]
    pub imu_delay_s: f64,
    /// RTK epoch → first byte at the host, s.
    #[serde(default = "d_rtk_delay")]
    pub rtk_delay_s: f64,
    /// Serial line rates, baud (10 bits per byte).
    #[serde(default = "d_imu_baud")]
    pub imu_baud: u32,
    #[serde(default = "d_rtk_baud")]
    pub rtk_baud: u32,
    /// Mean interval between the host's serial reads, s (reads return what has arrived).
    #[serde(default = "d_read_interval")]
    pub serial_read_interval_s: f64,
    /// Largest serial read, bytes.
    #[serde(default = "d_read_max")]
    pub serial_read_max: usize,
    /// Probability that a UDP packet is lost / delivered twice.
    #[serde(default)]
    pub udp_loss: f64,
    #[serde(default)]
    pub udp_duplication: f64,
    /// Intervals in which a sensor sends nothing.
    #[serde(default)]
    pub dropouts: Vec<Dropout>,
    /// Simulation time at which the LiDAR clock resets to 0 (as after a power glitch).
    #[serde(default)]
    pub lidar_clock_reset_s: Option<f64>,
}
fn d_start() -> f64 {
    // 2026-06-15T10:00:00Z
    1_781_517_600.0
}
fn d_host_offset() -> f64 {
    0.0473
}
fn d_host_drift() -> f64 {
    12.0
}
fn d_lidar_drift() -> f64 {
    -20.0
}
fn d_lidar_delay() -> f64 {
    0.003195
}
fn d_udp_jitter() -> f64 {
    0.00005
}
fn d_imu_delay() -> f64 {
    0.001409
}
fn d_rtk_delay() -> f64 {
    0.012
}
fn d_imu_baud() -> u32 {
    921_600
}
fn d_rtk_baud() -> u32 {
    115_200
}
fn d_read_interval() -> f64 {
    0.002
}
fn d_read_max() -> usize {
    256
}
impl Default for TransportSpec {
    fn default() -> Self {
        TransportSpec {
            start_unix_s: d_start(),
            host_clock_offset_s: d_host_offset(),
            host_clock_drift_ppm: d_host_drift(),
            lidar_clock_drift_ppm: d_lidar_drift(),
            lidar_delay_s: d_lidar_delay(),
            lidar_jitter_s: d_udp_jitter(),
            imu_delay_s: d_imu_delay(),
            rtk_delay_s: d_rtk_delay(),
            imu_baud: d_imu_baud(),
            rtk_baud: d_rtk_baud(),
            serial_read_interval_s: d_read_interval(),
            serial_read_max: d_read_max(),
            udp_loss: 0.0,
            udp_duplication: 0.0,
            dropouts: Vec::new(),
            lidar_clock_reset_s: None,
        }
    }
}

/// Which sensor a fault applies to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorKind {
    Lidar,
    Imu,
    Rtk,
}

/// The sensor sends nothing from `start_s` to `end_s` (simulation seconds).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Dropout {
    pub sensor: SensorKind,
    pub start_s: f64,
    pub end_s: f64,
}

impl Scenario {
    /// Parses a scenario from TOML text; `source_name` names it in errors.
    pub fn from_toml(text: &str, source_name: &str) -> Result<Scenario> {
        let s: Scenario = toml::from_str(text).map_err(|e| SimError::Parse {
            source_name: source_name.to_string(),
            message: e.to_string(),
        })?;
        s.validate()?;
        Ok(s)
    }

    /// The scenario as TOML text (all defaults spelled out).
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string_pretty(self).map_err(|e| SimError::Output(e.to_string()))
    }

    /// Checks ranges; every value the simulator divides by or loops over is checked here.
    pub fn validate(&self) -> Result<()> {
        let fin = |what: &str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(invalid(what, "not a finite number"))
            }
        };
        let pos = |what: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(invalid(what, format!("must be > 0, is {v}")))
            }
        };
        for v in self.area.min.iter().chain(&self.area.max) {
            fin("area", *v)?;
        }
        if self.area.min[0] >= self.area.max[0] || self.area.min[1] >= self.area.max[1] {
            return Err(invalid("area", "min must be below max"));
        }
        let t = &self.terrain;
        fin("terrain.height", t.height)?;
        fin("terrain.slope", t.slope[0])?;
        fin("terrain.slope", t.slope[1])?;
        if !(t.roughness.is_finite() && (0.0..=2.0).contains(&t.roughness)) {
            return Err(invalid("terrain.roughness", "must be in 0..=2 m"));
        }
        pos("terrain.roughness_wavelength", t.roughness_wavelength)?;
        if t.roughness_wavelength < 0.1 {
            return Err(invalid("terrain.roughness_wavelength", "must be ≥ 0.1 m"));
        }
        for (i, b) in t.bumps.iter().enumerate() {
            pos(&format!("terrain.bumps[{i}].radius"), b.radius)?;
            fin(&format!("terrain.bumps[{i}].height"), b.height)?;
        }
        for (i, k) in t.kerbs.iter().enumerate() {
            pos(&format!("terrain.kerbs[{i}].width"), k.width)?;
            fin(&format!("terrain.kerbs[{i}].height"), k.height)?;
        }
        for (i, o) in self.objects.iter().enumerate() {
            let w = format!("objects[{i}] ({})", o.name);
            match &o.shape {
                Shape::Box {
                    center,
                    size,
                    yaw_deg,
                    bottom,
                } => {
                    fin(&w, center[0] + center[1] + yaw_deg + bottom)?;
                    for s in size {
                        pos(&format!("{w}.size"), *s)?;
                    }
                }
                Shape::Cylinder {
                    center,
                    radius,
                    height,
                    bottom,
                } => {
                    fin(&w, center[0] + center[1] + bottom)?;
                    pos(&format!("{w}.radius"), *radius)?;
                    pos(&format!("{w}.height"), *height)?;
                }
                Shape::Sphere {
                    center,
                    radius,
                    bottom,
                } => {
                    fin(&w, center[0] + center[1] + bottom)?;
                    pos(&format!("{w}.radius"), *radius)?;
                }
                Shape::Table {
                    center,
                    size,
                    height,
                    yaw_deg,
                } => {
                    fin(&w, center[0] + center[1] + yaw_deg)?;
                    pos(&format!("{w}.size"), size[0])?;
                    pos(&format!("{w}.size"), size[1])?;
                    pos(&format!("{w}.height"), *height)?;
                }
                Shape::Tree {
                    center,
                    trunk_radius,
                    canopy_radius,
                    canopy_bottom,
                } => {
                    fin(&w, center[0] + center[1])?;
                    pos(&format!("{w}.trunk_radius"), *trunk_radius)?;
                    pos(&format!("{w}.canopy_radius"), *canopy_radius)?;
                    pos(&format!("{w}.canopy_bottom"), *canopy_bottom)?;
                }
            }
        }
        if self.objects.len() + self.movers.len() > 60_000 {
            return Err(invalid("objects", "at most 60 000 objects and movers"));
        }
        for (i, m) in self.movers.iter().enumerate() {
            let w = format!("movers[{i}] ({})", m.name);
            if m.path.is_empty() {
                return Err(invalid(&w, "path is empty"));
            }
            for p in &m.path {
                fin(&w, p[0] + p[1])?;
            }
            pos(&format!("{w}.speed_mps"), m.speed_mps)?;
            pos(&format!("{w}.radius"), m.radius)?;
            pos(&format!("{w}.height"), m.height)?;
            if !(m.start_s.is_finite() && m.start_s >= 0.0) {
                return Err(invalid(format!("{w}.start_s"), "must be ≥ 0"));
            }
            if m.waits_s.len() > m.path.len()
                || m.waits_s.iter().any(|w| !(w.is_finite() && *w >= 0.0))
            {
                return Err(invalid(
                    format!("{w}.waits_s"),
                    "one wait ≥ 0 s per path point at most",
                ));
            }
        }
        let mi = &self.mission;
        fin("mission.start", mi.start[0] + mi.start[1] + mi.start[2])?;
        for p in &mi.waypoints {
            fin("mission.waypoints", p[0] + p[1])?;
        }
        pos("mission.speed_mps", mi.speed_mps)?;
        let v = &self.rover.vehicle;
        pos("rover.vehicle.wheelbase_m", v.wheelbase_m)?;
        pos("rover.vehicle.max_speed_mps", v.max_speed_mps)?;
        pos("rover.vehicle.max_accel_mps2", v.max_accel_mps2)?;
        if !(v.max_steer_deg > 0.0 && v.max_steer_deg < 80.0) {
            return Err(invalid("rover.vehicle.max_steer_deg", "must be in (0, 80)"));
        }
        let s = &self.sensors;
        if !(5.0..=20.0).contains(&s.lidar_rotation_hz) {
            return Err(invalid("sensors.lidar_rotation_hz", "must be 5–20 Hz"));
        }
        if !(s.lidar_range_sigma_m.is_finite() && s.lidar_range_sigma_m >= 0.0) {
            return Err(invalid("sensors.lidar_range_sigma_m", "must be ≥ 0"));
        }
        if !(s.lidar_max_range_m > 1.0 && s.lidar_max_range_m <= 130.0) {
            return Err(invalid(
                "sensors.lidar_max_range_m",
                "must be in (1, 130] m",
            ));
        }
        if !(s.lidar_powered_for_s.is_finite() && s.lidar_powered_for_s >= 0.0) {
            return Err(invalid("sensors.lidar_powered_for_s", "must be ≥ 0"));
        }
        pos(
            "sensors.lidar_position_interval_s",
            s.lidar_position_interval_s,
        )?;
        if !(1.0..=1000.0).contains(&s.imu_rate_hz) {
            return Err(invalid("sensors.imu_rate_hz", "must be 1–1000 Hz"));
        }
        if !(0.1..=100.0).contains(&s.rtk_rate_hz) {
            return Err(invalid("sensors.rtk_rate_hz", "must be 0.1–100 Hz"));
        }
        for (w, v) in [
            (
                "sensors.imu_roll_pitch_sigma_deg",
                s.imu_roll_pitch_sigma_deg,
            ),
            ("sensors.imu_heading_sigma_deg", s.imu_heading_sigma_deg),
            ("sensors.imu_accel_sigma_g", s.imu_accel_sigma_g),
            ("sensors.imu_gyro_sigma_rads", s.imu_gyro_sigma_rads),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(w, "must be ≥ 0"));
            }
        }
        fin(
            "sensors.imu_heading_misalignment_deg",
            s.imu_heading_misalignment_deg,
        )?;
        for seg in &s.rtk_schedule {
            fin("sensors.rtk_schedule.start_s", seg.start_s)?;
        }
        let tr = &self.transport;
        fin("transport.start_unix_s", tr.start_unix_s)?;
        if tr.start_unix_s < 400_000_000.0 {
            return Err(invalid("transport.start_unix_s", "must be after 1982"));
        }
        for (w, v) in [
            ("transport.host_clock_offset_s", tr.host_clock_offset_s),
            ("transport.host_clock_drift_ppm", tr.host_clock_drift_ppm),
            ("transport.lidar_clock_drift_ppm", tr.lidar_clock_drift_ppm),
        ] {
            fin(w, v)?;
        }
        for (w, v) in [
            ("transport.lidar_delay_s", tr.lidar_delay_s),
            ("transport.lidar_jitter_s", tr.lidar_jitter_s),
            ("transport.imu_delay_s", tr.imu_delay_s),
            ("transport.rtk_delay_s", tr.rtk_delay_s),
        ] {
            if !(v.is_finite() && (0.0..=10.0).contains(&v)) {
                return Err(invalid(w, "must be in 0..=10 s"));
            }
        }
        if tr.imu_baud < 1200 || tr.rtk_baud < 1200 {
            return Err(invalid("transport baud", "must be ≥ 1200"));
        }
        pos(
            "transport.serial_read_interval_s",
            tr.serial_read_interval_s,
        )?;
        if tr.serial_read_max == 0 {
            return Err(invalid("transport.serial_read_max", "must be ≥ 1"));
        }
        for (w, p) in [
            ("transport.udp_loss", tr.udp_loss),
            ("transport.udp_duplication", tr.udp_duplication),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(invalid(w, "must be a probability in 0..=1"));
            }
        }
        for d in &tr.dropouts {
            fin("transport.dropouts", d.start_s + d.end_s)?;
        }
        if let Some(r) = tr.lidar_clock_reset_s {
            fin("transport.lidar_clock_reset_s", r)?;
        }
        Ok(())
    }

    /// The object id of the `i`-th static object (ground is 0).
    pub fn object_id(i: usize) -> u16 {
        (i + 1) as u16
    }
}
