//! The filter chains of the criterion bench on the same synthetic VLP-16 revolution, timed by
//! the CPU time of the running thread (`/proc/thread-self/stat`, Linux) as well as by the wall
//! clock: on a shared machine the wall clock counts the time other processes hold the core,
//! the thread's CPU time is what "on one core" costs. Prints one JSON line per chain.
//!
//! `cargo run --release -p lidarnav-filters --example chain_cpu -- [SECONDS]`
use lidarnav_core::PointCloud;
use lidarnav_filters::{ChainOutput, FilterChain};

#[path = "../benches/common/revolution.rs"]
mod revolution;
use revolution::{chains, revolution};

/// CPU time of this thread in seconds (user + system, clock ticks of 10 ms), if readable.
fn thread_cpu_s() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = s.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ut: f64 = f.get(11)?.parse().ok()?;
    let st: f64 = f.get(12)?.parse().ok()?;
    Some((ut + st) / 100.0)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let secs: f64 = std::env::args().nth(1).map_or(Ok(4.0), |s| s.parse())?;
    let (pts, origin) = revolution();
    let cloud = PointCloud::from_xyz(pts.iter().copied());
    for (name, cfg) in chains(origin) {
        let mut chain = FilterChain::new(cfg)?;
        let mut out = ChainOutput::default();
        chain.run(&cloud, &mut out)?;
        let (w0, c0) = (std::time::Instant::now(), thread_cpu_s());
        let mut runs = 0u32;
        let mut stage_us = Vec::new();
        while w0.elapsed().as_secs_f64() < secs || runs < 20 {
            let st = chain.run(&cloud, &mut out)?;
            stage_us.resize(st.stages.len(), 0u64);
            for (a, x) in stage_us.iter_mut().zip(&st.stages) {
                *a += x.micros;
            }
            runs += 1;
        }
        let wall = w0.elapsed().as_secs_f64();
        let cpu = match (c0, thread_cpu_s()) {
            (Some(a), Some(b)) => format!("{:.3}", (b - a) * 1e3 / runs as f64),
            _ => "null".into(),
        };
        let stages: Vec<String> = stage_us
            .iter()
            .map(|u| format!("{:.3}", *u as f64 / 1e3 / runs as f64))
            .collect();
        println!(
            "{{\"chain\":\"{name}\",\"points\":{},\"runs\":{runs},\"wall_ms\":{:.3},\"cpu_ms\":{cpu},\"stage_wall_ms\":[{}]}}",
            cloud.points.len(),
            wall * 1e3 / runs as f64,
            stages.join(",")
        );
    }
    Ok(())
}
