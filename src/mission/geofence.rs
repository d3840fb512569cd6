//! Geofences as the MAVLink mission protocol carries them (MAV_MISSION_TYPE_FENCE): polygons
//! (consecutive NAV_FENCE_POLYGON_VERTEX_* items, param1 = vertex count) and circles
//! (NAV_FENCE_CIRCLE_*, param1 = radius), each an inclusion or an exclusion zone, in a local
//! horizontal frame. The containment rule is PX4's (`src/modules/navigator/geofence.cpp`,
//! `checkPolygons`): inside the fence means inside at least one inclusion zone (when there is
//! one) and outside every exclusion zone. Altitude is not fenced by zones; PX4's
//! GF_MAX_HOR_DIST / GF_MAX_VER_DIST limits from home are [`within_limits`].

use super::{Geo, MissionItem, cmd};
use crate::math::Vec3;

/// A zone of the fence, in the local frame of the origin it was built with (m, x east, y north).
#[derive(Debug, Clone, PartialEq)]
pub enum Zone {
    /// A polygon (vertices in order, at least three).
    Polygon {
        /// Inside is allowed (else forbidden).
        inclusion: bool,
        /// Vertices (x, y).
        vertices: Vec<(f64, f64)>,
    },
    /// A circle.
    Circle {
        /// Inside is allowed (else forbidden).
        inclusion: bool,
        /// Centre (x, y).
        centre: (f64, f64),
        /// Radius (m).
        radius_m: f64,
    },
}

/// A set of zones.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Geofence {
    /// The zones, in upload order.
    pub zones: Vec<Zone>,
}

/// Why a fence list does not make a fence.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FenceError {
    /// A polygon's vertex count disagrees with the items that follow.
    #[error("fence item {item}: a polygon of {count} vertices, but {found} follow")]
    Polygon {
        /// Index of the polygon's first item.
        item: usize,
        /// Its param1.
        count: usize,
        /// Vertices of the same kind found from there.
        found: usize,
    },
}

/// Even-odd crossing test (the rule PX4's `insidePolygon` uses).
fn inside_polygon(v: &[(f64, f64)], p: (f64, f64)) -> bool {
    let mut inside = false;
    let mut j = v.len() - 1;
    for i in 0..v.len() {
        let (xi, yi) = v[i];
        let (xj, yj) = v[j];
        if (yi > p.1) != (yj > p.1) && p.0 < (xj - xi) * (p.1 - yi) / (yj - yi) + xi {
            inside = !inside;
        }
        j = i;
    }
    inside
}

impl Zone {
    /// True when `p` (x, y) is inside the zone.
    pub fn contains(&self, p: (f64, f64)) -> bool {
        match self {
            Zone::Polygon { vertices, .. } => inside_polygon(vertices, p),
            Zone::Circle { centre, radius_m, .. } => (p.0 - centre.0).hypot(p.1 - centre.1) <= *radius_m,
        }
    }

    /// True for an inclusion zone.
    pub fn inclusion(&self) -> bool {
        match self {
            Zone::Polygon { inclusion, .. } | Zone::Circle { inclusion, .. } => *inclusion,
        }
    }
}

impl Geofence {
    /// Builds the fence from a fence list (items already checked one by one, see
    /// [`MissionItem::validate`]); positions are made local to `origin`.
    ///
    /// # Errors
    /// [`FenceError`] when polygon vertex counts and items disagree.
    pub fn from_items(items: &[MissionItem], origin: &Geo) -> Result<Self, FenceError> {
        let local = |it: &MissionItem| {
            let g = Geo { lat_deg: f64::from(it.x) * 1e-7, lon_deg: f64::from(it.y) * 1e-7, alt_m: origin.alt_m };
            let l = origin.local_of(&g);
            (l.x, l.y)
        };
        let mut zones = Vec::new();
        let mut i = 0;
        while i < items.len() {
            let it = &items[i];
            match it.command {
                cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION | cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION => {
                    let count = (it.params[0] + 0.5).floor().max(0.0) as usize;
                    let found = items[i..].iter().take(count).take_while(|o| o.command == it.command).count();
                    if count < 3 || found != count {
                        return Err(FenceError::Polygon { item: i, count, found });
                    }
                    let vertices = items[i..i + count].iter().map(local).collect();
                    zones.push(Zone::Polygon {
                        inclusion: it.command == cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                        vertices,
                    });
                    i += count;
                }
                cmd::NAV_FENCE_CIRCLE_INCLUSION | cmd::NAV_FENCE_CIRCLE_EXCLUSION => {
                    zones.push(Zone::Circle {
                        inclusion: it.command == cmd::NAV_FENCE_CIRCLE_INCLUSION,
                        centre: local(it),
                        radius_m: f64::from(it.params[0]),
                    });
                    i += 1;
                }
                // A return point (or anything else) is not a zone.
                _ => i += 1,
            }
        }
        Ok(Self { zones })
    }

    /// True without zones.
    pub fn is_empty(&self) -> bool {
        self.zones.is_empty()
    }

    /// PX4's rule: inside at least one inclusion zone, if there are any, and outside every
    /// exclusion zone. `p` is local (m).
    pub fn contains(&self, p: &Vec3) -> bool {
        let xy = (p.x, p.y);
        let mut had_inclusion = false;
        let mut inside_inclusion = false;
        for z in &self.zones {
            if z.inclusion() {
                had_inclusion = true;
                inside_inclusion |= z.contains(xy);
            } else if z.contains(xy) {
                return false;
            }
        }
        !had_inclusion || inside_inclusion
    }
}

/// PX4's GF_MAX_HOR_DIST / GF_MAX_VER_DIST: `p` within `max_hor_m` horizontally and
/// `max_ver_m` above `home` (0 = no limit).
pub fn within_limits(p: &Vec3, home: &Vec3, max_hor_m: f64, max_ver_m: f64) -> bool {
    let d = p - home;
    (max_hor_m <= 0.0 || d.xy().norm() <= max_hor_m) && (max_ver_m <= 0.0 || d.z <= max_ver_m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::{PX4_SITL_HOME, frame};

    fn at(command: u16, p1: f32, e: f64, n: f64) -> MissionItem {
        let g = PX4_SITL_HOME.offset(&Vec3::new(e, n, 0.0));
        MissionItem {
            command,
            frame: frame::GLOBAL,
            params: [p1, 0.0, 0.0, 0.0],
            x: (g.lat_deg * 1e7).round() as i32,
            y: (g.lon_deg * 1e7).round() as i32,
            z: 0.0,
            autocontinue: true,
        }
    }

    #[test]
    fn inclusion_polygons_and_exclusion_circles_combine_as_in_px4() {
        let square = [(-10.0, -10.0), (10.0, -10.0), (10.0, 10.0), (-10.0, 10.0)];
        let mut items: Vec<MissionItem> =
            square.iter().map(|&(e, n)| at(cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION, 4.0, e, n)).collect();
        items.push(at(cmd::NAV_FENCE_CIRCLE_EXCLUSION, 2.0, 5.0, 5.0));
        let f = Geofence::from_items(&items, &PX4_SITL_HOME).unwrap();
        assert_eq!(f.zones.len(), 2);
        assert!(f.contains(&Vec3::new(0.0, 0.0, 100.0)), "inside the square, any altitude");
        assert!(!f.contains(&Vec3::new(11.0, 0.0, 1.0)), "outside the inclusion");
        assert!(!f.contains(&Vec3::new(5.5, 5.5, 1.0)), "inside the exclusion");
        // Only exclusions: everywhere else is allowed.
        let only = Geofence::from_items(&items[4..], &PX4_SITL_HOME).unwrap();
        assert!(only.contains(&Vec3::new(100.0, 0.0, 0.0)) && !only.contains(&Vec3::new(5.0, 5.0, 0.0)));
        assert!(Geofence::default().contains(&Vec3::new(1e6, 0.0, 0.0)));
        // A count that disagrees with the items is refused.
        let err = Geofence::from_items(&items[..3], &PX4_SITL_HOME).unwrap_err();
        assert_eq!(err, FenceError::Polygon { item: 0, count: 4, found: 3 });
    }

    #[test]
    fn distance_limits_from_home() {
        let home = Vec3::new(1.0, 1.0, 0.0);
        assert!(within_limits(&Vec3::new(50.0, 50.0, 500.0), &home, 0.0, 0.0));
        assert!(!within_limits(&Vec3::new(12.0, 1.0, 1.0), &home, 10.0, 0.0));
        assert!(!within_limits(&Vec3::new(1.0, 1.0, 11.0), &home, 0.0, 10.0));
    }
}
