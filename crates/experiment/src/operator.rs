//! An operator in the loop (a ground station's buttons): the experiment runner asks it every
//! control cycle, before the agent's tick, so what it orders applies to that cycle's command.
//! Without an operator ([`crate::run_agent`]) the runner behaves exactly as before.
use lidarnav_autonomy::{Agent, DriveCommand, Mission};
use lidarnav_core::HostTime;

/// An operator's order to the running experiment.
#[derive(Clone, Debug, PartialEq)]
pub enum Control {
    /// Replace the mission; the agent keeps its map and plans to the new first waypoint.
    SetMission(Mission),
    /// Hold the rover where it stands (mapping goes on) until [`Control::Resume`].
    Pause,
    /// Stop the rover; only [`Control::Resume`] or a new mission moves it again.
    Stop,
    /// Drive on after a pause or a stop.
    Resume,
}

/// The operator's hold on the rover.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OperatorHold {
    Paused,
    Stopped,
}

/// What the runner asks every control cycle.
pub trait Operator {
    /// The orders since the last cycle, oldest first (`t`: simulation time, s).
    fn poll(&mut self, t: f64) -> Vec<Control>;
    /// Whether the run goes on after the mission is done (until `max_time_s`), waiting for
    /// another mission.
    fn keep_alive(&self) -> bool {
        false
    }
}

/// The runner's side: the hold in force and the orders applied this cycle.
#[derive(Debug, Default)]
pub(crate) struct OperatorState {
    pub hold: Option<OperatorHold>,
    pub applied: Vec<Control>,
    /// Waypoints of the missions the operator gave (for the metrics).
    pub waypoints_added: usize,
}

impl OperatorState {
    /// Applies the orders, then runs the agent for this cycle: its own command, or STOP (the
    /// map still updating) while held.
    pub fn cycle(
        &mut self,
        op: Option<&mut (dyn Operator + '_)>,
        t: f64,
        now: HostTime,
        agent: &mut Agent,
    ) -> DriveCommand {
        self.applied.clear();
        if let Some(op) = op {
            for c in op.poll(t) {
                match &c {
                    Control::SetMission(m) => {
                        agent.set_mission(now, m.clone());
                        self.waypoints_added += m.waypoints.len();
                        self.hold = None;
                    }
                    Control::Pause => {
                        if self.hold != Some(OperatorHold::Stopped) {
                            self.hold = Some(OperatorHold::Paused);
                        }
                    }
                    Control::Stop => self.hold = Some(OperatorHold::Stopped),
                    Control::Resume => self.hold = None,
                }
                self.applied.push(c);
            }
        }
        if self.hold.is_some() {
            agent.ingest(now);
            DriveCommand::STOP
        } else {
            agent.tick(now)
        }
    }
}
