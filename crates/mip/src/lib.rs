//! MicroStrain MIP wire format (3DM-GX4-45): framing, Fletcher-16, IMU and filter data sets.
