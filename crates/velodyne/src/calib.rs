//! Per-laser calibration: the VLP-16 defaults and VeloView XML calibration files.
//!
//! Angles are stored in radians, lengths in metres. A laser's *ring* is its rank by vertical
//! angle (0 = lowest beam), as ROS drivers and velodyne-decoder number them; the *laser id* is
//! the channel index within a firing sequence (0–15), as the sensor orders them in a block.
use thiserror::Error;

/// Number of lasers of a VLP-16.
pub const VLP16_LASERS: usize = 16;

/// VLP-16 elevation angles in degrees, by laser id (VLP-16 user manual, table 9-1).
pub const VLP16_ELEVATION_DEG: [f64; VLP16_LASERS] = [
    -15.0, 1.0, -13.0, 3.0, -11.0, 5.0, -9.0, 7.0, -7.0, 9.0, -5.0, 11.0, -3.0, 13.0, -1.0, 15.0,
];

/// VLP-16 vertical offsets in millimetres, by laser id (VLP-16 user manual, table 9-1: the
/// "vertical correction" of each beam's origin relative to the sensor's optical centre).
pub const VLP16_VERTICAL_OFFSET_MM: [f64; VLP16_LASERS] = [
    11.2, -0.7, 9.7, -2.2, 8.1, -3.7, 6.6, -5.1, 5.1, -6.6, 3.7, -8.1, 2.2, -9.7, 0.7, -11.2,
];

/// Calibration of one laser.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LaserCalibration {
    /// Azimuth correction (radians); the beam points at `azimuth − rot_correction`.
    pub rot_correction: f64,
    /// Elevation angle (radians), positive up.
    pub vert_correction: f64,
    /// Added to the measured range (metres).
    pub dist_correction: f64,
    /// Two-point distance corrections in x and y (metres), near point of the HDL-64E manual.
    pub dist_correction_x: f64,
    pub dist_correction_y: f64,
    /// Added to z (metres).
    pub vert_offset_correction: f64,
    /// Horizontal offset of the beam origin (metres).
    pub horiz_offset_correction: f64,
    /// Intensity correction parameters (metres and unitless), zero when unused.
    pub focal_distance: f64,
    pub focal_slope: f64,
    pub min_intensity: u8,
    pub max_intensity: u8,
}

impl LaserCalibration {
    /// A laser with only an elevation angle and a vertical offset.
    pub fn simple(vert_correction: f64, vert_offset_correction: f64) -> Self {
        LaserCalibration {
            rot_correction: 0.0,
            vert_correction,
            dist_correction: 0.0,
            dist_correction_x: 0.0,
            dist_correction_y: 0.0,
            vert_offset_correction,
            horiz_offset_correction: 0.0,
            focal_distance: 0.0,
            focal_slope: 0.0,
            min_intensity: 0,
            max_intensity: 255,
        }
    }

    /// Whether anything beyond azimuth, elevation and vertical offset is set (then the slower
    /// VeloView "advanced" formula applies).
    pub fn is_advanced(&self) -> bool {
        self.dist_correction != 0.0
            || self.dist_correction_x != 0.0
            || self.dist_correction_y != 0.0
            || self.horiz_offset_correction != 0.0
            || self.focal_distance != 0.0
            || self.focal_slope != 0.0
            || self.min_intensity != 0
            || self.max_intensity != 255
    }
}

/// Calibration of all 16 lasers of a VLP-16, indexed by laser id.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    pub lasers: [LaserCalibration; VLP16_LASERS],
    /// Metres per raw distance unit (0.002 for the VLP-16).
    pub distance_resolution: f64,
}

impl Default for Calibration {
    fn default() -> Self {
        Self::vlp16_default()
    }
}

/// A calibration file that cannot be used.
#[derive(Debug, Error)]
pub enum CalibrationError {
    #[error("calibration XML is not well-formed")]
    Xml(#[from] roxmltree::Error),
    #[error("calibration XML has no <{0}> element")]
    Missing(&'static str),
    #[error("calibration XML: laser {laser}: <{field}> is {value:?}, not a number")]
    BadNumber {
        laser: usize,
        field: &'static str,
        value: String,
    },
    #[error("calibration XML: laser {laser}: <{field}> = {value} is out of range")]
    OutOfRange {
        laser: usize,
        field: &'static str,
        value: f64,
    },
    #[error("calibration XML lists {found} lasers, a VLP-16 needs {VLP16_LASERS}")]
    TooFewLasers { found: usize },
    #[error("calibration XML: laser entry {index} has id {id}, expected {index}")]
    BadLaserId { index: usize, id: i64 },
}

impl Calibration {
    /// The VLP-16 factory calibration: elevations −15°…15° interleaved, no azimuth correction,
    /// the manual's vertical offsets, 2 mm range resolution.
    pub fn vlp16_default() -> Self {
        let lasers = std::array::from_fn(|i| {
            LaserCalibration::simple(
                VLP16_ELEVATION_DEG[i].to_radians(),
                VLP16_VERTICAL_OFFSET_MM[i] * 1e-3,
            )
        });
        Calibration {
            lasers,
            distance_resolution: 0.002,
        }
    }

    /// Ring of each laser id: its rank by elevation angle (stable for equal angles).
    pub fn rings(&self) -> [u8; VLP16_LASERS] {
        let mut idx: [usize; VLP16_LASERS] = std::array::from_fn(|i| i);
        idx.sort_by(|&a, &b| {
            self.lasers[a]
                .vert_correction
                .total_cmp(&self.lasers[b].vert_correction)
        });
        let mut rings = [0u8; VLP16_LASERS];
        for (rank, &laser) in idx.iter().enumerate() {
            rings[laser] = rank as u8;
        }
        rings
    }

    /// Whether any laser needs the advanced formula.
    pub fn is_advanced(&self) -> bool {
        self.lasers.iter().any(|l| l.is_advanced())
    }

    /// Parses a VeloView calibration file (`boost_serialization` XML with `<DB>`, `<distLSB_>`,
    /// `<points_>` of `<px>` entries). Units in the file: degrees and centimetres; the first 16
    /// `<px>` entries are used (VeloView's VLP-16 file repeats them to 64).
    pub fn from_veloview_xml(text: &str) -> Result<Self, CalibrationError> {
        let opts = roxmltree::ParsingOptions {
            allow_dtd: true,
            ..Default::default()
        };
        let doc = roxmltree::Document::parse_with_options(text, opts)?;
        let db = doc
            .descendants()
            .find(|n| n.has_tag_name("DB"))
            .ok_or(CalibrationError::Missing("DB"))?;
        let child_text = |node: roxmltree::Node, name: &'static str| -> Option<String> {
            node.children()
                .find(|c| c.has_tag_name(name))
                .map(|c| c.text().unwrap_or("").trim().to_string())
        };
        let num = |laser: usize, field: &'static str, s: String| -> Result<f64, CalibrationError> {
            match s.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(CalibrationError::BadNumber {
                    laser,
                    field,
                    value: s,
                }),
            }
        };
        let dist_lsb_cm = match child_text(db, "distLSB_") {
            Some(s) => num(0, "distLSB_", s)?,
            None => 0.2,
        };
        if !(dist_lsb_cm > 0.0 && dist_lsb_cm < 10.0) {
            return Err(CalibrationError::OutOfRange {
                laser: 0,
                field: "distLSB_",
                value: dist_lsb_cm,
            });
        }
        let points = db
            .children()
            .find(|c| c.has_tag_name("points_"))
            .ok_or(CalibrationError::Missing("points_"))?;
        let pxs: Vec<roxmltree::Node> = points
            .children()
            .filter(|c| c.has_tag_name("item"))
            .filter_map(|item| item.children().find(|c| c.has_tag_name("px")))
            .collect();
        if pxs.len() < VLP16_LASERS {
            return Err(CalibrationError::TooFewLasers { found: pxs.len() });
        }
        // optional per-laser intensity limits: <minIntensity_>/<maxIntensity_> lists of <item>
        let int_list = |name: &'static str| -> Vec<String> {
            db.children()
                .find(|c| c.has_tag_name(name))
                .map(|n| {
                    n.children()
                        .filter(|c| c.has_tag_name("item"))
                        .map(|c| c.text().unwrap_or("").trim().to_string())
                        .collect()
                })
                .unwrap_or_default()
        };
        let min_int = int_list("minIntensity_");
        let max_int = int_list("maxIntensity_");
        let mut lasers = [LaserCalibration::simple(0.0, 0.0); VLP16_LASERS];
        for (i, px) in pxs.iter().take(VLP16_LASERS).enumerate() {
            if let Some(id) = child_text(*px, "id_") {
                let id_v = num(i, "id_", id)?;
                if id_v != i as f64 {
                    return Err(CalibrationError::BadLaserId {
                        index: i,
                        id: id_v as i64,
                    });
                }
            }
            let field = |name: &'static str| -> Result<f64, CalibrationError> {
                match child_text(*px, name) {
                    Some(s) => num(i, name, s),
                    None => Ok(0.0),
                }
            };
            let rot = field("rotCorrection_")?;
            let vert = field("vertCorrection_")?;
            for (name, v, lim) in [
                ("rotCorrection_", rot, 180.0),
                ("vertCorrection_", vert, 90.0),
            ] {
                if v.abs() > lim {
                    return Err(CalibrationError::OutOfRange {
                        laser: i,
                        field: name,
                        value: v,
                    });
                }
            }
            let intensity = |list: &[String], name: &'static str, dflt: u8| match list.get(i) {
                Some(s) => {
                    let v = num(i, name, s.clone())?;
                    if (0.0..=255.0).contains(&v) {
                        Ok(v as u8)
                    } else {
                        Err(CalibrationError::OutOfRange {
                            laser: i,
                            field: name,
                            value: v,
                        })
                    }
                }
                None => Ok(dflt),
            };
            lasers[i] = LaserCalibration {
                rot_correction: rot.to_radians(),
                vert_correction: vert.to_radians(),
                dist_correction: field("distCorrection_")? * 0.01,
                dist_correction_x: field("distCorrectionX_")? * 0.01,
                dist_correction_y: field("distCorrectionY_")? * 0.01,
                vert_offset_correction: field("vertOffsetCorrection_")? * 0.01,
                horiz_offset_correction: field("horizOffsetCorrection_")? * 0.01,
                focal_distance: field("focalDistance_")? * 0.01,
                focal_slope: field("focalSlope_")?,
                min_intensity: intensity(&min_int, "minIntensity_", 0)?,
                max_intensity: intensity(&max_int, "maxIntensity_", 255)?,
            };
        }
        Ok(Calibration {
            lasers,
            distance_resolution: dist_lsb_cm * 0.01,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_rings_follow_elevation() {
        let r = Calibration::vlp16_default().rings();
        // laser 0 is −15° (lowest, ring 0), laser 15 is +15° (ring 15), laser 1 (+1°) ring 8
        assert_eq!(r[0], 0);
        assert_eq!(r[15], 15);
        assert_eq!(r[1], 8);
        assert_eq!(r[14], 7);
    }

    #[test]
    fn bad_xml_is_an_error() {
        assert!(Calibration::from_veloview_xml("<DB>").is_err());
        assert!(matches!(
            Calibration::from_veloview_xml("<DB><points_></points_></DB>"),
            Err(CalibrationError::TooFewLasers { found: 0 })
        ));
    }
}
