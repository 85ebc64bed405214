//! ArduPilot Rover's flight modes, as HEARTBEAT `custom_mode` carries them (ArduPilot's Rover
//! documentation and the `ROVER_MODE` enum of the ardupilotmega dialect).
use serde::{Deserialize, Serialize};

/// A Rover mode. Numbers nobody documented stay visible as `Unknown`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum RoverMode {
    Manual,
    Acro,
    Steering,
    Hold,
    Loiter,
    Follow,
    Simple,
    Dock,
    Circle,
    Auto,
    Rtl,
    SmartRtl,
    Guided,
    Initialising,
    Unknown(u32),
}

impl RoverMode {
    /// Every documented mode, in number order.
    pub const ALL: [RoverMode; 14] = [
        RoverMode::Manual,
        RoverMode::Acro,
        RoverMode::Steering,
        RoverMode::Hold,
        RoverMode::Loiter,
        RoverMode::Follow,
        RoverMode::Simple,
        RoverMode::Dock,
        RoverMode::Circle,
        RoverMode::Auto,
        RoverMode::Rtl,
        RoverMode::SmartRtl,
        RoverMode::Guided,
        RoverMode::Initialising,
    ];

    /// The mode of a HEARTBEAT's `custom_mode` (sent by an ArduPilot Rover).
    pub fn from_custom_mode(n: u32) -> RoverMode {
        match n {
            0 => RoverMode::Manual,
            1 => RoverMode::Acro,
            3 => RoverMode::Steering,
            4 => RoverMode::Hold,
            5 => RoverMode::Loiter,
            6 => RoverMode::Follow,
            7 => RoverMode::Simple,
            8 => RoverMode::Dock,
            9 => RoverMode::Circle,
            10 => RoverMode::Auto,
            11 => RoverMode::Rtl,
            12 => RoverMode::SmartRtl,
            15 => RoverMode::Guided,
            16 => RoverMode::Initialising,
            n => RoverMode::Unknown(n),
        }
    }

    /// The `custom_mode` number of this mode.
    pub fn custom_mode(self) -> u32 {
        match self {
            RoverMode::Manual => 0,
            RoverMode::Acro => 1,
            RoverMode::Steering => 3,
            RoverMode::Hold => 4,
            RoverMode::Loiter => 5,
            RoverMode::Follow => 6,
            RoverMode::Simple => 7,
            RoverMode::Dock => 8,
            RoverMode::Circle => 9,
            RoverMode::Auto => 10,
            RoverMode::Rtl => 11,
            RoverMode::SmartRtl => 12,
            RoverMode::Guided => 15,
            RoverMode::Initialising => 16,
            RoverMode::Unknown(n) => n,
        }
    }

    /// The name a ground station shows (MAVProxy's spelling).
    pub fn name(self) -> &'static str {
        match self {
            RoverMode::Manual => "MANUAL",
            RoverMode::Acro => "ACRO",
            RoverMode::Steering => "STEERING",
            RoverMode::Hold => "HOLD",
            RoverMode::Loiter => "LOITER",
            RoverMode::Follow => "FOLLOW",
            RoverMode::Simple => "SIMPLE",
            RoverMode::Dock => "DOCK",
            RoverMode::Circle => "CIRCLE",
            RoverMode::Auto => "AUTO",
            RoverMode::Rtl => "RTL",
            RoverMode::SmartRtl => "SMART_RTL",
            RoverMode::Guided => "GUIDED",
            RoverMode::Initialising => "INITIALISING",
            RoverMode::Unknown(_) => "UNKNOWN",
        }
    }

    /// The mode of a name (case-insensitive), as an operator types it.
    pub fn from_name(s: &str) -> Option<RoverMode> {
        let s = s.to_ascii_uppercase();
        RoverMode::ALL.into_iter().find(|m| m.name() == s)
    }
}

impl std::fmt::Display for RoverMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RoverMode::Unknown(n) => write!(f, "mode {n}"),
            m => f.write_str(m.name()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_round_trip_and_match_the_documented_table() {
        let documented = [
            (0, "MANUAL"),
            (1, "ACRO"),
            (3, "STEERING"),
            (4, "HOLD"),
            (5, "LOITER"),
            (6, "FOLLOW"),
            (7, "SIMPLE"),
            (8, "DOCK"),
            (9, "CIRCLE"),
            (10, "AUTO"),
            (11, "RTL"),
            (12, "SMART_RTL"),
            (15, "GUIDED"),
            (16, "INITIALISING"),
        ];
        for (n, name) in documented {
            let m = RoverMode::from_custom_mode(n);
            assert_eq!(m.name(), name);
            assert_eq!(m.custom_mode(), n);
            assert_eq!(RoverMode::from_name(name), Some(m));
        }
        assert_eq!(RoverMode::from_custom_mode(2), RoverMode::Unknown(2));
        assert_eq!(RoverMode::Unknown(2).custom_mode(), 2);
    }
}
