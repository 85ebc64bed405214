//! lidarnav recordings: MCAP files of raw wire bytes, read and written.
