//! GUIDED driving: a path follower's `DriveCommand` as ArduPilot Rover's velocity + turn-rate
//! target.
//!
//! Decision (ArduPilot's "Rover Commands in Guided Mode" and Rover's handling of
//! SET_POSITION_TARGET_LOCAL_NED): a SET_POSITION_TARGET_LOCAL_NED with type mask
//! [`MASK_VEL_YAW_RATE`] (0x05E7 = 1511: position, vz, acceleration and yaw ignored; vx, vy and
//! yaw rate used) puts Rover's GUIDED mode in its TurnRateAndSpeed sub-mode: speed = |(vx, vy)|
//! (forward when vx ≥ 0, capped at WP_SPEED) and turn rate = `yaw_rate` (rad/s, positive
//! clockwise seen from above, NED). That is exactly what pure pursuit computes — a speed and a
//! curvature — so the autopilot's own speed and turn-rate controllers close the loop without
//! lidarnav guessing at headings. Heading + speed would need a heading ahead of time, and
//! SET_ATTITUDE_TARGET takes thrust as a fraction of WP_SPEED (a parameter lidarnav would have
//! to read). A target must come again within GUID_TIMEOUT (3 s): lidarnav sends one each
//! control tick, and when it stops sending the rover stops by itself.
use lidarnav_autonomy::follow::DriveCommand;
use mavlink::dialects::ardupilotmega::{
    MavFrame, MavMessage, PositionTargetTypemask, SET_POSITION_TARGET_LOCAL_NED_DATA,
};

/// POSITION_TARGET_TYPEMASK: velocity (x, y) + yaw rate; the rest ignored (0x05E7).
pub const MASK_VEL_YAW_RATE: u16 = 0x05E7;
/// POSITION_TARGET_TYPEMASK: velocity (x, y) only, heading from its direction (0x0DE7).
pub const MASK_VEL: u16 = 0x0DE7;
/// POSITION_TARGET_TYPEMASK: velocity (x, y) + yaw (0x09E7).
pub const MASK_VEL_YAW: u16 = 0x09E7;
/// POSITION_TARGET_TYPEMASK: position only (0x0DFC).
pub const MASK_POS: u16 = 0x0DFC;
/// The acceleration bits ArduPilot Rover requires set (it ignores a target without them).
pub const MASK_ACC_IGNORED: u16 = 0x01C0;

/// Speed (m/s, signed: negative reverses) and turn rate (rad/s, positive clockwise = right)
/// of a drive command for a car of `wheelbase_m`: rate = −v·tan(steer)/wheelbase (steer
/// positive turns left).
pub fn speed_and_turn_rate(cmd: DriveCommand, wheelbase_m: f64) -> (f64, f64) {
    let v = if cmd.speed_mps.is_finite() {
        cmd.speed_mps
    } else {
        0.0
    };
    let steer = if cmd.steer_rad.is_finite() {
        cmd.steer_rad
    } else {
        0.0
    };
    let k = steer.tan() / wheelbase_m.max(1e-3);
    (v, -v * k)
}

/// The GUIDED target of a drive command (body frame: vx forward, vy 0).
pub fn drive_target(
    cmd: DriveCommand,
    wheelbase_m: f64,
    time_boot_ms: u32,
    target_system: u8,
    target_component: u8,
) -> MavMessage {
    let (v, rate) = speed_and_turn_rate(cmd, wheelbase_m);
    // MAV_FRAME_BODY_NED (8): deprecated in MAVLink for BODY_FRD (12), but ArduPilot Rover
    // takes 1, 7, 8 and 9 only
    #[allow(deprecated)]
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms,
        target_system,
        target_component,
        coordinate_frame: MavFrame::MAV_FRAME_BODY_NED,
        type_mask: PositionTargetTypemask::from_bits_truncate(MASK_VEL_YAW_RATE),
        vx: v as f32,
        yaw_rate: rate as f32,
        ..Default::default()
    })
}

/// Whether a message would make the rover move (a non-zero GUIDED target): what lidarnav
/// must never send outside GUIDED.
pub fn is_moving_target(msg: &MavMessage) -> bool {
    match msg {
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(t) => {
            let m = t.type_mask.bits();
            let pos = m & 0x0003 != 0x0003;
            let vel = m & 0x0018 != 0x0018 && (t.vx != 0.0 || t.vy != 0.0);
            let rate = m & 0x0800 == 0 && t.yaw_rate != 0.0;
            let yaw = m & 0x0400 == 0;
            pos || vel || rate || yaw
        }
        MavMessage::SET_POSITION_TARGET_GLOBAL_INT(_) | MavMessage::SET_ATTITUDE_TARGET(_) => true,
        MavMessage::RC_CHANNELS_OVERRIDE(_) | MavMessage::MANUAL_CONTROL(_) => true,
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn masks_are_the_documented_numbers() {
        assert_eq!(MASK_VEL_YAW_RATE, 1511);
        assert_eq!(MASK_VEL, 3559);
        assert_eq!(MASK_VEL_YAW, 2535);
        assert_eq!(MASK_POS, 3580);
        for m in [MASK_VEL_YAW_RATE, MASK_VEL, MASK_VEL_YAW, MASK_POS] {
            assert_eq!(m & MASK_ACC_IGNORED, MASK_ACC_IGNORED);
        }
    }

    #[test]
    fn a_left_turn_is_a_negative_ned_yaw_rate() {
        let (v, r) = speed_and_turn_rate(
            DriveCommand {
                steer_rad: 0.3,
                speed_mps: 1.0,
            },
            0.5,
        );
        assert_eq!(v, 1.0);
        assert!((r + 0.3f64.tan() / 0.5).abs() < 1e-12);
        let (_, r) = speed_and_turn_rate(DriveCommand::STOP, 0.5);
        assert_eq!(r, 0.0);
        let m = drive_target(
            DriveCommand {
                steer_rad: -0.2,
                speed_mps: 0.8,
            },
            0.5,
            7,
            1,
            1,
        );
        let MavMessage::SET_POSITION_TARGET_LOCAL_NED(t) = &m else {
            panic!("not a target")
        };
        assert_eq!(t.type_mask.bits(), 1511);
        assert_eq!(t.coordinate_frame as u32, 8);
        assert!(t.yaw_rate > 0.0, "right turn is clockwise");
        assert!(is_moving_target(&m));
        assert!(!is_moving_target(&drive_target(
            DriveCommand::STOP,
            0.5,
            0,
            1,
            1
        )));
    }
}
