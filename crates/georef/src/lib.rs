//! Georeferencing: per-point interpolation of attitude and position, frames, misalignment.
