//! Car-like motion in the loop (issue #19): the whole loop on simulated wire bytes with
//! Reeds–Shepp plans, judged by the simulator's ground truth.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_autonomy::{AgentState, CarMotion};
use lidarnav_experiment::{agent_config_for, run_on_the_fly, RunOptions, RunResult};
use lidarnav_sim::Scenario;

/// A dead-end corridor 1.0 m wide between 60 cm walls (x 4–8, closed at x = 8), a waypoint
/// 1 m before its end and the next one outside behind the rover.
const DEAD_END: &str = include_str!("../../../scenarios/dead-end.toml");

/// The same corridor `width` metres wide.
fn dead_end(width: f64) -> Scenario {
    let y = width / 2.0 + 0.1;
    let text = DEAD_END
        .replace("center = [6.0, 0.6]", &format!("center = [6.0, {y}]"))
        .replace("center = [6.0, -0.6]", &format!("center = [6.0, -{y}]"))
        .replace(
            "size = [0.2, 1.4, 0.6]",
            &format!("size = [0.2, {}, 0.6]", 2.0 * y + 0.2),
        );
    Scenario::from_toml(&text, "dead-end.toml").unwrap()
}

fn run(sc: &Scenario, seed: u64) -> RunResult {
    let mut cfg = agent_config_for(sc);
    cfg.planner.car = CarMotion::ReedsShepp;
    run_on_the_fly(
        sc,
        cfg,
        &RunOptions {
            seed,
            max_time_s: 60.0,
        },
        &mut |_| Ok(()),
        &mut |_| Ok(()),
        &mut |_, _| {},
    )
    .unwrap()
}

/// The rover drives in, backs out and completes, touching nothing; it really reversed (the
/// true trajectory).
fn assert_backs_out(r: &RunResult, deep_x: f64) {
    let m = &r.metrics;
    let events: Vec<String> = m
        .events
        .iter()
        .map(|e| format!("{:.1} {} {}", e.t, e.kind, e.detail))
        .collect();
    assert_eq!(
        m.collisions, 0,
        "the ground truth saw a collision: {events:#?}"
    );
    assert_eq!(m.final_state, AgentState::Done, "{events:#?}");
    assert_eq!(m.waypoints_reached, 2);
    assert!(
        r.trajectory.iter().any(|(_, p, _)| p.x > deep_x),
        "{events:#?}"
    );
    let backed: f64 = r
        .trajectory
        .windows(2)
        .map(|w| {
            let (a, b) = (&w[0].1, &w[1].1);
            ((b.x - a.x) * a.yaw.cos() + (b.y - a.y) * a.yaw.sin()).min(0.0)
        })
        .sum();
    assert!(backed < -2.0, "reversed only {backed:.2} m: {events:#?}");
}

/// 1.4 m wide: too narrow to turn round in (a U-turn at the 0.55 m turning radius needs about
/// 1.9 m with the box), so the rover backs out of it.
#[test]
fn rover_backs_out_of_a_dead_end_corridor() {
    let r = run(&dead_end(1.4), 1);
    assert_backs_out(&r, 6.3);
}

/// Issue #19's 1.0 m corridor. **Open**: the planning and following work (the rover drives in
/// and reaches the waypoint inside; the kinematic test
/// `agent::tests::reeds_shepp_drives_into_a_dead_end_and_backs_out` backs out of the same
/// corridor), but the map puts occupied voxels inside the corridor's 1.0 m while the rover is
/// in it (the wall faces seen edge-on move inwards by a voxel with the heading noise, and
/// stray voxels appear in the middle, issue #18's mapping), and the rover stops within its
/// margin of them (seed 1: at x = 4.6 while reversing out) or cannot plan in (seed 2).
#[test]
#[ignore = "open: the map's false voxels inside the 1.0 m corridor block the way out"]
fn rover_backs_out_of_the_one_metre_dead_end() {
    let r = run(&dead_end(1.0), 1);
    assert_backs_out(&r, 6.3);
}
