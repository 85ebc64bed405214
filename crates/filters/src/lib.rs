//! Obstacle-detection filters: crop, voxel grid, statistical outlier removal, ground
//! segmentation, and a configurable chain of them.
//!
//! Pure algorithms: everything takes and returns data (slices of `[f32; 3]` positions,
//! [`lidarnav_core::PointCloud`], index lists) and never opens a file.
//!
//! - [`voxel`]: PCL-compatible voxel grid without PCL's int32 overflow limit;
//! - [`sor`]: PCL-compatible statistical outlier removal, parallel;
//! - [`ransac`]: PCL-compatible plane RANSAC with an inclination limit (same inlier set);
//! - [`ground`]: local ground model (concentric-zone bins, per-bin plane fits) that keeps low
//!   obstacles, and single-plane RANSAC as the baseline;
//! - [`crop`]: range / box crop;
//! - [`chain`]: the serde-configurable chain (`[filters]` in the rover TOML);
//! - [`scene`]: labelled synthetic VLP-16 scenes and the ground-segmentation scores.

pub mod chain;
pub mod crop;
pub mod error;
pub mod ground;
mod knn;
mod linalg;
pub mod ransac;
pub mod scene;
pub mod sor;
pub mod voxel;

pub use chain::{ChainConfig, ChainOutput, ChainStats, FilterChain, Stage};
pub use crop::CropParams;
pub use error::FilterError;
pub use ground::{GroundMethod, GroundParams, GroundSegmenter, LocalGroundParams};
pub use ransac::{fit_plane, PlaneFit, PlaneRansacParams, RansacMode};
pub use sor::{statistical_outlier_removal, OutlierRemoval, SorParams, SorStats};
pub use voxel::{voxel_grid, VoxelGrid, VoxelParams, VoxelStats};
