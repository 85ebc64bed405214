//! Shared vocabulary of lidarnav.
//!
//! Everything that more than one stage of the data flow needs lives here and nothing else:
//! host time stamps ([`HostTime`]), geometry ([`Pose3`], [`Pose2`], re-exported `glam` vectors),
//! LiDAR and cloud points ([`CloudPoint`], [`ReturnType`]), GNSS fix modes ([`FixMode`]) and the
//! accounting of skipped input ([`SkipStats`]), and the error convention ([`error`]). The crate does no I/O.

pub mod error;
pub mod geodesy;
pub mod geom;
pub mod point;
pub mod rover;
pub mod skip;
pub mod time;

pub use error::error_chain;
pub use geodesy::{EnuFrame, Llh};
pub use geom::{DQuat, DVec3, Pose2, Pose3, Vec3};
pub use point::{CloudPoint, FixMode, PointCloud, ReturnType};
pub use rover::{Extrinsic, Mounts, VehicleParams};
pub use skip::{SkipReason, SkipStats};
pub use time::HostTime;
