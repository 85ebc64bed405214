//! Path planning: bypass planner, RRT*, car-like curves.
