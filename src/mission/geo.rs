//! Geodesy between a local ENU frame (m) and latitude, longitude and altitude: the azimuthal
//! equidistant projection PX4 uses for its local frame.

use crate::math::Vec3;

/// A geodetic point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geo {
    /// Latitude (deg).
    pub lat_deg: f64,
    /// Longitude (deg).
    pub lon_deg: f64,
    /// Altitude above mean sea level (m).
    pub alt_m: f64,
}

/// PX4 SITL's default home (Zurich): 47.397742 N, 8.545594 E, 488 m.
pub const PX4_SITL_HOME: Geo = Geo { lat_deg: 47.397742, lon_deg: 8.545594, alt_m: 488.0 };

/// Mean Earth radius used for the local tangent plane (m).
const EARTH_RADIUS_M: f64 = 6_371_000.0;

impl Geo {
    /// The point at local ENU offset `p` (m) from `self`, by the azimuthal equidistant
    /// projection (PX4's map projection); exact enough over the few hundred metres of a
    /// simulated world (error < 1 mm at 1 km).
    pub fn offset(&self, p: &Vec3) -> Geo {
        let (lat0, lon0) = (self.lat_deg.to_radians(), self.lon_deg.to_radians());
        let (x, y) = (p.x / EARTH_RADIUS_M, p.y / EARTH_RADIUS_M);
        let c = x.hypot(y);
        let (lat, lon) = if c < 1e-15 {
            (lat0, lon0)
        } else {
            let (sc, cc) = (c.sin(), c.cos());
            let lat = (cc * lat0.sin() + y * sc * lat0.cos() / c).asin();
            let lon = lon0 + (x * sc).atan2(c * lat0.cos() * cc - y * lat0.sin() * sc);
            (lat, lon)
        };
        Geo { lat_deg: lat.to_degrees(), lon_deg: lon.to_degrees(), alt_m: self.alt_m + p.z }
    }

    /// Local ENU offset (m) of `g` from `self` (inverse of [`Geo::offset`]).
    pub fn local_of(&self, g: &Geo) -> Vec3 {
        let (lat0, lon0) = (self.lat_deg.to_radians(), self.lon_deg.to_radians());
        let (lat, lon) = (g.lat_deg.to_radians(), g.lon_deg.to_radians());
        let cos_c = lat0.sin() * lat.sin() + lat0.cos() * lat.cos() * (lon - lon0).cos();
        let c = cos_c.clamp(-1.0, 1.0).acos();
        let k = if c < 1e-15 { 1.0 } else { c / c.sin() };
        let x = k * lat.cos() * (lon - lon0).sin() * EARTH_RADIUS_M;
        let y = k * (lat0.cos() * lat.sin() - lat0.sin() * lat.cos() * (lon - lon0).cos()) * EARTH_RADIUS_M;
        Vec3::new(x, y, g.alt_m - self.alt_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn geodetic_offsets_round_trip_and_scale() {
        let h = PX4_SITL_HOME;
        for p in [Vec3::new(10.0, 0.0, 0.0), Vec3::new(-3.0, 250.0, 5.0), Vec3::new(700.0, -400.0, -2.0)] {
            let g = h.offset(&p);
            assert!((h.local_of(&g) - p).norm() < 1e-6, "{p} -> {g:?}");
        }
        // 1e-5 deg of latitude is 1.112 m on a 6371 km sphere.
        let north = h.local_of(&Geo { lat_deg: h.lat_deg + 1e-5, ..h });
        assert!((north.y - 1.11195).abs() < 1e-4 && north.x.abs() < 1e-9, "{north}");
    }
}
