//! Automatic estimation of the IMU-to-RTK heading misalignment.
//!
//! While the rover drives straight, the direction of its RTK track (course over ground) is its
//! true heading; the IMU's heading differs from it by the misalignment. The estimator cuts the
//! drive into straight segments (yaw rate and heading change small, moving), compares each
//! segment's chord direction with the mean IMU heading along it, and combines the segments
//! weighted by their uncertainty (chord: `√2·σ_rtk / length`; IMU: the heading scatter over √n).
//! The lever arm does not matter: on a straight segment it adds the same vector to every fix.
//! Reversing is recognised (course and heading opposite) and folded back, so the estimate is
//! limited to ±90°.
use crate::config::MisalignmentConfig;
use lidarnav_core::{geom::wrap_angle, DVec3};
use serde::{Deserialize, Serialize};

/// One straight stretch.
#[derive(Clone, Copy, Debug)]
struct Segment {
    t0: f64,
    p0: DVec3,
    t1: f64,
    p1: DVec3,
    ref_heading: f64,
    n: u64,
    sum_sin: f64,
    sum_cos: f64,
}

impl Segment {
    fn start(t: f64, p: DVec3, heading: f64) -> Self {
        Segment {
            t0: t,
            p0: p,
            t1: t,
            p1: p,
            ref_heading: heading,
            n: 1,
            sum_sin: heading.sin(),
            sum_cos: heading.cos(),
        }
    }
    fn length(&self) -> f64 {
        let d = self.p1 - self.p0;
        (d.x * d.x + d.y * d.y).sqrt()
    }
}

/// A finished segment's contribution: misalignment in the ENU-yaw sense (IMU yaw − true yaw)
/// and its variance (rad²).
#[derive(Clone, Copy, Debug)]
struct Contribution {
    m_enu: f64,
    var: f64,
    length: f64,
}

/// The estimator's result.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MisalignmentEstimate {
    /// IMU heading − true heading, compass sense (clockwise positive), degrees.
    pub heading_deg: f64,
    /// Standard uncertainty, degrees.
    pub sigma_deg: f64,
    /// Straight driving that went into it, m.
    pub straight_m: f64,
    pub segments: u32,
}

/// Streams of (time, antenna position, IMU body heading, yaw rate) in; the estimate out.
#[derive(Clone, Debug)]
pub struct MisalignmentEstimator {
    cfg: MisalignmentConfig,
    current: Option<Segment>,
    done: Vec<Contribution>,
    history: std::collections::VecDeque<(f64, f64)>,
}

impl MisalignmentEstimator {
    pub fn new(cfg: MisalignmentConfig) -> Self {
        MisalignmentEstimator {
            cfg,
            current: None,
            done: Vec::new(),
            history: std::collections::VecDeque::new(),
        }
    }

    /// One fixed-RTK antenna position (ENU, m) at time `t` (s) with the IMU's (uncorrected)
    /// heading of the body's forward axis at that time, ENU yaw (rad, counter-clockwise from
    /// east). The yaw rate is taken over the last half second of pushes (RTK epochs), where it is
    /// far less noisy than between two IMU records.
    pub fn push(&mut self, t: f64, p: DVec3, imu_yaw: f64) {
        // yaw rate over the last ~0.5 s of epochs
        while self.history.front().is_some_and(|&(t0, _)| t - t0 > 1.0) {
            self.history.pop_front();
        }
        let base = self
            .history
            .iter()
            .rev()
            .find(|&&(t0, _)| t - t0 >= 0.5)
            .or(self.history.front())
            .copied();
        let yaw_rate = match base {
            Some((t0, y0)) if t - t0 >= 0.05 => wrap_angle(imu_yaw - y0) / (t - t0),
            _ => f64::INFINITY,
        };
        if self.history.back().is_none_or(|&(t0, _)| t > t0) {
            self.history.push_back((t, imu_yaw));
        }
        let straight = yaw_rate.abs() <= self.cfg.max_yaw_rate_dps.to_radians();
        let max_dh = self.cfg.max_heading_change_deg.to_radians();
        if let Some(seg) = &mut self.current {
            let dt = t - seg.t1;
            let fits = straight
                && dt > 0.0
                && dt < 1.0
                && wrap_angle(imu_yaw - seg.ref_heading).abs() <= max_dh;
            if fits {
                seg.t1 = t;
                seg.p1 = p;
                seg.n += 1;
                seg.sum_sin += imu_yaw.sin();
                seg.sum_cos += imu_yaw.cos();
                return;
            }
            if dt <= 0.0 {
                return;
            }
            self.close();
        }
        if straight {
            self.current = Some(Segment::start(t, p, imu_yaw));
        }
    }

    /// Ends the current segment (a turn, a gap, or the end of the data).
    pub fn close(&mut self) {
        if let Some(seg) = self.current.take() {
            if let Some(c) = self.contribution(&seg) {
                self.done.push(c);
            }
        }
    }

    fn contribution(&self, seg: &Segment) -> Option<Contribution> {
        let length = seg.length();
        let dur = seg.t1 - seg.t0;
        if length < self.cfg.min_segment_m || dur <= 0.0 || length / dur < self.cfg.min_speed_mps {
            return None;
        }
        let d = seg.p1 - seg.p0;
        let mut course = d.y.atan2(d.x);
        let n = seg.n as f64;
        let mean = seg.sum_sin.atan2(seg.sum_cos);
        let rbar = (seg.sum_sin.powi(2) + seg.sum_cos.powi(2)).sqrt() / n;
        let heading_var = (-2.0 * rbar.clamp(1e-12, 1.0).ln()).max(0.0);
        let mut m = wrap_angle(mean - course);
        if m.abs() > std::f64::consts::FRAC_PI_2 {
            // reversing
            course = wrap_angle(course + std::f64::consts::PI);
            m = wrap_angle(mean - course);
        }
        let chord_var = 2.0 * (self.cfg.rtk_sigma_m / length).powi(2);
        Some(Contribution {
            m_enu: m,
            var: chord_var + heading_var / n,
            length,
        })
    }

    /// The combined estimate of finished segments and the current one, if any contributes.
    pub fn estimate(&self) -> Option<MisalignmentEstimate> {
        let cur = self.current.as_ref().and_then(|s| self.contribution(s));
        let all: Vec<Contribution> = self.done.iter().copied().chain(cur).collect();
        if all.is_empty() {
            return None;
        }
        // weighted circular mean
        let (mut ws, mut wc, mut wsum, mut len) = (0.0, 0.0, 0.0, 0.0);
        for c in &all {
            let w = 1.0 / c.var.max(1e-12);
            ws += w * c.m_enu.sin();
            wc += w * c.m_enu.cos();
            wsum += w;
            len += c.length;
        }
        let m = ws.atan2(wc);
        let mut var = 1.0 / wsum;
        if all.len() >= 2 {
            // the scatter between segments, if larger than their stated uncertainty
            let chi: f64 = all
                .iter()
                .map(|c| wrap_angle(c.m_enu - m).powi(2) / c.var.max(1e-12))
                .sum::<f64>()
                / (all.len() - 1) as f64;
            var *= chi.max(1.0);
        }
        Some(MisalignmentEstimate {
            // compass sense is the opposite of ENU yaw
            heading_deg: -m.to_degrees(),
            sigma_deg: var.sqrt().to_degrees(),
            straight_m: len,
            segments: all.len() as u32,
        })
    }

    /// The estimate once it is good enough to apply (enough straight driving, small uncertainty).
    pub fn converged(&self) -> Option<MisalignmentEstimate> {
        self.estimate().filter(|e| {
            e.straight_m >= self.cfg.min_straight_m && e.sigma_deg <= self.cfg.max_sigma_deg
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// Straight drives in several directions with a known misalignment; noise on both sensors.
    #[test]
    fn recovers_misalignment_from_straight_drives() {
        for truth_deg in [-12.0f64, 0.0, 7.5, 12.0] {
            let mut e = MisalignmentEstimator::new(MisalignmentConfig::default());
            let mut rng = ChaCha8Rng::seed_from_u64(9);
            let pos = Normal::new(0.0, 0.015).unwrap();
            let head = Normal::new(0.0, 0.2f64.to_radians()).unwrap();
            let mut t = 0.0;
            let mut p = DVec3::new(5.0, -3.0, 0.0);
            for (yaw_deg, secs) in [(170.0f64, 10.0), (-95.0, 8.0)] {
                let yaw = yaw_deg.to_radians();
                for _ in 0..(secs as usize * 10) {
                    t += 0.1;
                    p += DVec3::new(yaw.cos(), yaw.sin(), 0.0) * 0.15;
                    let noisy = p + DVec3::new(pos.sample(&mut rng), pos.sample(&mut rng), 0.0);
                    // compass misalignment m: IMU ENU yaw = true yaw − m
                    let imu = wrap_angle(yaw - truth_deg.to_radians() + head.sample(&mut rng));
                    e.push(t, noisy, imu);
                }
                // a turn in between
                t += 0.1;
                e.push(t, p, 1.0);
            }
            let est = e.converged().expect("converged");
            assert!(
                (est.heading_deg - truth_deg).abs() < 3.0 * est.sigma_deg + 0.05,
                "{truth_deg}: {est:?}"
            );
            assert!((est.heading_deg - truth_deg).abs() < 0.5, "{est:?}");
            assert_eq!(est.segments, 2);
            assert!(est.straight_m > 24.0 && est.straight_m < 27.1, "{est:?}");
        }
    }

    #[test]
    fn reversing_is_folded_back_and_short_or_slow_segments_ignored() {
        let mut e = MisalignmentEstimator::new(MisalignmentConfig::default());
        // reversing along +x with the nose pointing −x… heading (π) and course (0) opposite
        for i in 0..60 {
            let t = i as f64 * 0.1;
            e.push(
                t,
                DVec3::new(i as f64 * 0.1, 0.0, 0.0),
                std::f64::consts::PI - 0.1,
            );
        }
        let est = e.estimate().expect("estimate");
        assert!(
            (est.heading_deg - 0.1f64.to_degrees()).abs() < 1e-6,
            "{est:?}"
        );
        // standing still contributes nothing
        let mut s = MisalignmentEstimator::new(MisalignmentConfig::default());
        for i in 0..100 {
            s.push(i as f64 * 0.1, DVec3::ZERO, 0.3);
        }
        assert!(s.estimate().is_none());
        assert!(s.converged().is_none());
    }
}
