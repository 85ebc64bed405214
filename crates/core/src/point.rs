//! Points of a georeferenced cloud, return types and GNSS fix modes.
use serde::{Deserialize, Serialize};

/// Which echo of a laser pulse a point comes from (VLP-16 dual return numbering, as
/// velodyne-decoder: 1 strongest, 2 last, 3 both).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u8)]
pub enum ReturnType {
    #[default]
    Strongest = 1,
    Last = 2,
    /// Dual-return mode, the strongest and the last echo are the same.
    Both = 3,
}

impl ReturnType {
    pub fn code(self) -> u8 {
        self as u8
    }
    pub fn from_code(c: u8) -> Option<Self> {
        match c {
            1 => Some(ReturnType::Strongest),
            2 => Some(ReturnType::Last),
            3 => Some(ReturnType::Both),
            _ => None,
        }
    }
}

/// GNSS solution quality, one vocabulary for every receiver and firmware generation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FixMode {
    /// No solution.
    Invalid,
    /// Single point positioning.
    Spp,
    /// Differential code solution.
    Dgnss,
    /// SBAS-aided solution.
    Sbas,
    /// Dead reckoning.
    DeadReckoning,
    /// Float RTK: carrier ambiguities not fixed (decimetres).
    FloatRtk,
    /// Fixed RTK: carrier ambiguities fixed (centimetres). The only mode georeferencing uses by
    /// default.
    FixedRtk,
}

impl FixMode {
    pub fn is_fixed_rtk(self) -> bool {
        self == FixMode::FixedRtk
    }
    pub fn name(self) -> &'static str {
        match self {
            FixMode::Invalid => "invalid",
            FixMode::Spp => "spp",
            FixMode::Dgnss => "dgnss",
            FixMode::Sbas => "sbas",
            FixMode::DeadReckoning => "dead_reckoning",
            FixMode::FloatRtk => "float_rtk",
            FixMode::FixedRtk => "fixed_rtk",
        }
    }
}

/// One point of a (usually georeferenced) cloud: the common currency of cloud files, filters and
/// the map.
///
/// Coordinates are metres in the cloud's frame (the local ENU frame for georeferenced clouds,
/// the sensor frame for raw scans). `time` is seconds on the host clock (seconds since the Unix
/// epoch) or, for LAS output, GPS time; the producer says which.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CloudPoint {
    pub x: f32,
    pub y: f32,
    pub z: f32,
    /// Calibrated reflectivity 0–255 as the sensor reports it.
    pub intensity: u8,
    /// Ring: the laser's rank by elevation (0 = lowest, 15 = highest for a VLP-16), as ROS drivers
    /// and velodyne-decoder number rings.
    pub ring: u8,
    pub return_type: ReturnType,
    pub time: f64,
}

impl CloudPoint {
    pub fn xyz(x: f32, y: f32, z: f32) -> Self {
        CloudPoint {
            x,
            y,
            z,
            ..Default::default()
        }
    }
    #[inline]
    pub fn pos(&self) -> [f32; 3] {
        [self.x, self.y, self.z]
    }
}

/// A cloud: points plus the fields that the file it came from actually had, so writers do not
/// invent attributes that were never measured.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointCloud {
    pub points: Vec<CloudPoint>,
    /// Which attributes beyond x y z carry data.
    pub has_intensity: bool,
    pub has_ring: bool,
    pub has_time: bool,
    pub has_return_type: bool,
}

impl PointCloud {
    pub fn from_xyz(xyz: impl IntoIterator<Item = [f32; 3]>) -> Self {
        PointCloud {
            points: xyz
                .into_iter()
                .map(|[x, y, z]| CloudPoint::xyz(x, y, z))
                .collect(),
            ..Default::default()
        }
    }
    pub fn len(&self) -> usize {
        self.points.len()
    }
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
    /// Positions only, in f32 as filters and PCL use them.
    pub fn positions(&self) -> Vec<[f32; 3]> {
        self.points.iter().map(|p| p.pos()).collect()
    }
    /// Axis-aligned bounds `(min, max)`, `None` for an empty cloud.
    pub fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        let first = self.points.first()?.pos();
        let mut lo = first;
        let mut hi = first;
        for p in &self.points {
            for (i, v) in p.pos().into_iter().enumerate() {
                lo[i] = lo[i].min(v);
                hi[i] = hi[i].max(v);
            }
        }
        Some((lo, hi))
    }
    /// A cloud with the same attribute flags and the points at `indices`.
    pub fn select(&self, indices: &[usize]) -> PointCloud {
        PointCloud {
            points: indices
                .iter()
                .filter_map(|&i| self.points.get(i).copied())
                .collect(),
            ..self.clone_flags()
        }
    }
    /// An empty cloud with the same attribute flags.
    pub fn clone_flags(&self) -> PointCloud {
        PointCloud {
            points: Vec::new(),
            has_intensity: self.has_intensity,
            has_ring: self.has_ring,
            has_time: self.has_time,
            has_return_type: self.has_return_type,
        }
    }
}
