//! Probabilistic occupancy octree, OctoMap-compatible (.bt/.ot/.graph).
