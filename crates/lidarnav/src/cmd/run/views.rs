//! The live views of `lidarnav run`: the ground station (`--gcs`) and the Foxglove stream
//! (`--foxglove`), fed from the pipeline after each processed message. Both only take short
//! locks: nothing here waits for a client.
use lidarnav_core::CloudPoint;
use lidarnav_live::liveness::{HealthEvent, HealthKind};
use lidarnav_live::RawMessage;

use lidarnav_autonomy::AgentState;
use lidarnav_autopilot::{OperatorOrder, RoverMode};
use lidarnav_experiment::{Control, Operator, OperatorHold};
use lidarnav_gcs::{AgentStateKind, AgentStatus};

use super::drive::DrivePage;
use super::pipeline::Pipeline;
use crate::foxglove::{FoxgloveArgs, FoxgloveLive};
use crate::gcs::{Gcs, GcsServeArgs, LoopView};
use crate::topics::{Cadence, Topic, TopicView};

/// How often the ground station gets an update, s of the receive clock (the pipeline runs per
/// message: ≈ 900 a second).
const GCS_EVERY_S: f64 = 0.05;
/// Points kept for the ground station between two updates at most (a revolution).
const GCS_POINTS_MAX: usize = 40_000;

pub struct Views {
    gcs: Option<Gcs>,
    fox: Option<FoxgloveLive>,
    cadence: Cadence,
    last_gcs_t: f64,
    points: Vec<CloudPoint>,
    /// The operator's orders taken since the last update (shown as events).
    applied: Vec<Control>,
}

impl Views {
    /// Starts what is asked for (the command line first, then `[gcs]`); `drives`: an
    /// autopilot drives the rover (the ground station takes commands; a survey's refuses
    /// them and says why).
    pub fn start(
        gcs: &GcsServeArgs,
        fox: &FoxgloveArgs,
        area: [[f64; 2]; 2],
        voxel_size_m: f64,
        drives: bool,
    ) -> anyhow::Result<Views> {
        Ok(Views {
            gcs: crate::gcs::start(gcs, area, voxel_size_m, drives)?,
            fox: crate::foxglove::start(fox, &Topic::SURVEY)?,
            cadence: Cadence::default(),
            last_gcs_t: f64::NEG_INFINITY,
            points: Vec::new(),
            applied: Vec::new(),
        })
    }

    /// The operator's orders since the last call (none without a ground station).
    pub fn commands(&mut self) -> Vec<Control> {
        let Some(g) = self.gcs.as_mut() else {
            return Vec::new();
        };
        let c = g.operator.poll(0.0);
        self.applied.extend(c.iter().cloned());
        c
    }

    /// After the pipeline processed `m`; `drive`: the autopilot's drive, if any.
    pub fn step(&mut self, p: &Pipeline, m: &RawMessage, drive: Option<DrivePage>) {
        if self.gcs.is_none() && self.fox.is_none() {
            return;
        }
        let t = m.log_time.as_secs_f64();
        let fresh = p.fresh_points();
        if let Some(f) = self.fox.as_mut() {
            let view = TopicView {
                t,
                host: m.log_time,
                agent: &p.agent,
                new_points: fresh,
                plan_changed: false,
                true_pose: None,
            };
            let mut msgs = Vec::new();
            let r = self
                .cadence
                .step(&view, &|topic| f.wanted(topic), &mut |topic, msg| {
                    msgs.push((topic, msg));
                    Ok(())
                });
            if r.is_ok() {
                for (topic, msg) in &msgs {
                    f.publish(*topic, m.log_time, msg);
                }
            }
        }
        if let Some(g) = self.gcs.as_mut() {
            if self.points.len() + fresh.len() <= GCS_POINTS_MAX {
                self.points.extend_from_slice(fresh);
            }
            if t - self.last_gcs_t >= GCS_EVERY_S {
                self.last_gcs_t = t;
                let (hold, status, speed) = match &drive {
                    Some(d) => (
                        d.operator.map(|o| match o {
                            OperatorOrder::Pause => OperatorHold::Paused,
                            OperatorOrder::Stop => OperatorHold::Stopped,
                        }),
                        drive_status(d, p.agent.state()),
                        d.command_speed_mps,
                    ),
                    None => (None, None, 0.0),
                };
                g.bridge.observe(&LoopView {
                    t,
                    host: m.log_time,
                    agent: &p.agent,
                    new_points: &self.points,
                    true_pose: None,
                    command_speed_mps: speed,
                    hold,
                    applied: &self.applied,
                    // a survey takes no command: the server refuses them (409) and says why
                    survey: drive.is_none(),
                    status,
                });
                self.applied.clear();
                self.points.clear();
            }
        }
    }

    /// The sensors' health reports, as events on the page.
    pub fn health(&mut self, events: &[HealthEvent]) {
        let Some(g) = self.gcs.as_mut() else {
            return;
        };
        g.bridge.push_events(events.iter().map(|e| {
            lidarnav_gcs::Event {
                t: e.t,
                kind: lidarnav_gcs::EventKind::Sensor,
                code: match e.kind {
                    HealthKind::Silent { .. } => "silent",
                    HealthKind::Back { .. } => "back",
                    HealthKind::RtkDegraded { .. } => "rtk_degraded",
                    HealthKind::RtkFixed { .. } => "rtk_fixed",
                }
                .to_string(),
                detail: e.to_string(),
            }
        }));
    }

    /// A summary of the streams for summary.json.
    pub fn summary(&self) -> serde_json::Value {
        serde_json::json!({
            "gcs": self.gcs.as_ref().map(|g| g.stats()),
            "foxglove": self.fox.as_ref().map(FoxgloveLive::stats),
        })
    }
}

/// The page's state of a drive through the autopilot where it differs from the agent's:
/// no heartbeat yet, the operator's own mode, lidarnav's hold for a fault.
fn drive_status(d: &DrivePage, agent: &AgentState) -> Option<AgentStatus> {
    if matches!(agent, AgentState::Done) {
        return None;
    }
    let status = |state, reason: String| {
        Some(AgentStatus {
            state,
            reason: Some(reason),
        })
    };
    match (d.mode, &d.holding) {
        (None, _) => status(
            AgentStateKind::Initialising,
            "waiting for the autopilot's heartbeat".into(),
        ),
        (_, Some(r)) => status(
            AgentStateKind::Holding,
            format!("lidarnav holds the rover (autopilot HOLD): {r}"),
        ),
        (Some(RoverMode::Guided), None) => None,
        (Some(m), None) => status(
            AgentStateKind::Holding,
            format!(
                "the autopilot is in {m}: the operator has the rover (GUIDED lets lidarnav drive)"
            ),
        ),
    }
}
