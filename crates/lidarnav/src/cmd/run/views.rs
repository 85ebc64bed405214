//! The live views of `lidarnav run`: the ground station (`--gcs`) and the Foxglove stream
//! (`--foxglove`), fed from the pipeline after each processed message. Both only take short
//! locks: nothing here waits for a client.
use lidarnav_core::CloudPoint;
use lidarnav_live::liveness::{HealthEvent, HealthKind};
use lidarnav_live::RawMessage;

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
}

impl Views {
    /// Starts what is asked for (the command line first, then `[gcs]`).
    pub fn start(
        gcs: &GcsServeArgs,
        fox: &FoxgloveArgs,
        area: [[f64; 2]; 2],
        voxel_size_m: f64,
    ) -> anyhow::Result<Views> {
        Ok(Views {
            // a survey drives nothing: the ground station refuses commands and says why
            gcs: crate::gcs::start(gcs, area, voxel_size_m, false)?,
            fox: crate::foxglove::start(fox, &Topic::SURVEY)?,
            cadence: Cadence::default(),
            last_gcs_t: f64::NEG_INFINITY,
            points: Vec::new(),
        })
    }

    /// After the pipeline processed `m`.
    pub fn step(&mut self, p: &Pipeline, m: &RawMessage) {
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
                // a survey takes no command: the server refuses them (409) and says why
                g.bridge.observe(&LoopView {
                    t,
                    host: m.log_time,
                    agent: &p.agent,
                    new_points: &self.points,
                    true_pose: None,
                    command_speed_mps: 0.0,
                    hold: None,
                    applied: &[],
                    survey: true,
                });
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
