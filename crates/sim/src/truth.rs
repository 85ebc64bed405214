//! Reading the ground truth back: the pose track and the LiDAR clock, from a run's outputs or
//! from the JSON records of a recording.
use crate::sim::{Channel, Payload, SensorOutput};
use lidarnav_core::{DQuat, DVec3, Pose3};

/// The true body pose over simulation time, from `/truth/pose` records.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PoseTrack {
    /// (simulation time s, body → ENU pose), increasing in time.
    pub samples: Vec<(f64, Pose3)>,
}

impl PoseTrack {
    /// Adds one `/truth/pose` JSON record; returns false if it is not one.
    pub fn push_json(&mut self, v: &serde_json::Value) -> bool {
        let num = |k: &str, i: usize| v.get(k).and_then(|a| a.get(i)).and_then(|x| x.as_f64());
        let (Some(t), Some(px), Some(py), Some(pz)) = (
            v.get("t").and_then(|x| x.as_f64()),
            num("position", 0),
            num("position", 1),
            num("position", 2),
        ) else {
            return false;
        };
        let (Some(qx), Some(qy), Some(qz), Some(qw)) = (
            num("quaternion_xyzw", 0),
            num("quaternion_xyzw", 1),
            num("quaternion_xyzw", 2),
            num("quaternion_xyzw", 3),
        ) else {
            return false;
        };
        if self.samples.last().is_some_and(|(tl, _)| *tl >= t) {
            return false;
        }
        self.samples.push((
            t,
            Pose3::new(
                DQuat::from_xyzw(qx, qy, qz, qw).normalize(),
                DVec3::new(px, py, pz),
            ),
        ));
        true
    }

    /// The track of a run's outputs.
    pub fn from_outputs(outs: &[SensorOutput]) -> PoseTrack {
        let mut p = PoseTrack::default();
        for o in outs {
            if let (Channel::TruthPose, Payload::Json(v)) = (o.channel, &o.payload) {
                p.push_json(v);
            }
        }
        p
    }

    /// The pose at simulation time `t` (linear / slerp between samples), `None` outside.
    pub fn at(&self, t: f64) -> Option<Pose3> {
        let s = &self.samples;
        let i = s.partition_point(|(ts, _)| *ts <= t);
        if i == 0 || i >= s.len() {
            return s
                .last()
                .filter(|(tl, _)| (*tl - t).abs() < 1e-9)
                .map(|x| x.1);
        }
        let (t0, a) = s[i - 1];
        let (t1, b) = s[i];
        let f = (t - t0) / (t1 - t0);
        Some(Pose3::new(
            a.rotation.slerp(b.rotation, f),
            a.translation.lerp(b.translation, f),
        ))
    }
}

/// The LiDAR's clock as the simulation set it (from `/truth/setup` → `lidar`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LidarClock {
    pub powered_for_s: f64,
    pub drift_ppm: f64,
    pub reset_s: Option<f64>,
}

impl LidarClock {
    /// From the `/truth/setup` record.
    pub fn from_setup(v: &serde_json::Value) -> Option<LidarClock> {
        let l = v.get("lidar")?;
        Some(LidarClock {
            powered_for_s: l.get("powered_for_s")?.as_f64()?,
            drift_ppm: l.get("clock_drift_ppm")?.as_f64()?,
            reset_s: l.get("clock_reset_s").and_then(|x| x.as_f64()),
        })
    }

    /// Simulation time of a sensor time (s past the top of the hour), before any reset and
    /// within the first hour of the sensor's clock.
    pub fn sim_time(&self, sensor_s: f64) -> f64 {
        sensor_s / (1.0 + self.drift_ppm * 1e-6) - self.powered_for_s
    }
}
