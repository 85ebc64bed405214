//! `lidarnav experiment batch`: randomised worlds and missions, optionally with faults.
use crate::ui::Ctx;
use anyhow::Context;
use lidarnav_autonomy::{EventKind, Latency, LatencySummary};
use lidarnav_experiment::batch::{
    apply_faults, batch_world, corridor_feasible, reason_pattern, route_length_m, time_limit_s,
    Faults, InjectedFault,
};
use lidarnav_experiment::{agent_config_for, figure, run_on_the_fly, RunOptions};
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

#[derive(clap::Args, Debug, Clone)]
pub struct BatchArgs {
    /// Seeds: an inclusive range `A..B` or a list `1,5,9`.
    #[arg(long, default_value = "1..200")]
    pub seeds: String,
    /// Faults injected into every run: `all`, `none`, or a comma list of imu-dropout,
    /// float-rtk, packet-loss, clock-reset (1 s IMU dropout, 5 s float RTK, 5 % LiDAR packet
    /// loss, a LiDAR clock reset; times drawn per seed while the rover drives).
    #[arg(long, default_value = "none")]
    pub faults: String,
    /// Boxes (10 cm – 1 m tall) placed across the route of every world, each kept only where
    /// the mission stays feasible, so that the rover meets obstacles in its plan's way.
    #[arg(long, default_value_t = 2)]
    pub blockers: usize,
    /// People walking to and fro across and along the route's legs in every world (seeded,
    /// 0.5–1.5 m/s, away from the start and the waypoints; `batch::add_movers`).
    #[arg(long, default_value_t = 0)]
    pub movers: usize,
    /// Runs in parallel (threads).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Output folder: runs.jsonl (one line per run), summary.json, figures.
    #[arg(short, long, default_value = "out/batch")]
    pub out: PathBuf,
    /// Give up a run after this much simulated time, s. Default: per mission, 30 s plus three
    /// times the straight route at the mission's speed (`batch::time_limit_s`).
    #[arg(long)]
    pub max_time: Option<f64>,
    /// Which runs get a figure-SEED.png: failures, all or none.
    #[arg(long, default_value = "failures")]
    pub figures: String,
    /// How the loop's plans move the rover (as `experiment on-the-fly --car`).
    #[arg(long, value_enum, default_value_t = crate::cmd::experiment::LoopCar::Straight)]
    pub car: crate::cmd::experiment::LoopCar,
}

/// One run's line in runs.jsonl.
#[derive(Serialize)]
struct RunLine {
    seed: u64,
    /// The ground truth's corridor check passed (see `corridor_feasible`).
    feasible: bool,
    blockers: usize,
    faults: Vec<InjectedFault>,
    /// Straight-line route length, m, and the run's simulated time limit, s.
    route_length_m: f64,
    time_limit_s: f64,
    success: bool,
    waypoints_reached: usize,
    waypoints_total: usize,
    collisions: usize,
    /// Collisions in which the rover moved, and those where a person walked into it standing.
    collisions_rover_moving: usize,
    collisions_walked_into: usize,
    min_clearance_m: f64,
    /// People: how many, the closest the box came to one, time stood waiting near one (s).
    movers: usize,
    min_distance_to_people_m: f64,
    waiting_for_people_s: f64,
    /// Stops of the collision monitor and the time it held the rover, s.
    monitor_stops: u64,
    monitor_wait_s: f64,
    mission_time_s: f64,
    path_length_m: f64,
    replans: usize,
    stops: usize,
    final_state: String,
    stop_reasons: Vec<String>,
    reaction_ms: LatencySummary,
    reaction_after_map_ms: LatencySummary,
    /// Reaction samples over the 100 ms target, and what happened in each.
    reactions_over_target: usize,
    slow_reactions: Vec<String>,
    /// 1 when the run ended while an invalidated plan still waited for a new one.
    reactions_pending: usize,
    map_update_ms: LatencySummary,
    planning_ms: LatencySummary,
    /// The final map against the truth (see `lidarnav_experiment::map_quality`).
    map_occupied_in_band: usize,
    map_false_in_band: usize,
    map_below_terrain: usize,
    /// False voxels along a person's path: what people left in the map.
    map_ghosts: usize,
    /// Objects at least 5 cm tall that the final map lacks, by name.
    map_missed_objects: Vec<String>,
    sim_time_s: f64,
    wall_time_s: f64,
    error: Option<String>,
}

/// summary.json.
#[derive(Serialize)]
pub struct BatchSummary {
    pub seeds: String,
    pub faults: Faults,
    pub blockers_per_world: usize,
    /// The simulated time limit of a run: `--max-time`, or the per-mission rule.
    pub time_limit: String,
    pub runs: usize,
    pub errors: usize,
    pub feasible: usize,
    pub succeeded: usize,
    pub succeeded_feasible: usize,
    /// Of the feasible missions, the share that reached every waypoint without a collision.
    pub success_rate_feasible: f64,
    pub collisions: usize,
    pub runs_with_collisions: Vec<u64>,
    /// People per world (`--movers`), collisions in which the rover moved (and their seeds),
    /// collisions where a person walked into the standing rover, the smallest distance to a
    /// person, the time spent standing near people and the collision monitor's stops.
    pub movers_per_world: usize,
    pub collisions_rover_moving: usize,
    pub runs_with_moving_collisions: Vec<u64>,
    pub collisions_walked_into: usize,
    pub min_distance_to_people_m: f64,
    pub waiting_for_people_s: f64,
    pub monitor_stops: u64,
    pub failed_feasible: Vec<u64>,
    pub min_clearance_m: f64,
    pub stops: usize,
    /// Stop reasons (numbers stripped) and how often they were given.
    pub stop_reasons: BTreeMap<String, usize>,
    /// Reaction over every run: from the oldest LiDAR return of the map update that made
    /// the current plan collide to the adoption of a new plan (see `AgentMetrics::reaction`).
    pub reaction_ms: LatencySummary,
    /// The part of the reaction after the map update (see `AgentMetrics::reaction_after_map`).
    pub reaction_after_map_ms: LatencySummary,
    /// Reaction samples over the one-revolution target of 100 ms
    /// (`autonomy::REACTION_TARGET_S`), and the seeds they came from.
    pub reactions_over_target: usize,
    pub seeds_with_slow_reactions: Vec<u64>,
    /// Runs that ended while an invalidated plan still waited for a new one (no sample).
    pub reactions_pending: usize,
    pub map_update_ms: LatencySummary,
    pub planning_ms: LatencySummary,
    /// Map quality of the final maps, summed over the runs: occupied voxels in the vehicle's
    /// band, those farther than 0.3 m from every true object, those a voxel or more below
    /// the terrain, and the true objects ≥ 5 cm missing (with the seeds of each).
    pub map_occupied_in_band: usize,
    pub map_false_in_band: usize,
    pub seeds_with_false_voxels: Vec<u64>,
    pub map_below_terrain: usize,
    /// Ghosts: false voxels along a person's path (and the seeds with any).
    pub map_ghosts: usize,
    pub seeds_with_ghosts: Vec<u64>,
    pub map_missed_objects: usize,
    pub seeds_with_missed_objects: Vec<u64>,
    pub sim_time_s: f64,
    pub cpu_time_s: Option<f64>,
    pub cpu_s_per_sim_s: Option<f64>,
    pub wall_time_s: f64,
}

fn parse_seeds(s: &str) -> anyhow::Result<Vec<u64>> {
    if let Some((a, b)) = s.split_once("..") {
        let a: u64 = a
            .trim()
            .parse()
            .with_context(|| format!("seed range start {a:?}"))?;
        let b: u64 = b
            .trim()
            .trim_start_matches('=')
            .parse()
            .with_context(|| format!("seed range end {b:?}"))?;
        anyhow::ensure!(a <= b, "empty seed range {s:?}");
        return Ok((a..=b).collect());
    }
    s.split(',')
        .map(|w| {
            w.trim()
                .parse::<u64>()
                .with_context(|| format!("seed {w:?} is not a number"))
        })
        .collect()
}

pub fn run(ctx: &Ctx, a: &BatchArgs) -> anyhow::Result<BatchSummary> {
    let seeds = parse_seeds(&a.seeds)?;
    let faults = Faults::parse(&a.faults).map_err(anyhow::Error::msg)?;
    anyhow::ensure!(
        matches!(a.figures.as_str(), "failures" | "all" | "none"),
        "--figures must be failures, all or none"
    );
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let runs_path = a.out.join("runs.jsonl");
    let runs_file = Mutex::new(std::io::BufWriter::new(
        std::fs::File::create(&runs_path)
            .with_context(|| format!("creating {}", runs_path.display()))?,
    ));
    let cpu0 = crate::cmd::experiment::cpu_time_s();
    let wall0 = std::time::Instant::now();
    let pb = ctx.progress(seeds.len() as u64, "runs");
    let next = AtomicUsize::new(0);
    struct Acc {
        lines: Vec<RunLine>,
        reaction: Latency,
        after_map: Latency,
        map_update: Latency,
        planning: Latency,
    }
    let acc = Mutex::new(Acc {
        lines: Vec::new(),
        reaction: Latency::new(),
        after_map: Latency::new(),
        map_update: Latency::new(),
        planning: Latency::new(),
    });
    let first_err: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    let jobs = a.jobs.clamp(1, 64);
    std::thread::scope(|s| {
        for _ in 0..jobs {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(&seed) = seeds.get(i) else { break };
                let res = one_run(a, seed, &faults);
                let line = match res {
                    Ok((line, reaction, after_map, mu, pl, png)) => {
                        if let Some(png) = png {
                            let p = a.out.join(format!("figure-{seed}.png"));
                            if let Err(e) = std::fs::write(&p, png) {
                                tracing::warn!(path = %p.display(), error = %e, "figure not written");
                            }
                        }
                        if let Ok(mut g) = acc.lock() {
                            g.reaction.extend(&reaction);
                            g.after_map.extend(&after_map);
                            g.map_update.extend(&mu);
                            g.planning.extend(&pl);
                        }
                        line
                    }
                    Err(e) => {
                        tracing::error!(seed, error = %format!("{e:#}"), "batch run failed");
                        error_line(seed, &e)
                    }
                };
                let text = serde_json::to_string(&line).unwrap_or_default();
                if let Ok(mut f) = runs_file.lock() {
                    // one flushed line per finished run: an interrupted batch keeps its runs
                    if let Err(e) = writeln!(f, "{text}").and_then(|_| f.flush()) {
                        if let Ok(mut fe) = first_err.lock() {
                            fe.get_or_insert(anyhow::anyhow!("writing {}: {e}", runs_path.display()));
                        }
                    }
                }
                pb.set_message(format!(
                    "seed {seed}: {}",
                    if line.error.is_some() {
                        "error"
                    } else if line.success {
                        "ok"
                    } else {
                        "FAILED"
                    }
                ));
                if let Ok(mut g) = acc.lock() {
                    g.lines.push(line);
                }
                pb.inc(1);
            });
        }
    });
    pb.finish_and_clear();
    if let Some(e) = first_err.into_inner().ok().flatten() {
        return Err(e);
    }
    runs_file
        .into_inner()
        .map_err(|_| anyhow::anyhow!("runs.jsonl writer poisoned"))?
        .flush()
        .with_context(|| format!("writing {}", runs_path.display()))?;
    let acc = acc
        .into_inner()
        .map_err(|_| anyhow::anyhow!("batch results poisoned"))?;
    let mut lines = acc.lines;
    lines.sort_by_key(|l| l.seed);
    let ok: Vec<&RunLine> = lines.iter().filter(|l| l.error.is_none()).collect();
    let feasible = ok.iter().filter(|l| l.feasible).count();
    let succeeded_feasible = ok.iter().filter(|l| l.feasible && l.success).count();
    let mut stop_reasons = BTreeMap::new();
    for l in &ok {
        for r in &l.stop_reasons {
            *stop_reasons.entry(reason_pattern(r)).or_insert(0) += 1;
        }
    }
    let sim_time_s: f64 = ok.iter().map(|l| l.sim_time_s).sum();
    let cpu = match (cpu0, crate::cmd::experiment::cpu_time_s()) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    let seeds_where = |f: fn(&RunLine) -> bool| -> Vec<u64> {
        ok.iter().filter(|l| f(l)).map(|l| l.seed).collect()
    };
    let summary = BatchSummary {
        seeds: a.seeds.clone(),
        faults,
        blockers_per_world: a.blockers,
        time_limit: a.max_time.map_or_else(
            || {
                format!(
                    "per mission: {} s + {} x straight route / speed",
                    lidarnav_experiment::batch::TIME_BASE_S,
                    lidarnav_experiment::batch::TIME_FACTOR
                )
            },
            |t| format!("{t} s"),
        ),
        runs: lines.len(),
        errors: lines.len() - ok.len(),
        feasible,
        succeeded: ok.iter().filter(|l| l.success).count(),
        succeeded_feasible,
        success_rate_feasible: if feasible > 0 {
            succeeded_feasible as f64 / feasible as f64
        } else {
            0.0
        },
        collisions: ok.iter().map(|l| l.collisions).sum(),
        runs_with_collisions: seeds_where(|l| l.collisions > 0),
        movers_per_world: a.movers,
        collisions_rover_moving: ok.iter().map(|l| l.collisions_rover_moving).sum(),
        runs_with_moving_collisions: seeds_where(|l| l.collisions_rover_moving > 0),
        collisions_walked_into: ok.iter().map(|l| l.collisions_walked_into).sum(),
        min_distance_to_people_m: ok
            .iter()
            .map(|l| l.min_distance_to_people_m)
            .filter(|c| *c >= 0.0)
            .fold(f64::INFINITY, f64::min),
        waiting_for_people_s: ok.iter().map(|l| l.waiting_for_people_s).sum(),
        monitor_stops: ok.iter().map(|l| l.monitor_stops).sum(),
        failed_feasible: seeds_where(|l| l.feasible && !l.success),
        min_clearance_m: ok
            .iter()
            .map(|l| l.min_clearance_m)
            .filter(|c| *c >= 0.0)
            .fold(f64::INFINITY, f64::min),
        stops: ok.iter().map(|l| l.stops).sum(),
        stop_reasons,
        reaction_ms: acc.reaction.summary(),
        reaction_after_map_ms: acc.after_map.summary(),
        reactions_over_target: ok.iter().map(|l| l.reactions_over_target).sum(),
        seeds_with_slow_reactions: seeds_where(|l| l.reactions_over_target > 0),
        reactions_pending: ok.iter().map(|l| l.reactions_pending).sum(),
        map_update_ms: acc.map_update.summary(),
        planning_ms: acc.planning.summary(),
        map_occupied_in_band: ok.iter().map(|l| l.map_occupied_in_band).sum(),
        map_false_in_band: ok.iter().map(|l| l.map_false_in_band).sum(),
        seeds_with_false_voxels: seeds_where(|l| l.map_false_in_band > 0),
        map_below_terrain: ok.iter().map(|l| l.map_below_terrain).sum(),
        map_ghosts: ok.iter().map(|l| l.map_ghosts).sum(),
        seeds_with_ghosts: seeds_where(|l| l.map_ghosts > 0),
        map_missed_objects: ok.iter().map(|l| l.map_missed_objects.len()).sum(),
        seeds_with_missed_objects: seeds_where(|l| !l.map_missed_objects.is_empty()),
        sim_time_s,
        cpu_time_s: cpu,
        cpu_s_per_sim_s: cpu.map(|c| c / sim_time_s.max(1e-9)),
        wall_time_s: wall0.elapsed().as_secs_f64(),
    };
    let p = a.out.join("summary.json");
    std::fs::write(&p, serde_json::to_string_pretty(&summary)?)
        .with_context(|| format!("writing {}", p.display()))?;
    let s = &summary;
    ctx.summary(s, || {
        format!(
            "batch {} (faults: {}): {} runs, {} feasible by the ground truth; {} of those succeeded ({:.1} %); \
             {} collisions (ground truth){}; {} stops; reaction p50 {:.1} ms / p99 {:.1} ms / max {:.1} ms over {} plan invalidations ({} over 100 ms); \
             map update p99 {:.1} ms, planning p99 {:.1} ms; {:.0} s simulated, {} CPU s per simulated s; {:.0} s wall.\n\
             outputs in {}: runs.jsonl, summary.json{}",
            s.seeds,
            if a.faults == "none" { "none".to_string() } else { a.faults.clone() },
            s.runs,
            s.feasible,
            s.succeeded_feasible,
            100.0 * s.success_rate_feasible,
            s.collisions,
            if s.runs_with_collisions.is_empty() {
                String::new()
            } else {
                format!(" in seeds {:?}", s.runs_with_collisions)
            },
            s.stops,
            s.reaction_ms.p50_ms,
            s.reaction_ms.p99_ms,
            s.reaction_ms.max_ms,
            s.reaction_ms.count,
            s.reactions_over_target,
            s.map_update_ms.p99_ms,
            s.planning_ms.p99_ms,
            s.sim_time_s,
            s.cpu_s_per_sim_s.map_or("?".to_string(), |c| format!("{c:.2}")),
            s.wall_time_s,
            a.out.display(),
            if a.figures == "none" { "" } else { ", figure-SEED.png" },
        )
    });
    Ok(summary)
}

type RunOut = (RunLine, Latency, Latency, Latency, Latency, Option<Vec<u8>>);

fn one_run(a: &BatchArgs, seed: u64, faults: &Faults) -> anyhow::Result<RunOut> {
    let (mut sc, blockers) = batch_world(seed, a.blockers).context("building the world")?;
    let feasible = corridor_feasible(&sc, &sc.rover.vehicle).is_ok();
    lidarnav_experiment::batch::add_movers(&mut sc, a.movers, seed);
    let injected = apply_faults(&mut sc, faults, seed);
    let mut cfg = agent_config_for(&sc);
    cfg.planner.seed = seed;
    cfg.planner.car = a.car.into();
    let limit = a.max_time.unwrap_or_else(|| time_limit_s(&sc));
    anyhow::ensure!(
        limit.is_finite() && limit > 0.0,
        "--max-time must be a positive number of seconds, not {limit}"
    );
    let opts = RunOptions {
        seed,
        max_time_s: limit,
    };
    let r = run_on_the_fly(
        &sc,
        cfg,
        &opts,
        &mut |_| Ok(()),
        &mut |_| Ok(()),
        &mut |_, _| {},
    )
    .context("running")?;
    let m = &r.metrics;
    let png = match a.figures.as_str() {
        "all" => Some(figure(&r)?),
        "failures" if !m.success => Some(figure(&r)?),
        _ => None,
    };
    let mut stop_reasons: Vec<String> = m
        .events
        .iter()
        .filter(|e| e.kind == EventKind::Stop)
        .map(|e| e.detail.clone())
        .collect();
    stop_reasons.dedup();
    let am = r.agent.metrics();
    let line = RunLine {
        seed,
        feasible,
        blockers,
        faults: injected,
        route_length_m: route_length_m(&sc),
        time_limit_s: limit,
        success: m.success,
        waypoints_reached: m.waypoints_reached,
        waypoints_total: m.waypoints_total,
        collisions: m.collisions,
        collisions_rover_moving: m.collisions_rover_moving,
        collisions_walked_into: m.collisions_walked_into,
        min_clearance_m: m.min_clearance_m,
        movers: sc.movers.len(),
        min_distance_to_people_m: m.min_distance_to_people_m,
        waiting_for_people_s: m.waiting_for_people_s,
        monitor_stops: m.monitor_stops,
        monitor_wait_s: m.monitor_wait_s,
        mission_time_s: m.mission_time_s,
        path_length_m: m.path_length_m,
        replans: m.replans,
        stops: m.stops,
        final_state: match &m.final_state {
            lidarnav_autonomy::AgentState::Stopped(r) => format!("stopped: {r}"),
            s => format!("{s:?}").to_lowercase(),
        },
        stop_reasons,
        reaction_ms: m.reaction_ms,
        reaction_after_map_ms: m.reaction_after_map_ms,
        reactions_over_target: m.reactions_over_target,
        slow_reactions: m
            .events
            .iter()
            .filter(|e| e.kind == EventKind::SlowReaction)
            .map(|e| e.detail.clone())
            .collect(),
        reactions_pending: m.reactions_pending,
        map_update_ms: m.map_update_ms,
        planning_ms: m.planning_ms,
        map_occupied_in_band: m.map_quality.occupied_in_band,
        map_false_in_band: m.map_quality.false_in_band,
        map_below_terrain: m.map_quality.below_terrain,
        map_ghosts: m.map_quality.ghosts,
        map_missed_objects: m
            .map_quality
            .objects
            .iter()
            .filter(|o| o.required && !o.found)
            .map(|o| o.name.clone())
            .collect(),
        sim_time_s: m.sim_time_s,
        wall_time_s: m.wall_time_s,
        error: None,
    };
    Ok((
        line,
        r.reaction.clone(),
        am.reaction_after_map.clone(),
        am.map_update.clone(),
        am.planning.clone(),
        png,
    ))
}

fn error_line(seed: u64, e: &anyhow::Error) -> RunLine {
    let empty = Latency::new().summary();
    RunLine {
        seed,
        feasible: false,
        blockers: 0,
        faults: Vec::new(),
        route_length_m: 0.0,
        time_limit_s: 0.0,
        success: false,
        waypoints_reached: 0,
        waypoints_total: 0,
        collisions: 0,
        collisions_rover_moving: 0,
        collisions_walked_into: 0,
        min_clearance_m: -1.0,
        movers: 0,
        min_distance_to_people_m: -1.0,
        waiting_for_people_s: 0.0,
        monitor_stops: 0,
        monitor_wait_s: 0.0,
        mission_time_s: 0.0,
        path_length_m: 0.0,
        replans: 0,
        stops: 0,
        final_state: "error".into(),
        stop_reasons: Vec::new(),
        reaction_ms: empty,
        reaction_after_map_ms: empty,
        reactions_over_target: 0,
        slow_reactions: Vec::new(),
        reactions_pending: 0,
        map_update_ms: empty,
        planning_ms: empty,
        map_occupied_in_band: 0,
        map_false_in_band: 0,
        map_below_terrain: 0,
        map_ghosts: 0,
        map_missed_objects: Vec::new(),
        sim_time_s: 0.0,
        wall_time_s: 0.0,
        error: Some(format!("{e:#}")),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn seeds() {
        assert_eq!(parse_seeds("1..3").unwrap(), vec![1, 2, 3]);
        assert_eq!(parse_seeds("1..=3").unwrap(), vec![1, 2, 3]);
        assert_eq!(parse_seeds("4,9").unwrap(), vec![4, 9]);
        assert!(parse_seeds("3..1").is_err());
        assert!(parse_seeds("x").is_err());
    }
}
