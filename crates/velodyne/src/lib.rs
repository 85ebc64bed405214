//! Velodyne VLP-16 wire format: data and position packets, calibration, pcap/pcapng, UDP.
