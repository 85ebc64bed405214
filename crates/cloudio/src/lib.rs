//! Point cloud files: LAS/LAZ, PCD, PLY.
//!
//! - Reading: [`read_cloud`] picks the reader by extension (`.pcd`, `.ply`, `.las`, `.laz`);
//!   the format modules ([`pcd`]) take any `std::io::BufRead` and report what they skipped.
//! - Writing: [`create_writer`] picks a streaming [`CloudWriter`] by extension. Writers use
//!   constant memory: points are written as they come and the header is completed by
//!   [`CloudWriter::finish`]. [`VoxelThin`] wraps any of them to keep the first point per
//!   voxel (a long survey's cloud then grows with its area, not its duration).
//!
//! Only the attributes a [`PointCloud`] says it has (its `has_*` flags, or [`Fields`] for a
//! writer) are read into it or written out, so no file invents attributes that were never
//! measured.
pub mod error;
pub mod las;
mod lzf;
pub mod pcd;
pub mod ply;
pub mod thin;

pub use error::{CloudError, Format, Result};
pub use las::{LasOptions, LasWriter};
use lidarnav_core::{CloudPoint, PointCloud};
pub use pcd::PcdWriter;
pub use ply::PlyWriter;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
pub use thin::VoxelThin;

/// Options of [`create_writer`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WriteOptions {
    /// Attributes to store beyond x y z.
    pub fields: Fields,
    /// PLY: ASCII instead of binary little endian.
    pub ply_ascii: bool,
    /// LAS/LAZ: scale, offset, CRS, GPS time type.
    pub las: LasOptions,
}

impl WriteOptions {
    /// Options storing the attributes a cloud has.
    pub fn for_cloud(cloud: &PointCloud) -> Self {
        WriteOptions {
            fields: Fields::of(cloud),
            ..Default::default()
        }
    }
}

/// Which attributes beyond x y z a writer stores.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Fields {
    pub intensity: bool,
    pub ring: bool,
    pub time: bool,
    pub return_type: bool,
}

impl Fields {
    /// All attributes.
    pub const ALL: Fields = Fields {
        intensity: true,
        ring: true,
        time: true,
        return_type: true,
    };
    /// The attributes a cloud has.
    pub fn of(cloud: &PointCloud) -> Fields {
        Fields {
            intensity: cloud.has_intensity,
            ring: cloud.has_ring,
            time: cloud.has_time,
            return_type: cloud.has_return_type,
        }
    }
}

/// A streaming point cloud writer: constant memory, header completed on [`CloudWriter::finish`].
pub trait CloudWriter {
    /// Appends points.
    fn write_points(&mut self, points: &[CloudPoint]) -> Result<()>;
    /// Completes the file (header counts, bounds) and flushes it; returns the number of points
    /// written. Any call after this fails with [`CloudError::Finished`].
    fn finish(&mut self) -> Result<u64>;
}

/// Reads a whole cloud file, choosing the format by extension.
pub fn read_cloud(path: impl AsRef<Path>) -> Result<PointCloud> {
    let path = path.as_ref();
    let fmt = Format::from_path(path).ok_or_else(|| CloudError::UnknownExtension(path.into()))?;
    let inner = || -> Result<PointCloud> {
        let f = File::open(path).map_err(|e| CloudError::io("opening the file", e))?;
        let r = std::io::BufReader::with_capacity(1 << 16, f);
        match fmt {
            Format::Pcd => Ok(pcd::read_pcd(r, &pcd::PcdReadOptions::default())?.cloud),
            Format::Ply => Ok(ply::read_ply(r)?.cloud),
            Format::Las | Format::Laz => las::read_las(r),
        }
    };
    inner().map_err(|e| e.at(path))
}

/// Creates (truncates) a cloud file, choosing the writer by extension: `.pcd` (binary),
/// `.ply`, `.las`, `.laz`.
pub fn create_writer(path: impl AsRef<Path>, opts: &WriteOptions) -> Result<Box<dyn CloudWriter>> {
    let path = path.as_ref();
    let fmt = Format::from_path(path).ok_or_else(|| CloudError::UnknownExtension(path.into()))?;
    let inner = || -> Result<Box<dyn CloudWriter>> {
        let f = File::create(path).map_err(|e| CloudError::io("creating the file", e))?;
        let w = BufWriter::with_capacity(1 << 16, f);
        Ok(match fmt {
            Format::Pcd => Box::new(PcdWriter::new(w, opts.fields)?),
            Format::Ply => Box::new(PlyWriter::new(w, opts.fields, opts.ply_ascii)?),
            Format::Las => Box::new(LasWriter::new(w, opts.fields, opts.las.clone(), false)?),
            Format::Laz => Box::new(LasWriter::new(w, opts.fields, opts.las.clone(), true)?),
        })
    };
    inner().map_err(|e| e.at(path))
}

/// Writes a whole cloud (the attributes its `has_*` flags name) to `path`, by extension.
pub fn write_cloud(
    path: impl AsRef<Path>,
    cloud: &PointCloud,
    las: Option<LasOptions>,
) -> Result<u64> {
    let path = path.as_ref();
    let opts = WriteOptions {
        fields: Fields::of(cloud),
        las: las.unwrap_or_default(),
        ..Default::default()
    };
    let mut w = create_writer(path, &opts)?;
    for chunk in cloud.points.chunks(65_536) {
        w.write_points(chunk).map_err(|e| e.at(path))?;
    }
    w.finish().map_err(|e| e.at(path))
}
