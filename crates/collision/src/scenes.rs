//! Test maps: the text voxel-list format and generated scenes (clutter, maze).
//!
//! The voxel-list format is the one of `park.voxels.txt` (from the FCL reference data): `#`
//! comment lines, then one occupied voxel `i j k` per line, the voxel being
//! `[i, i+1)·res × [j, j+1)·res × [k, k+1)·res`.
use crate::grid::VoxelIndex;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeSet;

/// A voxel-list line that is not three integers.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("voxel list line {line}: expected `i j k` integers, got {text:?}")]
pub struct VoxelListError {
    pub line: usize,
    pub text: String,
}

/// Parses a voxel list (see the module doc).
pub fn parse_voxel_list(text: &str) -> Result<Vec<VoxelIndex>, VoxelListError> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let err = || VoxelListError {
            line: n + 1,
            text: t.chars().take(80).collect(),
        };
        let mut it = t.split_whitespace().map(|s| s.parse::<i32>());
        let (Some(Ok(i)), Some(Ok(j)), Some(Ok(k)), None) =
            (it.next(), it.next(), it.next(), it.next())
        else {
            return Err(err());
        };
        out.push([i, j, k]);
    }
    Ok(out)
}

/// Writes a voxel list with a one-line header comment.
pub fn format_voxel_list(header: &str, voxels: &[VoxelIndex]) -> String {
    let mut s = String::with_capacity(voxels.len() * 12 + header.len() + 4);
    for l in header.lines() {
        s.push_str("# ");
        s.push_str(l);
        s.push('\n');
    }
    for v in voxels {
        s.push_str(&format!("{} {} {}\n", v[0], v[1], v[2]));
    }
    s
}

/// A generated scene: occupied voxels at `res`, and the square area `[-half, half]²` in which
/// start and goal poses are drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    pub name: String,
    pub res: f64,
    pub half: f64,
    pub voxels: Vec<VoxelIndex>,
}

fn fill_box(set: &mut BTreeSet<VoxelIndex>, res: f64, x0: f64, y0: f64, x1: f64, y1: f64, h: f64) {
    let i0 = (x0 / res).floor() as i32;
    let i1 = ((x1 / res).ceil() as i32 - 1).max(i0);
    let j0 = (y0 / res).floor() as i32;
    let j1 = ((y1 / res).ceil() as i32 - 1).max(j0);
    let k1 = ((h / res).ceil() as i32 - 1).max(0);
    for i in i0..=i1 {
        for j in j0..=j1 {
            for k in 0..=k1 {
                set.insert([i, j, k]);
            }
        }
    }
}

/// Cluttered field: `count` random boxes (0.4–1.4 m sides, 0.6–1.6 m tall) on a 40 × 40 m
/// area, seeded.
pub fn clutter(seed: u64, count: usize) -> Scene {
    let res = 0.2;
    let half = 20.0;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut set = BTreeSet::new();
    for _ in 0..count {
        let sx = rng.gen_range(0.4..1.4);
        let sy = rng.gen_range(0.4..1.4);
        let h = rng.gen_range(0.6..1.6);
        let cx = rng.gen_range(-half..half);
        let cy = rng.gen_range(-half..half);
        fill_box(
            &mut set,
            res,
            cx - sx / 2.0,
            cy - sy / 2.0,
            cx + sx / 2.0,
            cy + sy / 2.0,
            h,
        );
    }
    Scene {
        name: format!("clutter(seed={seed},count={count})"),
        res,
        half,
        voxels: set.into_iter().collect(),
    }
}

/// Maze: an `n × n` grid of cells on 40 × 40 m (cell side 40/n m) carved by a seeded
/// depth-first search, walls one voxel (0.2 m) thick and 1 m tall, with `loops` extra walls
/// removed so that several routes exist.
pub fn maze(seed: u64, n: usize, loops: usize) -> Scene {
    let res = 0.2;
    let half = 20.0;
    let n = n.clamp(2, 200);
    let cell = 2.0 * half / n as f64;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // walls: east[c] between (x, y) and (x+1, y); north[c] between (x, y) and (x, y+1)
    let mut east = vec![true; n * n];
    let mut north = vec![true; n * n];
    let mut seen = vec![false; n * n];
    let mut stack = vec![(0usize, 0usize)];
    seen[0] = true;
    while let Some(&(x, y)) = stack.last() {
        let mut nb = Vec::with_capacity(4);
        if x + 1 < n && !seen[y * n + x + 1] {
            nb.push((x + 1, y));
        }
        if x > 0 && !seen[y * n + x - 1] {
            nb.push((x - 1, y));
        }
        if y + 1 < n && !seen[(y + 1) * n + x] {
            nb.push((x, y + 1));
        }
        if y > 0 && !seen[(y - 1) * n + x] {
            nb.push((x, y - 1));
        }
        if nb.is_empty() {
            stack.pop();
            continue;
        }
        let (nx, ny) = nb[rng.gen_range(0..nb.len())];
        if nx > x {
            east[y * n + x] = false;
        } else if nx < x {
            east[y * n + nx] = false;
        } else if ny > y {
            north[y * n + x] = false;
        } else {
            north[ny * n + x] = false;
        }
        seen[ny * n + nx] = true;
        stack.push((nx, ny));
    }
    for _ in 0..loops {
        let x = rng.gen_range(0..n - 1);
        let y = rng.gen_range(0..n - 1);
        if rng.gen_bool(0.5) {
            east[y * n + x] = false;
        } else {
            north[y * n + x] = false;
        }
    }
    let mut set = BTreeSet::new();
    let t = res; // wall thickness
    let h = 1.0;
    let org = -half;
    // outer walls
    fill_box(&mut set, res, org - t, org - t, half + t, org, h);
    fill_box(&mut set, res, org - t, half, half + t, half + t, h);
    fill_box(&mut set, res, org - t, org, org, half, h);
    fill_box(&mut set, res, half, org, half + t, half, h);
    for y in 0..n {
        for x in 0..n {
            let x0 = org + x as f64 * cell;
            let y0 = org + y as f64 * cell;
            if x + 1 < n && east[y * n + x] {
                let wx = x0 + cell;
                fill_box(
                    &mut set,
                    res,
                    wx - t / 2.0 - 1e-9,
                    y0 - t / 2.0,
                    wx + t / 2.0,
                    y0 + cell + t / 2.0,
                    h,
                );
            }
            if y + 1 < n && north[y * n + x] {
                let wy = y0 + cell;
                fill_box(
                    &mut set,
                    res,
                    x0 - t / 2.0,
                    wy - t / 2.0 - 1e-9,
                    x0 + cell + t / 2.0,
                    wy + t / 2.0,
                    h,
                );
            }
        }
    }
    Scene {
        name: format!("maze(seed={seed},n={n},loops={loops})"),
        res,
        half,
        voxels: set.into_iter().collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn voxel_list_round_trip_and_errors() {
        let v = vec![[1, -2, 3], [0, 0, 0]];
        let s = format_voxel_list("hello", &v);
        assert_eq!(parse_voxel_list(&s).unwrap(), v);
        let e = parse_voxel_list("# c\n1 2 3\n1 2\n").unwrap_err();
        assert_eq!(e.line, 3);
        assert!(parse_voxel_list("1 2 3 4").is_err());
        assert!(parse_voxel_list("1 2 x").is_err());
    }

    #[test]
    fn scenes_are_seeded() {
        assert_eq!(clutter(3, 50), clutter(3, 50));
        assert_ne!(clutter(3, 50).voxels, clutter(4, 50).voxels);
        let m = maze(1, 10, 30);
        assert!(!m.voxels.is_empty());
        assert_eq!(m, maze(1, 10, 30));
    }
}
