//! lidarnav's Reeds–Shepp lengths against OMPL 1.5's on 1000 random pairs
//! (test-data/planning/reeds_shepp_ompl.txt, see PROVENANCE.md there).
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_core::Pose2;
use lidarnav_planning::reeds_shepp;

const PLAN: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../test-data/planning/");

#[test]
fn lengths_equal_ompl_on_1000_pairs() {
    let text = std::fs::read_to_string(format!("{PLAN}reeds_shepp_ompl.txt")).unwrap();
    let mut n = 0;
    for line in text.lines().filter(|l| !l.starts_with('#')) {
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|s| s.parse().unwrap())
            .collect();
        let (a, b) = (Pose2::new(v[0], v[1], v[2]), Pose2::new(v[3], v[4], v[5]));
        let p = reeds_shepp::shortest(a, b, v[6]).expect("a path exists");
        // ours lands on the goal (checked inside) and is exactly as long as OMPL's
        assert!(
            (p.length() - v[7]).abs() < 1e-6 * (1.0 + v[7]),
            "pair {n}: {} vs OMPL {} ({:?})",
            p.length(),
            v[7],
            p.pieces()
        );
        n += 1;
    }
    assert_eq!(n, 1000);
}
