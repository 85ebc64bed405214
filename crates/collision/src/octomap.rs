//! Building the grid from a `lidarnav-octree` tree (OctoMap semantics).
use crate::grid::{GridError, OccupancyGrid, VoxelIndex};
use lidarnav_octree::{OcTree, OcTreeKey, TREE_MAX_VAL};

/// The voxel index of an OctoMap key at full depth (`key − 32768`).
pub fn voxel_index(key: OcTreeKey) -> VoxelIndex {
    key.0.map(|k| i32::from(k) - TREE_MAX_VAL)
}

/// The grid of a tree: occupied leaves (log-odds ≥ the tree's occupancy threshold, pruned
/// blocks expanded) and, with `include_free`, the known-free leaves (needed for
/// [`crate::UnknownSpace::Occupied`]); `margin` voxels of unknown space around them.
pub fn grid_from_octree(
    tree: &OcTree,
    include_free: bool,
    margin: i32,
) -> Result<OccupancyGrid, GridError> {
    let boxes = tree.leaves().filter_map(|l| {
        let occupied = tree.is_occupied_log_odds(l.log_odds);
        (occupied || include_free).then(|| (voxel_index(l.min_key), l.span() as i32, occupied))
    });
    OccupancyGrid::from_boxes(tree.resolution(), boxes, margin)
}
