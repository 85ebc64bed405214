//! WGS-84 geodesy: geodetic ↔ ECEF ↔ local East-North-Up.
//!
//! The local frame of every lidarnav cloud and map is ENU at a reference point (the RTK base
//! station, or the first fix): x east, y north, z up, metres.
use serde::{Deserialize, Serialize};

/// WGS-84 semi-major axis, m.
pub const WGS84_A: f64 = 6_378_137.0;
/// WGS-84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// First eccentricity squared.
pub const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);

/// A geodetic position: latitude and longitude in degrees, height above the ellipsoid in metres.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Llh {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub height_m: f64,
}

impl Llh {
    pub fn new(lat_deg: f64, lon_deg: f64, height_m: f64) -> Self {
        Llh {
            lat_deg,
            lon_deg,
            height_m,
        }
    }

    /// Earth-centred, Earth-fixed coordinates, m.
    pub fn to_ecef(&self) -> [f64; 3] {
        let (lat, lon) = (self.lat_deg.to_radians(), self.lon_deg.to_radians());
        let (sl, cl) = lat.sin_cos();
        let n = WGS84_A / (1.0 - WGS84_E2 * sl * sl).sqrt();
        [
            (n + self.height_m) * cl * lon.cos(),
            (n + self.height_m) * cl * lon.sin(),
            (n * (1.0 - WGS84_E2) + self.height_m) * sl,
        ]
    }

    /// From ECEF (iterative; converges to well below a millimetre in a few steps).
    pub fn from_ecef(p: [f64; 3]) -> Llh {
        let [x, y, z] = p;
        let lon = y.atan2(x);
        let r = (x * x + y * y).sqrt();
        let mut lat = z.atan2(r * (1.0 - WGS84_E2));
        let mut h = 0.0;
        for _ in 0..8 {
            let sl = lat.sin();
            let n = WGS84_A / (1.0 - WGS84_E2 * sl * sl).sqrt();
            h = if lat.cos().abs() > 1e-12 {
                r / lat.cos() - n
            } else {
                z.abs() - n * (1.0 - WGS84_E2)
            };
            lat = z.atan2(r * (1.0 - WGS84_E2 * n / (n + h)));
        }
        Llh {
            lat_deg: lat.to_degrees(),
            lon_deg: lon.to_degrees(),
            height_m: h,
        }
    }
}

/// A local East-North-Up frame tangent to the ellipsoid at `origin`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnuFrame {
    pub origin: Llh,
    origin_ecef: [f64; 3],
    /// Rows: east, north, up unit vectors in ECEF.
    rot: [[f64; 3]; 3],
}

impl EnuFrame {
    pub fn new(origin: Llh) -> Self {
        let (lat, lon) = (origin.lat_deg.to_radians(), origin.lon_deg.to_radians());
        let (sl, cl) = lat.sin_cos();
        let (so, co) = lon.sin_cos();
        EnuFrame {
            origin,
            origin_ecef: origin.to_ecef(),
            rot: [
                [-so, co, 0.0],
                [-sl * co, -sl * so, cl],
                [cl * co, cl * so, sl],
            ],
        }
    }

    /// ENU coordinates (m) of a geodetic position.
    pub fn to_enu(&self, p: &Llh) -> [f64; 3] {
        let e = p.to_ecef();
        let d = [
            e[0] - self.origin_ecef[0],
            e[1] - self.origin_ecef[1],
            e[2] - self.origin_ecef[2],
        ];
        let r = &self.rot;
        [
            r[0][0] * d[0] + r[0][1] * d[1] + r[0][2] * d[2],
            r[1][0] * d[0] + r[1][1] * d[1] + r[1][2] * d[2],
            r[2][0] * d[0] + r[2][1] * d[1] + r[2][2] * d[2],
        ]
    }

    /// The geodetic position of ENU coordinates (m).
    pub fn to_llh(&self, enu: [f64; 3]) -> Llh {
        let r = &self.rot;
        let o = self.origin_ecef;
        let ecef = [
            o[0] + r[0][0] * enu[0] + r[1][0] * enu[1] + r[2][0] * enu[2],
            o[1] + r[0][1] * enu[0] + r[1][1] * enu[1] + r[2][1] * enu[2],
            o[2] + r[0][2] * enu[0] + r[1][2] * enu[1] + r[2][2] * enu[2],
        ];
        Llh::from_ecef(ecef)
    }
}

/// A North-East-Down vector (as an RTK baseline) in East-North-Up.
pub fn ned_to_enu(ned: [f64; 3]) -> [f64; 3] {
    [ned[1], ned[0], -ned[2]]
}

/// An East-North-Up vector in North-East-Down.
pub fn enu_to_ned(enu: [f64; 3]) -> [f64; 3] {
    [enu[1], enu[0], -enu[2]]
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn ecef_of_known_point() {
        // Equator, prime meridian, on the ellipsoid.
        let e = Llh::new(0.0, 0.0, 0.0).to_ecef();
        assert!((e[0] - WGS84_A).abs() < 1e-6 && e[1].abs() < 1e-6 && e[2].abs() < 1e-6);
        // North pole: z = b.
        let b = WGS84_A * (1.0 - WGS84_F);
        let p = Llh::new(90.0, 0.0, 0.0).to_ecef();
        assert!((p[2] - b).abs() < 1e-6);
    }

    #[test]
    fn enu_axes() {
        let f = EnuFrame::new(Llh::new(50.0, 14.0, 300.0));
        let north = f.to_enu(&Llh::new(50.0 + 1e-5, 14.0, 300.0));
        assert!(north[1] > 1.0 && north[0].abs() < 1e-6);
        let east = f.to_enu(&Llh::new(50.0, 14.0 + 1e-5, 300.0));
        assert!(east[0] > 0.5 && east[1].abs() < 1e-3);
        let up = f.to_enu(&Llh::new(50.0, 14.0, 301.0));
        assert!((up[2] - 1.0).abs() < 1e-6);
    }

    proptest! {
        #[test]
        fn llh_ecef_round_trip(lat in -89.0f64..89.0, lon in -179.0f64..179.0, h in -100.0f64..5000.0) {
            let p = Llh::new(lat, lon, h);
            let q = Llh::from_ecef(p.to_ecef());
            prop_assert!((q.lat_deg - lat).abs() < 1e-9);
            prop_assert!((q.lon_deg - lon).abs() < 1e-9);
            prop_assert!((q.height_m - h).abs() < 1e-4);
        }

        #[test]
        fn enu_round_trip(lat in -80.0f64..80.0, lon in -179.0f64..179.0,
                          e in -2000.0f64..2000.0, n in -2000.0f64..2000.0, u in -50.0f64..50.0) {
            let f = EnuFrame::new(Llh::new(lat, lon, 200.0));
            let back = f.to_enu(&f.to_llh([e, n, u]));
            prop_assert!((back[0] - e).abs() < 1e-4 && (back[1] - n).abs() < 1e-4 && (back[2] - u).abs() < 1e-4);
        }
    }
}
