//! Curve connections as arcs: the pieces of Dubins and Reeds–Shepp paths as
//! [`lidarnav_collision::Arc`]s, their exact swept checks, and the arcs of a curve run's path.
use crate::dubins::{self, DubinsPath, Turn};
use crate::reeds_shepp::{self, RsPath};
use crate::rrt::Connection;
use lidarnav_collision::{Arc, CollisionChecker};
use lidarnav_core::geom::wrap_angle;
use lidarnav_core::Pose2;

/// The pieces of a Dubins path as arcs.
pub fn dubins_arcs(p: &DubinsPath) -> Vec<Arc> {
    p.parts()
        .into_iter()
        .map(|(start, turn, len)| {
            let k = match turn {
                Turn::Left => 1.0 / p.radius,
                Turn::Straight => 0.0,
                Turn::Right => -1.0 / p.radius,
            };
            Arc::new(start, k, len)
        })
        .collect()
}

/// The pieces of a Reeds–Shepp path as arcs (negative lengths in reverse).
pub fn rs_arcs(p: &RsPath) -> Vec<Arc> {
    p.parts()
        .into_iter()
        .map(|q| Arc::new(q.start, q.curvature, q.length))
        .collect()
}

/// Exact swept check of a Reeds–Shepp path, piece by piece (each piece an [`Arc`], forward or
/// reverse).
pub fn rs_free(checker: &CollisionChecker, p: &RsPath) -> bool {
    rs_arcs(p).iter().all(|a| !checker.arc_collides(a))
}

/// The length driven along a Reeds–Shepp path before contact cannot be excluded (a lower
/// bound within [`lidarnav_collision::SWEEP_TOLERANCE`] of travel), `None` if it is free.
pub fn rs_first_contact(checker: &CollisionChecker, p: &RsPath) -> Option<f64> {
    let mut done = 0.0;
    for a in rs_arcs(p) {
        if let Some(t) = checker.arc_first_contact(&a) {
            return Some(done + t * a.length.abs());
        }
        done += a.length.abs();
    }
    None
}

/// The arcs that join consecutive `vertices` of a curve run (`connection` Dubins or
/// Reeds–Shepp, as in [`RrtOutcome::vertices`]), each cut into pieces of at most `step`
/// metres; empty for straight connections. The same curves the run checked, so every arc is
/// free in the run's checker.
pub fn curve_arcs(vertices: &[Pose2], connection: Connection, step: f64) -> Vec<Arc> {
    let mut out = Vec::new();
    for w in vertices.windows(2) {
        let pieces = match connection {
            Connection::Straight => return Vec::new(),
            Connection::Dubins { radius } => {
                dubins::shortest(w[0], w[1], radius).map_or_else(Vec::new, |p| dubins_arcs(&p))
            }
            Connection::ReedsShepp {
                radius,
                reverse_weight,
            } => reeds_shepp::shortest_weighted(w[0], w[1], radius, reverse_weight)
                .map_or_else(Vec::new, |p| rs_arcs(&p)),
        };
        for a in pieces.into_iter().filter(|a| a.length.abs() > 1e-9) {
            let n = (a.length.abs() / step.max(1e-3)).ceil().max(1.0) as usize;
            for k in 0..n {
                let from = a.at(k as f64 / n as f64);
                out.push(Arc::new(
                    Pose2::new(from.x, from.y, wrap_angle(from.yaw)),
                    a.curvature,
                    a.length / n as f64,
                ));
            }
        }
    }
    out
}

/// Exact swept check of a Dubins path, piece by piece.
pub fn dubins_free(checker: &CollisionChecker, p: &DubinsPath) -> bool {
    for (start, turn, len) in p.parts() {
        let r = p.radius;
        let ang = match turn {
            Turn::Straight => 0.0,
            _ => len / r,
        };
        if checker.sweep_collides(|t| dubins::advance(start, turn, len * t, r), len, ang) {
            return false;
        }
    }
    true
}
