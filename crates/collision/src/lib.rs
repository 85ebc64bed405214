//! Collision checking of the vehicle box against the occupancy map.
