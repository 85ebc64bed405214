//! Swift Binary Protocol (Piksi) records: positions, baselines, GPS time, fix modes.
