//! Built-in scenarios: TOML round trip, validation, and missions the rover can drive.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_core::DVec3;
use lidarnav_sim::builtin::{builtin, BUILTINS};
use lidarnav_sim::rover::{body_pose, RoverState, WaypointFollower};
use lidarnav_sim::world::{prim_surface_distance, Prim};
use lidarnav_sim::{Scenario, SimError, World};

fn inside(p: &Prim, q: DVec3) -> bool {
    // a point is inside when it is inside the primitive's bounds and near no face from outside
    match *p {
        Prim::Box { c, half, cos, sin } => {
            let r = q - c;
            let l = DVec3::new(cos * r.x + sin * r.y, -sin * r.x + cos * r.y, r.z);
            l.x.abs() <= half.x && l.y.abs() <= half.y && l.z.abs() <= half.z
        }
        Prim::Cylinder { x, y, r, z0, z1 } => {
            (q.x - x).hypot(q.y - y) <= r && q.z >= z0 && q.z <= z1
        }
        Prim::Sphere { c, r } => (q - c).length() <= r,
    }
}

/// Drives the mission and returns (reached, first collision).
fn drive(sc: &Scenario) -> (bool, Option<(f64, String)>) {
    let world = World::new(sc);
    let v = sc.rover.vehicle;
    let mut st = RoverState {
        pose: lidarnav_core::Pose2::new(
            sc.mission.start[0],
            sc.mission.start[1],
            sc.mission.start[2].to_radians(),
        ),
        ..Default::default()
    };
    let mut ctl = WaypointFollower::new(sc.mission.waypoints.clone(), sc.mission.speed_mps);
    let dt = 0.02;
    for k in 0..(600.0 / dt) as usize {
        let cmd = ctl.command(&st, &v);
        st.step(cmd, &v, dt);
        if ctl.done() {
            return (true, None);
        }
        let pose = body_pose(st.pose, &world.terrain, &v);
        // sample the vehicle box (lifted 5 cm off the ground: wheels touch the relief)
        for i in 0..5 {
            for j in 0..4 {
                for kk in 0..4 {
                    let b = DVec3::new(
                        v.box_center_m[0] + (i as f64 / 4.0 - 0.5) * v.box_size_m[0],
                        v.box_center_m[1] + (j as f64 / 3.0 - 0.5) * v.box_size_m[1],
                        0.05 + kk as f64 / 3.0 * (v.box_size_m[2] - 0.05),
                    );
                    let w = pose.transform_point(b);
                    for id in 1..=world.object_count() as u16 {
                        if world.object_prims(id).iter().any(|p| inside(p, w)) {
                            let name = sc.objects[id as usize - 1].name.clone();
                            return (false, Some((k as f64 * dt, name)));
                        }
                    }
                }
            }
        }
    }
    (false, None)
}

#[test]
fn every_builtin_mission_is_drivable() {
    for name in BUILTINS
        .iter()
        .copied()
        .chain(["random:2", "random:99", "random:3:70"])
    {
        let sc = builtin(name, 1).unwrap();
        let (ok, hit) = drive(&sc);
        if name == "crossing" {
            // made so: the crate lies on the straight route (the planner must go around it)
            assert_eq!(hit.map(|h| h.1), Some("crate".to_string()), "{name}");
            continue;
        }
        if name == "field-blocked" {
            // made so: the straight lanes run into the box at waypoint 6 first
            assert_eq!(
                hit.map(|h| h.1),
                Some("low box (25 cm)".to_string()),
                "{name}"
            );
            continue;
        }
        assert!(hit.is_none(), "{name}: the mission runs into {hit:?}");
        assert!(ok, "{name}: the mission does not finish");
    }
}

#[test]
fn a_blocked_mission_is_detected() {
    // the check above can fail: put a wall across the benches route
    let mut sc = builtin("benches", 1).unwrap();
    sc.objects.push(lidarnav_sim::scenario::Object {
        name: "wall".into(),
        reflectivity: 10,
        shape: lidarnav_sim::scenario::Shape::Box {
            center: [-2.0, -2.7],
            size: [0.2, 2.0, 1.0],
            yaw_deg: 0.0,
            bottom: 0.0,
        },
    });
    let (_, hit) = drive(&sc);
    assert_eq!(hit.unwrap().1, "wall");
}

#[test]
fn builtins_round_trip_through_toml() {
    for name in BUILTINS {
        let sc = builtin(name, 5).unwrap();
        let text = sc.to_toml().unwrap();
        let back = Scenario::from_toml(&text, name).unwrap();
        assert_eq!(back, sc, "{name}");
    }
    assert!(builtin("clutter", 1).unwrap().objects.len() >= 300);
    assert!(matches!(
        builtin("nope", 1),
        Err(SimError::UnknownBuiltin(_))
    ));
}

#[test]
fn bad_scenarios_are_errors() {
    let ok = "name = \"x\"\n[area]\nmin = [0.0, 0.0]\nmax = [5.0, 5.0]\n";
    assert!(Scenario::from_toml(ok, "t").is_ok());
    let typo = format!("{ok}[terrain]\nroughnes = 0.1\n");
    assert!(matches!(
        Scenario::from_toml(&typo, "t"),
        Err(SimError::Parse { .. })
    ));
    let neg = format!(
        "{ok}[[objects]]\nshape = {{ kind = \"sphere\", center = [1.0, 1.0], radius = -1.0 }}\n"
    );
    let e = Scenario::from_toml(&neg, "t").unwrap_err().to_string();
    assert!(e.contains("objects[0]") && e.contains("radius"), "{e}");
    let rate = format!("{ok}[sensors]\nlidar_rotation_hz = 50.0\n");
    assert!(Scenario::from_toml(&rate, "t").is_err());
    let area = "name = \"x\"\n[area]\nmin = [5.0, 0.0]\nmax = [5.0, 5.0]\n";
    assert!(Scenario::from_toml(area, "t").is_err());
}

#[test]
fn ground_truth_surface_distance_of_a_hit_is_zero() {
    let sc = builtin("park", 1).unwrap();
    let w = World::new(&sc);
    let o = DVec3::new(0.0, 0.0, 0.5);
    let mut n = 0;
    for k in 0..360 {
        let a = (k as f64).to_radians();
        let d = DVec3::new(a.cos() * 0.98, a.sin() * 0.98, -0.2).normalize();
        if let Some(h) = w.raycast(o, d, 100.0, 0.0) {
            let p = o + d * h.t;
            assert!(w.surface_distance(h.id, p, 0.0).unwrap() < 2e-3);
            n += 1;
        }
    }
    assert!(n > 300);
    let _ = prim_surface_distance;
}

#[test]
fn the_field_is_large_with_a_long_survey_and_random_worlds_take_a_size() {
    let sc = builtin("field", 1).unwrap();
    assert_eq!((sc.area.min, sc.area.max), ([-30.0, -30.0], [30.0, 30.0]));
    assert!(sc.objects.len() >= 50, "{} objects", sc.objects.len());
    let m = &sc.mission;
    assert_eq!(m.waypoints.len(), 12);
    let mut len = 0.0;
    let mut last = [m.start[0], m.start[1]];
    for w in &m.waypoints {
        len += (w[0] - last[0]).hypot(w[1] - last[1]);
        last = *w;
    }
    assert!(len >= 300.0, "{len} m");
    // the blocked variant: waypoint 9 0.25 m inside a 92 cm box, waypoint 6 on a 25 cm box's face
    let b = builtin("field-blocked", 1).unwrap();
    assert_eq!(b.mission.waypoints, m.waypoints);
    let world = lidarnav_sim::World::new(&b);
    let n = b.objects.len() as u16;
    let at = |w: [f64; 2], id: u16| {
        world
            .object_prims(id)
            .iter()
            .any(|p| inside(p, DVec3::new(w[0], w[1], 0.1)))
    };
    assert!(at(m.waypoints[8], n - 1));
    let w6 = m.waypoints[5];
    assert!(!at([w6[0] - 0.01, w6[1]], n) && at(w6, n) && at([w6[0] + 0.01, w6[1]], n));
    // random:SEED:SIZE: the size, objects per square metre of the seeded worlds, more waypoints
    let r = builtin("random:4:80", 1).unwrap();
    assert_eq!((r.area.min, r.area.max), ([-40.0, -40.0], [40.0, 40.0]));
    assert_eq!(r.mission.waypoints.len(), 10);
    assert!(r.objects.len() > 100, "{}", r.objects.len());
    assert_eq!(
        builtin("random:4", 1).unwrap(),
        builtin("random", 4).unwrap()
    );
    assert!(builtin("random:4:5", 1).is_err() && builtin("random:4:x", 1).is_err());
}
