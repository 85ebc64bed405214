//! Reeds–Shepp curves: shortest paths of a car with a minimum turning radius that may drive
//! forward and in reverse (Reeds & Shepp 1990).
//!
//! Reeds and Shepp show that a shortest path is one of 48 words made of circular arcs at the
//! minimum radius (C) and straight pieces (S), with at most two cusps, in the families
//! C|C|C, CC|C, C|CC, CSC, CC_u|C_uC, C|C_uC_u|C, C|C_{π/2}SC, CSC_{π/2}|C, C|C_{π/2}SC_{π/2}|C.
//! The closed-form solutions below are written for a few base words that start with a forward
//! left turn, in the unit-radius frame of the start pose; the other words follow from three
//! symmetries of the problem (the paper's section 8):
//! - *time flip* — the goal `(−x, y, −φ)` with every piece's direction reversed;
//! - *reflection* — the goal `(x, −y, −φ)` with left and right swapped;
//! - *backwards* — the goal seen from the end, `(x cos φ + y sin φ, x sin φ − y cos φ, φ)`,
//!   with the pieces in reverse order.
//!
//! Every candidate is integrated to its end pose and kept only if it lands on the target (as
//! in [`crate::dubins`]), so a slip in a formula can cost optimality, never correctness.
use crate::dubins::{advance, Turn};
use lidarnav_core::geom::wrap_angle;
use lidarnav_core::Pose2;
use std::f64::consts::{FRAC_PI_2, PI};

/// Most pieces in a Reeds–Shepp word (C|C_{π/2}SC_{π/2}|C).
pub const MAX_PIECES: usize = 5;

/// A Reeds–Shepp path: up to five pieces `(turn, signed length in metres)` at turning radius
/// `radius`; a negative length is driven in reverse.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RsPath {
    pub start: Pose2,
    pub radius: f64,
    pieces: [(Turn, f64); MAX_PIECES],
    n: usize,
}

/// One piece of a path as driven: where it starts, its turn, its signed length (metres,
/// negative in reverse) and its signed curvature (1/m, positive to the left).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Piece {
    pub start: Pose2,
    pub turn: Turn,
    pub length: f64,
    pub curvature: f64,
}

impl Piece {
    /// The pose after the signed arc length `s` along the piece.
    pub fn at(&self, s: f64) -> Pose2 {
        advance_k(self.start, self.curvature, s)
    }
}

/// The pose after the signed arc length `s` at signed curvature `k` from `p`.
pub fn advance_k(p: Pose2, k: f64, s: f64) -> Pose2 {
    if k == 0.0 {
        advance(p, Turn::Straight, s, 1.0)
    } else if k > 0.0 {
        advance(p, Turn::Left, s, 1.0 / k)
    } else {
        advance(p, Turn::Right, s, -1.0 / k)
    }
}

fn curvature(turn: Turn, r: f64) -> f64 {
    match turn {
        Turn::Left => 1.0 / r,
        Turn::Straight => 0.0,
        Turn::Right => -1.0 / r,
    }
}

impl RsPath {
    /// The pieces with their signed lengths (metres).
    pub fn pieces(&self) -> &[(Turn, f64)] {
        &self.pieces[..self.n]
    }

    /// Total length driven (forward and reverse), metres.
    pub fn length(&self) -> f64 {
        self.pieces().iter().map(|p| p.1.abs()).sum()
    }

    /// Length driven, metres, with every metre in reverse counted `reverse_weight` times.
    pub fn cost(&self, reverse_weight: f64) -> f64 {
        self.pieces()
            .iter()
            .map(|p| {
                if p.1 < 0.0 {
                    -reverse_weight * p.1
                } else {
                    p.1
                }
            })
            .sum()
    }

    /// Length driven in reverse, metres.
    pub fn reverse_length(&self) -> f64 {
        self.pieces()
            .iter()
            .filter(|p| p.1 < 0.0)
            .map(|p| -p.1)
            .sum()
    }

    /// Number of changes of direction (cusps) between non-empty pieces.
    pub fn cusps(&self) -> usize {
        let dirs: Vec<bool> = self
            .pieces()
            .iter()
            .filter(|p| p.1 != 0.0)
            .map(|p| p.1 > 0.0)
            .collect();
        dirs.windows(2).filter(|w| w[0] != w[1]).count()
    }

    /// The non-empty pieces as driven.
    pub fn parts(&self) -> Vec<Piece> {
        let mut p = self.start;
        let mut out = Vec::with_capacity(self.n);
        for &(turn, len) in self.pieces() {
            if len != 0.0 {
                out.push(Piece {
                    start: p,
                    turn,
                    length: len,
                    curvature: curvature(turn, self.radius),
                });
            }
            p = advance(p, turn, len, self.radius);
        }
        out
    }

    /// The pose after `s` metres driven (clamped to the path).
    pub fn sample(&self, s: f64) -> Pose2 {
        let mut p = self.start;
        let mut left = s.clamp(0.0, self.length());
        for &(t, l) in self.pieces() {
            let d = left.min(l.abs());
            p = advance(p, t, d * l.signum(), self.radius);
            left -= d;
            if left <= 0.0 {
                break;
            }
        }
        p
    }

    /// The end pose.
    pub fn end(&self) -> Pose2 {
        let mut p = self.start;
        for &(t, l) in self.pieces() {
            p = advance(p, t, l, self.radius);
        }
        p
    }

    /// The first `s` metres driven of the path.
    pub fn truncated(&self, s: f64) -> RsPath {
        let mut left = s.max(0.0);
        let mut out = *self;
        for p in out.pieces[..out.n].iter_mut() {
            let d = left.min(p.1.abs());
            p.1 = d * p.1.signum();
            left -= d;
        }
        out
    }
}

/// `(r, θ)` of the vector `(x, y)`.
fn polar(x: f64, y: f64) -> (f64, f64) {
    ((x * x + y * y).sqrt(), y.atan2(x))
}

/// Slack for the sign conditions: boundary cases go through, the end-pose check decides.
const EPS: f64 = 1e-10;

type Word = ([Turn; MAX_PIECES], [f64; MAX_PIECES], usize);
type Lens = [f64; MAX_PIECES];

fn lens(v: &[f64]) -> Lens {
    let mut out = [0.0; MAX_PIECES];
    out[..v.len()].copy_from_slice(v);
    out
}

use Turn::{Left as L, Right as R, Straight as S};

/// L⁺S⁺L⁺.
fn lp_sp_lp(x: f64, y: f64, phi: f64, sp: f64, cp: f64) -> Option<Lens> {
    let (u, t) = polar(x - sp, y - 1.0 + cp);
    if t < -EPS {
        return None;
    }
    let v = wrap_angle(phi - t);
    (v >= -EPS).then(|| lens(&[t, u, v]))
}

/// L⁺S⁺R⁺.
fn lp_sp_rp(x: f64, y: f64, phi: f64, sp: f64, cp: f64) -> Option<Lens> {
    let (u1, t1) = polar(x + sp, y - 1.0 - cp);
    let u1s = u1 * u1;
    if u1s < 4.0 {
        return None;
    }
    let u = (u1s - 4.0).sqrt();
    let t = wrap_angle(t1 + 2.0f64.atan2(u));
    let v = wrap_angle(t - phi);
    (t >= -EPS && v >= -EPS).then(|| lens(&[t, u, v]))
}

/// L⁺R⁻L (the last piece either way: C|C|C and C|CC).
fn lp_rm_l(x: f64, y: f64, phi: f64, sp: f64, cp: f64) -> Option<Lens> {
    let (u1, th) = polar(x - sp, y - 1.0 + cp);
    if u1 > 4.0 {
        return None;
    }
    let u = -2.0 * (0.25 * u1).min(1.0).asin();
    let t = wrap_angle(th + 0.5 * u + PI);
    let v = wrap_angle(phi - t + u);
    (t >= -EPS && u <= EPS).then(|| lens(&[t, u, v]))
}

/// The first and last angles of the CCCC words, given the middle ones.
fn tau_omega(u: f64, v: f64, xi: f64, eta: f64, phi: f64) -> (f64, f64) {
    let delta = wrap_angle(u - v);
    let a = u.sin() - delta.sin();
    let b = u.cos() - delta.cos() - 1.0;
    let t1 = (eta * a - xi * b).atan2(xi * a + eta * b);
    let t2 = 2.0 * (delta.cos() - v.cos() - u.cos()) + 3.0;
    let tau = if t2 < 0.0 {
        wrap_angle(t1 + PI)
    } else {
        wrap_angle(t1)
    };
    (tau, wrap_angle(tau - u + v - phi))
}

/// L⁺R⁺_u L⁻_u R⁻ (CC_u|C_uC).
fn lp_rup_lum_rm(x: f64, y: f64, phi: f64, sp: f64, cp: f64) -> Option<Lens> {
    let (xi, eta) = (x + sp, y - 1.0 - cp);
    let rho = 0.25 * (2.0 + (xi * xi + eta * eta).sqrt());
    if rho > 1.0 {
        return None;
    }
    let u = rho.acos();
    let (t, v) = tau_omega(u, -u, xi, eta, phi);
    (t >= -EPS && v <= EPS).then(|| lens(&[t, u, -u, v]))
}

/// L⁺R⁻_u L⁻_u R⁺ (C|C_uC_u|C).
fn lp_rum_lum_rp(x: f64, y: f64, phi: f64, sp: f64, cp: f64) -> Option<Lens> {
    let (xi, eta) = (x + sp, y - 1.0 - cp);
    let rho = (20.0 - xi * xi - eta * eta) / 16.0;
    if !(0.0..=1.0).contains(&rho) {
        return None;
    }
    let u = -rho.acos();
    if u < -FRAC_PI_2 - EPS {
        return None;
    }
    let (t, v) = tau_omega(u, u, xi, eta, phi);
    (t >= -EPS && v >= -EPS).then(|| lens(&[t, u, u, v]))
}

/// L⁺R⁻_{π/2}S⁻L⁻ (C|C_{π/2}SC).
fn lp_rm_sm_lm(x: f64, y: f64, phi: f64, sp: f64, cp: f64) -> Option<Lens> {
    let (rho, th) = polar(x - sp, y - 1.0 + cp);
    if rho < 2.0 {
        return None;
    }
    let r = (rho * rho - 4.0).sqrt();
    let u = 2.0 - r;
    let t = wrap_angle(th + r.atan2(-2.0));
    let v = wrap_angle(phi - FRAC_PI_2 - t);
    (t >= -EPS && u <= EPS && v <= EPS).then(|| lens(&[t, -FRAC_PI_2, u, v]))
}

/// L⁺R⁻_{π/2}S⁻R⁻ (C|C_{π/2}SC).
fn lp_rm_sm_rm(x: f64, y: f64, phi: f64, sp: f64, cp: f64) -> Option<Lens> {
    let (xi, eta) = (x + sp, y - 1.0 - cp);
    let (rho, th) = polar(-eta, xi);
    if rho < 2.0 {
        return None;
    }
    let t = th;
    let u = 2.0 - rho;
    let v = wrap_angle(t + FRAC_PI_2 - phi);
    (t >= -EPS && u <= EPS && v <= EPS).then(|| lens(&[t, -FRAC_PI_2, u, v]))
}

/// L⁺R⁻_{π/2}S⁻L⁻_{π/2}R⁺ (C|C_{π/2}SC_{π/2}|C).
fn lp_rm_s_lm_rp(x: f64, y: f64, phi: f64, sp: f64, cp: f64) -> Option<Lens> {
    let (xi, eta) = (x + sp, y - 1.0 - cp);
    let (rho, _) = polar(xi, eta);
    if rho < 2.0 {
        return None;
    }
    let u = 4.0 - (rho * rho - 4.0).sqrt();
    if u > EPS {
        return None;
    }
    let t = wrap_angle(((4.0 - u) * xi - 2.0 * eta).atan2(-2.0 * xi + (u - 4.0) * eta));
    let v = wrap_angle(t - phi);
    (t >= -EPS && v >= -EPS).then(|| lens(&[t, -FRAC_PI_2, u, -FRAC_PI_2, v]))
}

/// A base word's lengths for the goal `(x, y, φ)`, with `sin φ`, `cos φ` precomputed.
type Base = fn(f64, f64, f64, f64, f64) -> Option<Lens>;

/// The base words with their turns, and whether the backwards symmetry applies.
const BASES: [(Base, &[Turn], bool); 8] = [
    (lp_sp_lp, &[L, S, L], false),
    (lp_sp_rp, &[L, S, R], false),
    (lp_rm_l, &[L, R, L], true),
    (lp_rup_lum_rm, &[L, R, L, R], false),
    (lp_rum_lum_rp, &[L, R, L, R], false),
    (lp_rm_sm_lm, &[L, R, S, L], true),
    (lp_rm_sm_rm, &[L, R, S, R], true),
    (lp_rm_s_lm_rp, &[L, R, S, L, R], false),
];

fn swap(t: Turn) -> Turn {
    match t {
        L => R,
        R => L,
        S => S,
    }
}

/// Every candidate word for the goal `(x, y, φ)` in the unit-radius frame of the start.
fn candidates(x: f64, y: f64, phi: f64, mut out: impl FnMut(Word)) {
    let (sphi, cphi) = phi.sin_cos();
    let (xb, yb) = (x * cphi + y * sphi, x * sphi - y * cphi);
    for &(f, turns, backwards) in &BASES {
        let n = turns.len();
        let views: &[(f64, f64, bool)] = if backwards {
            &[(x, y, false), (xb, yb, true)]
        } else {
            &[(x, y, false)]
        };
        for &(gx, gy, rev) in views {
            // identity, time flip, reflection, both
            for (flip, refl) in [(false, false), (true, false), (false, true), (true, true)] {
                let (qx, qy, qphi) = (
                    if flip { -gx } else { gx },
                    if refl { -gy } else { gy },
                    if flip != refl { -phi } else { phi },
                );
                let Some(lens) = f(qx, qy, qphi, if flip != refl { -sphi } else { sphi }, cphi)
                else {
                    continue;
                };
                let mut w: Word = ([S; MAX_PIECES], [0.0; MAX_PIECES], n);
                for k in 0..n {
                    let src = if rev { n - 1 - k } else { k };
                    w.0[k] = if refl { swap(turns[src]) } else { turns[src] };
                    w.1[k] = if flip { -lens[src] } else { lens[src] };
                }
                out(w);
            }
        }
    }
}

/// The shortest Reeds–Shepp path from `a` to `b` at turning radius `r`; `None` for a
/// non-positive radius or non-finite poses.
pub fn shortest(a: Pose2, b: Pose2, r: f64) -> Option<RsPath> {
    shortest_weighted(a, b, r, 1.0)
}

/// The Reeds–Shepp word from `a` to `b` with the least [`RsPath::cost`] at `reverse_weight`
/// (metres in reverse count that many times: a rover slower in reverse weighs them by the
/// ratio of its speeds). Among the 48 words only — the exact optimum of the weighted problem
/// may be another path — but always a valid one; at weight 1 it is [`shortest`].
pub fn shortest_weighted(a: Pose2, b: Pose2, r: f64, reverse_weight: f64) -> Option<RsPath> {
    if !(reverse_weight.is_finite() && reverse_weight > 0.0) {
        return None;
    }
    let w = reverse_weight;
    let finite = [a.x, a.y, a.yaw, b.x, b.y, b.yaw]
        .iter()
        .all(|v| v.is_finite());
    if !(r.is_finite() && r > 0.0 && finite) {
        return None;
    }
    let (s, c) = a.yaw.sin_cos();
    let (dx, dy) = (b.x - a.x, b.y - a.y);
    let x = (c * dx + s * dy) / r;
    let y = (-s * dx + c * dy) / r;
    let phi = wrap_angle(b.yaw - a.yaw);
    let tol = 1e-6 * (1.0 + r + dx.hypot(dy));
    let mut best: Option<RsPath> = None;
    candidates(x, y, phi, |(turns, lens, n)| {
        let len: f64 = lens[..n]
            .iter()
            .map(|&l| if l < 0.0 { -w * l } else { l })
            .sum::<f64>()
            * r;
        if !len.is_finite() || best.is_some_and(|bp| len >= bp.cost(w)) {
            return;
        }
        let mut pieces = [(S, 0.0); MAX_PIECES];
        for k in 0..n {
            pieces[k] = (turns[k], lens[k] * r);
        }
        let path = RsPath {
            start: a,
            radius: r,
            pieces,
            n,
        };
        let e = path.end();
        if (e.x - b.x).abs() > tol
            || (e.y - b.y).abs() > tol
            || wrap_angle(e.yaw - b.yaw).abs() > 1e-6
        {
            return;
        }
        best = Some(path);
    });
    best
}

/// Length of the shortest Reeds–Shepp path, `f64::INFINITY` when there is none.
pub fn distance(a: Pose2, b: Pose2, r: f64) -> f64 {
    shortest(a, b, r).map_or(f64::INFINITY, |p| p.length())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dubins;
    use proptest::prelude::*;

    fn pose() -> impl Strategy<Value = Pose2> {
        (-6.0f64..6.0, -6.0f64..6.0, -3.2f64..3.2).prop_map(|(x, y, a)| Pose2::new(x, y, a))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]
        #[test]
        fn lands_on_the_goal_between_the_bounds(a in pose(), b in pose(), r in 0.2f64..2.0) {
            let p = shortest(a, b, r);
            prop_assert!(p.is_some(), "a Reeds–Shepp path always exists");
            let p = p.unwrap();
            let e = p.end();
            prop_assert!((e.x - b.x).abs() < 1e-5 && (e.y - b.y).abs() < 1e-5);
            prop_assert!(wrap_angle(e.yaw - b.yaw).abs() < 1e-5);
            prop_assert!(p.length() >= a.distance(&b) - 1e-9);
            let d = dubins::shortest(a, b, r).unwrap();
            prop_assert!(p.length() <= d.length() + 1e-7,
                "Reeds–Shepp {} longer than Dubins {} ({:?})", p.length(), d.length(), p.pieces());
            prop_assert!(p.cusps() <= 2);
        }

        /// The weighted choice lands on the goal, costs no more than the shortest path at the
        /// same weight, and reverses no more than it.
        #[test]
        fn weighted_choice_prefers_forward(a in pose(), b in pose(), r in 0.2f64..2.0, w in 1.0f64..4.0) {
            let p = shortest_weighted(a, b, r, w).unwrap();
            let s = shortest(a, b, r).unwrap();
            let e = p.end();
            prop_assert!((e.x - b.x).abs() < 1e-5 && (e.y - b.y).abs() < 1e-5);
            prop_assert!(wrap_angle(e.yaw - b.yaw).abs() < 1e-5);
            prop_assert!(p.cost(w) <= s.cost(w) + 1e-9);
            prop_assert!(p.length() >= s.length() - 1e-9);
            prop_assert!(p.reverse_length() <= s.reverse_length() + 1e-9);
        }

        /// Driving the path backwards from the goal is a path of the same length to the start,
        /// and mirroring the problem mirrors the length: the symmetries of the paper.
        #[test]
        fn symmetric(a in pose(), b in pose(), r in 0.2f64..2.0) {
            let ab = distance(a, b, r);
            let ba = distance(b, a, r);
            prop_assert!((ab - ba).abs() < 1e-7 * (1.0 + ab), "{ab} vs {ba}");
            let m = |p: Pose2| Pose2::new(p.x, -p.y, -p.yaw);
            let mm = distance(m(a), m(b), r);
            prop_assert!((ab - mm).abs() < 1e-7 * (1.0 + ab), "{ab} vs mirrored {mm}");
            // scaling the problem scales the length
            let s = |p: Pose2| Pose2::new(2.0 * p.x, 2.0 * p.y, p.yaw);
            let sc = distance(s(a), s(b), 2.0 * r);
            prop_assert!((2.0 * ab - sc).abs() < 1e-7 * (1.0 + sc), "{ab} vs scaled {sc}");
        }

        /// Samples along the path move as a car at the radius: each short step is an arc of
        /// curvature at most 1/r, and the samples are continuous.
        #[test]
        fn curvature_bounded(a in pose(), b in pose(), r in 0.2f64..2.0) {
            let p = shortest(a, b, r).unwrap();
            let n = 400;
            let h = p.length() / n as f64;
            let mut prev = p.sample(0.0);
            for k in 1..=n {
                let q = p.sample(h * k as f64);
                let dyaw = wrap_angle(q.yaw - prev.yaw).abs();
                let step = prev.distance(&q);
                prop_assert!(step <= h + 1e-9);
                prop_assert!(dyaw <= h / r + 1e-9, "turned {dyaw} over {h} at radius {r}");
                prev = q;
            }
        }
    }

    #[test]
    fn simple_cases() {
        let o = Pose2::new(0.0, 0.0, 0.0);
        // straight ahead and straight back
        let p = shortest(o, Pose2::new(3.0, 0.0, 0.0), 0.5).unwrap();
        assert!((p.length() - 3.0).abs() < 1e-9 && p.cusps() == 0);
        let p = shortest(o, Pose2::new(-2.0, 0.0, 0.0), 0.5).unwrap();
        assert!((p.length() - 2.0).abs() < 1e-9, "{:?}", p.pieces());
        assert!(p.parts().iter().all(|q| q.length < 0.0));
        // a quarter circle to the left, forward
        let r = 0.5;
        let p = shortest(o, Pose2::new(r, r, FRAC_PI_2), r).unwrap();
        assert!((p.length() - FRAC_PI_2 * r).abs() < 1e-9);
        // sideways by a small step: a Dubins car needs a loop, Reeds–Shepp a parallel park
        let goal = Pose2::new(0.0, 0.3, 0.0);
        let rs = shortest(o, goal, r).unwrap();
        let du = dubins::shortest(o, goal, r).unwrap();
        assert!(
            rs.length() < 0.5 * du.length(),
            "{} vs {}",
            rs.length(),
            du.length()
        );
        assert!(rs.cusps() >= 1);
        // the same pose: nothing to drive
        let p = shortest(o, o, r).unwrap();
        assert!(p.length() < 1e-9);
        assert!(shortest(o, goal, 0.0).is_none());
        assert!(shortest(o, Pose2::new(f64::NAN, 0.0, 0.0), r).is_none());
    }

    #[test]
    fn truncation_and_sampling_agree() {
        let a = Pose2::new(0.0, 0.0, 0.3);
        let b = Pose2::new(-1.0, 0.7, 2.5);
        let p = shortest(a, b, 0.55).unwrap();
        for s in [0.0, 0.1, 0.5, 1.0, p.length()] {
            let t = p.truncated(s);
            assert!((t.length() - s.min(p.length())).abs() < 1e-12);
            let (e, q) = (t.end(), p.sample(s));
            assert!(e.distance(&q) < 1e-9 && wrap_angle(e.yaw - q.yaw).abs() < 1e-9);
        }
        let parts = p.parts();
        let total: f64 = parts.iter().map(|q| q.length.abs()).sum();
        assert!((total - p.length()).abs() < 1e-12);
        let last = parts.last().unwrap();
        let e = last.at(last.length);
        assert!(e.distance(&b) < 1e-6);
    }
}
