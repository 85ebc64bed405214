//! Point cloud files: LAS/LAZ, PCD, PLY.
//!
//! - Reading: [`read_cloud`] picks the reader by extension (`.pcd`, `.ply`, `.las`, `.laz`);
//!   the format modules ([`pcd`]) take any `std::io::BufRead` and report what they skipped.
//! - Writing: [`create_writer`] picks a streaming [`CloudWriter`] by extension. Writers use
//!   constant memory: points are written as they come and the header is completed by
//!   [`CloudWriter::finish`].
//!
//! Only the attributes a [`PointCloud`] says it has (its `has_*` flags, or [`Fields`] for a
//! writer) are read into it or written out, so no file invents attributes that were never
//! measured.
pub mod error;
mod lzf;
pub mod pcd;

pub use error::{CloudError, Format, Result};
use lidarnav_core::{CloudPoint, PointCloud};
use std::path::Path;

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
        let f = std::fs::File::open(path).map_err(|e| CloudError::io("opening the file", e))?;
        let r = std::io::BufReader::with_capacity(1 << 16, f);
        match fmt {
            Format::Pcd => Ok(pcd::read_pcd(r, &pcd::PcdReadOptions::default())?.cloud),
            other => Err(CloudError::Options(format!(
                "{other} reading not built yet"
            ))),
        }
    };
    inner().map_err(|e| e.at(path))
}
