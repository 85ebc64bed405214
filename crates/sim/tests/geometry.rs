//! Points decoded from a simulated recording, put into the world with the true poses, lie on
//! the surfaces they are labelled with, within the configured range noise.
#![allow(clippy::unwrap_used, clippy::expect_used)]
mod common;
use common::*;
use lidarnav_core::DVec3;
use lidarnav_sim::truth::{LidarClock, PoseTrack};
use lidarnav_sim::{Channel, World};
use lidarnav_velodyne::{Decoder, DecoderConfig};

/// Per decoded point: distance to the labelled surface, and the range residual (measured range
/// minus the range to the surface along the same laser ray, cast from the true pose).
fn residuals(sigma: f64, name: &str, secs: f64) -> (Vec<f64>, Vec<f64>) {
    let mut sc = scenario(name);
    sc.sensors.lidar_range_sigma_m = sigma;
    let (outs, _) = run(&sc, secs, 11);
    let world = World::new(&sc);
    let track = PoseTrack::from_outputs(&outs);
    let setup = json(&outs, Channel::TruthSetup)[0];
    let clock = LidarClock::from_setup(setup).unwrap();
    let lidar = sc.rover.mounts.lidar.pose();
    let mut dec = Decoder::new(DecoderConfig::default());
    let data = raw(&outs, Channel::LidarData);
    let labels = json(&outs, Channel::TruthLabels);
    let mut res = Vec::new();
    let mut range_res = Vec::new();
    let cal = lidarnav_velodyne::Calibration::vlp16_default();
    for (pkt, lab) in data.iter().zip(&labels) {
        let mut pts = Vec::new();
        dec.decode(pkt, 0.0, &mut pts).unwrap();
        let ids: Vec<i64> = lab["ids"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_i64().unwrap())
            .collect();
        let mut it = pts.iter();
        for id in ids.iter().filter(|i| **i >= 0) {
            let p = it.next().unwrap();
            let t = clock.sim_time(p.time);
            let Some(body) = track.at(t) else { continue };
            let sensor = body.compose(&lidar);
            let w = sensor.transform_point(DVec3::new(p.x as f64, p.y as f64, p.z as f64));
            res.push(world.surface_distance(*id as u16, w, t).unwrap());
            // the laser's origin: its vertical offset along the beam's normal
            let l = &cal.lasers[p.laser_id as usize];
            let (se, ce) = l.vert_correction.sin_cos();
            let az = (p.azimuth as f64).to_radians();
            let o_s = DVec3::new(-se * az.cos(), se * az.sin(), ce) * l.vert_offset_correction;
            let o = sensor.transform_point(o_s);
            let d = (w - o).normalize();
            if let Some(h) = world.raycast(o, d, 150.0, t) {
                if h.id == *id as u16 {
                    range_res.push((w - o).length() - h.t);
                }
            }
        }
        assert!(it.next().is_none());
    }
    (res, range_res)
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

#[test]
fn noise_free_points_lie_on_their_surfaces() {
    // the mission drives and turns: motion within a revolution must be undone per firing
    let (mut r, rr) = residuals(0.0, "benches", 3.0);
    assert!(r.len() > 300_000, "{}", r.len());
    assert!(rr.len() as f64 > 0.95 * r.len() as f64);
    r.sort_by(f64::total_cmp);
    let p99 = r[r.len() * 99 / 100];
    // 2 mm range quantisation, f32 points, 0.01° azimuth rounding at up to 20 m
    assert!(p99 < 0.006, "99th percentile {p99}");
    assert!(rms(&r) < 0.003, "rms {}", rms(&r));
    assert!(rms(&rr) < 0.004, "range rms {}", rms(&rr));
}

#[test]
fn noisy_points_lie_within_the_configured_noise() {
    let sigma = 0.03;
    let (r, rr) = residuals(sigma, "square", 1.0);
    // along the ray the residual is the range noise itself
    let range_rms = rms(&rr);
    assert!(
        (range_rms - sigma).abs() < 0.1 * sigma,
        "range rms {range_rms}"
    );
    let mean = rr.iter().sum::<f64>() / rr.len() as f64;
    assert!(mean.abs() < 0.002, "range bias {mean}");
    // the distance to the surface is that error projected on the normal: at most σ
    assert!(rms(&r) < sigma, "surface rms {}", rms(&r));
    let within = r.iter().filter(|x| **x < 4.0 * sigma).count();
    assert!(within as f64 > 0.999 * r.len() as f64);
}
