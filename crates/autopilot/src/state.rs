//! The autopilot's state as its messages report it. Pure: `apply` takes a decoded frame and
//! the receive time, so it tests without a link.
use crate::frame::Frame;
use crate::mode::RoverMode;
use mavlink::dialects::ardupilotmega::{
    EkfStatusFlags, MavAutopilot, MavMessage, MavModeFlag, MavSeverity, MavType,
};
use serde::Serialize;
use std::collections::VecDeque;
use std::time::Instant;

/// What the last HEARTBEAT of the autopilot said.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Heartbeat {
    pub mode: RoverMode,
    pub armed: bool,
    /// MAV_TYPE (10 = ground rover, 11 = surface boat).
    pub mav_type: u32,
    /// MAV_AUTOPILOT (3 = ArduPilot).
    pub autopilot: u32,
}

impl Heartbeat {
    /// An ArduPilot Rover (or boat) is on the other end.
    pub fn is_ardupilot_rover(&self) -> bool {
        self.autopilot == MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA as u32
            && (self.mav_type == MavType::MAV_TYPE_GROUND_ROVER as u32
                || self.mav_type == MavType::MAV_TYPE_SURFACE_BOAT as u32)
    }
}

/// Release type of a firmware version (the low byte of `flight_sw_version`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum FirmwareType {
    Dev,
    Alpha,
    Beta,
    Rc,
    Official,
    Other(u8),
}

/// The firmware version of AUTOPILOT_VERSION (`major<<24 | minor<<16 | patch<<8 | type`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct FirmwareVersion {
    pub major: u8,
    pub minor: u8,
    pub patch: u8,
    pub kind: FirmwareType,
}

impl FirmwareVersion {
    pub fn from_flight_sw_version(v: u32) -> FirmwareVersion {
        let [kind, patch, minor, major] = v.to_le_bytes();
        let kind = match kind {
            0 => FirmwareType::Dev,
            64 => FirmwareType::Alpha,
            128 => FirmwareType::Beta,
            192 => FirmwareType::Rc,
            255 => FirmwareType::Official,
            k => FirmwareType::Other(k),
        };
        FirmwareVersion {
            major,
            minor,
            patch,
            kind,
        }
    }

    pub fn to_flight_sw_version(self) -> u32 {
        let kind = match self.kind {
            FirmwareType::Dev => 0,
            FirmwareType::Alpha => 64,
            FirmwareType::Beta => 128,
            FirmwareType::Rc => 192,
            FirmwareType::Official => 255,
            FirmwareType::Other(k) => k,
        };
        u32::from_le_bytes([kind, self.patch, self.minor, self.major])
    }
}

impl std::fmt::Display for FirmwareVersion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}.{}", self.major, self.minor, self.patch)?;
        match self.kind {
            FirmwareType::Official => Ok(()),
            k => write!(f, " ({k:?})"),
        }
    }
}

/// GLOBAL_POSITION_INT in SI units.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct GlobalPosition {
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Altitude above mean sea level, m.
    pub alt_m: f64,
    /// Altitude above home, m.
    pub relative_alt_m: f64,
    /// Ground velocity north, east, down, m/s.
    pub vel_ned_mps: [f64; 3],
    /// Heading, degrees clockwise from north; `None` when the autopilot does not know it.
    pub heading_deg: Option<f64>,
}

/// LOCAL_POSITION_NED: metres and m/s from the EKF origin.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LocalPosition {
    pub ned_m: [f64; 3],
    pub vel_ned_mps: [f64; 3],
}

/// ATTITUDE: radians and rad/s (yaw clockwise from north).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Attitude {
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
    pub rates: [f64; 3],
}

/// EKF_STATUS_REPORT.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct EkfStatus {
    pub flags: u16,
    pub velocity_variance: f32,
    pub pos_horiz_variance: f32,
}

impl EkfStatus {
    /// The EKF has an absolute horizontal position and velocity (what GUIDED needs).
    pub fn position_ok(&self) -> bool {
        let need =
            EkfStatusFlags::EKF_VELOCITY_HORIZ.bits() | EkfStatusFlags::EKF_POS_HORIZ_ABS.bits();
        let bad = EkfStatusFlags::EKF_UNINITIALIZED.bits();
        self.flags & need == need && self.flags & bad == 0
    }
}

/// MISSION_CURRENT.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct MissionCurrent {
    pub seq: u16,
    /// Items on the vehicle (MAVLink 2 extension; 0 from senders that do not fill it).
    pub total: u16,
    /// Opaque id of the mission plan (0 when the autopilot does not give one).
    pub mission_id: u32,
}

/// Severity of a STATUSTEXT (MAV_SEVERITY).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
pub enum Severity {
    Emergency,
    Alert,
    Critical,
    Error,
    Warning,
    Notice,
    Info,
    Debug,
}

impl Severity {
    pub fn to_mav(self) -> MavSeverity {
        match self {
            Severity::Emergency => MavSeverity::MAV_SEVERITY_EMERGENCY,
            Severity::Alert => MavSeverity::MAV_SEVERITY_ALERT,
            Severity::Critical => MavSeverity::MAV_SEVERITY_CRITICAL,
            Severity::Error => MavSeverity::MAV_SEVERITY_ERROR,
            Severity::Warning => MavSeverity::MAV_SEVERITY_WARNING,
            Severity::Notice => MavSeverity::MAV_SEVERITY_NOTICE,
            Severity::Info => MavSeverity::MAV_SEVERITY_INFO,
            Severity::Debug => MavSeverity::MAV_SEVERITY_DEBUG,
        }
    }

    pub fn from_mav(s: MavSeverity) -> Severity {
        match s {
            MavSeverity::MAV_SEVERITY_EMERGENCY => Severity::Emergency,
            MavSeverity::MAV_SEVERITY_ALERT => Severity::Alert,
            MavSeverity::MAV_SEVERITY_CRITICAL => Severity::Critical,
            MavSeverity::MAV_SEVERITY_ERROR => Severity::Error,
            MavSeverity::MAV_SEVERITY_WARNING => Severity::Warning,
            MavSeverity::MAV_SEVERITY_NOTICE => Severity::Notice,
            MavSeverity::MAV_SEVERITY_INFO => Severity::Info,
            MavSeverity::MAV_SEVERITY_DEBUG => Severity::Debug,
        }
    }
}

/// Something that changed, for the caller to log or act on.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum StateEvent {
    /// The first heartbeat of the autopilot.
    Connected(Heartbeat),
    ModeChanged {
        from: RoverMode,
        to: RoverMode,
    },
    ArmedChanged(bool),
    Firmware(FirmwareVersion),
    StatusText(Severity, String),
    /// MISSION_CURRENT shows another mission (count or id changed): read it again.
    MissionChanged(MissionCurrent),
    ItemReached(u16),
}

/// How many STATUSTEXTs are kept.
pub const STATUSTEXT_KEEP: usize = 32;

/// Everything known about the autopilot.
#[derive(Clone, Debug, Default)]
pub struct AutopilotState {
    pub heartbeat: Option<Heartbeat>,
    pub last_heartbeat: Option<Instant>,
    pub last_message: Option<Instant>,
    pub firmware: Option<FirmwareVersion>,
    pub global: Option<GlobalPosition>,
    pub local: Option<LocalPosition>,
    pub attitude: Option<Attitude>,
    pub ekf: Option<EkfStatus>,
    pub mission_current: Option<MissionCurrent>,
    pub last_reached: Option<u16>,
    pub statustexts: VecDeque<(Severity, String)>,
    /// Frames of the autopilot applied.
    pub messages: u64,
}

impl AutopilotState {
    /// The mode of the last heartbeat.
    pub fn mode(&self) -> Option<RoverMode> {
        self.heartbeat.map(|h| h.mode)
    }

    pub fn armed(&self) -> bool {
        self.heartbeat.is_some_and(|h| h.armed)
    }

    /// Applies one frame. Only frames of the autopilot count: system `sysid`, component
    /// `compid`; a heartbeat counts only from an autopilot (not from a ground station or a
    /// companion computer on the same system).
    pub fn apply(&mut self, f: &Frame, sysid: u8, compid: u8, now: Instant) -> Vec<StateEvent> {
        let mut ev = Vec::new();
        if f.header.system_id != u32::from(sysid) || f.header.component_id != compid {
            return ev;
        }
        self.messages += 1;
        self.last_message = Some(now);
        match &f.msg {
            MavMessage::HEARTBEAT(h) => {
                if h.autopilot == MavAutopilot::MAV_AUTOPILOT_INVALID {
                    return ev;
                }
                let hb = Heartbeat {
                    mode: RoverMode::from_custom_mode(h.custom_mode),
                    armed: h
                        .base_mode
                        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
                    mav_type: h.mavtype as u32,
                    autopilot: h.autopilot as u32,
                };
                match self.heartbeat {
                    None => ev.push(StateEvent::Connected(hb)),
                    Some(old) => {
                        if old.mode != hb.mode {
                            ev.push(StateEvent::ModeChanged {
                                from: old.mode,
                                to: hb.mode,
                            });
                        }
                        if old.armed != hb.armed {
                            ev.push(StateEvent::ArmedChanged(hb.armed));
                        }
                    }
                }
                self.heartbeat = Some(hb);
                self.last_heartbeat = Some(now);
            }
            MavMessage::AUTOPILOT_VERSION(v) => {
                let fw = FirmwareVersion::from_flight_sw_version(v.flight_sw_version);
                if self.firmware != Some(fw) {
                    ev.push(StateEvent::Firmware(fw));
                }
                self.firmware = Some(fw);
            }
            MavMessage::GLOBAL_POSITION_INT(g) => {
                self.global = Some(GlobalPosition {
                    lat_deg: f64::from(g.lat) * 1e-7,
                    lon_deg: f64::from(g.lon) * 1e-7,
                    alt_m: f64::from(g.alt) * 1e-3,
                    relative_alt_m: f64::from(g.relative_alt) * 1e-3,
                    vel_ned_mps: [
                        f64::from(g.vx) * 0.01,
                        f64::from(g.vy) * 0.01,
                        f64::from(g.vz) * 0.01,
                    ],
                    heading_deg: (g.hdg != u16::MAX).then(|| f64::from(g.hdg) * 0.01),
                });
            }
            MavMessage::LOCAL_POSITION_NED(l) => {
                self.local = Some(LocalPosition {
                    ned_m: [f64::from(l.x), f64::from(l.y), f64::from(l.z)],
                    vel_ned_mps: [f64::from(l.vx), f64::from(l.vy), f64::from(l.vz)],
                });
            }
            MavMessage::ATTITUDE(a) => {
                self.attitude = Some(Attitude {
                    roll: f64::from(a.roll),
                    pitch: f64::from(a.pitch),
                    yaw: f64::from(a.yaw),
                    rates: [
                        f64::from(a.rollspeed),
                        f64::from(a.pitchspeed),
                        f64::from(a.yawspeed),
                    ],
                });
            }
            MavMessage::EKF_STATUS_REPORT(e) => {
                self.ekf = Some(EkfStatus {
                    flags: e.flags.bits(),
                    velocity_variance: e.velocity_variance,
                    pos_horiz_variance: e.pos_horiz_variance,
                });
            }
            MavMessage::STATUSTEXT(s) => {
                let text =
                    String::from_utf8_lossy(s.text.split(|&b| b == 0).next().unwrap_or_default())
                        .into_owned();
                let sev = Severity::from_mav(s.severity);
                if self.statustexts.len() == STATUSTEXT_KEEP {
                    self.statustexts.pop_front();
                }
                self.statustexts.push_back((sev, text.clone()));
                ev.push(StateEvent::StatusText(sev, text));
            }
            MavMessage::MISSION_CURRENT(m) => {
                let mc = MissionCurrent {
                    seq: m.seq,
                    total: m.total,
                    mission_id: m.mission_id,
                };
                let changed = self
                    .mission_current
                    .is_none_or(|o| o.total != mc.total || o.mission_id != mc.mission_id);
                if changed {
                    ev.push(StateEvent::MissionChanged(mc));
                }
                self.mission_current = Some(mc);
            }
            MavMessage::MISSION_ITEM_REACHED(r) => {
                self.last_reached = Some(r.seq);
                ev.push(StateEvent::ItemReached(r.seq));
            }
            _ => {}
        }
        ev
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{MavState, HEARTBEAT_DATA, MISSION_CURRENT_DATA};
    use mavlink::{MavHeader, MavlinkVersion};

    fn frame(sys: u32, comp: u8, msg: MavMessage) -> Frame {
        Frame {
            version: MavlinkVersion::V2,
            header: MavHeader {
                system_id: sys,
                component_id: comp,
                sequence: 0,
            },
            msg,
            signed: false,
        }
    }

    fn hb(mode: u32, armed: bool, autopilot: MavAutopilot, mavtype: MavType) -> MavMessage {
        let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if armed {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: mode,
            mavtype,
            autopilot,
            base_mode: base,
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    #[test]
    fn only_the_autopilot_counts_and_changes_are_events() {
        let ap = MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA;
        let rover = MavType::MAV_TYPE_GROUND_ROVER;
        let now = Instant::now();
        let mut s = AutopilotState::default();
        // a ground station and a companion on the same link are not the autopilot
        let gcs = hb(
            0,
            false,
            MavAutopilot::MAV_AUTOPILOT_INVALID,
            MavType::MAV_TYPE_GCS,
        );
        assert!(s.apply(&frame(255, 190, gcs), 1, 1, now).is_empty());
        let companion = hb(
            0,
            false,
            MavAutopilot::MAV_AUTOPILOT_INVALID,
            MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        );
        assert!(s
            .apply(&frame(1, 191, companion.clone()), 1, 1, now)
            .is_empty());
        assert!(s.apply(&frame(1, 1, companion), 1, 1, now).is_empty());
        assert!(s.heartbeat.is_none());
        let ev = s.apply(&frame(1, 1, hb(0, false, ap, rover)), 1, 1, now);
        assert!(
            matches!(ev[..], [StateEvent::Connected(h)] if h.is_ardupilot_rover() && h.mode == RoverMode::Manual)
        );
        let ev = s.apply(&frame(1, 1, hb(15, true, ap, rover)), 1, 1, now);
        assert_eq!(
            ev,
            vec![
                StateEvent::ModeChanged {
                    from: RoverMode::Manual,
                    to: RoverMode::Guided
                },
                StateEvent::ArmedChanged(true)
            ]
        );
        assert!(s.armed() && s.mode() == Some(RoverMode::Guided));
        // the same mission again is no change; another count is
        let mc = |total| {
            MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
                seq: 1,
                total,
                mission_id: 7,
                ..Default::default()
            })
        };
        assert_eq!(s.apply(&frame(1, 1, mc(2)), 1, 1, now).len(), 1);
        assert!(s.apply(&frame(1, 1, mc(2)), 1, 1, now).is_empty());
        assert_eq!(s.apply(&frame(1, 1, mc(3)), 1, 1, now).len(), 1);
    }

    #[test]
    fn firmware_version_bytes() {
        let v = FirmwareVersion::from_flight_sw_version(0x0406_01FF);
        assert_eq!(
            (v.major, v.minor, v.patch, v.kind),
            (4, 6, 1, FirmwareType::Official)
        );
        assert_eq!(v.to_string(), "4.6.1");
        assert_eq!(v.to_flight_sw_version(), 0x0406_01FF);
        assert_eq!(
            FirmwareVersion::from_flight_sw_version(0x0407_0040).to_string(),
            "4.7.0 (Alpha)"
        );
    }
}
