//! Point cloud files: LAS/LAZ, PCD, PLY.
