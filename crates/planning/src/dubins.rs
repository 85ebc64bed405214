//! Dubins curves: shortest forward paths of a car with a minimum turning radius.
//!
//! The six words (LSL, RSR, LSR, RSL, RLR, LRL) are computed in closed form (Shkel & Lumelsky
//! 2001); every candidate is checked by integrating it to its end pose, and the shortest one
//! that lands on the target is kept, so a formula slip can never yield a wrong path.
use lidarnav_core::geom::wrap_angle;
use lidarnav_core::Pose2;
use std::f64::consts::TAU;

/// One piece of a Dubins path.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Turn {
    Left,
    Straight,
    Right,
}

/// A Dubins path: three pieces of given lengths (metres) at turning radius `radius`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DubinsPath {
    pub start: Pose2,
    pub radius: f64,
    pub pieces: [(Turn, f64); 3],
}

fn mod2pi(a: f64) -> f64 {
    let r = a.rem_euclid(TAU);
    if r.is_finite() {
        r
    } else {
        0.0
    }
}

/// Advances `p` along one piece by `s` metres.
pub fn advance(p: Pose2, turn: Turn, s: f64, r: f64) -> Pose2 {
    let th = p.yaw;
    match turn {
        Turn::Straight => Pose2::new(p.x + s * th.cos(), p.y + s * th.sin(), th),
        Turn::Left => {
            let phi = s / r;
            Pose2::new(
                p.x + r * ((th + phi).sin() - th.sin()),
                p.y + r * (th.cos() - (th + phi).cos()),
                th + phi,
            )
        }
        Turn::Right => {
            let phi = s / r;
            Pose2::new(
                p.x + r * (th.sin() - (th - phi).sin()),
                p.y + r * ((th - phi).cos() - th.cos()),
                th - phi,
            )
        }
    }
}

impl DubinsPath {
    /// Total length, metres.
    pub fn length(&self) -> f64 {
        self.pieces.iter().map(|p| p.1).sum()
    }

    /// The pose after `s` metres (clamped to the path).
    pub fn sample(&self, s: f64) -> Pose2 {
        let mut p = self.start;
        let mut left = s.clamp(0.0, self.length());
        for &(t, l) in &self.pieces {
            let d = left.min(l);
            p = advance(p, t, d, self.radius);
            left -= d;
            if left <= 0.0 {
                break;
            }
        }
        p
    }

    /// The end pose.
    pub fn end(&self) -> Pose2 {
        self.sample(self.length())
    }

    /// The first `s` metres of the path.
    pub fn truncated(&self, s: f64) -> DubinsPath {
        let mut left = s.max(0.0);
        let mut pieces = self.pieces;
        for p in pieces.iter_mut() {
            let d = left.min(p.1);
            p.1 = d;
            left -= d;
        }
        DubinsPath { pieces, ..*self }
    }

    /// The pieces as `(start pose, turn, length)`.
    pub fn parts(&self) -> Vec<(Pose2, Turn, f64)> {
        let mut p = self.start;
        let mut out = Vec::with_capacity(3);
        for &(t, l) in &self.pieces {
            if l > 0.0 {
                out.push((p, t, l));
            }
            p = advance(p, t, l, self.radius);
        }
        out
    }
}

/// The shortest Dubins path from `a` to `b` at radius `r`, `None` for a non-positive radius or
/// non-finite poses.
pub fn shortest(a: Pose2, b: Pose2, r: f64) -> Option<DubinsPath> {
    let finite = [a.x, a.y, a.yaw, b.x, b.y, b.yaw]
        .iter()
        .all(|v| v.is_finite());
    if !(r.is_finite() && r > 0.0 && finite) {
        return None;
    }
    let dx = b.x - a.x;
    let dy = b.y - a.y;
    let d = dx.hypot(dy) / r;
    let th = if d > 0.0 { dy.atan2(dx) } else { 0.0 };
    let al = mod2pi(a.yaw - th);
    let be = mod2pi(b.yaw - th);
    let (sa, ca, sb, cb) = (al.sin(), al.cos(), be.sin(), be.cos());
    let cab = (al - be).cos();
    use Turn::{Left as L, Right as R, Straight as S};
    let mut cands: Vec<([Turn; 3], [f64; 3])> = Vec::with_capacity(6);
    // LSL
    let tmp = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sa - sb);
    if tmp >= 0.0 {
        let at = (cb - ca).atan2(d + sa - sb);
        cands.push(([L, S, L], [mod2pi(-al + at), tmp.sqrt(), mod2pi(be - at)]));
    }
    // RSR
    let tmp = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sb - sa);
    if tmp >= 0.0 {
        let at = (ca - cb).atan2(d - sa + sb);
        cands.push(([R, S, R], [mod2pi(al - at), tmp.sqrt(), mod2pi(-be + at)]));
    }
    // LSR
    let tmp = -2.0 + d * d + 2.0 * cab + 2.0 * d * (sa + sb);
    if tmp >= 0.0 {
        let p = tmp.sqrt();
        let at = (-ca - cb).atan2(d + sa + sb) - (-2.0f64).atan2(p);
        cands.push(([L, S, R], [mod2pi(-al + at), p, mod2pi(-mod2pi(be) + at)]));
    }
    // RSL
    let tmp = d * d - 2.0 + 2.0 * cab - 2.0 * d * (sa + sb);
    if tmp >= 0.0 {
        let p = tmp.sqrt();
        let at = (ca + cb).atan2(d - sa - sb) - 2.0f64.atan2(p);
        cands.push(([R, S, L], [mod2pi(al - at), p, mod2pi(be - at)]));
    }
    // RLR
    let tmp = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0;
    if tmp.abs() <= 1.0 {
        let p = mod2pi(TAU - tmp.acos());
        let t = mod2pi(al - (ca - cb).atan2(d - sa + sb) + p / 2.0);
        cands.push(([R, L, R], [t, p, mod2pi(al - be - t + p)]));
    }
    // LRL
    let tmp = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sb - sa)) / 8.0;
    if tmp.abs() <= 1.0 {
        let p = mod2pi(TAU - tmp.acos());
        let t = mod2pi(-al - (ca - cb).atan2(d + sa - sb) + p / 2.0);
        cands.push(([L, R, L], [t, p, mod2pi(mod2pi(be) - al - t + p)]));
    }
    let mut best: Option<DubinsPath> = None;
    for (turns, lens) in cands {
        let path = DubinsPath {
            start: a,
            radius: r,
            pieces: [
                (turns[0], lens[0] * r),
                (turns[1], lens[1] * r),
                (turns[2], lens[2] * r),
            ],
        };
        let e = path.end();
        let tol = 1e-6 * (1.0 + r);
        if (e.x - b.x).abs() > tol
            || (e.y - b.y).abs() > tol
            || wrap_angle(e.yaw - b.yaw).abs() > 1e-6
        {
            continue;
        }
        if best.is_none_or(|bp| path.length() < bp.length()) {
            best = Some(path);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn reaches_target_and_bounds_hold(x0 in -5.0f64..5.0, y0 in -5.0f64..5.0, a0 in -3.2f64..3.2,
                                         x1 in -5.0f64..5.0, y1 in -5.0f64..5.0, a1 in -3.2f64..3.2,
                                         r in 0.2f64..2.0) {
            let a = Pose2::new(x0, y0, a0);
            let b = Pose2::new(x1, y1, a1);
            let p = shortest(a, b, r);
            prop_assert!(p.is_some(), "a Dubins path always exists");
            let p = p.unwrap();
            let e = p.end();
            prop_assert!((e.x - b.x).abs() < 1e-5 && (e.y - b.y).abs() < 1e-5);
            // never shorter than the straight line, never longer than turn + line + turn
            prop_assert!(p.length() >= a.distance(&b) - 1e-9);
            prop_assert!(p.length() <= a.distance(&b) + 4.0 * std::f64::consts::PI * r + 1e-6);
        }
    }

    #[test]
    fn straight_ahead_is_a_line() {
        let p = shortest(Pose2::new(0.0, 0.0, 0.0), Pose2::new(3.0, 0.0, 0.0), 0.55).unwrap();
        assert!((p.length() - 3.0).abs() < 1e-9);
        // half circle to the left: from (0,0,0) to (0, 2r, π)
        let r = 0.5;
        let p = shortest(
            Pose2::new(0.0, 0.0, 0.0),
            Pose2::new(0.0, 2.0 * r, std::f64::consts::PI),
            r,
        )
        .unwrap();
        assert!((p.length() - std::f64::consts::PI * r).abs() < 1e-9);
    }
}
