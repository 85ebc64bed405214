//! Randomised batches: worlds with obstacles across the route, injected faults, and a
//! ground-truth check that a mission can be driven at all.
//!
//! A batch world is the simulator's `random:SEED` (terrain with slope, roughness and bumps,
//! scaled into the vehicle's terrain envelope by [`within_terrain_envelope`]; 20–80 boxes,
//! posts, boulders and trees kept off the straight route; the first [`BATCH_WAYPOINTS`] of its
//! waypoints) plus `blockers` boxes
//! placed *across* legs of the route, 10 cm to 1 m tall, so that the rover meets obstacles in
//! the way of its current plan and must react. Every world is then checked against the ground
//! truth ([`corridor_feasible`]): the mission counts as feasible when a corridor as wide as
//! the vehicle's circumscribed circle plus margins connects the start and every waypoint;
//! blockers that would close the route are moved or dropped.
use lidarnav_core::{DVec3, VehicleParams};
use lidarnav_sim::scenario::{Dropout, Object, RtkMode, RtkSegment, SensorKind, Shape};
use lidarnav_sim::terrain::Terrain;
use lidarnav_sim::world::Prim;
use lidarnav_sim::{Scenario, World};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::collections::VecDeque;

use crate::truth::TrueBox;

/// The faults a batch run can inject (the list).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Faults {
    /// The IMU sends nothing for 1 s.
    pub imu_dropout: bool,
    /// 5 s of float RTK.
    pub float_rtk: bool,
    /// 5 % of the LiDAR's UDP packets are lost (all run long).
    pub packet_loss: bool,
    /// The LiDAR's clock resets to 0 (a power glitch).
    pub clock_reset: bool,
}

impl Faults {
    pub const NAMES: [&'static str; 4] = ["imu-dropout", "float-rtk", "packet-loss", "clock-reset"];

    pub fn all() -> Faults {
        Faults {
            imu_dropout: true,
            float_rtk: true,
            packet_loss: true,
            clock_reset: true,
        }
    }

    /// Parses a comma-separated list of [`Faults::NAMES`], `all` or `none`.
    pub fn parse(s: &str) -> Result<Faults, String> {
        let mut f = Faults::default();
        for w in s.split(',').map(str::trim).filter(|w| !w.is_empty()) {
            match w {
                "all" => f = Faults::all(),
                "none" => {}
                "imu-dropout" => f.imu_dropout = true,
                "float-rtk" => f.float_rtk = true,
                "packet-loss" => f.packet_loss = true,
                "clock-reset" => f.clock_reset = true,
                other => {
                    return Err(format!(
                        "unknown fault {other:?}: expected all, none or a list of {}",
                        Faults::NAMES.join(", ")
                    ))
                }
            }
        }
        Ok(f)
    }

    pub fn any(&self) -> bool {
        self.imu_dropout || self.float_rtk || self.packet_loss || self.clock_reset
    }
}

/// A fault as injected into one run (simulation seconds).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct InjectedFault {
    pub kind: &'static str,
    pub start_s: f64,
    pub end_s: f64,
}

/// Injects `faults` into a scenario at times drawn from `seed`, while the rover drives
/// (between 6 and 20 s of simulation time).
pub fn apply_faults(sc: &mut Scenario, faults: &Faults, seed: u64) -> Vec<InjectedFault> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xFA17_5EED);
    let mut out = Vec::new();
    if faults.imu_dropout {
        let t = rng.gen_range(6.0..20.0);
        sc.transport.dropouts.push(Dropout {
            sensor: SensorKind::Imu,
            start_s: t,
            end_s: t + 1.0,
        });
        out.push(InjectedFault {
            kind: "imu-dropout",
            start_s: t,
            end_s: t + 1.0,
        });
    }
    if faults.float_rtk {
        let t: f64 = rng.gen_range(6.0..20.0);
        // the schedule's mode at t+5 continues after the float period
        let after = sc
            .sensors
            .rtk_schedule
            .iter()
            .rfind(|s| s.start_s <= t + 5.0)
            .map_or(RtkMode::Fixed, |s| s.mode);
        sc.sensors
            .rtk_schedule
            .retain(|s| s.start_s < t || s.start_s > t + 5.0);
        sc.sensors.rtk_schedule.push(RtkSegment {
            start_s: t,
            mode: RtkMode::Float,
        });
        sc.sensors.rtk_schedule.push(RtkSegment {
            start_s: t + 5.0,
            mode: after,
        });
        sc.sensors
            .rtk_schedule
            .sort_by(|a, b| a.start_s.total_cmp(&b.start_s));
        out.push(InjectedFault {
            kind: "float-rtk",
            start_s: t,
            end_s: t + 5.0,
        });
    }
    if faults.packet_loss {
        sc.transport.udp_loss = 0.05;
        out.push(InjectedFault {
            kind: "packet-loss",
            start_s: 0.0,
            end_s: f64::INFINITY,
        });
    }
    if faults.clock_reset {
        let t = rng.gen_range(6.0..20.0);
        sc.transport.lidar_clock_reset_s = Some(t);
        out.push(InjectedFault {
            kind: "clock-reset",
            start_s: t,
            end_s: t,
        });
    }
    out
}

/// Waypoints of a batch mission: the first three of `random:SEED`'s five (routes of
/// 10–60 m), so that a batch of 200 worlds fits in about an hour of this 2-core machine.
pub const BATCH_WAYPOINTS: usize = 3;

/// Largest relief amplitude of a batch world's rough ground, ±m.
pub const MAX_ROUGHNESS_M: f64 = 0.03;
/// Smallest radius of a batch world's bump, m.
pub const MIN_BUMP_RADIUS_M: f64 = 2.0;

/// Scales the terrain of `random:SEED` into the envelope the vehicle can drive and the
/// feasibility check can vouch for. `random:SEED` draws relief up to ±8 cm on a 0.6 m lattice
/// (local slopes up to 40 %, 16 cm of relief under a 0.32 m wheelbase) and bumps from 1 m
/// radius: a boulder field for a 1:8 rover with a few centimetres of ground clearance, whose
/// crests are as tall as the 7 cm brick the rover must avoid. [`corridor_feasible`] only
/// knows the objects, so in such terrain "feasible" would promise a drive the vehicle cannot
/// make. Batch worlds therefore keep the relief within ±3 cm (grass, gravel; slopes ≤ 15 %)
/// and bumps 2–6 m in radius (≤ 16 % at 20 cm): the amplitudes are the drawn ones scaled by
/// 3/8, the radii doubled, everything else as drawn.
pub fn within_terrain_envelope(t: &mut lidarnav_sim::scenario::TerrainSpec) {
    t.roughness *= MAX_ROUGHNESS_M / 0.08;
    for b in &mut t.bumps {
        b.radius = (2.0 * b.radius).max(MIN_BUMP_RADIUS_M);
    }
}

/// The batch world of `seed`: `random:SEED` plus up to `blockers` boxes across the route,
/// each kept only if the mission stays feasible ([`corridor_feasible`]). Returns the scenario
/// and how many blockers were placed.
pub fn batch_world(
    seed: u64,
    blockers: usize,
) -> Result<(Scenario, usize), lidarnav_sim::SimError> {
    let mut sc = lidarnav_sim::builtin::random(seed);
    sc.name = format!("batch:{seed}");
    within_terrain_envelope(&mut sc.terrain);
    sc.mission.waypoints.truncate(BATCH_WAYPOINTS);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xB10C_4E25);
    let v = sc.rover.vehicle;
    let mut legs = Vec::new();
    let mut from = [sc.mission.start[0], sc.mission.start[1]];
    for w in &sc.mission.waypoints {
        legs.push((from, *w));
        from = *w;
    }
    let mut placed = 0;
    for _ in 0..blockers {
        for _try in 0..12 {
            let (a, b) = legs[rng.gen_range(0..legs.len())];
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let len = dx.hypot(dy);
            if len < 6.0 {
                continue;
            }
            let f = rng.gen_range(3.0 / len..1.0 - 2.0 / len);
            let c = [a[0] + f * dx, a[1] + f * dy];
            let yaw = dy.atan2(dx).to_degrees() + 90.0 + rng.gen_range(-25.0..25.0);
            let size = [
                rng.gen_range(0.6..2.0),
                rng.gen_range(0.2..0.6),
                rng.gen_range(0.1..1.0),
            ];
            let mut trial = sc.clone();
            trial.objects.push(Object {
                name: format!("blocker {}", placed + 1),
                reflectivity: rng.gen_range(10..90),
                shape: Shape::Box {
                    center: c,
                    size,
                    yaw_deg: yaw,
                    bottom: 0.0,
                },
            });
            trial.validate()?;
            if corridor_feasible(&trial, &v).is_ok() {
                sc = trial;
                placed += 1;
                break;
            }
        }
    }
    Ok((sc, placed))
}

/// Adds `n` walking people (seeded by `seed`) to a batch world: each walks to and fro across
/// one leg of the mission (3 m to either side of it) or along it (up to 6 m of its line,
/// up to 0.4 m beside it), at 0.5–1.5 m/s, starting at a time drawn in the first 20 s, never
/// within 3 m of the start or a waypoint (where the rover must stand). People do not change
/// feasibility: the corridor check is of static objects.
pub fn add_movers(sc: &mut Scenario, n: usize, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x9E0_71E5);
    let mut legs = Vec::new();
    let mut from = [sc.mission.start[0], sc.mission.start[1]];
    for w in &sc.mission.waypoints {
        legs.push((from, *w));
        from = *w;
    }
    let long: Vec<_> = legs
        .into_iter()
        .filter(|(a, b)| (b[0] - a[0]).hypot(b[1] - a[1]) >= 8.0)
        .collect();
    if long.is_empty() {
        return;
    }
    for i in 0..n {
        let (a, b) = long[rng.gen_range(0..long.len())];
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len = dx.hypot(dy);
        let (ux, uy) = (dx / len, dy / len);
        let (nx, ny) = (-uy, ux);
        let across = rng.gen_bool(0.6);
        let path = if across {
            let f = rng.gen_range(3.0..len - 3.0);
            let c = [a[0] + f * ux, a[1] + f * uy];
            vec![
                [c[0] - 3.0 * nx, c[1] - 3.0 * ny],
                [c[0] + 3.0 * nx, c[1] + 3.0 * ny],
            ]
        } else {
            let walk = rng.gen_range(3.0..6.0f64).min(len - 6.0);
            let f = rng.gen_range(3.0..(len - 3.0 - walk).max(3.0 + 1e-6));
            let off = rng.gen_range(-0.4..0.4);
            let p = |s: f64| [a[0] + s * ux + off * nx, a[1] + s * uy + off * ny];
            vec![p(f), p(f + walk.max(1.0))]
        };
        sc.movers.push(lidarnav_sim::scenario::Mover {
            name: format!("person {}", i + 1),
            path,
            speed_mps: rng.gen_range(0.5..1.5),
            radius: 0.25,
            height: 1.75,
            reflectivity: rng.gen_range(20..70),
            start_s: rng.gen_range(0.0..20.0),
            repeat: true,
            waits_s: Vec::new(),
        });
    }
}

/// The straight-line length of a mission's route: start → waypoint 1 → … → last, m.
pub fn route_length_m(sc: &Scenario) -> f64 {
    let mut from = [sc.mission.start[0], sc.mission.start[1]];
    let mut len = 0.0;
    for w in &sc.mission.waypoints {
        len += (w[0] - from[0]).hypot(w[1] - from[1]);
        from = *w;
    }
    len
}

/// The simulated time a batch mission gets, s: [`TIME_BASE_S`] plus [`TIME_FACTOR`] times the
/// time to drive the straight route at the mission's speed (capped by the vehicle's top speed).
///
/// Random worlds range from 24 to 50 m across with 5 waypoints at least 4 m apart and speeds
/// of 0.6–1.8 m/s, so one fixed limit is either far too long for a short fast mission or too
/// short for a long slow one (at 0.6 m/s a 120 m route alone takes 200 s). The base covers
/// the start-up (sensors, first map, the first plan) and a standing plan at each waypoint;
/// the factor covers what the straight line leaves out: detours around the obstacles across
/// the route, the turns at the waypoints (the next one can lie behind the rover, and the
/// minimum turning radius is 0.55 m) and the slow-downs near obstacles and before each
/// waypoint. A rover that needs more than three times the straight-line time has not
/// succeeded.
pub fn time_limit_s(sc: &Scenario) -> f64 {
    let v = sc
        .mission
        .speed_mps
        .min(sc.rover.vehicle.max_speed_mps)
        .max(0.1);
    TIME_BASE_S + TIME_FACTOR * route_length_m(sc) / v
}

/// Base of [`time_limit_s`], s.
pub const TIME_BASE_S: f64 = 30.0;
/// Factor of [`time_limit_s`] on the straight-line driving time.
pub const TIME_FACTOR: f64 = 3.0;

/// Why [`corridor_feasible`] found no corridor.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Infeasible {
    /// The leg (0 = start → waypoint 1) with no corridor.
    pub leg: usize,
}

/// Whether the mission can be driven by the ground truth: on a 10 cm grid over the scenario's
/// area, a cell is blocked when an obstacle part that overlaps the vehicle's height range above
/// the local ground lies within the box's circumscribed radius plus 10 cm of the cell centre;
/// the mission is feasible when free cells connect the start and each waypoint in turn (within
/// the 0.35 m goal radius). The vehicle is treated as a disk, so turning limits are not
/// checked: a pass says a corridor exists, not that a particular plan does.
pub fn corridor_feasible(sc: &Scenario, v: &VehicleParams) -> Result<(), Infeasible> {
    const CELL: f64 = 0.1;
    let world = World::new(sc);
    let terrain = Terrain::new(&sc.terrain, sc.area);
    let r = 0.5 * v.box_size_m[0].hypot(v.box_size_m[1]) + 0.1;
    let (x0, y0) = (sc.area.min[0] - 1.0, sc.area.min[1] - 1.0);
    let nx = ((sc.area.max[0] + 1.0 - x0) / CELL).ceil() as usize;
    let ny = ((sc.area.max[1] + 1.0 - y0) / CELL).ceil() as usize;
    let mut blocked = vec![false; nx * ny];
    let centre = |i: usize, j: usize| (x0 + (i as f64 + 0.5) * CELL, y0 + (j as f64 + 0.5) * CELL);
    for id in 1..=world.object_count() as u16 {
        for p in world.object_prims(id) {
            let (cx, cy, rad) = match *p {
                Prim::Box { c, half, .. } => (c.x, c.y, half.x.hypot(half.y)),
                Prim::Cylinder { x, y, r, .. } => (x, y, r),
                Prim::Sphere { c, r } => (c.x, c.y, r),
            };
            let reach = rad + r;
            let i_lo = (((cx - reach - x0) / CELL).floor().max(0.0)) as usize;
            let j_lo = (((cy - reach - y0) / CELL).floor().max(0.0)) as usize;
            let i_hi = (((cx + reach - x0) / CELL).ceil().max(0.0) as usize).min(nx);
            let j_hi = (((cy + reach - y0) / CELL).ceil().max(0.0) as usize).min(ny);
            for j in j_lo..j_hi {
                for i in i_lo..i_hi {
                    if blocked[j * nx + i] {
                        continue;
                    }
                    let (x, y) = centre(i, j);
                    let g = terrain.height(x, y);
                    // a vertical segment over the cell through the vehicle's height range
                    let probe = TrueBox {
                        center: DVec3::new(x, y, g + 0.03 + v.box_size_m[2] / 2.0),
                        half: DVec3::new(0.0, 0.0, v.box_size_m[2] / 2.0),
                        yaw: 0.0,
                    };
                    if probe.distance(p) < r {
                        blocked[j * nx + i] = true;
                    }
                }
            }
        }
    }
    let cell_of = |x: f64, y: f64| -> Option<usize> {
        let (i, j) = (((x - x0) / CELL).floor(), ((y - y0) / CELL).floor());
        (i >= 0.0 && j >= 0.0 && (i as usize) < nx && (j as usize) < ny)
            .then(|| j as usize * nx + i as usize)
    };
    let mut from = [sc.mission.start[0], sc.mission.start[1]];
    for (leg, w) in sc.mission.waypoints.iter().enumerate() {
        let (Some(s), Some(_)) = (cell_of(from[0], from[1]), cell_of(w[0], w[1])) else {
            return Err(Infeasible { leg });
        };
        let goal = |k: usize| {
            let (x, y) = centre(k % nx, k / nx);
            (x - w[0]).hypot(y - w[1]) <= 0.35
        };
        let mut seen = vec![false; nx * ny];
        let mut q = VecDeque::new();
        seen[s] = true;
        q.push_back(s);
        let mut ok = false;
        while let Some(k) = q.pop_front() {
            if goal(k) {
                ok = true;
                break;
            }
            let (i, j) = ((k % nx) as i64, (k / nx) as i64);
            for (di, dj) in [
                (1, 0),
                (-1, 0),
                (0, 1),
                (0, -1),
                (1, 1),
                (1, -1),
                (-1, 1),
                (-1, -1),
            ] {
                let (a, b) = (i + di, j + dj);
                if a < 0 || b < 0 || a as usize >= nx || b as usize >= ny {
                    continue;
                }
                let n = b as usize * nx + a as usize;
                if !seen[n] && !blocked[n] {
                    seen[n] = true;
                    q.push_back(n);
                }
            }
        }
        if !ok {
            return Err(Infeasible { leg });
        }
        from = *w;
    }
    Ok(())
}

/// A stop reason's words with their numbers replaced by `#`, so that equal causes with other
/// numbers (poses, iterations, waypoints) count as one: the keys of `summary.json`'s
/// `stop_reasons` (the runs' `stop_reasons` are the reasons' words, [`StopReason`]'s
/// `Display`; its `kind()` is the coarser, stable name).
///
/// [`StopReason`]: lidarnav_autonomy::StopReason
pub fn reason_pattern(r: &str) -> String {
    let mut out = String::with_capacity(r.len());
    let mut in_num = false;
    let mut chars = r.chars().peekable();
    while let Some(ch) = chars.next() {
        let sign = ch == '-' && chars.peek().is_some_and(|c| c.is_ascii_digit());
        if ch.is_ascii_digit() || sign || (in_num && ch == '.') {
            if !in_num {
                out.push('#');
            }
            in_num = true;
        } else {
            in_num = false;
            out.push(ch);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn faults_parse() {
        assert_eq!(Faults::parse("all").unwrap(), Faults::all());
        assert_eq!(Faults::parse("none").unwrap(), Faults::default());
        let f = Faults::parse("imu-dropout, clock-reset").unwrap();
        assert!(f.imu_dropout && f.clock_reset && !f.float_rtk && !f.packet_loss);
        assert!(Faults::parse("gremlins").is_err());
    }

    #[test]
    fn faults_change_the_scenario() {
        let mut sc = lidarnav_sim::builtin::random(3);
        let inj = apply_faults(&mut sc, &Faults::all(), 3);
        assert_eq!(inj.len(), 4);
        assert_eq!(sc.transport.udp_loss, 0.05);
        assert!(sc.transport.lidar_clock_reset_s.is_some());
        assert_eq!(sc.transport.dropouts.len(), 1);
        let fl = inj.iter().find(|f| f.kind == "float-rtk").unwrap();
        let mode_at = |t: f64| {
            sc.sensors
                .rtk_schedule
                .iter()
                .rfind(|s| s.start_s <= t)
                .unwrap()
                .mode
        };
        assert_eq!(mode_at(fl.start_s + 0.1), RtkMode::Float);
        assert_eq!(mode_at(fl.end_s + 0.1), RtkMode::Fixed);
        assert_eq!(mode_at(fl.start_s - 0.1), RtkMode::Fixed);
        sc.validate().unwrap();
    }

    #[test]
    fn corridor_check_sees_a_wall() {
        let mut sc = lidarnav_sim::builtin::random(5);
        let v = sc.rover.vehicle;
        corridor_feasible(&sc, &v).unwrap();
        // a wall across the whole area between the start and the first waypoint
        let s = sc.mission.start;
        let w = sc.mission.waypoints[0];
        let (dx, dy) = (w[0] - s[0], w[1] - s[1]);
        let yaw = dy.atan2(dx).to_degrees() + 90.0;
        sc.objects.push(Object {
            name: "wall".into(),
            reflectivity: 50,
            shape: Shape::Box {
                center: [(s[0] + w[0]) / 2.0, (s[1] + w[1]) / 2.0],
                size: [200.0, 0.3, 1.0],
                yaw_deg: yaw,
                bottom: 0.0,
            },
        });
        assert_eq!(corridor_feasible(&sc, &v), Err(Infeasible { leg: 0 }));
    }

    #[test]
    fn time_limit_follows_route_and_speed() {
        let mut sc = lidarnav_sim::builtin::random(4);
        sc.mission.start = [0.0, 0.0, 0.0];
        sc.mission.waypoints = vec![[3.0, 4.0], [3.0, 0.0]];
        assert!((route_length_m(&sc) - 9.0).abs() < 1e-12);
        sc.mission.speed_mps = 1.5;
        assert!((time_limit_s(&sc) - (TIME_BASE_S + TIME_FACTOR * 6.0)).abs() < 1e-9);
        // capped by the vehicle's top speed
        sc.mission.speed_mps = 50.0;
        let v = sc.rover.vehicle.max_speed_mps;
        assert!((time_limit_s(&sc) - (TIME_BASE_S + TIME_FACTOR * 9.0 / v)).abs() < 1e-9);
    }

    #[test]
    fn blockers_stay_on_the_route_and_feasible() {
        let (sc, placed) = batch_world(7, 3).unwrap();
        assert!(placed >= 1, "no blocker placed");
        corridor_feasible(&sc, &sc.rover.vehicle).unwrap();
        let n = sc
            .objects
            .iter()
            .filter(|o| o.name.starts_with("blocker"))
            .count();
        assert_eq!(n, placed);
    }

    #[test]
    fn reasons_group_by_pattern() {
        assert_eq!(
            reason_pattern("no path found after 6000 iterations in 0.104 s (58 tree nodes)"),
            "no path found after # iterations in # s (# tree nodes)"
        );
        assert_eq!(
            reason_pattern("the start (4.410, 11.171) is outside"),
            reason_pattern("the start (4.413, -11.175) is outside")
        );
        assert_ne!(reason_pattern("waypoint 1"), reason_pattern("pose 1"));
    }

    #[test]
    fn movers_walk_across_and_along_the_legs_away_from_the_waypoints() {
        let (mut sc, _) = batch_world(3, 2).unwrap();
        add_movers(&mut sc, 4, 3);
        assert_eq!(sc.movers.len(), 4);
        sc.validate().unwrap();
        let mut stops = vec![[sc.mission.start[0], sc.mission.start[1]]];
        stops.extend(sc.mission.waypoints.iter().copied());
        for m in &sc.movers {
            assert!((0.5..1.5).contains(&m.speed_mps));
            for p in &m.path {
                let near = stops
                    .iter()
                    .map(|w| (w[0] - p[0]).hypot(w[1] - p[1]))
                    .fold(f64::INFINITY, f64::min);
                assert!(near > 2.0, "{} passes {near:.1} m from a stop", m.name);
            }
        }
        let (mut again, _) = batch_world(3, 2).unwrap();
        add_movers(&mut again, 4, 3);
        assert_eq!(again.movers, sc.movers);
    }
}
