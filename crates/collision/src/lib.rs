//! Collision checking of the vehicle box against the occupancy map.
//!
//! - [`OccupancyGrid`]: the acceleration structure, a dense bitmap of occupied and known voxels
//!   at the map's leaf resolution, built from any iterator of leaf boxes ([`Leaf`]: centre,
//!   size, occupied) — an OctoMap tree's leaves, a voxel list, a generated scene — and updated
//!   voxel by voxel.
//! - [`CollisionChecker`]: one [`Vehicle`] box in one grid. [`CollisionChecker::collides`] is
//!   exact (closed box vs closed voxels, touching counts, as FCL decides);
//!   [`CollisionChecker::motion_collides`] is exact for straight motion with yaw along the
//!   shorter arc (conservative swept bounds refined down to exact tests, never missing a
//!   collision); [`CollisionChecker::arc_collides`] the same for a car's circular arcs (forward
//!   or reverse, [`Arc`]); [`CollisionChecker::clearance`] is the exact 3-D distance to the nearest
//!   blocked voxel.
//! - [`octomap`]: the grid of a `lidarnav-octree` tree (occupied leaves at the tree's threshold,
//!   optionally the known-free ones).
//! - [`scenes`]: generated test maps (clutter, maze) and the text voxel-list format.
//!
//! The crate does no I/O.
pub mod checker;
pub mod grid;
pub mod octomap;
pub mod scenes;

pub use checker::{
    arc_pose, Arc, CollisionChecker, Segment, Vehicle, VehicleError, SWEEP_TOLERANCE,
};
pub use grid::{GridError, Leaf, OccupancyGrid, UnknownSpace, VoxelIndex};
