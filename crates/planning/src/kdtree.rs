//! A 2-D kd-tree with incremental insertion, for the planner's neighbour queries.
//!
//! Points arrive in random order (RRT samples), which keeps an unbalanced insert-only tree
//! shallow in expectation; that is all the planner needs, and it avoids a dependency whose
//! mutable trees rebalance on every split.

#[derive(Clone, Debug)]
struct Node {
    p: [f64; 2],
    id: usize,
    left: u32,
    right: u32,
}

const NIL: u32 = u32::MAX;

/// Insert-only 2-D kd-tree of `(point, id)`.
#[derive(Clone, Debug, Default)]
pub struct KdTree2 {
    nodes: Vec<Node>,
}

impl KdTree2 {
    pub fn new() -> Self {
        KdTree2 { nodes: Vec::new() }
    }

    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// Adds a point with an id.
    pub fn insert(&mut self, p: [f64; 2], id: usize) {
        let new = self.nodes.len() as u32;
        self.nodes.push(Node {
            p,
            id,
            left: NIL,
            right: NIL,
        });
        if new == 0 {
            return;
        }
        let mut cur = 0u32;
        let mut axis = 0usize;
        loop {
            let n = &self.nodes[cur as usize];
            let go_left = p[axis] < n.p[axis];
            let next = if go_left { n.left } else { n.right };
            if next == NIL {
                let n = &mut self.nodes[cur as usize];
                if go_left {
                    n.left = new;
                } else {
                    n.right = new;
                }
                return;
            }
            cur = next;
            axis ^= 1;
        }
    }

    /// The id and squared distance of the nearest point, `None` when empty.
    pub fn nearest(&self, q: [f64; 2]) -> Option<(usize, f64)> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut best = (usize::MAX, f64::INFINITY);
        let mut stack: Vec<(u32, usize, f64)> = Vec::with_capacity(64);
        stack.push((0, 0, 0.0));
        while let Some((ni, axis, bound)) = stack.pop() {
            if bound >= best.1 {
                continue;
            }
            let n = &self.nodes[ni as usize];
            let d2 = (n.p[0] - q[0]).powi(2) + (n.p[1] - q[1]).powi(2);
            if d2 < best.1 {
                best = (n.id, d2);
            }
            let diff = q[axis] - n.p[axis];
            let (near, far) = if diff < 0.0 {
                (n.left, n.right)
            } else {
                (n.right, n.left)
            };
            if far != NIL {
                stack.push((far, axis ^ 1, diff * diff));
            }
            if near != NIL {
                stack.push((near, axis ^ 1, 0.0));
            }
        }
        Some(best)
    }

    /// Ids of all points within `r` of `q` (closed ball), appended to `out`.
    pub fn within(&self, q: [f64; 2], r: f64, out: &mut Vec<usize>) {
        if self.nodes.is_empty() {
            return;
        }
        let r2 = r * r;
        let mut stack: Vec<(u32, usize)> = Vec::with_capacity(64);
        stack.push((0, 0));
        while let Some((ni, axis)) = stack.pop() {
            let n = &self.nodes[ni as usize];
            let d2 = (n.p[0] - q[0]).powi(2) + (n.p[1] - q[1]).powi(2);
            if d2 <= r2 {
                out.push(n.id);
            }
            let diff = q[axis] - n.p[axis];
            if n.left != NIL && diff <= r {
                stack.push((n.left, axis ^ 1));
            }
            if n.right != NIL && diff >= -r {
                stack.push((n.right, axis ^ 1));
            }
        }
    }

    /// The ids of the `k` nearest points, nearest first.
    pub fn k_nearest(&self, q: [f64; 2], k: usize) -> Vec<usize> {
        // grow a radius until it holds k points; fine for the small k of RRT*
        if self.nodes.is_empty() || k == 0 {
            return Vec::new();
        }
        let Some((_, d2)) = self.nearest(q) else {
            return Vec::new();
        };
        let mut r = d2.sqrt().max(1e-3) * 2.0;
        let mut out = Vec::new();
        loop {
            out.clear();
            self.within(q, r, &mut out);
            if out.len() >= k || out.len() == self.nodes.len() {
                break;
            }
            r *= 2.0;
        }
        let dist = |id: usize| -> f64 {
            // ids are indices of insertion in the planner; search the node by id linearly is
            // too slow, so distances come from the stored points
            self.nodes
                .get(id)
                .filter(|n| n.id == id)
                .map_or(f64::INFINITY, |n| {
                    (n.p[0] - q[0]).powi(2) + (n.p[1] - q[1]).powi(2)
                })
        };
        out.sort_by(|a, b| dist(*a).total_cmp(&dist(*b)));
        out.truncate(k);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn matches_brute_force(pts in prop::collection::vec((-10.0f64..10.0, -10.0f64..10.0), 1..200),
                               qx in -12.0f64..12.0, qy in -12.0f64..12.0, r in 0.0f64..6.0, k in 1usize..20) {
            let mut t = KdTree2::new();
            for (i, p) in pts.iter().enumerate() {
                t.insert([p.0, p.1], i);
            }
            let d2 = |i: usize| (pts[i].0 - qx).powi(2) + (pts[i].1 - qy).powi(2);
            let (id, best) = t.nearest([qx, qy]).unwrap();
            let brute = (0..pts.len()).map(d2).fold(f64::INFINITY, f64::min);
            prop_assert_eq!(best, brute);
            prop_assert_eq!(d2(id), brute);
            let mut w = Vec::new();
            t.within([qx, qy], r, &mut w);
            w.sort_unstable();
            let bw: Vec<usize> = (0..pts.len()).filter(|&i| d2(i) <= r * r).collect();
            prop_assert_eq!(w, bw);
            let kn = t.k_nearest([qx, qy], k);
            let mut all: Vec<usize> = (0..pts.len()).collect();
            all.sort_by(|a, b| d2(*a).total_cmp(&d2(*b)));
            prop_assert_eq!(kn.len(), k.min(pts.len()));
            // the k-th distance agrees (ties may reorder ids)
            prop_assert_eq!(d2(*kn.last().unwrap()), d2(all[kn.len() - 1]));
        }
    }
}
