//! The `[base]` and `[georef]` sections of the rover configuration file.
use crate::error::GeorefError;
use lidarnav_core::Llh;
use serde::{Deserialize, Serialize};

/// Where the origin of the output's local East-North-Up frame is.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OriginMode {
    /// At the RTK base station (the origin of the RTK baselines).
    #[default]
    Base,
    /// At the rover's antenna at the first usable RTK fix.
    FirstFix,
}

/// The `[base]` section: the RTK base station and the output frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BaseConfig {
    /// Origin of the output ENU frame.
    pub origin: OriginMode,
    /// Surveyed position of the base station's antenna (WGS-84, degrees and metres above the
    /// ellipsoid). When known, the output is georeferenced (LAS files carry a topocentric CRS).
    pub llh: Option<Llh>,
}

impl BaseConfig {
    pub fn validate(&self) -> Result<(), GeorefError> {
        if let Some(l) = self.llh {
            if !(l.lat_deg.is_finite() && l.lat_deg.abs() <= 90.0) {
                return Err(GeorefError::config(
                    "base.llh.lat_deg",
                    "must be within ±90°",
                ));
            }
            if !(l.lon_deg.is_finite() && l.lon_deg.abs() <= 180.0) {
                return Err(GeorefError::config(
                    "base.llh.lon_deg",
                    "must be within ±180°",
                ));
            }
            if !(l.height_m.is_finite() && l.height_m.abs() < 1.0e5) {
                return Err(GeorefError::config(
                    "base.llh.height_m",
                    "must be a finite height",
                ));
            }
        }
        Ok(())
    }
}

/// Which time the output points carry.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TimeBase {
    /// GPS time, s since the GPS epoch 1980-01-06 (week · 604800 + time of week).
    #[default]
    Gps,
    /// Host clock, s since the Unix epoch.
    Host,
}

/// The `[georef]` section.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GeorefConfig {
    /// A point is dropped when the two attitude records around it are further apart, ms.
    pub max_imu_gap_ms: f64,
    /// A point is dropped when the two RTK positions around it are further apart, ms.
    pub max_rtk_gap_ms: f64,
    /// How long a point waits for the records that bracket it before it is dropped, ms
    /// (the latency buffer of the streaming path).
    pub max_latency_ms: f64,
    /// Points newer than the last RTK position may be placed by extrapolating the last two
    /// usable positions (constant velocity) up to this long after the last one, ms; 0 (the
    /// default) waits for the next position. For a low-latency consumer such as the autonomy
    /// loop: at 10 Hz RTK a point otherwise waits up to one RTK period plus the receiver's
    /// latency before it can be placed. With a 1.5 m/s² rover and 150 ms the position is off
    /// by at most ½·a·t² ≈ 17 mm; file outputs keep interpolating.
    pub max_rtk_extrapolation_ms: f64,
    /// Also use float-RTK positions (decimetres) instead of dropping the points they bracket.
    pub allow_float: bool,
    /// Also use SPP, DGNSS, SBAS and dead-reckoning positions (metres).
    pub allow_non_rtk: bool,
    /// Points closer to the sensor than this are dropped (the rover itself), m.
    pub min_range_m: f64,
    /// Time base of the output points.
    pub time: TimeBase,
    /// IMU-to-RTK heading misalignment.
    pub misalignment: MisalignmentConfig,
}

impl Default for GeorefConfig {
    fn default() -> Self {
        GeorefConfig {
            max_imu_gap_ms: 60.0,
            max_rtk_gap_ms: 250.0,
            max_latency_ms: 500.0,
            max_rtk_extrapolation_ms: 0.0,
            allow_float: false,
            allow_non_rtk: false,
            min_range_m: 0.3,
            time: TimeBase::Gps,
            misalignment: MisalignmentConfig::default(),
        }
    }
}

/// The `[georef.misalignment]` section.
///
/// The misalignment is the IMU's reported heading minus the true heading of the vehicle, in the
/// compass sense (clockwise from north positive), degrees. Corrected attitude:
/// `R_true = Rz_enu(+misalignment) · R_imu`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MisalignmentConfig {
    /// A measured misalignment, degrees. When absent, it is estimated from the drive.
    pub heading_deg: Option<f64>,
    /// Estimate it even when `heading_deg` is given (and use the estimate).
    pub estimate: bool,
    /// Straight driving needed before the estimate is used, m.
    pub min_straight_m: f64,
    /// The estimate is used only once its standard uncertainty is below this, degrees.
    pub max_sigma_deg: f64,
    /// Largest yaw rate that still counts as driving straight, °/s.
    pub max_yaw_rate_dps: f64,
    /// Largest heading change within one straight segment, degrees.
    pub max_heading_change_deg: f64,
    /// Slowest speed that counts as driving, m/s.
    pub min_speed_mps: f64,
    /// Shortest straight segment that contributes, m.
    pub min_segment_m: f64,
    /// Standard uncertainty of one fixed-RTK horizontal position, m.
    pub rtk_sigma_m: f64,
}

impl Default for MisalignmentConfig {
    fn default() -> Self {
        MisalignmentConfig {
            heading_deg: None,
            estimate: false,
            min_straight_m: 20.0,
            max_sigma_deg: 0.25,
            max_yaw_rate_dps: 2.0,
            max_heading_change_deg: 3.0,
            min_speed_mps: 0.3,
            min_segment_m: 3.0,
            rtk_sigma_m: 0.02,
        }
    }
}

impl MisalignmentConfig {
    /// Whether the misalignment is estimated (no value configured, or asked for).
    pub fn estimating(&self) -> bool {
        self.estimate || self.heading_deg.is_none()
    }
}

fn positive(key: &'static str, v: f64) -> Result<(), GeorefError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(GeorefError::config(key, "must be a positive number"))
    }
}

impl GeorefConfig {
    pub fn validate(&self) -> Result<(), GeorefError> {
        positive("georef.max_imu_gap_ms", self.max_imu_gap_ms)?;
        positive("georef.max_rtk_gap_ms", self.max_rtk_gap_ms)?;
        positive("georef.max_latency_ms", self.max_latency_ms)?;
        if !(self.max_rtk_extrapolation_ms.is_finite()
            && (0.0..=self.max_rtk_gap_ms).contains(&self.max_rtk_extrapolation_ms))
        {
            return Err(GeorefError::config(
                "georef.max_rtk_extrapolation_ms",
                "must be between 0 and max_rtk_gap_ms",
            ));
        }
        if !(self.min_range_m.is_finite() && self.min_range_m >= 0.0) {
            return Err(GeorefError::config(
                "georef.min_range_m",
                "must be a non-negative number",
            ));
        }
        let m = &self.misalignment;
        if let Some(h) = m.heading_deg {
            if !(h.is_finite() && h.abs() <= 180.0) {
                return Err(GeorefError::config(
                    "georef.misalignment.heading_deg",
                    "must be within ±180°",
                ));
            }
        }
        positive("georef.misalignment.min_straight_m", m.min_straight_m)?;
        positive("georef.misalignment.max_sigma_deg", m.max_sigma_deg)?;
        positive("georef.misalignment.max_yaw_rate_dps", m.max_yaw_rate_dps)?;
        positive(
            "georef.misalignment.max_heading_change_deg",
            m.max_heading_change_deg,
        )?;
        positive("georef.misalignment.min_speed_mps", m.min_speed_mps)?;
        positive("georef.misalignment.min_segment_m", m.min_segment_m)?;
        positive("georef.misalignment.rtk_sigma_m", m.rtk_sigma_m)?;
        Ok(())
    }
}
