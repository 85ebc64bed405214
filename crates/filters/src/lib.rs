//! Obstacle-detection filters: crop, voxel grid, statistical outlier removal, ground segmentation.
