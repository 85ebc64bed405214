//! What lidarnav does with the autopilot each control tick: drive, hold for a fault, hand
//! back to GUIDED after its own hold, or leave the rover alone. Pure (no link): the caller
//! gives the autopilot's mode and the faults it sees, and carries out the [`Action`].
//!
//! Rules (ARCHITECTURE.md, `crates/autopilot`):
//! - a moving command only in GUIDED, armed, and with no fault;
//! - a fault in GUIDED → [`Action::Hold`] (zero target, HOLD, STATUSTEXT): lidarnav holds the
//!   rover *for the operator*, who chose GUIDED;
//! - the fault gone while the mode is still lidarnav's HOLD → [`Action::Resume`] (GUIDED
//!   again), when `resume` is configured: the operator's choice is still GUIDED. Any other
//!   mode the heartbeat shows in between (MANUAL, AUTO, …) means the operator took over, and
//!   lidarnav resumes nothing;
//! - outside GUIDED (and not in lidarnav's own HOLD) lidarnav sends nothing at all.
use crate::mode::RoverMode;
use lidarnav_autonomy::follow::DriveCommand;
use lidarnav_autonomy::StopReason;
use lidarnav_core::FixMode;
use std::fmt;
use std::time::{Duration, Instant};

/// A sensor of the onboard process.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorName {
    Lidar,
    Imu,
    Rtk,
}

impl fmt::Display for SensorName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            SensorName::Lidar => "LiDAR",
            SensorName::Imu => "IMU",
            SensorName::Rtk => "RTK receiver",
        })
    }
}

/// An order of the operator at lidarnav's own ground station (the web page or its API).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OperatorOrder {
    /// Hold until `resume`.
    Pause,
    /// Stop now; only `resume` (or a new mission) moves the rover again.
    Stop,
}

/// Why lidarnav holds the rover.
#[derive(Clone, Debug, PartialEq)]
pub enum Fault {
    /// The operator paused or stopped the rover at lidarnav's ground station.
    Operator(OperatorOrder),
    /// The sensor's valid data stopped (the liveness watch).
    SensorSilent(SensorName),
    /// The RTK solution is not fixed (float, SPP, …).
    RtkNotFixed(FixMode),
    /// No message from the autopilot for the link's silence time (or no heartbeat for its
    /// time-out).
    AutopilotLink,
    /// The ground station's heartbeat stopped.
    GcsLink,
    /// The autopilot holds no mission (nothing to drive).
    NoMission,
    /// The recording failed and `[record] on_error = "hold"`.
    Recording,
    /// The agent stopped (no path, no fresh pose, mission done, …).
    Agent(StopReason),
}

impl Fault {
    /// A stable snake_case name.
    pub fn kind(&self) -> &'static str {
        match self {
            Fault::Operator(OperatorOrder::Pause) => "operator_pause",
            Fault::Operator(OperatorOrder::Stop) => "operator_stop",
            Fault::SensorSilent(SensorName::Lidar) => "lidar_silent",
            Fault::SensorSilent(SensorName::Imu) => "imu_silent",
            Fault::SensorSilent(SensorName::Rtk) => "rtk_silent",
            Fault::RtkNotFixed(_) => "rtk_not_fixed",
            Fault::AutopilotLink => "autopilot_link",
            Fault::GcsLink => "gcs_link",
            Fault::NoMission => "no_mission",
            Fault::Recording => "recording",
            Fault::Agent(r) => r.kind(),
        }
    }

    /// Faults that end by themselves and after which lidarnav may hand GUIDED back.
    /// A finished mission is not one: the operator gives the next one.
    pub fn is_transient(&self) -> bool {
        !matches!(self, Fault::Agent(StopReason::MissionDone))
    }
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Fault::Operator(OperatorOrder::Pause) => f.write_str("paused by the operator"),
            Fault::Operator(OperatorOrder::Stop) => f.write_str("stopped by the operator"),
            Fault::SensorSilent(s) => write!(f, "{s} stream stopped"),
            Fault::RtkNotFixed(m) => write!(f, "RTK not fixed ({m:?})"),
            Fault::AutopilotLink => f.write_str("autopilot link lost"),
            Fault::GcsLink => f.write_str("ground-station link lost"),
            Fault::NoMission => f.write_str("no mission on the autopilot"),
            Fault::Recording => f.write_str("recording failed"),
            Fault::Agent(r) => write!(f, "{r}"),
        }
    }
}

/// What to do this tick.
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    /// Send the command (GUIDED, armed, no fault).
    Drive(DriveCommand),
    /// Stop the rover and say why (zero target + HOLD while in GUIDED; STATUSTEXT).
    Hold(Fault),
    /// lidarnav's own hold is over: ask for GUIDED again (the operator's mode).
    Resume,
    /// The operator has the rover (another mode, disarmed, or no heartbeat): send nothing.
    Nothing,
}

/// What the supervisor reads of the autopilot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ApView {
    /// The mode of the last heartbeat (`None`: none yet).
    pub mode: Option<RoverMode>,
    pub armed: bool,
    /// When that heartbeat came.
    pub heartbeat_at: Option<Instant>,
}

/// The tick-to-tick memory of the rules above.
#[derive(Clone, Debug)]
pub struct Supervisor {
    resume: bool,
    /// lidarnav put the rover in HOLD (for a fault) and the operator has not changed the
    /// mode since.
    held_by_us: bool,
    /// When GUIDED was last asked for (after lidarnav's own hold).
    last_resume: Option<Instant>,
    /// When lidarnav last held the rover in GUIDED (HOLD commanded).
    hold_sent: Option<Instant>,
    /// The fault in force, and since when.
    current: Option<(Fault, Instant)>,
    /// The operator clicked `resume`: hand GUIDED back once after lidarnav's own hold even
    /// when `resume` is not configured (the click is the operator's decision).
    resume_once: bool,
}

/// How often a GUIDED request is repeated while the heartbeat still shows HOLD.
pub const RESUME_REPEAT: Duration = Duration::from_secs(2);

impl Supervisor {
    /// `resume`: hand GUIDED back after lidarnav's own hold once its fault is gone.
    pub fn new(resume: bool) -> Supervisor {
        Supervisor {
            resume,
            held_by_us: false,
            last_resume: None,
            hold_sent: None,
            current: None,
            resume_once: false,
        }
    }

    /// The operator asked to go on (lidarnav's ground station): the next tick without a
    /// fault in lidarnav's own HOLD asks for GUIDED, whatever `resume` says.
    pub fn operator_resume(&mut self) {
        self.resume_once = true;
    }

    /// Whether lidarnav holds the rover for a fault now (in GUIDED or in its own HOLD).
    pub fn holding(&self) -> bool {
        self.held_by_us
    }

    /// The fault in force and since when.
    pub fn fault(&self) -> Option<&(Fault, Instant)> {
        self.current.as_ref()
    }

    /// One tick: the autopilot's view, the first fault in force (by priority, the caller's
    /// order), the agent's command.
    pub fn decide(
        &mut self,
        now: Instant,
        ap: ApView,
        fault: Option<Fault>,
        cmd: DriveCommand,
    ) -> Action {
        match (&self.current, &fault) {
            (Some((c, _)), Some(f)) if c.kind() == f.kind() => {}
            (_, Some(f)) => self.current = Some((f.clone(), now)),
            (_, None) => self.current = None,
        }
        let Some(mut mode) = ap.mode else {
            return Action::Nothing;
        };
        // a GUIDED heartbeat from before our HOLD command is stale: the autopilot has been
        // told to hold (and a GUIDED one after a resume request is the answer to it)
        let stale = self
            .hold_sent
            .is_some_and(|h| ap.heartbeat_at.is_none_or(|t| t <= h));
        if mode == RoverMode::Guided && self.held_by_us && stale {
            mode = RoverMode::Hold;
        }
        match (mode, fault) {
            (RoverMode::Guided, Some(f)) => {
                self.held_by_us = true;
                self.hold_sent = Some(now);
                Action::Hold(f)
            }
            (RoverMode::Guided, None) => {
                self.held_by_us = false;
                self.last_resume = None;
                self.resume_once = false;
                if ap.armed {
                    Action::Drive(cmd)
                } else {
                    Action::Nothing
                }
            }
            (RoverMode::Hold, Some(f)) if self.held_by_us => {
                // keep saying why (the autopilot's STATUSTEXT repeats are rate-limited)
                if f.is_transient() {
                    Action::Hold(f)
                } else {
                    // a finished mission: the hold is the operator's from now on
                    self.held_by_us = false;
                    Action::Hold(f)
                }
            }
            (RoverMode::Hold, None) if self.held_by_us => {
                if !(self.resume || self.resume_once) || !ap.armed {
                    self.held_by_us = false;
                    self.resume_once = false;
                    return Action::Nothing;
                }
                self.resume_once = false;
                let again = self
                    .last_resume
                    .is_none_or(|t| now.duration_since(t) >= RESUME_REPEAT);
                if again {
                    self.last_resume = Some(now);
                    // the next GUIDED heartbeat counts again
                    self.hold_sent = None;
                    Action::Resume
                } else {
                    Action::Nothing
                }
            }
            (RoverMode::Hold, _) => Action::Nothing,
            // any other mode: the operator took over
            _ => {
                self.held_by_us = false;
                self.last_resume = None;
                Action::Nothing
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GO: DriveCommand = DriveCommand {
        speed_mps: 1.0,
        steer_rad: 0.1,
    };

    fn view(mode: RoverMode, armed: bool) -> ApView {
        ApView {
            mode: Some(mode),
            armed,
            heartbeat_at: Some(Instant::now() + Duration::from_secs(3600)),
        }
    }

    #[test]
    fn drives_only_in_guided_armed_without_fault() {
        let mut s = Supervisor::new(true);
        let t = Instant::now();
        assert_eq!(
            s.decide(t, view(RoverMode::Guided, true), None, GO),
            Action::Drive(GO)
        );
        for m in [RoverMode::Manual, RoverMode::Hold, RoverMode::Auto] {
            assert_eq!(s.decide(t, view(m, true), None, GO), Action::Nothing);
        }
        assert_eq!(
            s.decide(t, view(RoverMode::Guided, false), None, GO),
            Action::Nothing
        );
        let none = ApView {
            mode: None,
            armed: true,
            heartbeat_at: None,
        };
        assert_eq!(s.decide(t, none, None, GO), Action::Nothing);
    }

    #[test]
    fn a_fault_holds_and_its_end_resumes_when_the_mode_is_still_ours() {
        let mut s = Supervisor::new(true);
        let t = Instant::now();
        let f = Fault::SensorSilent(SensorName::Lidar);
        assert_eq!(
            s.decide(t, view(RoverMode::Guided, true), Some(f.clone()), GO),
            Action::Hold(f.clone())
        );
        assert!(s.holding());
        // the autopilot went to HOLD; the fault lasts
        assert_eq!(
            s.decide(t, view(RoverMode::Hold, true), Some(f.clone()), GO),
            Action::Hold(f)
        );
        // gone: GUIDED again, once per RESUME_REPEAT
        assert_eq!(
            s.decide(t, view(RoverMode::Hold, true), None, GO),
            Action::Resume
        );
        assert_eq!(
            s.decide(t, view(RoverMode::Hold, true), None, GO),
            Action::Nothing
        );
        assert_eq!(
            s.decide(t + RESUME_REPEAT, view(RoverMode::Hold, true), None, GO),
            Action::Resume
        );
        assert_eq!(
            s.decide(t, view(RoverMode::Guided, true), None, GO),
            Action::Drive(GO)
        );
        assert!(!s.holding());
    }

    #[test]
    fn a_guided_heartbeat_older_than_our_hold_is_stale() {
        let mut s = Supervisor::new(true);
        let t = Instant::now();
        let hb = ApView {
            mode: Some(RoverMode::Guided),
            armed: true,
            heartbeat_at: Some(t),
        };
        let later = t + Duration::from_millis(100);
        let f = Fault::NoMission;
        assert_eq!(s.decide(later, hb, Some(f.clone()), GO), Action::Hold(f));
        // the fault is gone before the next heartbeat: no drive on the old GUIDED, but GUIDED
        // asked for again (the autopilot is in HOLD by now)
        let t2 = later + Duration::from_millis(100);
        assert_eq!(s.decide(t2, hb, None, GO), Action::Resume);
        // after the request GUIDED counts again: targets go out at once (the autopilot
        // ignores them until its switch, then follows them)
        assert_eq!(s.decide(t2, hb, None, GO), Action::Drive(GO));
        assert!(!s.holding());
        // a new fault: held again, and the old heartbeat is stale again
        let t3 = t2 + Duration::from_millis(50);
        s.decide(t3, hb, Some(Fault::GcsLink), GO);
        assert!(s.holding());
        assert_eq!(
            s.decide(t3 + Duration::from_millis(10), hb, None, GO),
            Action::Resume
        );
    }

    #[test]
    fn the_operator_taking_over_ends_our_hold() {
        let mut s = Supervisor::new(true);
        let t = Instant::now();
        let f = Fault::RtkNotFixed(FixMode::FloatRtk);
        s.decide(t, view(RoverMode::Guided, true), Some(f.clone()), GO);
        // MANUAL from the transmitter while held
        assert_eq!(
            s.decide(t, view(RoverMode::Manual, true), Some(f), GO),
            Action::Nothing
        );
        // then HOLD from the ground station, fault gone: not ours, nothing resumes
        assert_eq!(
            s.decide(t, view(RoverMode::Hold, true), None, GO),
            Action::Nothing
        );
        assert!(!s.holding());
    }

    #[test]
    fn no_resume_without_the_setting_disarmed_or_after_the_mission() {
        let t = Instant::now();
        let f = Fault::GcsLink;
        let mut s = Supervisor::new(false);
        s.decide(t, view(RoverMode::Guided, true), Some(f.clone()), GO);
        assert_eq!(
            s.decide(t, view(RoverMode::Hold, true), None, GO),
            Action::Nothing
        );
        let mut s = Supervisor::new(true);
        s.decide(t, view(RoverMode::Guided, true), Some(f), GO);
        assert_eq!(
            s.decide(t, view(RoverMode::Hold, false), None, GO),
            Action::Nothing
        );
        let mut s = Supervisor::new(true);
        let done = Fault::Agent(StopReason::MissionDone);
        s.decide(t, view(RoverMode::Guided, true), Some(done.clone()), GO);
        s.decide(t, view(RoverMode::Hold, true), Some(done), GO);
        assert_eq!(
            s.decide(t, view(RoverMode::Hold, true), None, GO),
            Action::Nothing
        );
    }

    #[test]
    fn the_operators_resume_hands_guided_back_even_without_the_setting() {
        let t = Instant::now();
        let pause = Fault::Operator(OperatorOrder::Pause);
        let mut s = Supervisor::new(false);
        assert_eq!(
            s.decide(t, view(RoverMode::Guided, true), Some(pause.clone()), GO),
            Action::Hold(pause.clone())
        );
        // paused: the autopilot holds, lidarnav keeps saying why
        assert_eq!(
            s.decide(t, view(RoverMode::Hold, true), Some(pause.clone()), GO),
            Action::Hold(pause)
        );
        // the click: GUIDED once, although `resume` is off
        s.operator_resume();
        assert_eq!(
            s.decide(t, view(RoverMode::Hold, true), None, GO),
            Action::Resume
        );
        assert_eq!(
            s.decide(t, view(RoverMode::Guided, true), None, GO),
            Action::Drive(GO)
        );
        // a later fault's end does not resume by itself: the click was used up
        let f = Fault::GcsLink;
        s.decide(t, view(RoverMode::Guided, true), Some(f.clone()), GO);
        s.decide(t, view(RoverMode::Hold, true), Some(f), GO);
        assert_eq!(
            s.decide(t, view(RoverMode::Hold, true), None, GO),
            Action::Nothing
        );
    }

    #[test]
    fn the_fault_in_force_keeps_its_start_while_its_kind_lasts() {
        let mut s = Supervisor::new(true);
        let t = Instant::now();
        let g = view(RoverMode::Guided, true);
        s.decide(t, g, Some(Fault::RtkNotFixed(FixMode::FloatRtk)), GO);
        let later = t + Duration::from_millis(300);
        s.decide(later, g, Some(Fault::RtkNotFixed(FixMode::Spp)), GO);
        assert_eq!(s.fault().map(|f| f.1), Some(t));
        s.decide(later, g, Some(Fault::NoMission), GO);
        assert_eq!(s.fault().map(|f| f.1), Some(later));
        s.decide(later, g, None, GO);
        assert!(s.fault().is_none());
    }
}
