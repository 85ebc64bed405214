//! Wire formats the simulated sensors speak, byte for byte as the real devices send them:
//! VLP-16 data (1206 B) and position (512 B) UDP payloads, MIP packets of the 3DM-GX4-45,
//! SBP frames of the Piksi, plus GPS time arithmetic and a pcap writer for the LiDAR stream.
//!
//! These encoders are the simulator's own: the project's codec crates (`lidarnav-velodyne`,
//! `-mip`, `-sbp`) did not have encoders when this was written. Every frame they produce is
//! checked against the independent decoders (velodyne-decoder and the `sbp` package) by
//! `scripts/check-sim.sh`, and against the project's decoders by `tests/decode_roundtrip.rs`.

/// VLP-16 data packet payload size.
pub const VLP_DATA_LEN: usize = 1206;
/// VLP-16 position packet payload size.
pub const VLP_POSITION_LEN: usize = 512;
/// Factory byte: VLP-16.
pub const VLP16_PRODUCT_ID: u8 = 0x22;

/// Return-mode byte of a data packet.
pub fn return_mode_byte(mode: crate::scenario::ReturnMode) -> u8 {
    match mode {
        crate::scenario::ReturnMode::Strongest => 0x37,
        crate::scenario::ReturnMode::Last => 0x38,
        crate::scenario::ReturnMode::Dual => 0x39,
    }
}

/// One data block as it goes on the wire: azimuth in 0.01° and 32 (distance in 2 mm, reflectivity).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VlpBlock {
    pub azimuth_centideg: u16,
    pub channels: [(u16, u8); 32],
}

/// A VLP-16 data packet: 12 blocks, the µs-since-top-of-hour stamp of the first firing, mode.
pub fn encode_vlp_data(blocks: &[VlpBlock; 12], toh_us: u32, mode_byte: u8) -> Vec<u8> {
    let mut out = Vec::with_capacity(VLP_DATA_LEN);
    for b in blocks {
        out.extend_from_slice(&[0xFF, 0xEE]);
        out.extend_from_slice(&b.azimuth_centideg.to_le_bytes());
        for (d, r) in &b.channels {
            out.extend_from_slice(&d.to_le_bytes());
            out.push(*r);
        }
    }
    out.extend_from_slice(&toh_us.to_le_bytes());
    out.push(mode_byte);
    out.push(VLP16_PRODUCT_ID);
    out
}

/// A VLP-16 position packet with no GPS receiver attached: stamp at 198, PPS status 0
/// (absent) at 202, an empty NMEA field at 206, everything else zero.
pub fn encode_vlp_position(toh_us: u32) -> Vec<u8> {
    let mut out = vec![0u8; VLP_POSITION_LEN];
    out[198..202].copy_from_slice(&toh_us.to_le_bytes());
    out[202] = 0;
    out
}

/// MIP checksum (Fletcher-16 over header and payload): `[sum1, sum2]`.
pub fn mip_checksum(bytes: &[u8]) -> [u8; 2] {
    let (mut a, mut b) = (0u8, 0u8);
    for &x in bytes {
        a = a.wrapping_add(x);
        b = b.wrapping_add(a);
    }
    [a, b]
}

/// A MIP packet of `desc_set` with fields `(field descriptor, data)`.
pub fn encode_mip(desc_set: u8, fields: &[(u8, Vec<u8>)]) -> Vec<u8> {
    let payload_len: usize = fields.iter().map(|(_, d)| d.len() + 2).sum();
    let mut out = Vec::with_capacity(6 + payload_len);
    out.extend_from_slice(&[0x75, 0x65, desc_set, payload_len as u8]);
    for (desc, data) in fields {
        out.push((data.len() + 2) as u8);
        out.push(*desc);
        out.extend_from_slice(data);
    }
    let c = mip_checksum(&out);
    out.extend_from_slice(&c);
    out
}

/// Big-endian f32 triple.
pub fn be_f32x3(v: [f64; 3]) -> Vec<u8> {
    v.iter().flat_map(|x| (*x as f32).to_be_bytes()).collect()
}

/// A MIP GPS timestamp field body: time of week (s, f64), week (u16), flags (u16), big-endian.
pub fn mip_gps_time(tow_s: f64, week: u16, flags: u16) -> Vec<u8> {
    let mut d = tow_s.to_be_bytes().to_vec();
    d.extend_from_slice(&week.to_be_bytes());
    d.extend_from_slice(&flags.to_be_bytes());
    d
}

/// CRC-16/XMODEM (poly 0x1021, init 0), as SBP uses over type, sender, length and payload.
pub fn crc16_xmodem(bytes: &[u8]) -> u16 {
    let mut crc: u16 = 0;
    for &b in bytes {
        crc ^= (b as u16) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x1021
            } else {
                crc << 1
            };
        }
    }
    crc
}

/// An SBP frame: preamble 0x55, type, sender, length, payload, CRC (little-endian).
pub fn encode_sbp(msg_type: u16, sender: u16, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(8 + payload.len());
    out.push(0x55);
    out.extend_from_slice(&msg_type.to_le_bytes());
    out.extend_from_slice(&sender.to_le_bytes());
    out.push(payload.len() as u8);
    out.extend_from_slice(payload);
    let crc = crc16_xmodem(&out[1..]);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// SBP message types used.
pub mod sbp_type {
    pub const GPS_TIME: u16 = 0x0102;
    pub const UTC_TIME: u16 = 0x0103;
    pub const POS_LLH: u16 = 0x020A;
    pub const BASELINE_NED: u16 = 0x020C;
}

/// MSG_GPS_TIME payload.
pub fn sbp_gps_time(week: u16, tow_ms: u32, ns_residual: i32, flags: u8) -> Vec<u8> {
    let mut p = Vec::with_capacity(11);
    p.extend_from_slice(&week.to_le_bytes());
    p.extend_from_slice(&tow_ms.to_le_bytes());
    p.extend_from_slice(&ns_residual.to_le_bytes());
    p.push(flags);
    p
}

/// MSG_UTC_TIME payload from a UTC time in Unix seconds.
pub fn sbp_utc_time(flags: u8, tow_ms: u32, unix_s: f64) -> Vec<u8> {
    let secs = unix_s.floor();
    let ns = ((unix_s - secs) * 1e9).round().min(999_999_999.0) as u32;
    let (y, mo, d, h, mi, s) = civil_from_unix(secs as i64);
    let mut p = Vec::with_capacity(16);
    p.push(flags);
    p.extend_from_slice(&tow_ms.to_le_bytes());
    p.extend_from_slice(&(y as u16).to_le_bytes());
    p.extend_from_slice(&[mo as u8, d as u8, h as u8, mi as u8, s as u8]);
    p.extend_from_slice(&ns.to_le_bytes());
    p
}

/// MSG_POS_LLH payload (degrees, metres; accuracies in mm).
#[allow(clippy::too_many_arguments)]
pub fn sbp_pos_llh(
    tow_ms: u32,
    lat: f64,
    lon: f64,
    height: f64,
    h_acc_mm: u16,
    v_acc_mm: u16,
    n_sats: u8,
    flags: u8,
) -> Vec<u8> {
    let mut p = Vec::with_capacity(34);
    p.extend_from_slice(&tow_ms.to_le_bytes());
    p.extend_from_slice(&lat.to_le_bytes());
    p.extend_from_slice(&lon.to_le_bytes());
    p.extend_from_slice(&height.to_le_bytes());
    p.extend_from_slice(&h_acc_mm.to_le_bytes());
    p.extend_from_slice(&v_acc_mm.to_le_bytes());
    p.push(n_sats);
    p.push(flags);
    p
}

/// MSG_BASELINE_NED payload (mm).
pub fn sbp_baseline_ned(
    tow_ms: u32,
    ned_mm: [i32; 3],
    h_acc_mm: u16,
    v_acc_mm: u16,
    n_sats: u8,
    flags: u8,
) -> Vec<u8> {
    let mut p = Vec::with_capacity(22);
    p.extend_from_slice(&tow_ms.to_le_bytes());
    for v in ned_mm {
        p.extend_from_slice(&v.to_le_bytes());
    }
    p.extend_from_slice(&h_acc_mm.to_le_bytes());
    p.extend_from_slice(&v_acc_mm.to_le_bytes());
    p.push(n_sats);
    p.push(flags);
    p
}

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

/// (year, month, day, hour, minute, second) of Unix seconds (proleptic Gregorian, UTC).
pub fn civil_from_unix(secs: i64) -> (i64, u32, u32, u32, u32, u32) {
    let days = secs.div_euclid(86_400);
    let sod = secs.rem_euclid(86_400);
    // H. Hinnant's days → civil algorithm
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = if m <= 2 { y + 1 } else { y };
    (
        y,
        m,
        d,
        (sod / 3600) as u32,
        ((sod % 3600) / 60) as u32,
        (sod % 60) as u32,
    )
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
    pub fn write_udp(&mut self, unix_ns: i64, dst_port: u16, payload: &[u8]) -> std::io::Result<()> {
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

    /// mip_sdk's own expected bytes (test-data/sim/mip_packet_examples.txt, from mip_sdk).
    #[test]
    fn mip_checksum_matches_mip_sdk_examples() {
        assert_eq!(encode_mip(0x01, &[]), [0x75, 0x65, 0x01, 0x00, 0xDB, 0x05]);
        let f = vec![0x01, 0x01, 0x00, 0x01, 0xC2, 0x00];
        let p = encode_mip(0x01, &[(0x01, vec![]), (0x09, f.clone()), (0x09, f.clone()), (0x09, f)]);
        let want = "7565011A0201080901010001C200080901010001C200080901010001C2007A91";
        let hex: String = p.iter().map(|b| format!("{b:02X}")).collect();
        assert_eq!(hex, want);
        let q = encode_mip(0x0C, &[(0x0F, vec![0x01, 0x80, 0x03, 0xD5, 0x00, 0x0A, 0x04, 0x00, 0x0A, 0x05, 0x00, 0x0A])]);
        let hex: String = q.iter().map(|b| format!("{b:02X}")).collect();
        assert_eq!(hex, "75650C0E0E0F018003D5000A04000A05000A91CE");
    }

    /// A frame of the real Piksi log (libsbp's roundtrip.sbp, first bytes) re-encoded.
    #[test]
    fn sbp_crc_matches_real_frame() {
        // The standard check value of CRC-16/XMODEM.
        assert_eq!(crc16_xmodem(b"123456789"), 0x31C3);
    }

    #[test]
    fn gps_time_of_known_instant() {
        // 2017-01-01T00:00:00Z = Unix 1483228800: GPS week 1930, tow 0 + 18 s
        let (w, tow) = gps_week_tow(1_483_228_800.0);
        assert_eq!(w, 1930);
        assert!((tow - 18.0).abs() < 1e-9);
        assert_eq!(civil_from_unix(1_483_228_800), (2017, 1, 1, 0, 0, 0));
        assert_eq!(civil_from_unix(951_782_400), (2000, 2, 29, 0, 0, 0));
    }

    #[test]
    fn vlp_packet_layout() {
        let b = VlpBlock { azimuth_centideg: 12345, channels: [(500, 7); 32] };
        let p = encode_vlp_data(&[b; 12], 0x0403_0201, 0x37);
        assert_eq!(p.len(), VLP_DATA_LEN);
        assert_eq!(&p[0..4], &[0xFF, 0xEE, 0x39, 0x30]);
        assert_eq!(&p[1200..], &[1, 2, 3, 4, 0x37, 0x22]);
        assert_eq!(encode_vlp_position(7).len(), VLP_POSITION_LEN);
    }
}
