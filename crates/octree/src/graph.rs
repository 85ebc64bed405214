//! OctoMap ScanGraph `.graph` files: scans (point clouds with poses) and edges.
//!
//! Layout (native little-endian, packed): `u32 n_nodes`, then per node a point cloud
//! (`u32 n`, `n × {i32 3, f64 x, f64 y, f64 z}`), a pose (`i32 3, f64 ×3, i32 4, f64 ×4`
//! for translation and quaternion u,x,y,z) and a `u32 id`; then `u32 n_edges` and per edge
//! `u32 first, u32 second`, a pose and an `f64` weight. Doubles become `f32` on reading,
//! as in OctoMap; size tags are checked to be 3 and 4.
use crate::error::{OctreeError, Result};
use crate::math::{Pose6D, Quat};
use std::io::{Read, Write};

/// One scan: points in the sensor frame and the pose of that frame in the world.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanNode {
    /// Points (sensor frame unless the graph is already in world coordinates).
    pub points: Vec<[f32; 3]>,
    /// Pose of the scan.
    pub pose: Pose6D,
    /// Node id.
    pub id: u32,
}

impl ScanNode {
    /// The scan in world coordinates and its sensor origin, transformed the way graph2tree
    /// does it: points `pose.transform(p)`, origin `pose.transform(pose.inv().transform(t))`.
    pub fn to_world(&self) -> (Vec<[f32; 3]>, [f32; 3]) {
        let sensor_local = self.pose.inv().transform(self.pose.trans);
        let pts = self
            .points
            .iter()
            .map(|&p| self.pose.transform(p))
            .collect();
        (pts, self.pose.transform(sensor_local))
    }
}

/// An edge (pose constraint) between two scans.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanEdge {
    /// Id of the first node.
    pub first: u32,
    /// Id of the second node.
    pub second: u32,
    /// Relative pose.
    pub constraint: Pose6D,
    /// Weight.
    pub weight: f64,
}

/// A ScanGraph: scans and edges.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ScanGraph {
    /// Scans in file order.
    pub nodes: Vec<ScanNode>,
    /// Edges in file order.
    pub edges: Vec<ScanEdge>,
}

struct Rd<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl Rd<'_> {
    fn bytes<const N: usize>(&mut self, what: &'static str) -> Result<[u8; N]> {
        let s = self
            .buf
            .get(self.pos..self.pos + N)
            .ok_or(OctreeError::Truncated {
                what,
                offset: self.buf.len() as u64,
            })?;
        self.pos += N;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }
    fn u32(&mut self, what: &'static str) -> Result<u32> {
        Ok(u32::from_le_bytes(self.bytes::<4>(what)?))
    }
    fn f64(&mut self, what: &'static str) -> Result<f64> {
        Ok(f64::from_le_bytes(self.bytes::<8>(what)?))
    }
    fn tag(&mut self, what: &'static str, want: i32) -> Result<()> {
        let at = self.pos;
        let t = i32::from_le_bytes(self.bytes::<4>(what)?);
        if t != want {
            return Err(OctreeError::Corrupt {
                what,
                offset: at as u64,
                detail: format!("size tag is {t}, expected {want}"),
            });
        }
        Ok(())
    }
    fn pose(&mut self) -> Result<Pose6D> {
        self.tag("pose translation", 3)?;
        let mut t = [0f32; 3];
        for c in &mut t {
            *c = self.f64("pose translation")? as f32;
        }
        self.tag("pose rotation", 4)?;
        let mut q = [0f32; 4];
        for c in &mut q {
            *c = self.f64("pose rotation")? as f32;
        }
        Ok(Pose6D {
            trans: t,
            rot: Quat(q),
        })
    }
}

impl ScanGraph {
    /// Reads a binary `.graph` file.
    ///
    /// # Errors
    /// On truncation (with the byte offset), bad size tags, implausible counts or I/O errors.
    pub fn read<R: Read>(mut r: R) -> Result<ScanGraph> {
        let mut buf = Vec::new();
        r.read_to_end(&mut buf).map_err(|source| OctreeError::Io {
            context: "reading the scan graph".into(),
            source,
        })?;
        Self::parse(&buf)
    }

    /// Parses `.graph` bytes (see [`ScanGraph::read`]).
    ///
    /// # Errors
    /// On truncation (with the byte offset), bad size tags or implausible counts.
    pub fn parse(buf: &[u8]) -> Result<ScanGraph> {
        let mut rd = Rd { buf, pos: 0 };
        let n_nodes = rd.u32("node count")?;
        let mut g = ScanGraph::default();
        for _ in 0..n_nodes {
            let at = rd.pos;
            let n = rd.u32("point count")? as usize;
            if n.saturating_mul(28) > buf.len() - rd.pos {
                return Err(OctreeError::Truncated {
                    what: "point cloud",
                    offset: buf.len() as u64,
                });
            }
            let _ = at;
            let mut pts = Vec::with_capacity(n);
            for _ in 0..n {
                rd.tag("point", 3)?;
                let x = rd.f64("point")? as f32;
                let y = rd.f64("point")? as f32;
                let z = rd.f64("point")? as f32;
                pts.push([x, y, z]);
            }
            let pose = rd.pose()?;
            let id = rd.u32("node id")?;
            g.nodes.push(ScanNode {
                points: pts,
                pose,
                id,
            });
        }
        let n_edges = rd.u32("edge count")?;
        if (n_edges as usize).saturating_mul(80) > buf.len() - rd.pos {
            return Err(OctreeError::Truncated {
                what: "edge list",
                offset: buf.len() as u64,
            });
        }
        for _ in 0..n_edges {
            let at = rd.pos;
            let first = rd.u32("edge")?;
            let second = rd.u32("edge")?;
            for id in [first, second] {
                if !g.nodes.iter().any(|n| n.id == id) {
                    return Err(OctreeError::Corrupt {
                        what: "edge",
                        offset: at as u64,
                        detail: format!("node id {id} does not exist"),
                    });
                }
            }
            let constraint = rd.pose()?;
            let weight = rd.f64("edge weight")?;
            g.edges.push(ScanEdge {
                first,
                second,
                constraint,
                weight,
            });
        }
        Ok(g)
    }

    /// Writes the graph in OctoMap's binary layout.
    ///
    /// # Errors
    /// When the writer fails or a scan has more than `u32::MAX` points.
    pub fn write<W: Write>(&self, mut w: W) -> Result<()> {
        let mut out = Vec::new();
        let len32 = |n: usize, what: &'static str| -> Result<u32> {
            u32::try_from(n).map_err(|_| OctreeError::Param {
                name: what,
                detail: format!("{n} does not fit in 32 bits"),
            })
        };
        let pose = |out: &mut Vec<u8>, p: &Pose6D| {
            out.extend_from_slice(&3i32.to_le_bytes());
            for c in p.trans {
                out.extend_from_slice(&f64::from(c).to_le_bytes());
            }
            out.extend_from_slice(&4i32.to_le_bytes());
            for c in p.rot.0 {
                out.extend_from_slice(&f64::from(c).to_le_bytes());
            }
        };
        out.extend_from_slice(&len32(self.nodes.len(), "node count")?.to_le_bytes());
        for n in &self.nodes {
            out.extend_from_slice(&len32(n.points.len(), "point count")?.to_le_bytes());
            for p in &n.points {
                out.extend_from_slice(&3i32.to_le_bytes());
                for c in p {
                    out.extend_from_slice(&f64::from(*c).to_le_bytes());
                }
            }
            pose(&mut out, &n.pose);
            out.extend_from_slice(&n.id.to_le_bytes());
        }
        out.extend_from_slice(&len32(self.edges.len(), "edge count")?.to_le_bytes());
        for e in &self.edges {
            out.extend_from_slice(&e.first.to_le_bytes());
            out.extend_from_slice(&e.second.to_le_bytes());
            pose(&mut out, &e.constraint);
            out.extend_from_slice(&e.weight.to_le_bytes());
        }
        w.write_all(&out).map_err(|source| OctreeError::Io {
            context: "writing the scan graph".into(),
            source,
        })
    }

    /// Total number of points.
    pub fn num_points(&self) -> usize {
        self.nodes.iter().map(|n| n.points.len()).sum()
    }
}
