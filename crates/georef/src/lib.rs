//! Georeferencing: per-point interpolation of attitude and position, frames, misalignment.
//!
//! [`Georeferencer`] turns the three streams of a rover — LiDAR points stamped by the LiDAR's
//! clock, IMU attitude and RTK positions stamped in GPS time — into one cloud in a local
//! East-North-Up frame:
//!
//! 1. every stream is brought onto the host clock by a [`lidarnav_sync::ClockSync`] (the IMU
//!    feeds the GPS clock, RTK records are converted with it and checked for plausible latency);
//! 2. each point gets the attitude slerped between the two IMU records around its own time and
//!    the antenna position interpolated between the two RTK records around it; a point whose
//!    bracket is missing, too wide or (by default) not fixed RTK is dropped and counted by reason;
//! 3. `p_enu = p_antenna + R_true · (R_body←lidar · p_lidar + t_body←lidar − lever_arm)` with
//!    `R_true = Rz(misalignment) · R_enu←imu · R_imu←body`, the misalignment configured or
//!    estimated ([`misalign`]).
//!
//! The algorithm core takes plain records ([`records`]); adapters for the wire formats live in
//! the binary and the live pipeline. Streaming, with memory bounded by the latency buffer.
pub mod config;
pub mod error;
pub mod interp;
pub mod misalign;
pub mod pipeline;
pub mod records;
pub mod wire;

pub use config::{BaseConfig, GeorefConfig, MisalignmentConfig, OriginMode, TimeBase};
pub use error::GeorefError;
pub use misalign::{MisalignmentEstimate, MisalignmentEstimator};
pub use pipeline::{GeorefSummary, Georeferencer, MisalignmentReport, PoseGap, Settings};
pub use records::{AttitudeSample, LidarPoint, RtkPosition, RtkSample};
pub use wire::WireGeoreferencer;

/// WKT2 of the output's local frame as a topocentric coordinate reference system (EPSG method
/// 9837, Geographic/topocentric conversions) at `origin` on WGS-84, for LAS/LAZ headers.
pub fn topocentric_wkt(origin: &lidarnav_core::Llh) -> String {
    format!(
        concat!(
            "PROJCRS[\"lidarnav local ENU\",",
            "BASEGEOGCRS[\"WGS 84\",DATUM[\"World Geodetic System 1984\",",
            "ELLIPSOID[\"WGS 84\",6378137,298.257223563,LENGTHUNIT[\"metre\",1]]],",
            "PRIMEM[\"Greenwich\",0,ANGLEUNIT[\"degree\",0.0174532925199433]],ID[\"EPSG\",4979]],",
            "CONVERSION[\"Topocentric at {lat:.9} {lon:.9} {h:.4}\",",
            "METHOD[\"Geographic/topocentric conversions\",ID[\"EPSG\",9837]],",
            "PARAMETER[\"Latitude of topocentric origin\",{lat:.9},ANGLEUNIT[\"degree\",0.0174532925199433],ID[\"EPSG\",8834]],",
            "PARAMETER[\"Longitude of topocentric origin\",{lon:.9},ANGLEUNIT[\"degree\",0.0174532925199433],ID[\"EPSG\",8835]],",
            "PARAMETER[\"Ellipsoidal height of topocentric origin\",{h:.4},LENGTHUNIT[\"metre\",1],ID[\"EPSG\",8836]]],",
            "CS[Cartesian,3],",
            "AXIS[\"topocentric East (U)\",east,ORDER[1],LENGTHUNIT[\"metre\",1]],",
            "AXIS[\"topocentric North (V)\",north,ORDER[2],LENGTHUNIT[\"metre\",1]],",
            "AXIS[\"topocentric height (W)\",up,ORDER[3],LENGTHUNIT[\"metre\",1]]]"
        ),
        lat = origin.lat_deg,
        lon = origin.lon_deg,
        h = origin.height_m
    )
}
