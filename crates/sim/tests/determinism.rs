//! Same seed, same bytes; another seed, other bytes.
#![allow(clippy::unwrap_used, clippy::expect_used)]
mod common;
use common::*;
use lidarnav_sim::Payload;

fn digest(outs: &[lidarnav_sim::SensorOutput]) -> Vec<u8> {
    let mut v = Vec::new();
    for o in outs {
        v.extend_from_slice(&o.log_time.0.to_le_bytes());
        v.extend_from_slice(o.channel.topic().as_bytes());
        match &o.payload {
            Payload::Raw(b) => v.extend_from_slice(b),
            Payload::Json(j) => v.extend_from_slice(j.to_string().as_bytes()),
        }
    }
    v
}

#[test]
fn same_seed_same_bytes() {
    let mut sc = scenario("park");
    sc.transport.udp_loss = 0.01;
    sc.transport.udp_duplication = 0.01;
    let a = digest(&run(&sc, 0.5, 42).0);
    let b = digest(&run(&sc, 0.5, 42).0);
    assert!(a.len() > 300_000);
    assert!(a == b, "two runs with one seed differ");
    let c = digest(&run(&sc, 0.5, 43).0);
    assert!(a != c, "another seed must change the noise");
}

#[test]
fn log_times_never_go_back() {
    let (outs, _) = run(&scenario("square"), 0.5, 1);
    assert!(outs.windows(2).all(|w| w[0].log_time <= w[1].log_time));
}
