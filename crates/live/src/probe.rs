//! What a sensor sends: each probe takes a source's raw messages and says whether they are
//! valid data of the configured kind, and if not, what they are. Pure (no I/O, no clock), so
//! the start-up check and the liveness monitor test on synthetic bytes.
use lidarnav_core::FixMode;
use lidarnav_mip::{MipParser, MipRecord};
use lidarnav_sbp::{SbpParser, SbpRecord};
use lidarnav_velodyne::{validate_packet, PacketError, ReturnMode};
use std::fmt;

/// What a sensor has sent so far, when it is not (yet) valid data.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(tag = "seen", rename_all = "snake_case")]
pub enum Seen {
    /// Not a byte.
    Nothing,
    /// Bytes, but nothing of the expected wire format.
    Garbage {
        bytes: u64,
        /// The decoder's last complaint.
        detail: String,
    },
    /// VLP-16 data packets with another model byte.
    WrongModel { found: u8, expected: u8 },
    /// VLP-16 data packets in another return mode.
    WrongReturnMode {
        found: ReturnMode,
        expected: ReturnMode,
    },
    /// MIP packets, but no attitude from a running filter.
    FilterNotRunning {
        /// The last filter state reported (`None`: no filter status field at all).
        state: Option<u16>,
        /// Attitude packets seen.
        attitude_packets: u64,
    },
    /// MIP packets, none of them an attitude (filter) packet.
    NoAttitude { packets: u64 },
    /// SBP frames, but no position solution.
    NoPosition { frames: u64 },
}

/// The 3DM-GX4-45's filter states.
pub fn filter_state_name(state: u16) -> &'static str {
    match state {
        0 => "startup",
        1 => "initialisation",
        2 => "running, solution valid",
        3 => "running, solution error",
        _ => "unknown state",
    }
}

impl fmt::Display for Seen {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Seen::Nothing => write!(f, "nothing received"),
            Seen::Garbage { bytes, detail } => {
                write!(f, "{bytes} bytes of garbage, no valid packet ({detail})")
            }
            Seen::WrongModel { found, expected } => write!(
                f,
                "wrong model: packets carry model byte 0x{found:02X}, configured 0x{expected:02X}"
            ),
            Seen::WrongReturnMode { found, expected } => write!(
                f,
                "wrong return mode: packets are {found:?}, configured {expected:?}"
            ),
            Seen::FilterNotRunning {
                state: Some(s),
                attitude_packets,
            } => write!(
                f,
                "filter not running: state {s} ({}) in {attitude_packets} attitude packets",
                filter_state_name(*s)
            ),
            Seen::FilterNotRunning {
                state: None,
                attitude_packets,
            } => write!(
                f,
                "filter not running: {attitude_packets} attitude packets without a valid \
                 attitude or filter status"
            ),
            Seen::NoAttitude { packets } => write!(
                f,
                "{packets} MIP packets but no attitude (estimation filter) packet"
            ),
            Seen::NoPosition { frames } => {
                write!(f, "{frames} SBP frames but no position solution")
            }
        }
    }
}

/// The VLP-16 model and return mode the configuration expects.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LidarExpect {
    pub model: u8,
    pub return_mode: ReturnMode,
}

/// Watches VLP-16 data packets.
#[derive(Clone, Debug)]
pub struct LidarProbe {
    expect: LidarExpect,
    bytes: u64,
    valid: u64,
    wrong_model: Option<u8>,
    wrong_mode: Option<ReturnMode>,
    last_error: Option<String>,
}

impl LidarProbe {
    pub fn new(expect: LidarExpect) -> Self {
        LidarProbe {
            expect,
            bytes: 0,
            valid: 0,
            wrong_model: None,
            wrong_mode: None,
            last_error: None,
        }
    }

    /// One data-port datagram; returns whether it is a valid packet of the configured kind.
    pub fn push(&mut self, payload: &[u8]) -> bool {
        self.bytes += payload.len() as u64;
        match validate_packet(payload, self.expect.model, false) {
            Ok((mode, _, _)) if mode == self.expect.return_mode => {
                self.valid += 1;
                true
            }
            Ok((mode, _, _)) => {
                self.wrong_mode = Some(mode);
                false
            }
            Err(PacketError::ModelMismatch { found, .. }) => {
                self.wrong_model = Some(found);
                false
            }
            Err(e) => {
                self.last_error = Some(e.to_string());
                false
            }
        }
    }

    /// Valid packets so far.
    pub fn valid(&self) -> u64 {
        self.valid
    }

    /// What was seen instead of valid packets.
    pub fn seen(&self) -> Seen {
        if let Some(found) = self.wrong_model {
            Seen::WrongModel {
                found,
                expected: self.expect.model,
            }
        } else if let Some(found) = self.wrong_mode {
            Seen::WrongReturnMode {
                found,
                expected: self.expect.return_mode,
            }
        } else if self.bytes > 0 {
            Seen::Garbage {
                bytes: self.bytes,
                detail: self.last_error.clone().unwrap_or_default(),
            }
        } else {
            Seen::Nothing
        }
    }
}

/// Watches the MIP line: valid data is an attitude packet of a running filter (state 2)
/// whose Euler angles are flagged valid.
#[derive(Debug, Default)]
pub struct ImuProbe {
    parser: MipParser,
    bytes: u64,
    packets: u64,
    attitude: u64,
    valid: u64,
    last_state: Option<u16>,
}

impl ImuProbe {
    pub fn new() -> Self {
        Self::default()
    }

    /// One serial read; returns the number of valid attitude packets it completed.
    pub fn push(&mut self, bytes: &[u8]) -> u64 {
        self.bytes += bytes.len() as u64;
        self.parser.push(bytes);
        let mut n = 0;
        while let Some(p) = self.parser.next_packet() {
            self.packets += 1;
            if let MipRecord::Attitude(a) = &p.record {
                self.attitude += 1;
                if let Some(s) = a.status {
                    self.last_state = Some(s.filter_state);
                }
                let running = a.status.is_some_and(|s| s.filter_state == 2);
                if running && a.valid_rpy().is_some() {
                    n += 1;
                }
            }
        }
        self.valid += n;
        n
    }

    pub fn valid(&self) -> u64 {
        self.valid
    }

    /// The last filter state reported.
    pub fn filter_state(&self) -> Option<u16> {
        self.last_state
    }

    pub fn seen(&self) -> Seen {
        if self.attitude > 0 {
            Seen::FilterNotRunning {
                state: self.last_state,
                attitude_packets: self.attitude,
            }
        } else if self.packets > 0 {
            Seen::NoAttitude {
                packets: self.packets,
            }
        } else if self.bytes > 0 {
            Seen::Garbage {
                bytes: self.bytes,
                detail: format!(
                    "no MIP packet with a good checksum; {} checksum failures",
                    self.parser.skips().count("bad_checksum")
                ),
            }
        } else {
            Seen::Nothing
        }
    }
}

/// Watches the SBP line: valid data is a position solution (PosLLH or baseline NED with a
/// fix mode other than invalid).
#[derive(Debug, Default)]
pub struct RtkProbe {
    parser: SbpParser,
    bytes: u64,
    frames: u64,
    valid: u64,
    fix: Option<FixMode>,
}

impl RtkProbe {
    pub fn new() -> Self {
        Self::default()
    }

    /// One serial read; returns the fix mode of every position solution it completed.
    pub fn push(&mut self, bytes: &[u8]) -> Vec<FixMode> {
        self.bytes += bytes.len() as u64;
        self.parser.push(bytes);
        let mut out = Vec::new();
        while let Some(m) = self.parser.next_message() {
            self.frames += 1;
            let fix = match &m.record {
                SbpRecord::PosLlh(p) => Some(p.fix),
                SbpRecord::BaselineNed(b) => Some(b.fix),
                _ => None,
            };
            if let Some(f) = fix.filter(|f| *f != FixMode::Invalid) {
                out.push(f);
            }
        }
        self.valid += out.len() as u64;
        if let Some(f) = out.iter().copied().max_by_key(|f| fix_rank(*f)) {
            self.fix = Some(f);
        }
        out
    }

    pub fn valid(&self) -> u64 {
        self.valid
    }

    /// The best fix mode of the last read that had a solution.
    pub fn fix(&self) -> Option<FixMode> {
        self.fix
    }

    pub fn seen(&self) -> Seen {
        if self.frames > 0 {
            Seen::NoPosition {
                frames: self.frames,
            }
        } else if self.bytes > 0 {
            Seen::Garbage {
                bytes: self.bytes,
                detail: format!(
                    "no SBP frame with a good CRC; {} CRC failures",
                    self.parser.skips().count("bad_crc")
                ),
            }
        } else {
            Seen::Nothing
        }
    }
}

/// Orders fix modes by quality (a read with a PosLLH and a baseline of one epoch reports the
/// better one).
pub fn fix_rank(f: FixMode) -> u8 {
    match f {
        FixMode::Invalid => 0,
        FixMode::DeadReckoning => 1,
        FixMode::Spp => 2,
        FixMode::Sbas => 3,
        FixMode::Dgnss => 4,
        FixMode::FloatRtk => 5,
        FixMode::FixedRtk => 6,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use lidarnav_mip::{AttitudeSample, Euler, FilterStatus, ImuSample};
    use lidarnav_sbp::{Generation, PosLlh};
    use lidarnav_velodyne::{encode_data_packet, EncodeBlock, MODEL_PUCK_HIRES, MODEL_VLP16};

    pub fn vlp_packet(mode: ReturnMode, model: u8, toh_us: u32) -> Vec<u8> {
        let blocks: [EncodeBlock; 12] = std::array::from_fn(|i| {
            // dual mode: block pairs share an azimuth
            let k = if mode == ReturnMode::Dual { i / 2 } else { i };
            EncodeBlock::uniform(k as f64 * 0.4, 10.0, 50)
        });
        encode_data_packet(&blocks, toh_us, mode, model)
            .unwrap()
            .to_vec()
    }

    pub fn mip_attitude(state: u16, valid: bool) -> Vec<u8> {
        AttitudeSample {
            status: Some(FilterStatus {
                filter_state: state,
                dynamics_mode: 1,
                status_flags: 0,
            }),
            euler: Some(Euler {
                roll: 0.01,
                pitch: -0.02,
                yaw: 1.0,
                valid: u16::from(valid),
            }),
            ..Default::default()
        }
        .encode()
        .unwrap()
    }

    pub fn mip_imu_only() -> Vec<u8> {
        ImuSample {
            accel_g: Some([0.0, 0.0, -1.0]),
            ..Default::default()
        }
        .encode()
        .unwrap()
    }

    pub fn sbp_pos(flags: u8) -> Vec<u8> {
        let fix = lidarnav_sbp::pos_llh_fix(Generation::Current, flags);
        PosLlh {
            generation: Generation::Current,
            sender: 0x42,
            tow_ms: 1000,
            lat_deg: 50.0,
            lon_deg: 14.0,
            height_m: 300.0,
            h_acc_m: 0.02,
            v_acc_m: 0.03,
            n_sats: 12,
            flags,
            fix,
        }
        .encode()
        .unwrap()
    }

    pub fn sbp_gps_time() -> Vec<u8> {
        lidarnav_sbp::GpsTime {
            generation: Generation::Current,
            sender: 0x42,
            week: 2300,
            tow_ms: 1000,
            ns_residual: 0,
            flags: 1,
        }
        .encode()
        .unwrap()
    }

    #[test]
    fn lidar_probe_tells_model_mode_and_garbage_apart() {
        let e = LidarExpect {
            model: MODEL_VLP16,
            return_mode: ReturnMode::Strongest,
        };
        let mut p = LidarProbe::new(e);
        assert_eq!(p.seen(), Seen::Nothing);
        assert!(!p.push(&[0u8; 100]));
        assert!(matches!(p.seen(), Seen::Garbage { bytes: 100, .. }));
        assert!(!p.push(&vlp_packet(ReturnMode::Dual, MODEL_VLP16, 5)));
        assert_eq!(
            p.seen(),
            Seen::WrongReturnMode {
                found: ReturnMode::Dual,
                expected: ReturnMode::Strongest
            }
        );
        assert!(!p.push(&vlp_packet(ReturnMode::Strongest, MODEL_PUCK_HIRES, 5)));
        assert_eq!(
            p.seen(),
            Seen::WrongModel {
                found: MODEL_PUCK_HIRES,
                expected: MODEL_VLP16
            }
        );
        assert!(p.push(&vlp_packet(ReturnMode::Strongest, MODEL_VLP16, 5)));
        assert_eq!(p.valid(), 1);
    }

    #[test]
    fn imu_probe_needs_a_running_filter_and_valid_angles() {
        let mut p = ImuProbe::new();
        assert_eq!(p.push(&mip_imu_only()), 0);
        assert_eq!(p.seen(), Seen::NoAttitude { packets: 1 });
        assert_eq!(p.push(&mip_attitude(1, false)), 0);
        assert_eq!(
            p.seen(),
            Seen::FilterNotRunning {
                state: Some(1),
                attitude_packets: 1
            }
        );
        assert_eq!(p.push(&mip_attitude(2, false)), 0);
        // split across two reads
        let a = mip_attitude(2, true);
        assert_eq!(p.push(&a[..7]), 0);
        assert_eq!(p.push(&a[7..]), 1);
        let mut g = ImuProbe::new();
        g.push(&[0x75, 0x65, 1, 2, 3, 4, 5, 6, 7, 8]);
        assert!(matches!(g.seen(), Seen::Garbage { bytes: 10, .. }));
    }

    #[test]
    fn rtk_probe_reports_the_fix_mode() {
        let mut p = RtkProbe::new();
        assert!(p.push(&sbp_gps_time()).is_empty());
        assert_eq!(p.seen(), Seen::NoPosition { frames: 1 });
        // flags 0: invalid solution is no position
        assert!(p.push(&sbp_pos(0)).is_empty());
        assert_eq!(p.push(&sbp_pos(3)), vec![FixMode::FloatRtk]);
        assert_eq!(p.fix(), Some(FixMode::FloatRtk));
        assert_eq!(p.push(&sbp_pos(4)), vec![FixMode::FixedRtk]);
        assert_eq!(p.fix(), Some(FixMode::FixedRtk));
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        /// Arbitrary bytes, split anyhow: no panic, every byte counted, and nothing but a
        /// real packet counts as valid.
        #[test]
        fn probes_take_any_bytes(
            data in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..3000),
            cut in 0usize..3000,
        ) {
            let cut = cut.min(data.len());
            let mut l = LidarProbe::new(LidarExpect { model: MODEL_VLP16, return_mode: ReturnMode::Strongest });
            let mut i = ImuProbe::new();
            let mut r = RtkProbe::new();
            for part in [&data[..cut], &data[cut..]] {
                l.push(part);
                i.push(part);
                r.push(part);
            }
            proptest::prop_assert_eq!(l.valid(), 0);
            if data.is_empty() {
                proptest::prop_assert_eq!(l.seen(), Seen::Nothing);
                proptest::prop_assert_eq!(i.seen(), Seen::Nothing);
                proptest::prop_assert_eq!(r.seen(), Seen::Nothing);
            }
            // a real attitude packet after the garbage is still found
            let before = i.valid();
            i.push(&mip_attitude(2, true));
            proptest::prop_assert_eq!(i.valid(), before + 1);
        }
    }
}
