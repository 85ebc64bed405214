//! A synthetic feeder for the ground station page, for its benchmark (BENCHMARKS.md): a map of
//! `--voxels N` occupied voxels (blocks and walls 0–2 m tall over 120 m × 120 m) that keeps
//! changing (50 voxels added and 5 removed every 0.1 s), a rover driving a 30 m circle at
//! 1 m/s with its plan, 2000 points every 0.5 s, events and sensors. Not the navigation stack:
//! `lidarnav demo --gcs ADDR` is the real thing.
//!
//! `cargo run --release -p lidarnav-gcs --example synthetic -- --addr 127.0.0.1:8090
//!  --voxels 100000 --seconds 60 --token TOKEN`
use std::time::{Duration, Instant};

use lidarnav_gcs::{
    AgentStateKind, AgentStatus, Command, Event, EventKind, GcsConfig, GcsServer, RoverPose,
    SensorKind, SensorStatus, Update,
};

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        self.0 >> 33
    }
    fn below(&mut self, n: i32) -> i32 {
        (self.next() % n as u64) as i32
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut addr = "127.0.0.1:8090".to_string();
    let mut voxels = 100_000usize;
    let mut seconds = 60.0f64;
    let mut token = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut val = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--addr" => addr = val()?,
            "--voxels" => voxels = val()?.parse()?,
            "--seconds" => seconds = val()?.parse()?,
            "--token" => token = Some(val()?),
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    let gcs = GcsServer::start(GcsConfig {
        addr: addr.parse()?,
        token,
        ..GcsConfig::default()
    })?;
    println!("{}", gcs.url());

    // the map: blocks 0.3–1.5 m wide and up to 2 m tall, filled voxel by voxel
    let mut rng = Lcg(7);
    let mut map: Vec<[i32; 3]> = Vec::with_capacity(voxels);
    let mut seen = std::collections::HashSet::new();
    while map.len() < voxels {
        let (cx, cy) = (rng.below(1200) - 600, rng.below(1200) - 600);
        let (w, d, h) = (3 + rng.below(12), 3 + rng.below(12), 1 + rng.below(20));
        for i in 0..w {
            for j in 0..d {
                for k in 0..h {
                    let key = [cx + i, cy + j, k];
                    if map.len() < voxels && seen.insert(key) {
                        map.push(key);
                    }
                }
            }
        }
    }
    gcs.publish(Update {
        voxels_added: map.clone(),
        ..Update::default()
    });

    let t0 = Instant::now();
    let mut paused = false;
    let mut stopped = false;
    let mut phase = 0.0f64;
    let mut last_points = -1.0;
    let mut last_event = 0.0;
    let mut tick = 0u64;
    while t0.elapsed().as_secs_f64() < seconds {
        tick += 1;
        let t = t0.elapsed().as_secs_f64();
        let mut events = Vec::new();
        for c in gcs.try_commands() {
            match c {
                Command::Stop => stopped = true,
                Command::Pause => paused = true,
                Command::Resume => (stopped, paused) = (false, false),
                Command::SetMission { .. } => {}
            }
            events.push(Event {
                t,
                kind: EventKind::Operator,
                code: "operator".into(),
                detail: format!("{c:?}"),
            });
        }
        let moving = !paused && !stopped;
        if moving {
            phase += 0.02 / 15.0; // 1 m/s on a 15 m radius at 50 Hz
        }
        let pose = RoverPose {
            x: 15.0 * phase.cos(),
            y: 15.0 * phase.sin(),
            yaw: phase + std::f64::consts::FRAC_PI_2,
        };
        let mut u = Update {
            t,
            pose: Some(pose),
            speed_mps: if moving { 1.0 } else { 0.0 },
            agent: AgentStatus {
                state: if stopped {
                    AgentStateKind::Stopped
                } else if paused {
                    AgentStateKind::Paused
                } else {
                    AgentStateKind::Driving
                },
                reason: None,
            },
            waypoints: (0..8)
                .map(|n| {
                    let a = f64::from(n) * std::f64::consts::FRAC_PI_4;
                    [15.0 * a.cos(), 15.0 * a.sin()]
                })
                .collect(),
            current_waypoint: ((phase / std::f64::consts::FRAC_PI_4) as usize + 1) % 8,
            sensors: vec![
                SensorStatus {
                    sensor: SensorKind::Lidar,
                    rate_hz: Some(754.0),
                    sync_offset_ms: Some(0.1),
                    fix: None,
                    last_error: None,
                    ok: true,
                },
                SensorStatus {
                    sensor: SensorKind::Gnss,
                    rate_hz: Some(5.0),
                    sync_offset_ms: Some(2.0),
                    fix: Some(lidarnav_core::FixMode::FixedRtk),
                    last_error: None,
                    ok: true,
                },
            ],
            ..Update::default()
        };
        if tick.is_multiple_of(10) {
            u.plan = Some(
                (0..20)
                    .map(|n| {
                        let a = phase + f64::from(n) * 0.05;
                        [15.0 * a.cos(), 15.0 * a.sin()]
                    })
                    .collect(),
            );
        }
        if tick.is_multiple_of(5) {
            // 50 new voxels, 5 removed, every 0.1 s
            for _ in 0..50 {
                let key = [rng.below(1200) - 600, rng.below(1200) - 600, rng.below(20)];
                u.voxels_added.push(key);
            }
            for _ in 0..5 {
                let k = map[rng.below(map.len() as i32) as usize];
                u.voxels_removed.push(k);
            }
        }
        if t - last_points >= 0.5 {
            last_points = t;
            u.points = Some(
                (0..30_000)
                    .map(|n| {
                        let a = n as f32 * 0.00021;
                        let r = 4.0 + (n % 16) as f32 * 0.7;
                        [
                            pose.x as f32 + r * a.cos(),
                            pose.y as f32 + r * a.sin(),
                            (n % 16) as f32 * 0.1,
                        ]
                    })
                    .collect(),
            );
        }
        if t - last_event >= 5.0 {
            last_event = t;
            events.push(Event {
                t,
                kind: EventKind::Replan,
                code: "replanned".into(),
                detail: "a segment ahead became blocked".into(),
            });
        }
        u.events = events;
        gcs.publish(u);
        std::thread::sleep(Duration::from_millis(20));
    }
    let s = gcs.stats();
    println!(
        "{{\"bytes_sent\": {}, \"frames_sent\": {}, \"seconds\": {seconds}, \"snapshots\": {}}}",
        s.bytes_sent, s.frames_sent, s.snapshots
    );
    Ok(())
}
