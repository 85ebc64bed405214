use super::*;
use lidarnav_collision::octomap::voxel_index;

/// An agent on flat seen ground with a wall across x ∈ [1.0, 1.2] (|y| ≤ 1), free space
/// everywhere else below 1 m, and the rover's rear axle at (`x`, 0) facing the wall.
fn agent_before_a_wall(x: f64) -> (Agent, HostTime) {
    agent_in(x, [3.0, 0.0], |px, py| {
        (1.0..1.2).contains(&px) && py.abs() <= 1.0
    })
}

/// An agent at `(x, 0)` facing +x, bound for `wp`, in a 8 × 6 m map of seen floor whose
/// columns where `wall(x, y)` holds are occupied up to 0.5 m.
fn agent_in(x: f64, wp: [f64; 2], wall: impl Fn(f64, f64) -> bool) -> (Agent, HostTime) {
    agent_on_mission(x, vec![wp], wall)
}

/// [`agent_in`] with a mission of several waypoints.
fn agent_on_mission(
    x: f64,
    wps: Vec<[f64; 2]>,
    wall: impl Fn(f64, f64) -> bool,
) -> (Agent, HostTime) {
    agent_with_cells(x, wps, |px, py| Some(wall(px, py)))
}

/// [`agent_on_mission`] where `cell(x, y)` is `Some(occupied)` for a seen column, `None` for
/// one never seen (neither its floor nor anything above it: the inside of an object).
fn agent_with_cells(
    x: f64,
    wps: Vec<[f64; 2]>,
    cell: impl Fn(f64, f64) -> Option<bool>,
) -> (Agent, HostTime) {
    // the reference rover (core's defaults) in an 8 × 6 m area plus a metre, as the
    // experiments' `agent_config_for` makes it for such a scenario
    let settings = loop_settings(
        lidarnav_core::Mounts::default(),
        lidarnav_georef::BaseConfig::default(),
        0.0,
    );
    let area = lidarnav_planning::Bounds {
        xmin: -5.0,
        xmax: 5.0,
        ymin: -4.0,
        ymax: 4.0,
    };
    let mut cfg = AgentConfig::new(settings, lidarnav_core::VehicleParams::default(), area);
    cfg.follower.cruise_speed_mps = 1.0;
    let mut a = Agent::new(cfg, Mission::new(wps, 0.3).unwrap()).unwrap();
    let res = a.cfg.map.resolution_m;
    let mut cols = Vec::new();
    let n = |v: f64| (v / res).round() as i32;
    for i in n(-4.0)..n(4.0) {
        for j in n(-3.0)..n(3.0) {
            let (px, py) = ((f64::from(i) + 0.5) * res, (f64::from(j) + 0.5) * res);
            let Some(wall) = cell(px, py) else {
                cols.push((i, j));
                continue;
            };
            cols.extend(a.ground_map.add(px, py, 0.0));
            for k in 0..5 {
                let pz = (f64::from(k) + 0.5) * res;
                let key = a.tree.key_map().dpoint_to_key([px, py, pz]).unwrap();
                for _ in 0..4 {
                    a.tree.update_node_hit(key, wall, false);
                }
            }
        }
    }
    let now = HostTime::from_secs_f64(100.0);
    a.pose = Some((
        now,
        Pose3::new(lidarnav_core::DQuat::IDENTITY, DVec3::new(x, 0.0, 0.0)),
    ));
    a.tree.reset_change_detection();
    a.start_cleared = true;
    a.rebuild_columns(&mut cols);
    (a, now)
}

#[test]
fn backs_out_when_too_close_to_plan_and_never_into_anything() {
    // the box's front (0.36 m ahead of the axle) plus the 5 cm margin reaches into the wall
    let (mut a, now) = agent_before_a_wall(0.62);
    a.replan(now, false, false);
    assert!(
        matches!(&a.state, AgentState::Stopped(r) if r.is_start_in_collision()),
        "{:?}",
        a.state
    );
    let pose = a.pose2().unwrap();
    let cmd = a.back_out(now, pose);
    assert!(cmd.speed_mps < 0.0 && cmd.steer_rad == 0.0, "{cmd:?}");
    assert_eq!(a.metrics.back_outs, 1);
    // ESCAPE_M later it stops and plans again at once
    let back = Pose2::new(pose.x - ESCAPE_M, 0.0, 0.0);
    assert_eq!(a.back_out(now, back), DriveCommand::STOP);
    assert!(a.last_retry.is_none());
    // from there a plan exists
    a.pose = Some((
        now,
        Pose3::new(lidarnav_core::DQuat::IDENTITY, DVec3::new(back.x, 0.0, 0.0)),
    ));
    a.replan(now, true, false);
    assert_eq!(a.state, AgentState::Driving, "{:?}", a.events);

    // with a wall right behind as well, it does not move (no arc either way is free)
    let (mut a, now) = agent_before_a_wall(0.62);
    let mut cols = Vec::new();
    for y in [-0.7, -0.5, -0.3, -0.1, 0.1, 0.3, 0.5, 0.7] {
        let key = a.tree.key_map().dpoint_to_key([0.45, y, 0.3]).unwrap();
        for _ in 0..6 {
            a.tree.update_node_hit(key, true, false);
        }
        let v = voxel_index(key);
        cols.push((v[0], v[1]));
    }
    a.rebuild_columns(&mut cols);
    a.replan(now, false, false);
    let pose = a.pose2().unwrap();
    assert_eq!(a.back_out(now, pose), DriveCommand::STOP);
    assert_eq!(a.metrics.back_outs, 0);
    // and a rover stopped for another reason never backs
    let (mut a, now) = agent_before_a_wall(-1.0);
    a.state = AgentState::Stopped(StopReason::NoFreshPose { gap: None });
    let pose = a.pose2().unwrap();
    assert_eq!(a.back_out(now, pose), DriveCommand::STOP);
}

#[test]
fn plans_in_the_plain_margin_to_a_waypoint_too_narrow_for_the_plan_margin() {
    // a corridor 0.6 m wide (y from -0.2 to 0.4 between walls of 0.2 m voxels): the 0.4 m
    // wide box with its 5 cm safety margin fits, with the 12 cm plan margin on top
    // (0.64 m) it does not — at any yaw
    let near = |v: f64, c: f64| (v - c).abs() < 0.01;
    let (mut a, now) = agent_in(0.0, [2.8, 0.1], |px, py| {
        (1.5..3.9).contains(&px) && (near(py, -0.3) || near(py, 0.5))
    });
    assert!(a.planner.collides(Pose2::new(2.8, 0.1, 0.0)));
    assert!(!a.tight.collides(Pose2::new(2.8, 0.1, 0.0)));
    // a narrow passage takes RRT* a while: search until the first path, whatever the
    // machine's load (a short refinement, a long limit while unsolved)
    a.cfg.planner.replan_time_limit_s = 0.001;
    a.cfg.planner.replan_search_limit_s = 120.0;
    a.cfg.planner.max_iterations = 1_000_000;
    a.replan(now, false, true);
    assert_eq!(a.state, AgentState::Driving, "{:?}", a.events);
    assert!(a.plan_tight);
    let plan = a.plan.as_ref().unwrap();
    for w in plan.poses().windows(2) {
        assert!(!a.tight.motion_collides(w[0], w[1]), "{w:?}");
    }
    // 0.4 m wide (the box with its margin would touch both walls): refused, the rover stops
    // and says the waypoint is occupied
    let (mut a, now) = agent_in(0.0, [2.8, 0.1], |px, py| {
        (1.5..3.9).contains(&px) && (near(py, -0.1) || near(py, 0.5))
    });
    a.replan(now, false, false);
    assert!(
        matches!(
            &a.state,
            AgentState::Stopped(StopReason::GoalOccupied { waypoint: 1, .. })
        ),
        "{:?}",
        a.state
    );
}

#[test]
fn a_reaction_over_the_target_is_counted_and_explained() {
    let (mut a, now) = agent_before_a_wall(-1.0);
    a.replan(now, false, false);
    assert_eq!(a.state, AgentState::Driving);
    // an invalidation whose map update held returns 0.4 s old, answered at once: slow
    let t = now.as_secs_f64();
    a.event(now, EventKind::PlanInvalid, "segment 0 now collides".into());
    a.reaction_from = Some((t - 0.4, t));
    a.replan(now, true, true);
    assert_eq!(a.metrics.reaction.count_over(REACTION_TARGET_S), 1);
    let slow: Vec<_> = a
        .events
        .iter()
        .filter(|e| e.kind == EventKind::SlowReaction)
        .collect();
    assert_eq!(slow.len(), 1, "{:?}", a.events);
    assert!(
        slow[0].detail.starts_with("400 ms from the first return")
            && slow[0].detail.contains("plan_invalid → replanned"),
        "{}",
        slow[0].detail
    );
    // one within the target is counted as a sample only
    a.reaction_from = Some((t - 0.03, t));
    a.replan(now, true, true);
    assert_eq!(a.metrics.reaction.len(), 2);
    assert_eq!(
        a.events
            .iter()
            .filter(|e| e.kind == EventKind::SlowReaction)
            .count(),
        1
    );
}

/// Drives the agent's commands with the bicycle model in its own static map for up to
/// `secs`: the poses it went through, and whether it reached its mission.
fn drive_kinematic(a: &mut Agent, mut now: HostTime, secs: f64) -> (Vec<Pose2>, bool) {
    let dt = 0.05;
    a.metrics.map_updates = 1;
    let mut poses = vec![];
    let mut pose = a.pose2().unwrap();
    for _ in 0..(secs / dt) as usize {
        let cmd = a.control(now);
        a.last_cmd = cmd;
        a.speed = cmd.speed_mps.abs();
        pose = predict(pose, cmd, a.cfg.vehicle.wheelbase_m, dt);
        poses.push(pose);
        now = HostTime::from_secs_f64(now.as_secs_f64() + dt);
        a.pose = Some((
            now,
            Pose3::new(
                lidarnav_core::DQuat::from_rotation_z(pose.yaw),
                DVec3::new(pose.x, pose.y, 0.0),
            ),
        ));
        if a.state == AgentState::Done {
            return (poses, true);
        }
    }
    (poses, false)
}

#[test]
fn turns_round_by_reversing_where_a_forward_u_turn_would_hit() {
    // a wall across the way 0.9 m ahead (x from 1.3 m): the rover's forward U-turn (0.55 m
    // turning radius at full lock, the box 0.36 m ahead of the axle) cannot clear it, and the
    // goal is 2.5 m behind; the rover turns round by reversing and never touches the wall
    let wall = |px: f64, py: f64| (1.3..1.5).contains(&px) && py.abs() <= 2.5;
    let (mut a, now) = agent_in(0.4, [-2.2, 0.2], wall);
    a.replan(now, false, false);
    assert_eq!(a.state, AgentState::Driving, "{:?}", a.events);
    let (poses, done) = drive_kinematic(&mut a, now, 60.0);
    let kinds: Vec<String> = a
        .events
        .iter()
        .map(|e| format!("{} {}", e.kind, e.detail))
        .collect();
    assert!(done, "not at the goal: {:?}, {kinds:#?}", poses.last());
    assert!(a.metrics.back_outs >= 1, "{kinds:#?}");
    assert!(kinds
        .iter()
        .any(|k| k.contains("cannot turn onto the plan forward")));
    // ground truth: the box (its size and place on the rover) never overlaps the wall
    let v = a.cfg.vehicle;
    for p in &poses {
        let (c, s) = (p.yaw.cos(), p.yaw.sin());
        let (cx, cy) = (v.box_center_m[0], v.box_center_m[1]);
        let (hx, hy) = (v.box_size_m[0] / 2.0, v.box_size_m[1] / 2.0);
        for (dx, dy) in [(-hx, -hy), (-hx, hy), (hx, -hy), (hx, hy)] {
            let (bx, by) = (cx + dx, cy + dy);
            let (x, y) = (p.x + c * bx - s * by, p.y + s * bx + c * by);
            assert!(x < 1.3, "box corner ({x:.2}, {y:.2}) in the wall at {p:?}");
        }
    }
}

/// Whether the vehicle's box (its size and place on the rover) at `p` overlaps the closed
/// axis-aligned rectangle `[x0, x1] × [y0, y1]` (separating axes).
fn box_hits(v: &lidarnav_core::VehicleParams, p: Pose2, r: [f64; 4]) -> bool {
    let (c, s) = (p.yaw.cos(), p.yaw.sin());
    let (cx, cy) = (v.box_center_m[0], v.box_center_m[1]);
    let (hx, hy) = (v.box_size_m[0] / 2.0, v.box_size_m[1] / 2.0);
    let corners: Vec<[f64; 2]> = [(-hx, -hy), (-hx, hy), (hx, -hy), (hx, hy)]
        .iter()
        .map(|&(dx, dy)| {
            let (bx, by) = (cx + dx, cy + dy);
            [p.x + c * bx - s * by, p.y + s * bx + c * by]
        })
        .collect();
    let sq = [[r[0], r[2]], [r[1], r[2]], [r[1], r[3]], [r[0], r[3]]];
    for (ax, ay) in [(1.0, 0.0), (0.0, 1.0), (c, s), (-s, c)] {
        let span = |pts: &[[f64; 2]]| {
            pts.iter()
                .map(|q| q[0] * ax + q[1] * ay)
                .fold((f64::MAX, f64::MIN), |(l, h), d| (l.min(d), h.max(d)))
        };
        let (a0, a1) = span(&corners);
        let (b0, b1) = span(&sq);
        if a1 < b0 || b1 < a0 {
            return false;
        }
    }
    true
}

#[test]
fn reeds_shepp_drives_into_a_dead_end_and_backs_out() {
    // a dead-end corridor 1.0 m wide (free y from -0.4 to 0.6 between walls of 0.2 m voxels)
    // from x = 0.4 to its end wall at x = 3.4; a waypoint inside, the next one outside behind
    // the rover: the rover (0.55 m turning radius) cannot turn in it, it backs out
    let walls = [
        [0.4, 3.4, -0.6, -0.4],
        [0.4, 3.4, 0.6, 0.8],
        [3.4, 3.6, -0.6, 0.8],
    ];
    let inside = |px: f64, py: f64, r: &[f64; 4]| px > r[0] && px < r[1] && py > r[2] && py < r[3];
    let (mut a, now) = agent_on_mission(-2.0, vec![[2.8, 0.1], [-2.0, 1.5]], |px, py| {
        walls.iter().any(|r| inside(px, py, r))
    });
    a.cfg.planner.car = CarMotion::ReedsShepp;
    a.replan(now, false, false);
    assert_eq!(a.state, AgentState::Driving, "{:?}", a.events);
    let (poses, done) = drive_kinematic(&mut a, now, 30.0);
    let kinds: Vec<String> = a
        .events
        .iter()
        .map(|e| format!("{:.1} {} {}", e.t, e.kind, e.detail))
        .collect();
    assert!(done, "not at the goal: {:?}, {kinds:#?}", poses.last());
    // it was inside, deep in the corridor, and came out in reverse
    assert!(poses.iter().any(|p| p.x > 2.0), "{kinds:#?}");
    let backed: f64 = poses
        .windows(2)
        .map(|w| {
            let (dx, dy) = (w[1].x - w[0].x, w[1].y - w[0].y);
            (dx * w[0].yaw.cos() + dy * w[0].yaw.sin()).min(0.0)
        })
        .sum();
    assert!(backed < -2.0, "reversed {backed} m: {kinds:#?}");
    // ground truth: the box never overlaps a wall
    let v = a.cfg.vehicle;
    for p in &poses {
        for r in &walls {
            assert!(
                !box_hits(&v, *p, *r),
                "the box at {p:?} hits the wall {r:?}"
            );
        }
    }
    // the straight planner's loop on the same mission does not get out in 30 s (this one
    // needs about 23): its plans turn the box in place, the forward arcs onto them do not
    // fit, and its reversing turns do not turn it round in 1 m
    let (mut b, now) = agent_on_mission(-2.0, vec![[2.8, 0.1], [-2.0, 1.5]], |px, py| {
        walls.iter().any(|r| inside(px, py, r))
    });
    b.replan(now, false, false);
    let (poses, done) = drive_kinematic(&mut b, now, 30.0);
    let hit = poses
        .iter()
        .any(|p| walls.iter().any(|r| box_hits(&v, *p, *r)));
    assert!(!done || hit, "the straight loop got out too");
}

/// The stop events of `a` (their words).
fn stops(a: &Agent) -> Vec<String> {
    a.events
        .iter()
        .filter(|e| e.kind == EventKind::Stop)
        .map(|e| e.detail.clone())
        .collect()
}

#[test]
fn an_occupied_waypoint_is_named_at_once_and_one_touching_an_object_is_reached() {
    // a 0.8 × 0.8 m crate around (2.0, 1.4); the waypoint 0.25 m inside its edge
    let crate_ = |px: f64, py: f64| (1.6..2.4).contains(&px) && (1.0..1.8).contains(&py);
    let (mut a, now) = agent_in(-1.0, [1.85, 1.4], crate_);
    a.replan(now, false, false);
    let AgentState::Stopped(r) = &a.state else {
        panic!("{:?}", a.state)
    };
    let StopReason::GoalOccupied {
        waypoint, block, ..
    } = r
    else {
        panic!("{r}")
    };
    assert_eq!(*waypoint, 1);
    assert!(r.is_unreachable() && r.kind() == "goal_occupied");
    assert!(block.voxels >= 9, "{block:?}");
    assert!(
        (block.centre[0] - 2.0).abs() < 0.3 && (block.centre[1] - 1.4).abs() < 0.3,
        "{block:?}"
    );
    assert!(r.to_string().contains("is occupied"), "{r}");
    // a 1.2 m crate with only its faces seen (its inside unknown, so free to the planner's
    // views, and room for the box in there): occupied as far as seen, at once — not a
    // search through its unseen inside
    let faces = |px: f64, py: f64| {
        if (1.6..2.4).contains(&px) && (1.0..1.8).contains(&py) {
            None
        } else {
            Some((1.4..2.6).contains(&px) && (0.8..2.0).contains(&py))
        }
    };
    let (mut a, now) = agent_with_cells(-1.0, vec![[1.65, 1.4]], faces);
    assert!(!a.tight.collides(Pose2::new(1.9, 1.4, 0.0)));
    a.replan(now, false, false);
    let AgentState::Stopped(r) = &a.state else {
        panic!("{:?}", a.state)
    };
    assert!(
        matches!(r, StopReason::GoalOccupied { unseen: true, .. }),
        "{r}"
    );
    assert!(r.to_string().contains("unseen"), "{r}");
    // a waypoint touching the crate's side (its disk reaches the crate): reached
    let (mut a, now) = agent_in(-1.0, [1.5, 1.4], crate_);
    a.replan(now, false, false);
    assert_eq!(a.state, AgentState::Driving, "{:?}", stops(&a));
    let (_, done) = drive_kinematic(&mut a, now, 40.0);
    assert!(done, "{:?}", a.events);
}

/// A closed pen (walls 0.2 m thick, 1.8 m inside) around (2.5, −0.5) with a gap of `gap` m
/// (whole voxels, centred on y = −0.4) in its west wall, facing the rover (none for 0).
fn pen_with_gap(gap: f64) -> impl Fn(f64, f64) -> bool {
    move |px: f64, py: f64| {
        let ring = (px - 2.5).abs().max((py + 0.5).abs());
        let in_gap = px < 2.5 && (py + 0.4).abs() < gap / 2.0;
        (0.9..1.1).contains(&ring) && !in_gap
    }
}

#[test]
fn the_complete_search_drives_the_one_narrow_passage_the_sampler_misses() {
    // a pen with a 0.8 m gap; the sampler gets a budget too small to find it, the complete
    // search finds it and the rover drives through
    let (mut a, now) = agent_in(-2.0, [2.5, -0.5], pen_with_gap(0.8));
    a.cfg.planner.max_iterations = 30;
    a.replan(now, false, false);
    assert_eq!(a.state, AgentState::Driving, "{:?}", stops(&a));
    assert_eq!(a.metrics.complete_paths, 1);
    assert!(a
        .events
        .iter()
        .any(|e| e.detail.contains("complete search")));
    let (poses, done) = drive_kinematic(&mut a, now, 60.0);
    assert!(done, "{:?} {:?}", poses.last(), a.events);
    assert!(poses
        .windows(2)
        .any(|w| w[0].x < 1.5 && w[1].x >= 1.5 && (w[1].y + 0.5).abs() < 0.4));
    // no gap: no path exists, said as such (never "not found yet")
    let (mut a, now) = agent_in(-2.0, [2.5, -0.5], pen_with_gap(0.0));
    a.replan(now, false, false);
    let AgentState::Stopped(r) = &a.state else {
        panic!("{:?}", a.state)
    };
    assert_eq!(r.kind(), "no_path_exists", "{r}");
    assert!(r
        .to_string()
        .starts_with("no path exists in the known map to waypoint 1"));
    // a sampler and a complete search both short of budget: undecided, searching harder
    let (mut a, now) = agent_in(-2.0, [2.5, -0.5], pen_with_gap(0.8));
    a.cfg.planner.max_iterations = 30;
    a.cfg.planner.complete_expansions = 10;
    a.replan(now, false, false);
    let AgentState::Stopped(r) = &a.state else {
        panic!("{:?}", a.state)
    };
    assert_eq!(r.kind(), "search_budget", "{r}");
    assert!(!r.is_unreachable());
}

/// A crate with waypoint 1 inside it, a closed pen with waypoint 2 inside it, and a free
/// waypoint 3.
fn crate_and_pen(px: f64, py: f64) -> bool {
    let in_crate = (1.6..2.4).contains(&px) && (1.0..1.8).contains(&py);
    let ring = (px - 2.5).abs().max((py + 1.6).abs());
    in_crate || (0.6..0.8).contains(&ring)
}

#[test]
fn skip_goes_on_with_the_mission_and_lists_both_skipped_waypoints() {
    let (mut a, now) = agent_on_mission(
        -2.0,
        vec![[2.0, 1.4], [2.5, -1.6], [-2.5, 2.0]],
        crate_and_pen,
    );
    a.cfg.mission.on_unreachable = OnUnreachable::Skip;
    a.cfg.mission.patience_s = 2.0;
    a.replan(now, false, false);
    let (_, done) = drive_kinematic(&mut a, now, 60.0);
    let words: Vec<String> = a
        .events
        .iter()
        .map(|e| format!("{} {}", e.kind, e.detail))
        .collect();
    assert!(done, "{words:#?}");
    let skipped = &a.metrics.skipped;
    assert_eq!(skipped.len(), 2, "{words:#?}");
    assert_eq!((skipped[0].waypoint, skipped[0].kind), (1, "goal_occupied"));
    assert_eq!(
        (skipped[1].waypoint, skipped[1].kind),
        (2, "no_path_exists")
    );
    assert_eq!(a.metrics.waypoints_reached, 1);
    let done = a
        .events
        .iter()
        .rfind(|e| e.kind == EventKind::Done)
        .unwrap();
    assert_eq!(done.detail, "mission over: 1 waypoints reached, 2 skipped");
    assert_eq!(a.metrics.waits, 2);
    assert!(a.metrics.waiting_s >= 3.9, "{}", a.metrics.waiting_s);
    // each said once: one stop and one waiting event per waypoint
    for n in [1, 2] {
        let about = |k: EventKind| {
            a.events
                .iter()
                .filter(|e| {
                    e.kind == k && e.reason.as_ref().is_none_or(|r| r.waypoint() == Some(n))
                })
                .filter(|e| {
                    k != EventKind::Waiting || e.detail.starts_with(&format!("waypoint {n} "))
                })
                .count()
        };
        assert_eq!(about(EventKind::Waiting), 1, "{words:#?}");
        let unreachable_stops = a
            .events
            .iter()
            .filter(|e| {
                e.reason
                    .as_ref()
                    .is_some_and(|r| r.is_unreachable() && r.waypoint() == Some(n))
            })
            .count();
        assert_eq!(unreachable_stops, 1, "{words:#?}");
    }
    assert!(a.metrics.reaction.is_empty());
}

#[test]
fn hold_holds_and_says_so_once() {
    let (mut a, now) = agent_on_mission(-2.0, vec![[2.0, 1.4], [-2.5, 2.0]], crate_and_pen);
    assert_eq!(a.cfg.mission.on_unreachable, OnUnreachable::Hold);
    a.replan(now, false, false);
    let (poses, done) = drive_kinematic(&mut a, now, 20.0);
    assert!(!done);
    let last = poses.last().unwrap();
    assert!(
        last.distance(&Pose2::new(-2.0, 0.0, 0.0)) < 1e-6,
        "moved to {last:?}"
    );
    let waiting: Vec<_> = a
        .events
        .iter()
        .filter(|e| e.kind == EventKind::Waiting)
        .collect();
    assert_eq!(waiting.len(), 1, "{:?}", a.events);
    assert!(
        waiting[0].detail.contains("holding for the operator"),
        "{}",
        waiting[0].detail
    );
    assert_eq!(stops(&a).len(), 1, "{:?}", stops(&a));
    assert!(a.metrics.skipped.is_empty() && a.metrics.waiting_s > 19.0);
    // move: the waypoint goes to the nearest free pose beside the crate, and is reached
    let (mut a, now) = agent_on_mission(-2.0, vec![[2.0, 1.4]], crate_and_pen);
    a.cfg.mission.on_unreachable = OnUnreachable::Move;
    a.cfg.mission.move_radius_m = 1.0;
    a.replan(now, false, false);
    let (_, done) = drive_kinematic(&mut a, now, 40.0);
    assert!(done, "{:?}", a.events);
    assert_eq!(a.metrics.moved.len(), 1);
    let to = a.metrics.moved[0].moved_to.unwrap();
    assert!((to[0] - 2.0).hypot(to[1] - 1.4) <= 1.0, "{to:?}");
}
