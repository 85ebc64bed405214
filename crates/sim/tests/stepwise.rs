//! The step-wise API as the autonomy loop uses it: commands in, host-timed outputs and labelled
//! points out.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_sim::builtin::builtin;
use lidarnav_sim::{Channel, DriveCommand, Sim, SimOptions};

#[test]
fn commands_drive_and_points_are_labelled() {
    let mut sc = builtin("square", 1).unwrap();
    sc.sensors.lidar_range_sigma_m = 0.0;
    let opts = SimOptions {
        collect_points: true,
        ..Default::default()
    };
    let mut sim = Sim::new(&sc, opts).unwrap();
    let start = sim.true_pose().translation;
    let mut outs = Vec::new();
    let mut last_host = i64::MIN;
    for _ in 0..100 {
        let o = sim
            .step(DriveCommand {
                steer_rad: 0.2,
                speed_mps: 1.5,
            })
            .unwrap();
        // whatever a step returns was received by the host before the step's end
        let now = sim.host_time(sim.time()).0;
        for x in &o {
            assert!(x.log_time.0 <= now && x.log_time.0 >= last_host);
            last_host = x.log_time.0;
        }
        outs.extend(o);
    }
    assert!((sim.time() - 1.0).abs() < 1e-12);
    let moved = (sim.true_pose().translation - start).length();
    // accelerating at 1.5 m/s² for 1 s: 0.75 m
    assert!((moved - 0.75).abs() < 0.02, "{moved}");
    let pts = sim.take_points();
    let returns = sim.stats().lidar_returns as usize;
    // points of the packet still being filled are collected but not yet sent
    assert!(pts.len() >= returns && pts.len() - returns <= 384);
    for p in &pts {
        let d = sim.world().surface_distance(p.id, p.world, p.time).unwrap();
        assert!(d < 2e-3, "point off its surface by {d}");
    }
    assert!(pts.iter().any(|p| p.id == 1), "the trash bin is in view");
    assert!(outs.iter().any(|o| o.channel == Channel::GnssSerial));
}
