#![allow(dead_code)]
#![allow(clippy::unwrap_used, clippy::expect_used)]

use lidarnav_sim::{builtin, Channel, Payload, Scenario, SensorOutput, Sim, SimOptions};

/// Runs a built-in with its mission for `secs`, returning every output.
pub fn run(sc: &Scenario, secs: f64, seed: u64) -> (Vec<SensorOutput>, lidarnav_sim::SimStats) {
    let mut sim = Sim::new(
        sc,
        SimOptions {
            seed,
            ..Default::default()
        },
    )
    .unwrap();
    let mut outs = Vec::new();
    let stats = lidarnav_sim::run(&mut sim, Some(secs), secs, &mut outs, &mut |_| Ok(())).unwrap();
    (outs, stats)
}

pub fn scenario(name: &str) -> Scenario {
    builtin::builtin(name, 1).unwrap()
}

pub fn raw(outs: &[SensorOutput], ch: Channel) -> Vec<&[u8]> {
    outs.iter()
        .filter(|o| o.channel == ch)
        .filter_map(|o| match &o.payload {
            Payload::Raw(b) => Some(&b[..]),
            _ => None,
        })
        .collect()
}

pub fn json(outs: &[SensorOutput], ch: Channel) -> Vec<&serde_json::Value> {
    outs.iter()
        .filter(|o| o.channel == ch)
        .filter_map(|o| match &o.payload {
            Payload::Json(v) => Some(v),
            _ => None,
        })
        .collect()
}
