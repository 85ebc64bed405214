//! The Foxglove topics of a run: what `run.mcap` records and the live Foxglove stream
//! (`--foxglove`) sends, built once at one cadence so the two cannot differ. Frame `map` is
//! the map frame (the scenario's, or the output frame of georeferencing); `base_link` is the
//! rover body.
use lidarnav_autonomy::Agent;
use lidarnav_core::{CloudPoint, DQuat, DVec3, HostTime, Pose3};
use lidarnav_record::foxglove::{FoxgloveMessage, FoxgloveSchema};

pub const TOPIC_POSE: &str = "/lidarnav/pose";
pub const TOPIC_TRUE_POSE: &str = "/lidarnav/true_pose";
pub const TOPIC_TF: &str = "/tf";
pub const TOPIC_PLAN: &str = "/lidarnav/plan";
pub const TOPIC_POINTS: &str = "/lidarnav/points";
pub const TOPIC_MAP: &str = "/lidarnav/map";

/// One topic of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Topic {
    /// The pose estimate, 20 Hz.
    Pose,
    /// The simulator's true pose (simulated runs), 20 Hz.
    TruePose,
    /// `map` → `base_link` from the estimate, 20 Hz.
    Tf,
    /// The plan, when a new one is adopted.
    Plan,
    /// A revolution of georeferenced points, every 0.5 s.
    Points,
    /// The centres of the map's occupied voxels, every second.
    Map,
}

impl Topic {
    /// The topics of a simulated run (experiments, demo).
    pub const SIMULATED: [Topic; 6] = [
        Topic::Pose,
        Topic::Tf,
        Topic::TruePose,
        Topic::Plan,
        Topic::Points,
        Topic::Map,
    ];
    /// The topics of `lidarnav run`'s survey (no truth; no plan: it drives nothing).
    pub const SURVEY: [Topic; 4] = [Topic::Pose, Topic::Tf, Topic::Points, Topic::Map];

    pub fn name(self) -> &'static str {
        match self {
            Topic::Pose => TOPIC_POSE,
            Topic::TruePose => TOPIC_TRUE_POSE,
            Topic::Tf => TOPIC_TF,
            Topic::Plan => TOPIC_PLAN,
            Topic::Points => TOPIC_POINTS,
            Topic::Map => TOPIC_MAP,
        }
    }

    pub fn schema(self) -> FoxgloveSchema {
        match self {
            Topic::Pose | Topic::TruePose => FoxgloveSchema::PoseInFrame,
            Topic::Tf => FoxgloveSchema::FrameTransform,
            Topic::Plan => FoxgloveSchema::PosesInFrame,
            Topic::Points | Topic::Map => FoxgloveSchema::PointCloud,
        }
    }
}

/// What the loop shows after a step (a control tick, or a processed message of `run`).
pub struct TopicView<'a> {
    /// The run's clock, s (simulation time, or host seconds).
    pub t: f64,
    /// The host clock (the messages' log time and stamp).
    pub host: HostTime,
    pub agent: &'a Agent,
    /// The georeferenced points of this step (map frame).
    pub new_points: &'a [CloudPoint],
    /// A new plan was adopted in this step.
    pub plan_changed: bool,
    /// The simulator's true body pose (simulated runs).
    pub true_pose: Option<Pose3>,
}

/// The cadence of the topics.
pub struct Cadence {
    last_pose_t: f64,
    last_cloud_t: f64,
    last_map_t: f64,
    rev: Vec<CloudPoint>,
}

impl Default for Cadence {
    fn default() -> Self {
        Cadence {
            last_pose_t: f64::NEG_INFINITY,
            last_cloud_t: f64::NEG_INFINITY,
            last_map_t: f64::NEG_INFINITY,
            rev: Vec::new(),
        }
    }
}

impl Cadence {
    /// Hands `out` the messages due after this step, in a fixed order (pose, transform,
    /// truth, plan, points, map). Topics `wanted` refuses are not built (the cadence runs on
    /// all the same).
    pub fn step(
        &mut self,
        v: &TopicView,
        wanted: &dyn Fn(Topic) -> bool,
        out: &mut dyn FnMut(Topic, FoxgloveMessage) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        let id = Pose3::new(DQuat::IDENTITY, DVec3::ZERO);
        // poses at 20 Hz: the estimate (and its transform), the truth beside it
        if v.t - self.last_pose_t >= 0.05 {
            self.last_pose_t = v.t;
            if let Some((_, p)) = v.agent.pose() {
                if wanted(Topic::Pose) {
                    out(Topic::Pose, FoxgloveMessage::pose(v.host, "map", &p))?;
                }
                if wanted(Topic::Tf) {
                    let m = FoxgloveMessage::transform(v.host, "map", "base_link", &p);
                    out(Topic::Tf, m)?;
                }
            }
            if let Some(t) = &v.true_pose {
                if wanted(Topic::TruePose) {
                    out(Topic::TruePose, FoxgloveMessage::pose(v.host, "map", t))?;
                }
            }
        }
        if v.plan_changed && wanted(Topic::Plan) {
            if let Some(plan) = v.agent.plan() {
                let z = v.agent.pose().map_or(0.0, |(_, p)| p.translation.z);
                let poses: Vec<Pose3> = plan
                    .poses()
                    .iter()
                    .map(|q| Pose3::new(DQuat::from_rotation_z(q.yaw), DVec3::new(q.x, q.y, z)))
                    .collect();
                out(Topic::Plan, FoxgloveMessage::poses(v.host, "map", &poses))?;
            }
        }
        // one revolution of georeferenced points every 0.5 s
        if v.t - self.last_cloud_t >= 0.4 {
            self.rev.extend_from_slice(v.new_points);
        }
        if v.t - self.last_cloud_t >= 0.5 && !self.rev.is_empty() {
            self.last_cloud_t = v.t;
            if wanted(Topic::Points) {
                out(
                    Topic::Points,
                    FoxgloveMessage::cloud(v.host, "map", &id, &self.rev),
                )?;
            }
            self.rev.clear();
        }
        // the occupied voxels of the map (centres) every second
        if v.t - self.last_map_t >= 1.0 {
            self.last_map_t = v.t;
            if wanted(Topic::Map) {
                let pts = occupied_centres(v.agent);
                out(Topic::Map, FoxgloveMessage::cloud(v.host, "map", &id, &pts))?;
            }
        }
        Ok(())
    }
}

/// The centres of the map's occupied leaves.
pub fn occupied_centres(agent: &Agent) -> Vec<CloudPoint> {
    let tree = agent.tree();
    let res = tree.resolution();
    tree.leaves()
        .filter(|l| tree.is_occupied_log_odds(l.log_odds))
        .map(|l| {
            let v = lidarnav_collision::octomap::voxel_index(l.min_key);
            let h = f64::from(l.span()) / 2.0;
            CloudPoint {
                x: ((f64::from(v[0]) + h) * res) as f32,
                y: ((f64::from(v[1]) + h) * res) as f32,
                z: ((f64::from(v[2]) + h) * res) as f32,
                ..Default::default()
            }
        })
        .collect()
}
