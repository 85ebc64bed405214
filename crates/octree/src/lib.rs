//! Probabilistic occupancy octree, bit-compatible with OctoMap 1.9.7 (`.bt`, `.ot`,
//! ScanGraph `.graph`), and much faster at inserting scans.
//!
//! ```
//! use lidarnav_octree::{OcTree, OccupancyParams};
//! let mut tree = OcTree::with_params(0.2, OccupancyParams::default()).unwrap();
//! tree.insert_point_cloud(&[[2.0, 0.0, 0.0]], [0.0, 0.0, 0.0], 60.0, false, false);
//! assert_eq!(tree.is_occupied_at([2.0, 0.0, 0.0]), Some(true));
//! assert_eq!(tree.is_occupied_at([1.0, 0.0, 0.0]), Some(false));
//! assert_eq!(tree.is_occupied_at([0.0, 3.0, 0.0]), None);
//! ```
//!
//! The crate does no file or socket I/O: readers take [`std::io::Read`], writers
//! [`std::io::Write`].

mod dedup;
pub mod error;
pub mod graph;
pub mod insert;
pub mod io;
pub mod key;
pub mod math;
mod par;
pub mod ray;
pub mod tree;
pub mod vlp16;

pub use error::{OctreeError, Result};
pub use graph::{ScanEdge, ScanGraph, ScanNode};
pub use insert::{InsertOptions, ScanKeys, ScanUpdateStats};
pub use key::{KeyMap, OcTreeKey, TREE_DEPTH, TREE_MAX_VAL};
pub use math::{Pose6D, Quat};
pub use ray::{compute_ray_keys, ray_keys, CastResult};
pub use tree::{logodds, probability, Leaf, Leaves, NodeInfo, OcTree, OccupancyParams, TreeStats};
