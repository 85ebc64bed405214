//! Built-in scenarios: the two field experiments (`square`, `benches`) and generated worlds
//! (`park`, `clutter`, `maze`, `random`), and the large `field` with its lawn-mower survey.
//! Each carries a mission the rover can drive — except `field-blocked`, made so: two of the
//! field's waypoints lie on objects.
use crate::error::{Result, SimError};
use crate::scenario::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Names of the built-in scenarios (`random` takes a seed).
pub const BUILTINS: [&str; 9] = [
    "square",
    "benches",
    "park",
    "clutter",
    "maze",
    "crossing",
    "field",
    "field-blocked",
    "random",
];

/// One-line descriptions for `scenario list`.
pub fn describe(name: &str) -> &'static str {
    match name {
        "square" => "field test 1: flat 20×20 m square, a trash bin, a long brick, a low brick behind the bin",
        "benches" => "field test 2: rectangle with granite benches around it and a 60 cm flowerbed inside",
        "park" => "rough ground, trees (canopy overhang), a table, benches, bins, lamp posts, a kerb, a walking person",
        "clutter" => "hundreds of random boxes around a clear serpentine route",
        "maze" => "a walled maze of 2.5 m corridors, the mission runs through it",
        "crossing" => "flat 16×10 m field, one 12 m leg with a crate across the straight route (the autopilot experiment's world)",
        "field" => "flat 60×60 m field, 60 scattered boxes and posts, a 12-waypoint lawn-mower survey of 375 m",
        "field-blocked" => "the field with waypoint 9 0.25 m inside a 92 cm box and waypoint 6 touching a 25 cm box",
        "random" => "random terrain and objects from a seed (random:N or --seed N; random:N:SIZE for a SIZE m square)",
        _ => "",
    }
}

/// The built-in scenario `name` (`random` uses `seed`; `random:N` names its seed).
pub fn builtin(name: &str, seed: u64) -> Result<Scenario> {
    let bad = || SimError::UnknownBuiltin(name.to_string());
    let (base, seed, size) = match name.split_once(':') {
        Some(("random", rest)) => match rest.split_once(':') {
            Some((s, z)) => {
                let size = z.parse::<f64>().map_err(|_| bad())?;
                if !(size.is_finite() && (10.0..=1000.0).contains(&size)) {
                    return Err(bad());
                }
                ("random", s.parse::<u64>().map_err(|_| bad())?, Some(size))
            }
            None => ("random", rest.parse::<u64>().map_err(|_| bad())?, None),
        },
        Some((b, s)) => (b, s.parse::<u64>().map_err(|_| bad())?, None),
        None => (name, seed, None),
    };
    let s = match base {
        "square" => square(),
        "benches" => benches(),
        "park" => park(),
        "clutter" => clutter(),
        "maze" => maze(7),
        "crossing" => crossing(),
        "field" => field(),
        "field-blocked" => field_blocked(),
        "random" => random_sized(seed, size),
        _ => return Err(SimError::UnknownBuiltin(name.to_string())),
    };
    s.validate()?;
    Ok(s)
}

fn empty(name: &str, description: &str, min: [f64; 2], max: [f64; 2]) -> Scenario {
    Scenario {
        name: name.to_string(),
        description: description.to_string(),
        origin: lidarnav_core::Llh::new(50.0755, 14.4378, 280.0),
        base_station_enu: [min[0] - 2.0, min[1] - 2.0, 1.5],
        area: Area { min, max },
        terrain: TerrainSpec::default(),
        objects: Vec::new(),
        movers: Vec::new(),
        mission: Mission::default(),
        rover: RoverSpec::default(),
        sensors: SensorSpec::default(),
        transport: TransportSpec::default(),
    }
}

fn obj(name: &str, reflectivity: u8, shape: Shape) -> Object {
    Object {
        name: name.to_string(),
        reflectivity,
        shape,
    }
}

fn boxo(name: &str, refl: u8, c: [f64; 2], size: [f64; 3], yaw: f64) -> Object {
    obj(
        name,
        refl,
        Shape::Box {
            center: c,
            size,
            yaw_deg: yaw,
            bottom: 0.0,
        },
    )
}

/// Field test 1.
pub fn square() -> Scenario {
    let mut s = empty("square", describe("square"), [-10.0, -10.0], [10.0, 10.0]);
    s.terrain.reflectivity = 12;
    s.objects = vec![
        obj(
            "trash bin",
            35,
            Shape::Cylinder {
                center: [3.0, 2.0],
                radius: 0.3,
                height: 0.95,
                bottom: 0.0,
            },
        ),
        boxo("long brick", 45, [-3.0, 3.5], [1.8, 0.25, 0.25], 20.0),
        boxo("low brick", 45, [3.9, 2.6], [0.25, 0.12, 0.07], 35.0),
    ];
    s.mission = Mission {
        start: [-7.0, -7.0, 0.0],
        waypoints: vec![
            [0.0, -7.0],
            [6.5, -5.0],
            [7.0, 2.0],
            [5.0, 6.5],
            [0.0, 6.5],
            [-6.5, 6.0],
            [-7.0, 0.0],
            [-6.5, -6.0],
        ],
        speed_mps: 1.0,
    };
    s
}

/// The autopilot experiment's world (`experiment sitl`): one short leg east, a crate across
/// the straight route halfway, a post beside it.
pub fn crossing() -> Scenario {
    let mut s = empty("crossing", describe("crossing"), [-8.0, -5.0], [8.0, 5.0]);
    s.objects = vec![
        boxo("crate", 40, [0.0, 0.0], [0.8, 1.0, 0.7], 0.0),
        obj(
            "post",
            35,
            Shape::Cylinder {
                center: [0.5, 3.0],
                radius: 0.15,
                height: 1.2,
                bottom: 0.0,
            },
        ),
    ];
    s.mission = Mission {
        start: [-6.0, 0.0, 0.0],
        waypoints: vec![[6.0, 0.0]],
        speed_mps: 1.0,
    };
    s
}

/// Field test 2.
pub fn benches() -> Scenario {
    let mut s = empty("benches", describe("benches"), [-8.0, -5.0], [8.0, 5.0]);
    s.terrain.reflectivity = 18;
    let granite = 70;
    let mut o = vec![boxo("flowerbed", 25, [0.0, 0.0], [6.0, 2.5, 0.6], 0.0)];
    for (i, x) in [-5.0, 0.0, 5.0].iter().enumerate() {
        o.push(boxo(
            &format!("bench S{}", i + 1),
            granite,
            [*x, -4.4],
            [2.0, 0.5, 0.45],
            0.0,
        ));
        o.push(boxo(
            &format!("bench N{}", i + 1),
            granite,
            [*x, 4.4],
            [2.0, 0.5, 0.45],
            0.0,
        ));
    }
    o.push(boxo(
        "bench W",
        granite,
        [-7.4, 0.0],
        [2.0, 0.5, 0.45],
        90.0,
    ));
    o.push(boxo("bench E", granite, [7.4, 0.0], [2.0, 0.5, 0.45], 90.0));
    s.objects = o;
    s.mission = Mission {
        start: [-5.0, -2.7, 0.0],
        waypoints: vec![
            [0.0, -2.7],
            [4.6, -2.6],
            [5.3, 0.0],
            [4.6, 2.6],
            [0.0, 2.7],
            [-4.6, 2.6],
            [-5.3, 0.0],
            [-4.6, -2.6],
        ],
        speed_mps: 1.0,
    };
    s
}

/// A park: rough ground and a mixture of everything.
pub fn park() -> Scenario {
    let mut s = empty("park", describe("park"), [-20.0, -15.0], [20.0, 15.0]);
    s.terrain.roughness = 0.05;
    s.terrain.roughness_wavelength = 0.8;
    s.terrain.seed = 7;
    s.terrain.reflectivity = 20;
    s.terrain.bumps = vec![Bump {
        center: [8.0, -8.0],
        radius: 2.5,
        height: 0.25,
    }];
    s.terrain.kerbs = vec![Kerb {
        from: [-20.0, 11.0],
        to: [20.0, 11.0],
        width: 0.3,
        height: 0.12,
    }];
    let mut o = Vec::new();
    for (i, (x, y)) in [(-12.0, 6.0), (6.0, 7.0), (14.0, -4.0), (-6.0, -10.0)]
        .iter()
        .enumerate()
    {
        o.push(obj(
            &format!("tree {}", i + 1),
            30,
            Shape::Tree {
                center: [*x, *y],
                trunk_radius: 0.18,
                canopy_radius: 2.2,
                canopy_bottom: 1.6,
            },
        ));
    }
    o.push(obj(
        "table",
        40,
        Shape::Table {
            center: [0.0, -3.0],
            size: [2.0, 1.0],
            height: 0.75,
            yaw_deg: 10.0,
        },
    ));
    o.push(boxo("bench 1", 60, [-3.0, 4.0], [1.8, 0.45, 0.45], 0.0));
    o.push(boxo("bench 2", 60, [10.0, 2.0], [1.8, 0.45, 0.45], 75.0));
    for (i, (x, y)) in [(-9.0, -2.0), (4.0, 3.0), (16.0, 8.0)].iter().enumerate() {
        o.push(obj(
            &format!("bin {}", i + 1),
            35,
            Shape::Cylinder {
                center: [*x, *y],
                radius: 0.3,
                height: 0.95,
                bottom: 0.0,
            },
        ));
    }
    for (i, x) in [-16.0, -4.0, 8.0].iter().enumerate() {
        o.push(obj(
            &format!("lamp post {}", i + 1),
            150,
            Shape::Cylinder {
                center: [*x, 9.5],
                radius: 0.07,
                height: 4.0,
                bottom: 0.0,
            },
        ));
    }
    o.push(obj(
        "boulder",
        25,
        Shape::Sphere {
            center: [-14.0, -6.0],
            radius: 0.6,
            bottom: -0.2,
        },
    ));
    s.objects = o;
    s.movers = vec![Mover {
        name: "walking person".into(),
        path: vec![[-10.0, 1.0], [10.0, -1.0]],
        speed_mps: 1.2,
        radius: 0.25,
        height: 1.75,
        reflectivity: 45,
        start_s: 0.0,
        repeat: true,
        waits_s: Vec::new(),
    }];
    s.mission = Mission {
        start: [-16.0, -12.0, 0.0],
        waypoints: vec![
            [-2.0, -12.0],
            [12.0, -12.0],
            [17.0, -6.0],
            [17.0, 4.0],
            [12.0, 7.5],
            [0.0, 7.5],
            [-10.0, 8.0],
            [-17.0, 3.0],
            [-16.0, -8.0],
        ],
        speed_mps: 1.5,
    };
    s
}

/// Distance of a point to a polyline.
fn poly_dist(p: [f64; 2], pts: &[[f64; 2]]) -> f64 {
    let mut best = f64::INFINITY;
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l2 = dx * dx + dy * dy;
        let t = if l2 > 0.0 {
            (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        best = best.min(((p[0] - a[0] - t * dx).powi(2) + (p[1] - a[1] - t * dy).powi(2)).sqrt());
    }
    best
}

/// The path the built-in controller actually drives for a mission (rear axle and box front).
fn driven_path(sc: &Scenario) -> Vec<[f64; 2]> {
    use crate::rover::{RoverState, WaypointFollower};
    let v = sc.rover.vehicle;
    let m = &sc.mission;
    let mut st = RoverState {
        pose: lidarnav_core::Pose2::new(m.start[0], m.start[1], m.start[2].to_radians()),
        ..Default::default()
    };
    let mut ctl = WaypointFollower::new(m.waypoints.clone(), m.speed_mps);
    let mut pts = Vec::new();
    for _ in 0..30_000 {
        let cmd = ctl.command(&st, &v);
        st.step(cmd, &v, 0.02);
        let p = st.pose;
        pts.push([p.x, p.y]);
        let f = v.box_center_m[0] + 0.5 * v.box_size_m[0];
        pts.push([p.x + f * p.yaw.cos(), p.y + f * p.yaw.sin()]);
        if ctl.done() {
            break;
        }
    }
    pts
}

/// Removes the objects (of footprint radius `rad(o)`) that come within `margin` of the path
/// the rover really drives, so generated missions are feasible by construction.
fn clear_driven_path(sc: &mut Scenario, margin: f64, rad: impl Fn(&Shape) -> ([f64; 2], f64)) {
    let path = driven_path(sc);
    sc.objects.retain(|o| {
        let (c, r) = rad(&o.shape);
        path.iter()
            .all(|p| ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)).sqrt() > r + margin)
    });
}

fn footprint(s: &Shape) -> ([f64; 2], f64) {
    match *s {
        Shape::Box { center, size, .. } => (center, 0.5 * size[0].hypot(size[1])),
        Shape::Cylinder { center, radius, .. } | Shape::Sphere { center, radius, .. } => {
            (center, radius)
        }
        Shape::Table { center, size, .. } => (center, 0.5 * size[0].hypot(size[1])),
        Shape::Tree {
            center,
            canopy_radius,
            ..
        } => (center, canopy_radius),
    }
}

fn route(m: &Mission) -> Vec<[f64; 2]> {
    let mut v = vec![[m.start[0], m.start[1]]];
    v.extend_from_slice(&m.waypoints);
    v
}

/// Hundreds of random boxes around a clear serpentine route.
pub fn clutter() -> Scenario {
    let mut s = empty("clutter", describe("clutter"), [-15.0, -15.0], [15.0, 15.0]);
    s.mission = Mission {
        start: [-13.0, -12.0, 0.0],
        waypoints: vec![
            [12.0, -12.0],
            [12.0, -4.0],
            [-12.0, -4.0],
            [-12.0, 4.0],
            [12.0, 4.0],
            [12.0, 12.0],
            [-12.0, 12.0],
        ],
        speed_mps: 1.2,
    };
    let r = route(&s.mission);
    let mut rng = ChaCha8Rng::seed_from_u64(0xC1u64);
    let mut n = 0;
    while n < 400 {
        let c = [rng.gen_range(-14.5..14.5), rng.gen_range(-14.5..14.5)];
        let size: [f64; 3] = [
            rng.gen_range(0.15..1.0),
            rng.gen_range(0.15..1.0),
            rng.gen_range(0.1..1.5),
        ];
        let rad = 0.5 * (size[0].hypot(size[1]));
        if poly_dist(c, &r) < rad + 1.1 {
            continue;
        }
        n += 1;
        let refl = rng.gen_range(5..90);
        let yaw = rng.gen_range(0.0..180.0);
        s.objects
            .push(boxo(&format!("box {n}"), refl, c, size, yaw));
    }
    clear_driven_path(&mut s, 0.35, footprint);
    s
}

/// A maze of `n × n` cells of 2.5 m (depth-first carving), mission through it.
pub fn maze(n: usize) -> Scenario {
    let cell = 2.5;
    let half = 0.5 * cell * n as f64;
    let mut s = empty(
        "maze",
        describe("maze"),
        [-half - 1.0, -half - 1.0],
        [half + 1.0, half + 1.0],
    );
    let mut rng = ChaCha8Rng::seed_from_u64(0x3A2Eu64);
    // walls: east wall of (i, j) open? north wall open?
    let mut open_e = vec![false; n * n];
    let mut open_n = vec![false; n * n];
    let mut seen = vec![false; n * n];
    let mut stack = vec![(0usize, 0usize)];
    seen[0] = true;
    while let Some(&(i, j)) = stack.last() {
        let mut nb = Vec::new();
        if i + 1 < n && !seen[j * n + i + 1] {
            nb.push((i + 1, j));
        }
        if i > 0 && !seen[j * n + i - 1] {
            nb.push((i - 1, j));
        }
        if j + 1 < n && !seen[(j + 1) * n + i] {
            nb.push((i, j + 1));
        }
        if j > 0 && !seen[(j - 1) * n + i] {
            nb.push((i, j - 1));
        }
        if nb.is_empty() {
            stack.pop();
            continue;
        }
        let (a, b) = nb[rng.gen_range(0..nb.len())];
        if a > i {
            open_e[j * n + i] = true;
        } else if a < i {
            open_e[j * n + a] = true;
        } else if b > j {
            open_n[j * n + i] = true;
        } else {
            open_n[b * n + i] = true;
        }
        seen[b * n + a] = true;
        stack.push((a, b));
    }
    let x0 = -half;
    let wall = |name: String, c: [f64; 2], len: f64, yaw: f64| {
        boxo(&name, 50, c, [len + 0.15, 0.15, 1.0], yaw)
    };
    let mut o = vec![
        wall("wall S".into(), [0.0, -half], 2.0 * half, 0.0),
        wall("wall N".into(), [0.0, half], 2.0 * half, 0.0),
        wall("wall W".into(), [-half, 0.0], 2.0 * half, 90.0),
        wall("wall E".into(), [half, 0.0], 2.0 * half, 90.0),
    ];
    for j in 0..n {
        for i in 0..n {
            let cx = x0 + (i as f64 + 0.5) * cell;
            let cy = x0 + (j as f64 + 0.5) * cell;
            if i + 1 < n && !open_e[j * n + i] {
                o.push(wall(
                    format!("wall {i},{j}E"),
                    [cx + 0.5 * cell, cy],
                    cell,
                    90.0,
                ));
            }
            if j + 1 < n && !open_n[j * n + i] {
                o.push(wall(
                    format!("wall {i},{j}N"),
                    [cx, cy + 0.5 * cell],
                    cell,
                    0.0,
                ));
            }
        }
    }
    s.objects = o;
    // breadth-first path from (0,0) to (n−1, n−1)
    let mut prev = vec![usize::MAX; n * n];
    let mut q = std::collections::VecDeque::from([0usize]);
    prev[0] = 0;
    while let Some(k) = q.pop_front() {
        let (i, j) = (k % n, k / n);
        let mut go = |nk: usize, q: &mut std::collections::VecDeque<usize>| {
            if prev[nk] == usize::MAX {
                prev[nk] = k;
                q.push_back(nk);
            }
        };
        if i + 1 < n && open_e[k] {
            go(k + 1, &mut q);
        }
        if i > 0 && open_e[k - 1] {
            go(k - 1, &mut q);
        }
        if j + 1 < n && open_n[k] {
            go(k + n, &mut q);
        }
        if j > 0 && open_n[k - n] {
            go(k - n, &mut q);
        }
    }
    let mut path = vec![n * n - 1];
    while let Some(&k) = path.last() {
        if k == 0 {
            break;
        }
        path.push(prev[k]);
    }
    path.reverse();
    let centre = |k: usize| {
        [
            x0 + ((k % n) as f64 + 0.5) * cell,
            x0 + ((k / n) as f64 + 0.5) * cell,
        ]
    };
    // cell centres and the doorways between them, so the rover stays off the wall ends
    let mut pts: Vec<[f64; 2]> = Vec::new();
    for (i, k) in path.iter().enumerate() {
        let c = centre(*k);
        if i > 0 {
            let p = centre(path[i - 1]);
            pts.push([0.5 * (p[0] + c[0]), 0.5 * (p[1] + c[1])]);
        }
        pts.push(c);
    }
    let start = pts[0];
    let first_dir = pts
        .get(1)
        .map_or(0.0, |p| (p[1] - start[1]).atan2(p[0] - start[0]));
    s.mission = Mission {
        start: [start[0], start[1], first_dir.to_degrees()],
        waypoints: pts[1..].to_vec(),
        speed_mps: 0.8,
    };
    s
}

/// The large field: flat 60 × 60 m, 60 boxes (10 cm – 1.2 m tall) and posts scattered at
/// least 1.5 m from the survey's lanes, and a lawn-mower survey of 12 waypoints: six 50 m
/// lanes 10 m apart and a last 25 m leg (375 m).
pub fn field() -> Scenario {
    let mut s = empty("field", describe("field"), [-30.0, -30.0], [30.0, 30.0]);
    s.terrain.reflectivity = 14;
    let mut wps = Vec::new();
    for (k, x) in [-25.0, -15.0, -5.0, 5.0, 15.0, 25.0]
        .into_iter()
        .enumerate()
    {
        let (a, b) = if k % 2 == 0 {
            (-25.0, 25.0)
        } else {
            (25.0, -25.0)
        };
        if k > 0 {
            wps.push([x, a]);
        }
        wps.push([x, b]);
    }
    wps.push([0.0, -25.0]);
    s.mission = Mission {
        start: [-25.0, -27.0, 90.0],
        waypoints: wps,
        speed_mps: 1.0,
    };
    let r = route(&s.mission);
    let mut rng = ChaCha8Rng::seed_from_u64(0xF1E1D);
    let mut n = 0;
    while n < 60 {
        let c = [rng.gen_range(-29.0..29.0), rng.gen_range(-29.0..29.0)];
        let refl = rng.gen_range(8..90);
        let (shape, rad) = if rng.gen_bool(0.7) {
            let size = [
                rng.gen_range(0.25..1.2),
                rng.gen_range(0.25..1.2),
                rng.gen_range(0.1..1.2),
            ];
            (
                Shape::Box {
                    center: c,
                    size,
                    yaw_deg: rng.gen_range(0.0..180.0),
                    bottom: 0.0,
                },
                0.5 * size[0].hypot(size[1]),
            )
        } else {
            let r = rng.gen_range(0.05..0.25);
            (
                Shape::Cylinder {
                    center: c,
                    radius: r,
                    height: rng.gen_range(0.6..1.8),
                    bottom: 0.0,
                },
                r,
            )
        };
        if poly_dist(c, &r) < rad + 1.5 {
            continue;
        }
        n += 1;
        let name = match shape {
            Shape::Box { .. } => format!("box {n}"),
            _ => format!("post {n}"),
        };
        s.objects.push(obj(&name, refl, shape));
    }
    clear_driven_path(&mut s, 0.35, footprint);
    s
}

/// [`field`] with two waypoints on objects, as an operator placing them by hand might: a
/// 92 cm box whose west face lies 0.25 m west of waypoint 9, and a 25 cm box whose west face
/// touches waypoint 6.
pub fn field_blocked() -> Scenario {
    let mut s = field();
    s.name = "field-blocked".into();
    s.description = describe("field-blocked").into();
    let w9 = s.mission.waypoints[8];
    let w6 = s.mission.waypoints[5];
    s.objects.push(boxo(
        "bin crate (92 cm)",
        40,
        [w9[0] + 0.46 - 0.25, w9[1]],
        [0.92, 0.92, 0.92],
        0.0,
    ));
    s.objects.push(boxo(
        "low box (25 cm)",
        40,
        [w6[0] + 0.125, w6[1]],
        [0.25, 0.25, 0.25],
        0.0,
    ));
    s
}

/// Random terrain and objects.
pub fn random(seed: u64) -> Scenario {
    random_sized(seed, None)
}

/// [`random`] in a square of `size` m (else 24–50 m from the seed), with as many objects per
/// square metre as the seeded sizes have on average and a waypoint per 8 m of side (at least
/// 5). `random:SEED` is unchanged by the size option.
pub fn random_sized(seed: u64, size: Option<f64>) -> Scenario {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let drawn: f64 = rng.gen_range(12.0..25.0);
    let half = size.map_or(drawn, |z| z / 2.0);
    let mut s = empty("random", describe("random"), [-half, -half], [half, half]);
    s.name = match size {
        Some(z) => format!("random:{seed}:{z}"),
        None => format!("random:{seed}"),
    };
    s.terrain.slope = [rng.gen_range(-0.04..0.04), rng.gen_range(-0.04..0.04)];
    s.terrain.roughness = rng.gen_range(0.0..0.08);
    s.terrain.seed = seed;
    for _ in 0..rng.gen_range(0..4) {
        s.terrain.bumps.push(Bump {
            center: [rng.gen_range(-half..half), rng.gen_range(-half..half)],
            radius: rng.gen_range(1.0..3.0),
            height: rng.gen_range(-0.15..0.2),
        });
    }
    let inner = half - 3.0;
    let start = [rng.gen_range(-inner..inner), rng.gen_range(-inner..inner)];
    let mut wps: Vec<[f64; 2]> = Vec::new();
    let mut last = start;
    let (n_wps, spacing) = match size {
        Some(z) => (((z / 8.0).round() as usize).max(5), (z / 6.0).max(4.0)),
        None => (5, 4.0),
    };
    while wps.len() < n_wps {
        let p = [rng.gen_range(-inner..inner), rng.gen_range(-inner..inner)];
        let d = ((p[0] - last[0]).powi(2) + (p[1] - last[1]).powi(2)).sqrt();
        if d > spacing {
            wps.push(p);
            last = p;
        }
    }
    let yaw = (wps[0][1] - start[1])
        .atan2(wps[0][0] - start[0])
        .to_degrees();
    s.mission = Mission {
        start: [start[0], start[1], yaw],
        waypoints: wps,
        speed_mps: rng.gen_range(0.6..1.8),
    };
    let r = route(&s.mission);
    let mut n_obj = rng.gen_range(20..80);
    if size.is_some() {
        // the seeded worlds' mean density: 50 objects on (2 × 18.5 m)²
        let per_m2 = 50.0 / (37.0f64 * 37.0);
        let scaled = f64::from(n_obj as u32) / 50.0 * per_m2 * (2.0 * half).powi(2);
        n_obj = (scaled.round() as usize).clamp(1, 5000);
    }
    let mut tries = 0;
    while s.objects.len() < n_obj && tries < 100 * n_obj.max(100) {
        tries += 1;
        let c = [rng.gen_range(-half..half), rng.gen_range(-half..half)];
        let refl = rng.gen_range(5..100);
        let (shape, rad) = match rng.gen_range(0..5) {
            0 | 1 => {
                let size: [f64; 3] = [
                    rng.gen_range(0.2..2.0),
                    rng.gen_range(0.2..2.0),
                    rng.gen_range(0.1..2.0),
                ];
                (
                    Shape::Box {
                        center: c,
                        size,
                        yaw_deg: rng.gen_range(0.0..180.0),
                        bottom: 0.0,
                    },
                    0.5 * size[0].hypot(size[1]),
                )
            }
            2 => {
                let r = rng.gen_range(0.05..0.6);
                (
                    Shape::Cylinder {
                        center: c,
                        radius: r,
                        height: rng.gen_range(0.2..3.0),
                        bottom: 0.0,
                    },
                    r,
                )
            }
            3 => {
                let r = rng.gen_range(0.2..1.0);
                (
                    Shape::Sphere {
                        center: c,
                        radius: r,
                        bottom: rng.gen_range(-0.3 * r..0.0),
                    },
                    r,
                )
            }
            _ => {
                let cr = rng.gen_range(1.0..2.5);
                (
                    Shape::Tree {
                        center: c,
                        trunk_radius: rng.gen_range(0.1..0.3),
                        canopy_radius: cr,
                        canopy_bottom: rng.gen_range(1.2..2.5),
                    },
                    cr,
                )
            }
        };
        if poly_dist(c, &r) < rad + 1.1 {
            continue;
        }
        let n = s.objects.len() + 1;
        s.objects.push(obj(&format!("object {n}"), refl, shape));
    }
    clear_driven_path(&mut s, 0.35, footprint);
    s
}
