//! The test autopilot's vehicle logic: modes, arming, commands, GUIDED targets with their
//! time-out, AUTO through the mission, and its own steering/throttle controller that turns
//! targets into PWM. Written from ArduPilot Rover's documentation (not from its code): what a
//! companion computer and a ground station can observe. Pure: messages and time (s since
//! boot) in, messages and PWM out.
use super::mission_server::MissionServer;
use crate::json::PhysicsState;
use crate::physics::pwm_of;
use lidarnav_autopilot::frame::Frame;
use lidarnav_autopilot::mavlink::dialects::ardupilotmega::{
    AttitudeTargetTypemask, EkfStatusFlags, MavAutopilot, MavCmd, MavMessage, MavModeFlag,
    MavProtocolCapability, MavResult, MavSeverity, MavState, MavType, ATTITUDE_DATA,
    AUTOPILOT_VERSION_DATA, COMMAND_ACK_DATA, EKF_STATUS_REPORT_DATA, GLOBAL_POSITION_INT_DATA,
    HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, MISSION_CURRENT_DATA, MISSION_ITEM_REACHED_DATA,
    STATUSTEXT_DATA,
};
use lidarnav_autopilot::mission::MissionItem;
use lidarnav_autopilot::state::FirmwareVersion;
use lidarnav_autopilot::RoverMode;
use lidarnav_core::geom::wrap_angle;
use lidarnav_core::VehicleParams;

/// Earth radius of the flat-earth conversion NED ↔ latitude/longitude, m.
pub const EARTH_RADIUS_M: f64 = 6_378_137.0;

/// Where a message goes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dest {
    Link(usize),
    All,
}

/// The test autopilot's parameters (named after ArduPilot's where there is one).
#[derive(Clone, Debug)]
pub struct PilotConfig {
    pub sysid: u8,
    pub compid: u8,
    /// Home latitude, longitude (degrees) and altitude (m AMSL).
    pub home: (f64, f64, f64),
    /// WP_SPEED: default speed of AUTO and of SET_ATTITUDE_TARGET thrust 1, m/s.
    pub wp_speed: f64,
    /// WP_RADIUS: a waypoint is reached within this distance, m.
    pub wp_radius: f64,
    /// GUID_TIMEOUT: a velocity/turn-rate target stops the rover after this long, s.
    pub guided_timeout_s: f64,
    /// The vehicle the controller was tuned for (steering geometry, top speed).
    pub vehicle: VehicleParams,
    pub firmware: FirmwareVersion,
}

/// GUIDED's sub-modes (as ArduPilot Rover's documentation names them).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GuidedTarget {
    Stop,
    /// Heading (rad, clockwise from north) and speed (m/s), received at `at`.
    HeadingAndSpeed {
        heading: f64,
        speed: f64,
        at: f64,
    },
    /// Turn rate (rad/s, clockwise) and speed, received at `at`.
    TurnRateAndSpeed {
        rate: f64,
        speed: f64,
        at: f64,
    },
    /// Drive to a point (m, NED from home).
    Position {
        north: f64,
        east: f64,
    },
}

/// The navigation state the physics gives.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Nav {
    pub ned: [f64; 3],
    pub vel: [f64; 3],
    pub euler: [f64; 3],
    pub gyro: [f64; 3],
}

/// The test autopilot.
#[derive(Debug)]
pub struct Pilot {
    pub cfg: PilotConfig,
    pub mode: RoverMode,
    pub armed: bool,
    pub nav: Option<Nav>,
    pub guided: GuidedTarget,
    pub mission: MissionServer,
    pub mission_current: u16,
    /// Moving targets received outside GUIDED (ignored, as ArduPilot does).
    pub ignored_targets: u64,
    /// Moving targets received in GUIDED.
    pub guided_targets: u64,
    pending_text: Vec<(MavSeverity, String)>,
}

fn text(sev: MavSeverity, s: &str) -> MavMessage {
    MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        severity: sev,
        text: s.into(),
        id: 0,
        chunk_seq: 0,
    })
}

impl Pilot {
    pub fn new(cfg: PilotConfig) -> Pilot {
        Pilot {
            cfg,
            mode: RoverMode::Initialising,
            armed: false,
            nav: None,
            guided: GuidedTarget::Stop,
            mission: MissionServer::default(),
            mission_current: 0,
            ignored_targets: 0,
            guided_targets: 0,
            pending_text: Vec::new(),
        }
    }

    fn say(&mut self, sev: MavSeverity, s: impl Into<String>) {
        self.pending_text.push((sev, s.into()));
    }

    /// Latitude, longitude (degrees) of a NED position.
    pub fn lat_lon(&self, north: f64, east: f64) -> (f64, f64) {
        let (lat0, lon0, _) = self.cfg.home;
        let lat = lat0 + (north / EARTH_RADIUS_M).to_degrees();
        let lon = lon0 + (east / (EARTH_RADIUS_M * lat0.to_radians().cos())).to_degrees();
        (lat, lon)
    }

    /// NED (north, east) of a latitude/longitude.
    pub fn ned_of(&self, lat: f64, lon: f64) -> (f64, f64) {
        let (lat0, lon0, _) = self.cfg.home;
        let n = (lat - lat0).to_radians() * EARTH_RADIUS_M;
        let e = (lon - lon0).to_radians() * EARTH_RADIUS_M * lat0.to_radians().cos();
        (n, e)
    }

    fn home_item(&self) -> MissionItem {
        MissionItem::waypoint(0, self.cfg.home.0, self.cfg.home.1)
    }

    /// Takes a physics state.
    pub fn on_physics(&mut self, s: &PhysicsState) {
        self.nav = Some(Nav {
            ned: s.position,
            vel: s.velocity,
            euler: s.euler(),
            gyro: s.gyro,
        });
        if self.mode == RoverMode::Initialising {
            self.mode = RoverMode::Manual;
            self.say(MavSeverity::MAV_SEVERITY_INFO, "EKF3 IMU0 is using GPS");
        }
    }

    fn set_mode(&mut self, m: RoverMode, now: f64) -> MavResult {
        let needs_position = matches!(
            m,
            RoverMode::Guided
                | RoverMode::Auto
                | RoverMode::Rtl
                | RoverMode::SmartRtl
                | RoverMode::Loiter
        );
        match m {
            RoverMode::Unknown(_) | RoverMode::Initialising => return MavResult::MAV_RESULT_DENIED,
            _ if needs_position && self.nav.is_none() => {
                self.say(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    format!("Flight mode change failed: {} requires position", m.name()),
                );
                return MavResult::MAV_RESULT_FAILED;
            }
            RoverMode::Auto if self.mission.items.len() < 2 => {
                self.say(MavSeverity::MAV_SEVERITY_WARNING, "AUTO: no mission");
                return MavResult::MAV_RESULT_FAILED;
            }
            _ => {}
        }
        if m != self.mode {
            self.mode = m;
            self.guided = GuidedTarget::Stop;
            if m == RoverMode::Auto && self.mission_current == 0 {
                self.mission_current = 1;
            }
        }
        let _ = now;
        MavResult::MAV_RESULT_ACCEPTED
    }

    fn arm(&mut self, arm: bool) -> MavResult {
        if !arm {
            self.armed = false;
            self.say(MavSeverity::MAV_SEVERITY_INFO, "Disarming motors");
            return MavResult::MAV_RESULT_ACCEPTED;
        }
        if self.nav.is_none() {
            self.say(
                MavSeverity::MAV_SEVERITY_CRITICAL,
                "PreArm: no position estimate",
            );
            return MavResult::MAV_RESULT_FAILED;
        }
        self.armed = true;
        self.say(MavSeverity::MAV_SEVERITY_INFO, "Arming motors");
        MavResult::MAV_RESULT_ACCEPTED
    }

    fn ack(
        &self,
        link: usize,
        from: (u8, u8),
        command: MavCmd,
        result: MavResult,
    ) -> (Dest, MavMessage) {
        (
            Dest::Link(link),
            MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                command,
                result,
                progress: 0,
                result_param2: 0,
                target_system: from.0,
                target_component: from.1,
            }),
        )
    }

    /// Takes a frame that arrived on `link`, addressed to this vehicle (or broadcast).
    /// SET_MODE and REQUEST_AUTOPILOT_CAPABILITIES are deprecated in MAVLink and still
    /// what ground stations send.
    #[allow(deprecated)]
    pub fn on_frame(&mut self, link: usize, f: &Frame, now: f64) -> Vec<(Dest, MavMessage)> {
        let mut out = Vec::new();
        let from = (f.header.system_id as u8, f.header.component_id);
        match &f.msg {
            MavMessage::COMMAND_LONG(c) => {
                let result = match c.command {
                    MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => self.arm(c.param1 == 1.0),
                    MavCmd::MAV_CMD_DO_SET_MODE => {
                        if (c.param1 as u32)
                            & MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as u32
                            == 0
                        {
                            MavResult::MAV_RESULT_DENIED
                        } else {
                            self.set_mode(RoverMode::from_custom_mode(c.param2 as u32), now)
                        }
                    }
                    MavCmd::MAV_CMD_REQUEST_MESSAGE if c.param1 == 148.0 => {
                        out.push((Dest::Link(link), self.autopilot_version()));
                        MavResult::MAV_RESULT_ACCEPTED
                    }
                    MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                        out.push((Dest::Link(link), self.autopilot_version()));
                        MavResult::MAV_RESULT_ACCEPTED
                    }
                    MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => MavResult::MAV_RESULT_ACCEPTED,
                    MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT => {
                        let s = c.param1 as u16;
                        if usize::from(s) < self.mission.items.len().max(1) {
                            self.mission_current = s;
                            MavResult::MAV_RESULT_ACCEPTED
                        } else {
                            MavResult::MAV_RESULT_DENIED
                        }
                    }
                    _ => MavResult::MAV_RESULT_UNSUPPORTED,
                };
                // the ACK goes out after what the command asked for
                out.push(self.ack(link, from, c.command, result));
            }
            MavMessage::SET_MODE(m) => {
                let result = self.set_mode(RoverMode::from_custom_mode(m.custom_mode), now);
                out.push(self.ack(link, from, MavCmd::MAV_CMD_DO_SET_MODE, result));
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(t) => {
                if self.mode != RoverMode::Guided {
                    self.ignored_targets += 1;
                } else if let Some(g) = self.local_target(t, now) {
                    self.guided_targets += 1;
                    self.guided = g;
                }
            }
            MavMessage::SET_ATTITUDE_TARGET(t) => {
                if self.mode != RoverMode::Guided {
                    self.ignored_targets += 1;
                } else if !t
                    .type_mask
                    .contains(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE)
                {
                    self.guided_targets += 1;
                    let speed = f64::from(t.thrust.clamp(-1.0, 1.0)) * self.cfg.wp_speed;
                    self.guided = if t.type_mask.contains(
                        AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE,
                    ) {
                        let [w, x, y, z] = t.q.map(f64::from);
                        let heading = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
                        GuidedTarget::HeadingAndSpeed {
                            heading,
                            speed,
                            at: now,
                        }
                    } else {
                        GuidedTarget::TurnRateAndSpeed {
                            rate: f64::from(t.body_yaw_rate),
                            speed,
                            at: now,
                        }
                    };
                }
            }
            MavMessage::MISSION_COUNT(_)
            | MavMessage::MISSION_ITEM_INT(_)
            | MavMessage::MISSION_REQUEST_LIST(_)
            | MavMessage::MISSION_REQUEST_INT(_)
            | MavMessage::MISSION_CLEAR_ALL(_) => {
                let home = self.home_item();
                for (l, m) in self.mission.on_message(link, from, &f.msg, home, now) {
                    out.push((Dest::Link(l), m));
                }
            }
            _ => {}
        }
        out
    }

    /// A SET_POSITION_TARGET_LOCAL_NED as ArduPilot Rover's documentation reads it; `None`
    /// for what it ignores (acceleration not masked out, nothing usable).
    fn local_target(
        &self,
        t: &lidarnav_autopilot::mavlink::dialects::ardupilotmega::SET_POSITION_TARGET_LOCAL_NED_DATA,
        now: f64,
    ) -> Option<GuidedTarget> {
        let m = t.type_mask.bits();
        let pos = m & 0x0003 == 0;
        let vel = m & 0x0018 == 0;
        let acc_ignored = m & 0x01C0 == 0x01C0;
        let yaw = m & 0x0400 == 0;
        let rate = m & 0x0800 == 0;
        if !acc_ignored {
            return None;
        }
        let nav = self.nav?;
        let body = matches!(t.coordinate_frame as u32, 8 | 9);
        let offset = matches!(t.coordinate_frame as u32, 7 | 9);
        let yaw_now = nav.euler[2];
        let (x, y) = (f64::from(t.x), f64::from(t.y));
        if pos {
            let (dn, de) = if body {
                (
                    x * yaw_now.cos() - y * yaw_now.sin(),
                    x * yaw_now.sin() + y * yaw_now.cos(),
                )
            } else {
                (x, y)
            };
            let (n, e) = if offset || body {
                (nav.ned[0] + dn, nav.ned[1] + de)
            } else {
                (dn, de)
            };
            return Some(GuidedTarget::Position { north: n, east: e });
        }
        let (vx, vy) = (f64::from(t.vx), f64::from(t.vy));
        let speed_abs = vx
            .hypot(vy)
            .min(self.cfg.wp_speed.max(self.cfg.vehicle.max_speed_mps));
        let dir = if (yaw || rate) && vx < 0.0 { -1.0 } else { 1.0 };
        let mut heading = vy.atan2(vx);
        if body {
            heading = wrap_angle(heading + yaw_now);
        }
        if yaw {
            heading = f64::from(t.yaw);
            if body {
                heading = wrap_angle(heading + yaw_now);
            }
        }
        let speed = if vel { dir * speed_abs } else { 0.0 };
        match (vel, yaw, rate) {
            (_, _, true) => Some(GuidedTarget::TurnRateAndSpeed {
                rate: f64::from(t.yaw_rate),
                speed,
                at: now,
            }),
            (true, _, false) | (false, true, false) => Some(GuidedTarget::HeadingAndSpeed {
                heading,
                speed,
                at: now,
            }),
            (false, false, false) => None,
        }
    }

    fn autopilot_version(&self) -> MavMessage {
        MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
            capabilities: MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2,
            flight_sw_version: self.cfg.firmware.to_flight_sw_version(),
            ..Default::default()
        })
    }

    /// Steering and throttle (normalised, steering positive right) for the current target;
    /// time-outs and reached waypoints are reported in `out`.
    pub fn control(&mut self, now: f64, out: &mut Vec<(Dest, MavMessage)>) -> (f64, f64) {
        let Some(nav) = self.nav else {
            return (0.0, 0.0);
        };
        if !self.armed {
            return (0.0, 0.0);
        }
        let yaw = nav.euler[2];
        let v_fwd = nav.vel[0] * yaw.cos() + nav.vel[1] * yaw.sin();
        let (rate, speed) = match self.mode {
            RoverMode::Guided => match self.guided {
                GuidedTarget::Stop => (0.0, 0.0),
                GuidedTarget::HeadingAndSpeed { at, .. }
                | GuidedTarget::TurnRateAndSpeed { at, .. }
                    if now - at > self.cfg.guided_timeout_s =>
                {
                    self.guided = GuidedTarget::Stop;
                    self.say(
                        MavSeverity::MAV_SEVERITY_WARNING,
                        "no target for 3 s: stopping",
                    );
                    (0.0, 0.0)
                }
                GuidedTarget::HeadingAndSpeed { heading, speed, .. } => {
                    (self.heading_rate(heading, yaw), speed)
                }
                GuidedTarget::TurnRateAndSpeed { rate, speed, .. } => (rate, speed),
                GuidedTarget::Position { north, east } => {
                    let (dn, de) = (north - nav.ned[0], east - nav.ned[1]);
                    if dn.hypot(de) < self.cfg.wp_radius {
                        self.guided = GuidedTarget::Stop;
                        out.push((
                            Dest::All,
                            MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA { seq: 0 }),
                        ));
                        (0.0, 0.0)
                    } else {
                        (self.heading_rate(de.atan2(dn), yaw), self.cfg.wp_speed)
                    }
                }
            },
            RoverMode::Auto => {
                let Some(it) = self
                    .mission
                    .items
                    .get(usize::from(self.mission_current))
                    .copied()
                else {
                    self.mode = RoverMode::Hold;
                    self.say(MavSeverity::MAV_SEVERITY_INFO, "Mission Complete");
                    return (0.0, 0.0);
                };
                let (n, e) = self.ned_of(it.lat_deg(), it.lon_deg());
                let (dn, de) = (n - nav.ned[0], e - nav.ned[1]);
                if dn.hypot(de) < self.cfg.wp_radius {
                    out.push((
                        Dest::All,
                        MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA { seq: it.seq }),
                    ));
                    let seq = it.seq;
                    self.say(
                        MavSeverity::MAV_SEVERITY_INFO,
                        format!("Reached waypoint #{seq}"),
                    );
                    self.mission_current += 1;
                    (0.0, 0.0)
                } else {
                    (self.heading_rate(de.atan2(dn), yaw), self.cfg.wp_speed)
                }
            }
            _ => (0.0, 0.0),
        };
        let v = &self.cfg.vehicle;
        // throttle: feed-forward of the speed (full throttle = top speed) + P on the error
        let throttle = speed / v.max_speed_mps + 0.5 * (speed - v_fwd) / v.max_speed_mps;
        // steering: the Ackermann angle of the turn rate at the speed driven, + P on the rate
        let v_ref = if v_fwd.abs() > 0.2 {
            v_fwd
        } else {
            speed.signum() * 0.2
        };
        let steer = if speed == 0.0 && v_fwd.abs() < 0.05 {
            0.0
        } else {
            (rate * v.wheelbase_m / v_ref).atan() + 0.1 * (rate - nav.gyro[2])
        };
        let max_steer = v.max_steer_deg.to_radians();
        (
            (steer / max_steer).clamp(-1.0, 1.0),
            throttle.clamp(-1.0, 1.0),
        )
    }

    fn heading_rate(&self, heading: f64, yaw: f64) -> f64 {
        let v = &self.cfg.vehicle;
        let max_rate = v.max_speed_mps.max(0.5) / v.min_turn_radius();
        (2.0 * wrap_angle(heading - yaw)).clamp(-max_rate, max_rate)
    }

    /// PWM of the outputs (16 channels: 0 steering, 2 throttle, the rest neutral).
    pub fn pwm(&mut self, now: f64, out: &mut Vec<(Dest, MavMessage)>) -> [u16; 16] {
        let (steer, throttle) = self.control(now, out);
        let mut pwm = [0u16; 16];
        pwm[0] = pwm_of(steer);
        pwm[2] = pwm_of(throttle);
        pwm
    }

    pub fn heartbeat(&self) -> MavMessage {
        let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if self.armed {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        if matches!(self.mode, RoverMode::Guided | RoverMode::Auto) {
            base |= MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED
                | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: self.mode.custom_mode(),
            mavtype: MavType::MAV_TYPE_GROUND_ROVER,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: base,
            system_status: if self.armed {
                MavState::MAV_STATE_ACTIVE
            } else {
                MavState::MAV_STATE_STANDBY
            },
            mavlink_version: 3,
        })
    }

    /// The fast telemetry (position, attitude).
    pub fn fast_telemetry(&self, now: f64) -> Vec<MavMessage> {
        let Some(nav) = self.nav else {
            return Vec::new();
        };
        let ms = (now * 1000.0) as u32;
        let (lat, lon) = self.lat_lon(nav.ned[0], nav.ned[1]);
        let hdg = (nav.euler[2].to_degrees().rem_euclid(360.0) * 100.0) as u16;
        vec![
            MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                time_boot_ms: ms,
                lat: (lat * 1e7).round() as i32,
                lon: (lon * 1e7).round() as i32,
                alt: ((self.cfg.home.2 - nav.ned[2]) * 1000.0) as i32,
                relative_alt: (-nav.ned[2] * 1000.0) as i32,
                vx: (nav.vel[0] * 100.0) as i16,
                vy: (nav.vel[1] * 100.0) as i16,
                vz: (nav.vel[2] * 100.0) as i16,
                hdg,
            }),
            MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                time_boot_ms: ms,
                x: nav.ned[0] as f32,
                y: nav.ned[1] as f32,
                z: nav.ned[2] as f32,
                vx: nav.vel[0] as f32,
                vy: nav.vel[1] as f32,
                vz: nav.vel[2] as f32,
            }),
            MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: ms,
                roll: nav.euler[0] as f32,
                pitch: nav.euler[1] as f32,
                yaw: nav.euler[2] as f32,
                rollspeed: nav.gyro[0] as f32,
                pitchspeed: nav.gyro[1] as f32,
                yawspeed: nav.gyro[2] as f32,
            }),
        ]
    }

    /// The 1 Hz messages: heartbeat, EKF status, mission current, and pending texts.
    pub fn slow_telemetry(&mut self) -> Vec<MavMessage> {
        let mut v = vec![self.heartbeat()];
        if self.nav.is_some() {
            v.push(MavMessage::EKF_STATUS_REPORT(EKF_STATUS_REPORT_DATA {
                velocity_variance: 0.01,
                pos_horiz_variance: 0.01,
                pos_vert_variance: 0.01,
                compass_variance: 0.01,
                terrain_alt_variance: 0.0,
                flags: EkfStatusFlags::EKF_ATTITUDE
                    | EkfStatusFlags::EKF_VELOCITY_HORIZ
                    | EkfStatusFlags::EKF_VELOCITY_VERT
                    | EkfStatusFlags::EKF_POS_HORIZ_REL
                    | EkfStatusFlags::EKF_POS_HORIZ_ABS
                    | EkfStatusFlags::EKF_POS_VERT_ABS
                    | EkfStatusFlags::EKF_PRED_POS_HORIZ_REL
                    | EkfStatusFlags::EKF_PRED_POS_HORIZ_ABS,
                airspeed_variance: 0.0,
            }));
        }
        v.push(MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
            seq: self.mission_current,
            // home (item 0) is not counted; no mission is UINT16_MAX
            total: match self.mission.items.len() {
                0 => u16::MAX,
                n => (n - 1) as u16,
            },
            mission_id: self.mission.mission_id,
            ..Default::default()
        }));
        v
    }

    /// Texts said since the last call.
    pub fn take_texts(&mut self) -> Vec<MavMessage> {
        self.pending_text
            .drain(..)
            .map(|(s, t)| text(s, &t))
            .collect()
    }
}

#[cfg(test)]
#[allow(deprecated)]
mod tests {
    use super::*;
    use crate::json::AttitudeField;
    use lidarnav_autonomy::follow::DriveCommand;
    use lidarnav_autopilot::guided::drive_target;
    use lidarnav_autopilot::mavlink::dialects::ardupilotmega::{COMMAND_LONG_DATA, SET_MODE_DATA};
    use lidarnav_autopilot::mavlink::{MavHeader, MavlinkVersion};
    use lidarnav_autopilot::state::FirmwareType;

    fn pilot() -> Pilot {
        let mut p = Pilot::new(PilotConfig {
            sysid: 1,
            compid: 1,
            home: (47.0, 8.0, 500.0),
            wp_speed: 1.0,
            wp_radius: 0.5,
            guided_timeout_s: 3.0,
            vehicle: VehicleParams::default(),
            firmware: FirmwareVersion {
                major: 4,
                minor: 6,
                patch: 0,
                kind: FirmwareType::Official,
            },
        });
        p.on_physics(&PhysicsState {
            timestamp: 0.0,
            gyro: [0.0; 3],
            accel_body: [0.0, 0.0, -9.81],
            position: [0.0; 3],
            velocity: [0.0; 3],
            attitude: AttitudeField::Euler([0.0; 3]),
        });
        p
    }

    fn frame(msg: MavMessage) -> Frame {
        Frame {
            version: MavlinkVersion::V2,
            header: MavHeader {
                system_id: 255,
                component_id: 190,
                sequence: 0,
            },
            msg,
            signed: false,
        }
    }

    fn command(cmd: MavCmd, p1: f32, p2: f32) -> Frame {
        frame(MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p1,
            param2: p2,
            command: cmd,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }))
    }

    fn ack_result(out: &[(Dest, MavMessage)]) -> MavResult {
        out.iter()
            .find_map(|(_, m)| match m {
                MavMessage::COMMAND_ACK(a) => Some(a.result),
                _ => None,
            })
            .expect("a COMMAND_ACK")
    }

    fn target(speed: f64, steer: f64) -> Frame {
        frame(drive_target(
            DriveCommand {
                steer_rad: steer,
                speed_mps: speed,
            },
            0.32,
            0,
            1,
            1,
        ))
    }

    #[test]
    fn modes_change_by_command_and_by_set_mode_and_unknown_ones_are_denied() {
        let mut p = pilot();
        assert_eq!(p.mode, RoverMode::Manual);
        let out = p.on_frame(0, &command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 15.0), 0.0);
        assert_eq!(ack_result(&out), MavResult::MAV_RESULT_ACCEPTED);
        assert_eq!(p.mode, RoverMode::Guided);
        let out = p.on_frame(
            0,
            &frame(MavMessage::SET_MODE(SET_MODE_DATA {
                custom_mode: 4,
                target_system: 1,
                base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            })),
            0.0,
        );
        assert_eq!(ack_result(&out), MavResult::MAV_RESULT_ACCEPTED);
        assert_eq!(p.mode, RoverMode::Hold);
        let out = p.on_frame(0, &command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 2.0), 0.0);
        assert_eq!(ack_result(&out), MavResult::MAV_RESULT_DENIED);
        assert_eq!(p.mode, RoverMode::Hold);
        let out = p.on_frame(0, &command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 10.0), 0.0);
        assert_eq!(
            ack_result(&out),
            MavResult::MAV_RESULT_FAILED,
            "AUTO without a mission"
        );
        let MavMessage::HEARTBEAT(h) = p.heartbeat() else {
            panic!()
        };
        assert_eq!(
            (h.custom_mode, h.mavtype, h.autopilot),
            (
                4,
                MavType::MAV_TYPE_GROUND_ROVER,
                MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA
            )
        );
    }

    #[test]
    fn targets_are_ignored_outside_guided_and_time_out_after_3_s() {
        let mut p = pilot();
        let out = p.on_frame(
            0,
            &command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0),
            0.0,
        );
        assert_eq!(ack_result(&out), MavResult::MAV_RESULT_ACCEPTED);
        assert!(p.armed);
        p.on_frame(0, &target(1.0, 0.0), 0.0);
        assert_eq!((p.ignored_targets, p.guided_targets), (1, 0));
        let mut sink = Vec::new();
        assert_eq!(
            p.control(0.1, &mut sink),
            (0.0, 0.0),
            "MANUAL without RC: neutral"
        );
        p.on_frame(0, &command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 15.0), 1.0);
        p.on_frame(0, &target(1.0, 0.2), 1.0);
        assert_eq!(p.guided_targets, 1);
        assert!(matches!(p.guided, GuidedTarget::TurnRateAndSpeed { .. }));
        let (steer, throttle) = p.control(2.0, &mut sink);
        assert!(
            throttle > 0.4 && steer < 0.0,
            "a left turn forward: {steer} {throttle}"
        );
        assert!(p.take_texts().iter().all(|m| !matches!(m, MavMessage::STATUSTEXT(t) if t.text.to_str().unwrap_or("").contains("3 s"))));
        // 3 s after the last target it stops by itself and says so
        assert!(p.control(3.9, &mut sink).1 > 0.0);
        assert_eq!(p.control(4.1, &mut sink), (0.0, 0.0));
        assert_eq!(p.guided, GuidedTarget::Stop);
        assert!(p.take_texts().iter().any(|m| matches!(m, MavMessage::STATUSTEXT(t) if t.text.to_str().unwrap_or("").contains("3 s"))));
        // a target without the acceleration bits is ignored, as ArduPilot does
        let mut f = target(1.0, 0.0);
        if let MavMessage::SET_POSITION_TARGET_LOCAL_NED(t) = &mut f.msg {
            t.type_mask = lidarnav_autopilot::mavlink::dialects::ardupilotmega::PositionTargetTypemask::from_bits_truncate(0x0007);
        }
        p.on_frame(0, &f, 5.0);
        assert_eq!(p.guided, GuidedTarget::Stop);
    }

    #[test]
    fn arming_needs_a_position_and_the_version_is_reported() {
        let mut p = Pilot::new(pilot().cfg);
        let out = p.on_frame(
            0,
            &command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0),
            0.0,
        );
        assert_eq!(ack_result(&out), MavResult::MAV_RESULT_FAILED);
        let out = p.on_frame(
            0,
            &command(MavCmd::MAV_CMD_REQUEST_MESSAGE, 148.0, 0.0),
            0.0,
        );
        let v = out.iter().find_map(|(_, m)| match m {
            MavMessage::AUTOPILOT_VERSION(v) => Some(v.flight_sw_version),
            _ => None,
        });
        assert_eq!(v, Some(0x040600FF));
    }
}
