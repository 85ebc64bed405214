//! Voxel thinning of a point stream: the first point of each cubic voxel is written, the
//! others are counted and dropped — a long survey's cloud then grows with the area it
//! covers, not with the time it takes.
use crate::{CloudWriter, Result};
use lidarnav_core::CloudPoint;
use std::collections::HashSet;

/// A [`CloudWriter`] that passes the first point of each `voxel`-sized cube to `inner`.
/// Memory grows with the number of occupied voxels (8 bytes each plus the set's overhead).
pub struct VoxelThin {
    inner: Box<dyn CloudWriter>,
    inv: f64,
    seen: HashSet<u64>,
    kept: Vec<CloudPoint>,
    dropped: u64,
}

impl VoxelThin {
    /// Thins to cubes of `voxel` m (`voxel` must be finite and > 0; else every point passes).
    pub fn new(inner: Box<dyn CloudWriter>, voxel: f64) -> Self {
        let inv = if voxel.is_finite() && voxel > 0.0 {
            1.0 / voxel
        } else {
            0.0
        };
        VoxelThin {
            inner,
            inv,
            seen: HashSet::new(),
            kept: Vec::new(),
            dropped: 0,
        }
    }

    /// Points dropped so far (a voxel already had one).
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// The voxel key of a point: 21 bits per axis (±1 048 576 voxels around the origin; a
    /// point beyond wraps onto another key, which may drop it — never a wrong coordinate).
    fn key(&self, p: &CloudPoint) -> u64 {
        let k = |v: f32| ((f64::from(v) * self.inv).floor() as i64 & 0x1F_FFFF) as u64;
        k(p.x) | (k(p.y) << 21) | (k(p.z) << 42)
    }
}

impl CloudWriter for VoxelThin {
    fn write_points(&mut self, points: &[CloudPoint]) -> Result<()> {
        if self.inv == 0.0 {
            return self.inner.write_points(points);
        }
        self.kept.clear();
        for p in points {
            if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
                // the writer decides about such points (it refuses them)
                self.kept.push(*p);
                continue;
            }
            if self.seen.insert(self.key(p)) {
                self.kept.push(*p);
            } else {
                self.dropped += 1;
            }
        }
        self.inner.write_points(&self.kept)
    }

    fn finish(&mut self) -> Result<u64> {
        self.inner.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Default)]
    struct Collect(std::rc::Rc<std::cell::RefCell<Vec<CloudPoint>>>);
    impl CloudWriter for Collect {
        fn write_points(&mut self, p: &[CloudPoint]) -> Result<()> {
            self.0.borrow_mut().extend_from_slice(p);
            Ok(())
        }
        fn finish(&mut self) -> Result<u64> {
            Ok(self.0.borrow().len() as u64)
        }
    }

    #[test]
    fn keeps_the_first_point_of_each_voxel() {
        let out = std::rc::Rc::new(std::cell::RefCell::new(Vec::new()));
        let mut w = VoxelThin::new(Box::new(Collect(out.clone())), 0.1);
        let pts: Vec<CloudPoint> = [
            (0.01, 0.01, 0.01),
            (0.09, 0.02, 0.05), // same voxel
            (0.11, 0.0, 0.0),   // next in x
            (-0.01, 0.0, 0.0),  // below zero: its own voxel
            (0.05, 0.05, 0.15), // next in z
        ]
        .iter()
        .map(|&(x, y, z)| CloudPoint::xyz(x, y, z))
        .collect();
        w.write_points(&pts[..2]).unwrap();
        w.write_points(&pts[2..]).unwrap();
        // the same voxel again, in a later batch
        w.write_points(&[CloudPoint::xyz(0.02, 0.03, 0.04)])
            .unwrap();
        assert_eq!(w.finish().unwrap(), 4);
        assert_eq!(w.dropped(), 2);
        let got = out.borrow();
        assert_eq!(got[0], pts[0]);
        assert_eq!(&got[1..], &pts[2..]);
        // voxel 0 passes everything
        let out = std::rc::Rc::new(std::cell::RefCell::new(Vec::new()));
        let mut w = VoxelThin::new(Box::new(Collect(out.clone())), 0.0);
        w.write_points(&pts).unwrap();
        assert_eq!(w.finish().unwrap(), 5);
    }
}
