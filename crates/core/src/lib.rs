//! Shared vocabulary of lidarnav.
//!
//! Everything that more than one stage of the data flow needs lives here and nothing else:
//! host time stamps ([`HostTime`]), geometry ([`Pose3`], [`Pose2`], re-exported `glam` vectors),
//! LiDAR and cloud points ([`CloudPoint`], [`ReturnType`]), GNSS fix modes ([`FixMode`]) and the
//! accounting of skipped input ([`SkipStats`]). The crate does no I/O.

pub mod geom;
pub mod point;
pub mod skip;
pub mod time;

pub use geom::{DQuat, DVec3, Pose2, Pose3, Vec3};
pub use point::{CloudPoint, FixMode, PointCloud, ReturnType};
pub use skip::{SkipReason, SkipStats};
pub use time::HostTime;
