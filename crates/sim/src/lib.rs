//! Simulator: worlds, a rover, sensors that emit the real wire bytes.
