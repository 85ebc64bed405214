//! A small independent simulator for the georeferencing tests: a rover drives through a walled
//! yard along a known trajectory (straight stretches and 60°/s turns, rolling and pitching), and
//! a VLP-16-like LiDAR, an IMU and an RTK receiver report what they see with their own clocks,
//! line delays, noise and faults. Ground truth is analytic: the yard's planes.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]
use lidarnav_core::geom::rpy_to_quat;
use lidarnav_core::{geodesy::enu_to_ned, DQuat, DVec3, FixMode, HostTime, Mounts, ReturnType};
use lidarnav_georef::{AttitudeSample, LidarPoint, RtkPosition, RtkSample};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Exp, Normal};

pub const HOST0_S: f64 = 1_765_000_000.0;
/// GPS time = Unix time − 315 964 800 + 18 leap seconds.
pub const GPS_MINUS_UNIX: f64 = -315_964_800.0 + 18.0;

/// The yard: ground z = 0 and four walls (planes n·p = c).
pub const PLANES: [([f64; 3], f64); 5] = [
    ([0.0, 0.0, 1.0], 0.0),
    ([1.0, 0.0, 0.0], -25.0),
    ([1.0, 0.0, 0.0], 55.0),
    ([0.0, 1.0, 0.0], -25.0),
    ([0.0, 1.0, 0.0], 55.0),
];

pub fn surface_distance(p: DVec3) -> f64 {
    PLANES
        .iter()
        .map(|(n, c)| (DVec3::from_array(*n).dot(p) - c).abs())
        .fold(f64::INFINITY, f64::min)
}

fn ray(o: DVec3, u: DVec3) -> Option<f64> {
    let mut best: Option<f64> = None;
    for (n, c) in PLANES {
        let n = DVec3::from_array(n);
        let den = n.dot(u);
        if den.abs() < 1e-9 {
            continue;
        }
        let t = (c - n.dot(o)) / den;
        if t > 0.5 && t < 100.0 && best.is_none_or(|b| t < b) {
            best = Some(t);
        }
    }
    best
}

#[derive(Clone, Debug)]
pub struct Scenario {
    pub seed: u64,
    pub duration_s: f64,
    pub speed: f64,
    pub turn_rate_dps: f64,
    /// Straight driving before the first turn, s.
    pub first_straight_s: f64,
    /// IMU heading − true heading (compass sense), degrees.
    pub misalignment_deg: f64,
    pub mounts: Mounts,
    pub range_sigma: f64,
    pub imu_sigma_deg: f64,
    pub rtk_sigma_m: f64,
    pub imu_hz: f64,
    pub rtk_hz: f64,
    pub lidar_delay_s: f64,
    pub imu_delay_s: f64,
    pub rtk_latency_s: f64,
    /// GPS-time intervals (relative s) with float RTK.
    pub float_periods: Vec<(f64, f64)>,
    /// Intervals without IMU records.
    pub imu_dropouts: Vec<(f64, f64)>,
    /// Every n-th LiDAR packet is sent twice.
    pub duplicate_every: Option<usize>,
    /// Every n-th LiDAR packet swaps places with the next.
    pub reorder_every: Option<usize>,
    /// The LiDAR restarts at this time: its clock starts again from zero.
    pub lidar_reset_at: Option<f64>,
    /// LiDAR packets per second that are simulated (each with 16 points).
    pub packets_per_s: f64,
}

impl Default for Scenario {
    fn default() -> Self {
        Scenario {
            seed: 1,
            duration_s: 30.0,
            speed: 1.5,
            turn_rate_dps: 60.0,
            first_straight_s: 16.0,
            misalignment_deg: 0.0,
            mounts: Mounts::default(),
            range_sigma: 0.02,
            imu_sigma_deg: 0.01,
            rtk_sigma_m: 0.008,
            imu_hz: 100.0,
            rtk_hz: 10.0,
            lidar_delay_s: 0.003195,
            imu_delay_s: 0.001409,
            rtk_latency_s: 0.08,
            float_periods: vec![],
            imu_dropouts: vec![],
            duplicate_every: None,
            reorder_every: None,
            lidar_reset_at: None,
            packets_per_s: 754.0,
        }
    }
}

/// One input event in arrival order.
#[derive(Clone, Debug)]
pub enum Event {
    Lidar {
        host: HostTime,
        stamp: f64,
        points: Vec<LidarPoint>,
    },
    Imu(HostTime, AttitudeSample),
    Rtk(HostTime, RtkSample),
}

impl Event {
    pub fn host(&self) -> HostTime {
        match self {
            Event::Lidar { host, .. } | Event::Imu(host, _) | Event::Rtk(host, _) => *host,
        }
    }
}

impl Scenario {
    /// Yaw rate (rad/s) at relative time t: straight, then +turn 1.5 s, straight 3 s, −turn 1.5 s,
    /// straight 3 s, …
    pub fn yaw_rate(&self, t: f64) -> f64 {
        if t < self.first_straight_s {
            return 0.0;
        }
        let w = self.turn_rate_dps.to_radians();
        let c = (t - self.first_straight_s) % 9.0;
        if c < 1.5 {
            w
        } else if (4.5..6.0).contains(&c) {
            -w
        } else {
            0.0
        }
    }

    /// True body poses (rotation, position) on a grid of `dt` s, integrated exactly (the yaw
    /// rate is constant within each step; its switching times lie on the grid).
    pub fn pose_table(&self, dt: f64) -> Vec<(DQuat, DVec3)> {
        let n = (self.duration_s / dt) as usize + 2;
        let (mut x, mut y, mut yaw) = (0.0, 0.0, 0.3f64);
        let mut v = Vec::with_capacity(n);
        for i in 0..n {
            let t = i as f64 * dt;
            let roll = 1.5f64.to_radians() * (std::f64::consts::TAU * 0.3 * t).sin();
            let pitch = 1.0f64.to_radians() * (std::f64::consts::TAU * 0.2 * t + 1.0).sin();
            v.push((rpy_to_quat(roll, pitch, yaw), DVec3::new(x, y, 0.0)));
            let w = self.yaw_rate(t + dt / 2.0);
            if w.abs() < 1e-12 {
                x += self.speed * dt * yaw.cos();
                y += self.speed * dt * yaw.sin();
            } else {
                let y1 = yaw + w * dt;
                x += self.speed / w * (y1.sin() - yaw.sin());
                y -= self.speed / w * (y1.cos() - yaw.cos());
                yaw = y1;
            }
        }
        v
    }

    fn in_any(t: f64, iv: &[(f64, f64)]) -> bool {
        iv.iter().any(|&(a, b)| t >= a && t < b)
    }

    /// Every input event, sorted by host arrival time, plus a pose table for fast truth lookups.
    pub fn events(&self) -> Vec<Event> {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        let mut ev: Vec<Event> = Vec::new();
        let host = |t: f64| HostTime::from_secs_f64(HOST0_S + t);
        let jit_l = Exp::new(1.0 / 50e-6).unwrap();
        let jit_i = Exp::new(1.0 / 100e-6).unwrap();
        let noise = Normal::new(0.0, 1.0).unwrap();
        // pose table on a 0.5 ms grid, for the LiDAR (linear interpolation error < 0.1 mm)
        let grid = 0.0005;
        let poses = self.pose_table(grid);
        let pose_at = |t: f64| {
            let f = t / grid;
            let i = (f.floor() as usize).min(poses.len() - 2);
            let a = f - i as f64;
            let (q0, p0) = poses[i];
            let (q1, p1) = poses[i + 1];
            (q0.slerp(q1, a), p0.lerp(p1, a))
        };
        let lidar = self.mounts.lidar.pose();
        let imu_mount = self.mounts.imu.pose();
        let lever = DVec3::from_array(self.mounts.antenna_xyz);
        // IMU
        let n_imu = (self.duration_s * self.imu_hz) as usize;
        let mis = DQuat::from_rotation_z(-self.misalignment_deg.to_radians());
        for i in 0..n_imu {
            let t = i as f64 / self.imu_hz;
            if Self::in_any(t, &self.imu_dropouts) {
                continue;
            }
            let (q, _) = pose_at(t);
            let s = self.imu_sigma_deg.to_radians();
            let err = rpy_to_quat(
                noise.sample(&mut rng) * s,
                noise.sample(&mut rng) * s,
                noise.sample(&mut rng) * s,
            );
            let q_imu = err * mis * q * imu_mount.rotation;
            let a = AttitudeSample {
                gps_time_s: HOST0_S + t + GPS_MINUS_UNIX,
                q_enu_imu: q_imu.normalize(),
            };
            ev.push(Event::Imu(
                host(t + self.imu_delay_s + jit_i.sample(&mut rng)),
                a,
            ));
        }
        // RTK: baseline to a base at the ENU origin
        let n_rtk = (self.duration_s * self.rtk_hz) as usize;
        for k in 0..n_rtk {
            let t = k as f64 / self.rtk_hz;
            let (q, p) = pose_at(t);
            let float = Self::in_any(t, &self.float_periods);
            let (sh, sv) = if float {
                (0.25, 0.4)
            } else {
                (self.rtk_sigma_m, self.rtk_sigma_m * 1.5)
            };
            let ant = p
                + q * lever
                + DVec3::new(
                    noise.sample(&mut rng) * sh,
                    noise.sample(&mut rng) * sh,
                    noise.sample(&mut rng) * sv,
                );
            let r = RtkSample {
                gps_time_s: HOST0_S + t + GPS_MINUS_UNIX,
                position: RtkPosition::BaselineNed(enu_to_ned(ant.to_array())),
                fix: if float {
                    FixMode::FloatRtk
                } else {
                    FixMode::FixedRtk
                },
            };
            ev.push(Event::Rtk(
                host(t + self.rtk_latency_s + rng.gen_range(0.0..0.02)),
                r,
            ));
        }
        // LiDAR
        let n_pkt = (self.duration_s * self.packets_per_s) as usize;
        let mut lidar_events = Vec::with_capacity(n_pkt);
        let lidar_clock0 = 3590.0; // wraps at 10 s
        for pk in 0..n_pkt {
            let tp = pk as f64 / self.packets_per_s;
            let seq = (pk % 24) as f64;
            let clock = |t: f64| match self.lidar_reset_at {
                Some(r) if t >= r => t - r,
                _ => (lidar_clock0 + t) % 3600.0,
            };
            let mut pts = Vec::with_capacity(16);
            for ch in 0..16u8 {
                let t = tp + seq * 55.296e-6 + ch as f64 * 2.304e-6;
                let az = (360.0 * 10.0 * t).to_radians();
                let el = (-15.0 + 2.0 * ch as f64).to_radians();
                let u_l = DVec3::new(el.cos() * az.cos(), -el.cos() * az.sin(), el.sin());
                let (q, p) = pose_at(t);
                let o = q * lidar.translation + p;
                let u = q * (lidar.rotation * u_l);
                let Some(r) = ray(o, u) else { continue };
                let rm = r + noise.sample(&mut rng) * self.range_sigma;
                let xyz = u_l * rm;
                pts.push(LidarPoint {
                    xyz: [xyz.x as f32, xyz.y as f32, xyz.z as f32],
                    intensity: ch * 10,
                    ring: ch,
                    return_type: ReturnType::Strongest,
                    time_s: clock(t),
                });
            }
            lidar_events.push(Event::Lidar {
                host: host(tp + self.lidar_delay_s + jit_l.sample(&mut rng)),
                stamp: clock(tp),
                points: pts,
            });
        }
        if let Some(n) = self.reorder_every {
            let mut i = n;
            while i + 1 < lidar_events.len() {
                // swap the contents, keep the arrival times in order
                let (a, b) = lidar_events.split_at_mut(i + 1);
                if let (Event::Lidar { host: ha, .. }, Event::Lidar { host: hb, .. }) =
                    (&mut a[i], &mut b[0])
                {
                    std::mem::swap(ha, hb);
                }
                lidar_events.swap(i, i + 1);
                i += n;
            }
        }
        if let Some(n) = self.duplicate_every {
            let mut out = Vec::with_capacity(lidar_events.len() * (n + 1) / n);
            for (i, e) in lidar_events.into_iter().enumerate() {
                if i % n == n - 1 {
                    if let Event::Lidar {
                        host,
                        stamp,
                        points,
                    } = &e
                    {
                        out.push(Event::Lidar {
                            host: host.add_secs(0.0002),
                            stamp: *stamp,
                            points: points.clone(),
                        });
                    }
                }
                out.push(e);
            }
            lidar_events = out;
        }
        ev.extend(lidar_events);
        ev.sort_by_key(|e| e.host());
        ev
    }
}

/// Runs events through a georeferencer; returns the points.
pub fn run(
    g: &mut lidarnav_georef::Georeferencer,
    events: &[Event],
) -> Vec<lidarnav_core::CloudPoint> {
    let mut out = Vec::new();
    for e in events {
        push_event(g, e, &mut out);
    }
    g.finish(&mut out);
    out
}

/// Gives one event to a georeferencer; ready points are appended to `out`.
pub fn push_event(
    g: &mut lidarnav_georef::Georeferencer,
    e: &Event,
    out: &mut Vec<lidarnav_core::CloudPoint>,
) {
    match e {
        Event::Lidar {
            host,
            stamp,
            points,
        } => g.push_lidar(*host, *stamp, points, out),
        Event::Imu(h, a) => g.push_attitude(*h, a, out),
        Event::Rtk(h, r) => g.push_rtk(*h, r, out),
    }
}

/// Relative scenario time of an output point (GPS time base).
pub fn rel_time(p: &lidarnav_core::CloudPoint) -> f64 {
    p.time - GPS_MINUS_UNIX - HOST0_S
}

pub struct Errors {
    pub n: usize,
    pub rms: f64,
    pub max: f64,
}

pub fn errors<'a>(pts: impl Iterator<Item = &'a lidarnav_core::CloudPoint>) -> Errors {
    let (mut n, mut s2, mut max) = (0usize, 0.0, 0.0f64);
    for p in pts {
        let d = surface_distance(DVec3::new(p.x as f64, p.y as f64, p.z as f64));
        n += 1;
        s2 += d * d;
        max = max.max(d);
    }
    Errors {
        n,
        rms: if n > 0 {
            (s2 / n as f64).sqrt()
        } else {
            f64::NAN
        },
        max,
    }
}
