//! Real-time factor of the simulator: one simulated second of the `benches` scenario (VLP-16 at
//! 10 Hz strongest return, IMU 100 Hz, RTK 10 Hz, ground truth on), per iteration.
//! RTF = 1 s / (time per iteration).
#![allow(clippy::unwrap_used, clippy::expect_used)]
use criterion::{criterion_group, criterion_main, Criterion};
use lidarnav_sim::{builtin, Sim, SimOptions};

fn one_second(sc: &lidarnav_sim::Scenario) -> usize {
    let mut sim = Sim::new(sc, SimOptions::default()).unwrap();
    let mut n = 0;
    while sim.time() < 1.0 - 1e-9 {
        n += sim.step_auto().unwrap().len();
    }
    n + sim.finish().len()
}

fn bench(c: &mut Criterion) {
    let sc = builtin::builtin("benches", 1).unwrap();
    // one timed pass so the factor is printed in plain words as well
    let t = std::time::Instant::now();
    let n = one_second(&sc);
    let s = t.elapsed().as_secs_f64();
    eprintln!(
        "benches, 1 simulated s: {n} outputs in {s:.3} s → real-time factor {:.1}×",
        1.0 / s
    );
    let mut g = c.benchmark_group("sim");
    g.sample_size(10);
    g.bench_function("benches_10hz_1s", |b| b.iter(|| one_second(&sc)));
    let mut dual = sc.clone();
    dual.sensors.lidar_return_mode = lidarnav_sim::scenario::ReturnMode::Dual;
    g.bench_function("benches_10hz_dual_1s", |b| b.iter(|| one_second(&dual)));
    let park = builtin::builtin("park", 1).unwrap();
    g.bench_function("park_10hz_1s", |b| b.iter(|| one_second(&park)));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
