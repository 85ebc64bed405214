//! Time arithmetic of the wire formats and a pcap writer for the LiDAR stream.
//!
//! The bytes themselves come from the project's encoders (`lidarnav-velodyne`, `-mip`,
//! `-sbp`); this module adds what they do not have: UTC → GPS week / time of week, and writing
//! UDP payloads as a pcap that any Velodyne tool (velodyne-decoder, VeloView) reads.

/// GPS − UTC, s (leap seconds since 1980; 18 since 2017).
pub const GPS_UTC_LEAP_S: f64 = 18.0;
/// Unix time of the GPS epoch 1980-01-06T00:00:00Z.
pub const GPS_EPOCH_UNIX_S: f64 = 315_964_800.0;

/// GPS week and time of week (s) of a UTC instant in Unix seconds.
pub fn gps_week_tow(unix_utc_s: f64) -> (u16, f64) {
    let g = unix_utc_s - GPS_EPOCH_UNIX_S + GPS_UTC_LEAP_S;
    let week = (g / 604_800.0).floor();
    (week as u16, g - week * 604_800.0)
}

/// Writes UDP payloads as a classic pcap (Ethernet / IPv4 / UDP, microsecond stamps) as a
/// VLP-16 at 192.168.1.201 sends them to 255.255.255.255: data to port 2368, position to 8308.
pub struct PcapWriter<W: std::io::Write> {
    w: W,
    ip_id: u16,
}

impl<W: std::io::Write> PcapWriter<W> {
    pub fn new(mut w: W) -> std::io::Result<Self> {
        let mut h = Vec::with_capacity(24);
        h.extend_from_slice(&0xa1b2_c3d4u32.to_le_bytes());
        h.extend_from_slice(&2u16.to_le_bytes());
        h.extend_from_slice(&4u16.to_le_bytes());
        h.extend_from_slice(&0i32.to_le_bytes());
        h.extend_from_slice(&0u32.to_le_bytes());
        h.extend_from_slice(&65_535u32.to_le_bytes());
        h.extend_from_slice(&1u32.to_le_bytes()); // LINKTYPE_ETHERNET
        w.write_all(&h)?;
        Ok(PcapWriter { w, ip_id: 0 })
    }

    /// One packet received at `unix_ns` on the host.
    pub fn write_udp(
        &mut self,
        unix_ns: i64,
        dst_port: u16,
        payload: &[u8],
    ) -> std::io::Result<()> {
        let udp_len = 8 + payload.len();
        let ip_len = 20 + udp_len;
        let mut f = Vec::with_capacity(14 + ip_len);
        f.extend_from_slice(&[0xff; 6]);
        f.extend_from_slice(&[0x60, 0x76, 0x88, 0x00, 0x00, 0x01]);
        f.extend_from_slice(&[0x08, 0x00]);
        let mut ip = [0u8; 20];
        ip[0] = 0x45;
        ip[2..4].copy_from_slice(&(ip_len as u16).to_be_bytes());
        ip[4..6].copy_from_slice(&self.ip_id.to_be_bytes());
        self.ip_id = self.ip_id.wrapping_add(1);
        ip[6] = 0x40;
        ip[8] = 64;
        ip[9] = 17;
        ip[12..16].copy_from_slice(&[192, 168, 1, 201]);
        ip[16..20].copy_from_slice(&[255, 255, 255, 255]);
        let mut sum: u32 = 0;
        for c in ip.chunks(2) {
            sum += u16::from_be_bytes([c[0], c[1]]) as u32;
        }
        while sum > 0xffff {
            sum = (sum & 0xffff) + (sum >> 16);
        }
        ip[10..12].copy_from_slice(&(!(sum as u16)).to_be_bytes());
        f.extend_from_slice(&ip);
        f.extend_from_slice(&dst_port.to_be_bytes()); // source port = destination, as the VLP-16
        f.extend_from_slice(&dst_port.to_be_bytes());
        f.extend_from_slice(&(udp_len as u16).to_be_bytes());
        f.extend_from_slice(&[0, 0]); // no UDP checksum
        f.extend_from_slice(payload);
        let secs = unix_ns.div_euclid(1_000_000_000);
        let us = unix_ns.rem_euclid(1_000_000_000) / 1000;
        let mut rec = Vec::with_capacity(16);
        rec.extend_from_slice(&(secs as u32).to_le_bytes());
        rec.extend_from_slice(&(us as u32).to_le_bytes());
        rec.extend_from_slice(&(f.len() as u32).to_le_bytes());
        rec.extend_from_slice(&(f.len() as u32).to_le_bytes());
        self.w.write_all(&rec)?;
        self.w.write_all(&f)
    }

    pub fn into_inner(self) -> W {
        self.w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gps_time_of_known_instant() {
        // 2017-01-01T00:00:00Z = Unix 1483228800: GPS week 1930, Sunday, 18 leap seconds
        let (w, tow) = gps_week_tow(1_483_228_800.0);
        assert_eq!(w, 1930);
        assert!((tow - 18.0).abs() < 1e-9);
    }

    #[test]
    fn pcap_reads_back_with_the_project_reader() {
        let mut w = PcapWriter::new(Vec::new()).unwrap();
        let payload: Vec<u8> = (0..1206u32).map(|i| (i % 251) as u8).collect();
        w.write_udp(1_700_000_000_123_456_000, 2368, &payload)
            .unwrap();
        w.write_udp(1_700_000_000_223_456_000, 8308, &payload[..512])
            .unwrap();
        let bytes = w.into_inner();
        let mut r = lidarnav_velodyne::PcapReader::new(&bytes[..]).unwrap();
        let d = r.next_datagram().unwrap().unwrap();
        assert_eq!(d.payload, payload);
        assert!(d.is_data_packet());
        let d2 = r.next_datagram().unwrap().unwrap();
        assert!(d2.is_position_packet());
        assert!(r.next_datagram().is_none());
    }
}
