//! Obstacles beyond the paper's cylinders (issue #28): oriented boxes — a wall is a thin box,
//! a shelf a long one — and vertical prisms over a polygon footprint (a building), behind one
//! exact geometry that every part of the stack uses:
//!
//! - the horizontal closest point and signed distance ([`Nearest`]): the paper's d_i and o_i
//!   (§4.3) for a shape, and what OBSTACLE_DISTANCE_3D reports;
//! - the 3-D distance of a point ([`Shape::distance_3d`]): collisions;
//! - the closest return within a horizontal sector ([`sector_min`]) and a ray cast
//!   ([`ray_hit`]): the 72-sector scan (OBSTACLE_DISTANCE) and its brute-force check.
//!
//! A box's vertical extent is its centre's z ± half its height (world z); a prism stands on
//! the floor like the paper's cylinders, `height_m` tall. Horizontal geometry is exact; the
//! 3-D distance to a right prism `F × [lo, hi]` is `√(d_F² + d_z²)` with d_F the distance to
//! the footprint region and d_z the distance to the height interval (0 inside each).

use serde::{Deserialize, Serialize};

/// A point or vector of the horizontal plane (world x, y; m).
pub type P2 = [f64; 2];

fn sub(a: P2, b: P2) -> P2 {
    [a[0] - b[0], a[1] - b[1]]
}

fn dot(a: P2, b: P2) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

fn cross(a: P2, b: P2) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// The horizontal closest point of a shape's boundary to a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nearest {
    /// The closest point of the boundary (world x, y; m).
    pub point: P2,
    /// Signed horizontal distance (m): positive outside, negative inside; its magnitude is
    /// the distance to `point`.
    pub signed_m: f64,
    /// Radius of curvature of the boundary at `point` (m): `f64::INFINITY` on a face (and
    /// from inside), 0 at a convex corner — the surface radius the Hessian of Eq. (22) and
    /// fieldpilot's corridor read from a reading.
    pub surface_radius_m: f64,
}

/// An oriented box as a world file writes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxSpec {
    /// Centre, world ENU (m).
    pub centre_m: [f64; 3],
    /// Edge lengths along the box's own x (length), y (width) and z (height) (m).
    pub size_m: [f64; 3],
    /// Heading of the box's x axis, counter-clockwise from world +x (deg).
    #[serde(default)]
    pub yaw_deg: f64,
}

/// An oriented box (vertical axis): a wall, a shelf, a crate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(from = "BoxSpec", into = "BoxSpec")]
pub struct ObstacleBox {
    spec: BoxSpec,
    cos: f64,
    sin: f64,
    half: P2,
    corners: [P2; 4],
}

impl From<BoxSpec> for ObstacleBox {
    fn from(spec: BoxSpec) -> Self {
        // libm: the same bits on every machine, like the world generators.
        let a = spec.yaw_deg.to_radians();
        let (cos, sin) = (libm::cos(a), libm::sin(a));
        let half = [0.5 * spec.size_m[0], 0.5 * spec.size_m[1]];
        let [cx, cy, _] = spec.centre_m;
        let at = |u: f64, w: f64| [cx + cos * u - sin * w, cy + sin * u + cos * w];
        let corners = [at(half[0], half[1]), at(-half[0], half[1]), at(-half[0], -half[1]), at(half[0], -half[1])];
        Self { spec, cos, sin, half, corners }
    }
}

impl From<ObstacleBox> for BoxSpec {
    fn from(b: ObstacleBox) -> Self {
        b.spec
    }
}

impl ObstacleBox {
    /// A box with centre (m), edge lengths (m) and heading (deg).
    pub fn new(centre_m: [f64; 3], size_m: [f64; 3], yaw_deg: f64) -> Self {
        Self::from(BoxSpec { centre_m, size_m, yaw_deg })
    }

    /// A wall from `a` to `b` (world x, y; m), `thickness_m` thick, from `floor_m` up
    /// `height_m`: the box whose length is the segment and whose width is the thickness.
    pub fn wall(a: P2, b: P2, thickness_m: f64, floor_m: f64, height_m: f64) -> Self {
        let d = sub(b, a);
        let len = libm::hypot(d[0], d[1]);
        let yaw = libm::atan2(d[1], d[0]).to_degrees();
        Self::new(
            [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), floor_m + 0.5 * height_m],
            [len, thickness_m, height_m],
            yaw + 0.0,
        )
    }

    /// As written in the world file.
    pub fn spec(&self) -> &BoxSpec {
        &self.spec
    }

    /// The four footprint corners, counter-clockwise (world x, y; m).
    pub fn corners(&self) -> &[P2; 4] {
        &self.corners
    }

    /// Its vertical extent (world z, m).
    pub fn z_span(&self) -> (f64, f64) {
        let h = 0.5 * self.spec.size_m[2];
        (self.spec.centre_m[2] - h, self.spec.centre_m[2] + h)
    }

    /// The footprint's horizontal closest boundary point to (x, y): in the box's frame,
    /// `q = |local| − half`; outside beyond both faces it is the corner (distance |q|),
    /// beyond one it is that face (distance q of that axis), inside the nearer face.
    #[inline]
    pub fn nearest(&self, x: f64, y: f64) -> Nearest {
        let [cx, cy, _] = self.spec.centre_m;
        let (dx, dy) = (x - cx, y - cy);
        let (u, w) = (self.cos * dx + self.sin * dy, -self.sin * dx + self.cos * dy);
        let (su, sw) = (if u >= 0.0 { 1.0 } else { -1.0 }, if w >= 0.0 { 1.0 } else { -1.0 });
        let (qx, qy) = (u.abs() - self.half[0], w.abs() - self.half[1]);
        let (lu, lw, signed, radius) = if qx > 0.0 && qy > 0.0 {
            (su * self.half[0], sw * self.half[1], (qx * qx + qy * qy).sqrt(), 0.0)
        } else if qx > qy {
            (su * self.half[0], w, qx, f64::INFINITY)
        } else {
            (u, sw * self.half[1], qy, f64::INFINITY)
        };
        Nearest {
            point: [cx + self.cos * lu - self.sin * lw, cy + self.sin * lu + self.cos * lw],
            signed_m: signed,
            surface_radius_m: radius,
        }
    }

    /// Centre and radius of the smallest circle about the centre that holds the footprint.
    pub fn bounding_circle(&self) -> (P2, f64) {
        ([self.spec.centre_m[0], self.spec.centre_m[1]], libm::hypot(self.half[0], self.half[1]))
    }

    /// A message naming what is wrong with it, if anything.
    pub fn check(&self) -> Result<(), String> {
        let s = &self.spec;
        if !s.centre_m.iter().all(|v| v.is_finite()) {
            return Err(format!("centre_m must be finite (got {:?})", s.centre_m));
        }
        if !s.size_m.iter().all(|v| v.is_finite() && *v > 0.0) {
            return Err(format!("size_m must be three lengths > 0 (got {:?})", s.size_m));
        }
        if !s.yaw_deg.is_finite() {
            return Err(format!("yaw_deg must be finite (got {})", s.yaw_deg));
        }
        Ok(())
    }
}

/// A vertical prism as a world file writes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PrismSpec {
    /// Footprint corners in order, either way round (world x, y; m); a simple polygon,
    /// convex or not (an L-shaped building).
    pub vertices_m: Vec<P2>,
    /// Height above the floor (m).
    pub height_m: f64,
}

/// A vertical prism over a polygon footprint, standing on the floor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(from = "PrismSpec", into = "PrismSpec")]
pub struct Prism {
    spec: PrismSpec,
    /// The footprint counter-clockwise.
    ccw: Vec<P2>,
    /// Per vertex of `ccw`: the interior angle is below 180°.
    convex: Vec<bool>,
    centre: P2,
    radius: f64,
}

/// Twice the signed area of a polygon (positive when counter-clockwise).
fn twice_area(v: &[P2]) -> f64 {
    (0..v.len()).map(|i| cross(v[i], v[(i + 1) % v.len()])).sum()
}

impl From<PrismSpec> for Prism {
    fn from(spec: PrismSpec) -> Self {
        let mut ccw = spec.vertices_m.clone();
        if twice_area(&ccw) < 0.0 {
            ccw.reverse();
        }
        let n = ccw.len();
        let convex =
            (0..n).map(|i| cross(sub(ccw[i], ccw[(i + n - 1) % n]), sub(ccw[(i + 1) % n], ccw[i])) > 0.0).collect();
        let k = n.max(1) as f64;
        let centre = [ccw.iter().map(|p| p[0]).sum::<f64>() / k, ccw.iter().map(|p| p[1]).sum::<f64>() / k];
        let radius = ccw.iter().map(|p| libm::hypot(p[0] - centre[0], p[1] - centre[1])).fold(0.0, f64::max);
        Self { spec, ccw, convex, centre, radius }
    }
}

impl From<Prism> for PrismSpec {
    fn from(p: Prism) -> Self {
        p.spec
    }
}

/// Whether segments `a b` and `c d` share a point.
fn segments_meet(a: P2, b: P2, c: P2, d: P2) -> bool {
    let o = |p: P2, q: P2, r: P2| cross(sub(q, p), sub(r, p));
    let on = |p: P2, q: P2, r: P2| {
        r[0] >= p[0].min(q[0]) && r[0] <= p[0].max(q[0]) && r[1] >= p[1].min(q[1]) && r[1] <= p[1].max(q[1])
    };
    let (d1, d2, d3, d4) = (o(c, d, a), o(c, d, b), o(a, b, c), o(a, b, d));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0)) && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0)) {
        return true;
    }
    (d1 == 0.0 && on(c, d, a)) || (d2 == 0.0 && on(c, d, b)) || (d3 == 0.0 && on(a, b, c)) || (d4 == 0.0 && on(a, b, d))
}

impl Prism {
    /// A prism over `vertices_m`, `height_m` tall.
    pub fn new(vertices_m: Vec<P2>, height_m: f64) -> Self {
        Self::from(PrismSpec { vertices_m, height_m })
    }

    /// As written in the world file.
    pub fn spec(&self) -> &PrismSpec {
        &self.spec
    }

    /// The footprint, counter-clockwise.
    pub fn footprint(&self) -> &[P2] {
        &self.ccw
    }

    /// Its vertical extent above `floor_m` (world z, m).
    pub fn z_span(&self, floor_m: f64) -> (f64, f64) {
        (floor_m, floor_m + self.spec.height_m)
    }

    /// Centre and radius of a circle that holds the footprint.
    pub fn bounding_circle(&self) -> (P2, f64) {
        (self.centre, self.radius)
    }

    /// The footprint's horizontal closest boundary point to (x, y): the nearest of its
    /// edges' closest points; inside or out by the crossing number.
    pub fn nearest(&self, x: f64, y: f64) -> Nearest {
        let p = [x, y];
        let n = self.ccw.len();
        let (mut best, mut best_pt, mut at_vertex) = (f64::INFINITY, p, None);
        for i in 0..n {
            let (a, b) = (self.ccw[i], self.ccw[(i + 1) % n]);
            let d = sub(b, a);
            let t = (dot(sub(p, a), d) / dot(d, d)).clamp(0.0, 1.0);
            let q = [a[0] + t * d[0], a[1] + t * d[1]];
            let e = sub(p, q);
            let d2 = dot(e, e);
            if d2 < best {
                best = d2;
                best_pt = q;
                at_vertex = if t <= 0.0 {
                    Some(i)
                } else if t >= 1.0 {
                    Some((i + 1) % n)
                } else {
                    None
                };
            }
        }
        let inside = point_in_polygon(&self.ccw, p);
        let radius = match at_vertex {
            Some(i) if !inside && self.convex[i] => 0.0,
            _ => f64::INFINITY,
        };
        Nearest { point: best_pt, signed_m: if inside { -best.sqrt() } else { best.sqrt() }, surface_radius_m: radius }
    }

    /// Whether the footprint has no reflex corner (an L-shaped building has one).
    pub fn is_convex(&self) -> bool {
        self.convex.iter().all(|&c| c)
    }

    /// From outside the footprint, every local minimum of the distance from (x, y) to its
    /// boundary within `max_m`, as (part, nearest): a face the point is in front of (its
    /// foot inside the edge, the point on the outer side; part = the edge's index) or a convex
    /// corner whose two edges' feet both fall on it (part = edge count + the corner's index).
    /// A convex footprint has one, [`Self::nearest`]'s point; a reflex corner's two faces,
    /// both near a point in the notch between them, are each one: what a range sensor sees
    /// there, where the single nearest point hides the other face until it is the nearer.
    pub fn local_nearest(&self, x: f64, y: f64, max_m: f64, mut f: impl FnMut(usize, Nearest)) {
        let p = [x, y];
        let n = self.ccw.len();
        let foot = |i: usize| {
            let (a, b) = (self.ccw[i], self.ccw[(i + 1) % n]);
            let d = sub(b, a);
            (a, d, dot(sub(p, a), d) / dot(d, d))
        };
        for i in 0..n {
            let (a, d, t) = foot(i);
            // Counter-clockwise: the outside is to the edge's right.
            if t > 0.0 && t < 1.0 && cross(d, sub(p, a)) < 0.0 {
                let q = [a[0] + t * d[0], a[1] + t * d[1]];
                let dist = libm::hypot(p[0] - q[0], p[1] - q[1]);
                if dist <= max_m {
                    f(i, Nearest { point: q, signed_m: dist, surface_radius_m: f64::INFINITY });
                }
            }
        }
        for v in 0..n {
            if !self.convex[v] || foot((v + n - 1) % n).2 < 1.0 || foot(v).2 > 0.0 {
                continue;
            }
            let q = self.ccw[v];
            let dist = libm::hypot(p[0] - q[0], p[1] - q[1]);
            if dist <= max_m {
                f(n + v, Nearest { point: q, signed_m: dist, surface_radius_m: 0.0 });
            }
        }
    }

    /// A message naming what is wrong with it, if anything.
    pub fn check(&self) -> Result<(), String> {
        let v = &self.spec.vertices_m;
        if v.len() < 3 {
            return Err(format!("vertices_m needs at least 3 corners (got {})", v.len()));
        }
        if let Some((i, p)) = v.iter().enumerate().find(|(_, p)| !(p[0].is_finite() && p[1].is_finite())) {
            return Err(format!("vertices_m[{i}] must be finite (got {p:?})"));
        }
        if !(self.spec.height_m.is_finite() && self.spec.height_m > 0.0) {
            return Err(format!("height_m must be finite and > 0 (got {})", self.spec.height_m));
        }
        let n = v.len();
        for i in 0..n {
            if v[i] == v[(i + 1) % n] {
                return Err(format!("vertices_m[{i}] and the next corner are the same point"));
            }
        }
        for i in 0..n {
            for j in i + 1..n {
                // Neighbouring edges share a corner; only the others must not meet.
                if j == i + 1 || (i == 0 && j == n - 1) {
                    continue;
                }
                if segments_meet(v[i], v[(i + 1) % n], v[j], v[(j + 1) % n]) {
                    return Err(format!("edges {i} and {j} of the footprint cross (it must be a simple polygon)"));
                }
            }
        }
        if twice_area(v).abs() < 1e-9 {
            return Err("the footprint has no area".into());
        }
        Ok(())
    }
}

/// Crossing-number test: `p` strictly inside the simple polygon `poly` (either orientation).
pub fn point_in_polygon(poly: &[P2], p: P2) -> bool {
    let n = poly.len();
    let mut inside = false;
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
            if p[0] < x {
                inside = !inside;
            }
        }
    }
    inside
}

/// The gap between two polygon footprints (m): 0 when they touch or overlap, otherwise the
/// smallest distance between their boundaries — attained at a corner of one of them, as the
/// closest points of two segments include an end of one.
pub fn footprint_gap(a: &[P2], b: &[P2]) -> f64 {
    let edges = |v: &[P2]| (0..v.len()).map(move |i| (v[i], v[(i + 1) % v.len()])).collect::<Vec<_>>();
    let (ea, eb) = (edges(a), edges(b));
    if a.iter().any(|p| point_in_polygon(b, *p))
        || b.iter().any(|p| point_in_polygon(a, *p))
        || ea.iter().any(|&(p, q)| eb.iter().any(|&(r, s)| segments_meet(p, q, r, s)))
    {
        return 0.0;
    }
    let to_edge = |p: P2, (a, b): (P2, P2)| {
        let d = sub(b, a);
        let t = (dot(sub(p, a), d) / dot(d, d)).clamp(0.0, 1.0);
        let e = sub(p, [a[0] + t * d[0], a[1] + t * d[1]]);
        dot(e, e)
    };
    let ab = a.iter().flat_map(|&p| eb.iter().map(move |&e| to_edge(p, e)));
    let ba = b.iter().flat_map(|&p| ea.iter().map(move |&e| to_edge(p, e)));
    ab.chain(ba).fold(f64::INFINITY, f64::min).sqrt()
}

/// The nearest point of the boundary of polygon `poly` to `o` within the horizontal sector
/// of directions from `lo` counter-clockwise to `hi` (unit vectors, less than π apart): the
/// closest return a range sensor gets in that sector — the minimum over the sector's rays of
/// the first hit equals the minimum distance over the obstacle's points inside the sector,
/// which lie on its boundary. Each edge is clipped to the sector (two half-planes through
/// `o`) and its closest point to `o` taken. `Some(0)` when `o` is inside; `None` when the
/// sector misses the polygon.
pub fn sector_min(poly: &[P2], o: P2, lo: P2, hi: P2) -> Option<f64> {
    if point_in_polygon(poly, o) {
        return Some(0.0);
    }
    let n = poly.len();
    let mut best = f64::INFINITY;
    for i in 0..n {
        let a = sub(poly[i], o);
        let d = sub(poly[(i + 1) % n], poly[i]);
        // Inside the sector: cross(lo, x) ≥ 0 and cross(x, hi) ≥ 0, each α + β t ≥ 0 in t.
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        for (alpha, beta) in [(cross(lo, a), cross(lo, d)), (cross(a, hi), cross(d, hi))] {
            if beta > 0.0 {
                t0 = t0.max(-alpha / beta);
            } else if beta < 0.0 {
                t1 = t1.min(-alpha / beta);
            } else if alpha < 0.0 {
                t1 = -1.0;
            }
        }
        if t0 > t1 {
            continue;
        }
        let t = (-dot(a, d) / dot(d, d)).clamp(t0, t1);
        let q = [a[0] + t * d[0], a[1] + t * d[1]];
        best = best.min(dot(q, q).sqrt());
    }
    best.is_finite().then_some(best)
}

/// The distance along the ray from `o` in the unit direction `dir` to the first point of the
/// boundary of polygon `poly`, or `None` when it misses; 0 when `o` is inside.
pub fn ray_hit(poly: &[P2], o: P2, dir: P2) -> Option<f64> {
    if point_in_polygon(poly, o) {
        return Some(0.0);
    }
    let n = poly.len();
    let mut best = f64::INFINITY;
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        let e = sub(b, a);
        let den = cross(dir, e);
        if den == 0.0 {
            continue;
        }
        let ao = sub(a, o);
        let t = cross(ao, e) / den;
        let u = cross(ao, dir) / den;
        if t >= 0.0 && (-1e-12..=1.0 + 1e-12).contains(&u) {
            best = best.min(t);
        }
    }
    best.is_finite().then_some(best)
}

/// One obstacle of the world whatever its kind, for the code that treats them alike.
#[derive(Debug, Clone, Copy)]
pub enum Shape<'a> {
    /// An oriented box.
    Box(&'a ObstacleBox),
    /// A prism.
    Prism(&'a Prism),
}

impl<'a> Shape<'a> {
    /// Its vertical extent (world z, m) in a room whose floor is at `floor_m`.
    pub fn z_span(&self, floor_m: f64) -> (f64, f64) {
        match self {
            Self::Box(b) => b.z_span(),
            Self::Prism(p) => p.z_span(floor_m),
        }
    }

    /// The footprint's horizontal closest boundary point to (x, y).
    #[inline]
    pub fn nearest(&self, x: f64, y: f64) -> Nearest {
        match self {
            Self::Box(b) => b.nearest(x, y),
            Self::Prism(p) => p.nearest(x, y),
        }
    }

    /// The footprint, counter-clockwise.
    pub fn footprint(&self) -> &'a [P2] {
        match *self {
            Self::Box(b) => b.corners(),
            Self::Prism(p) => p.footprint(),
        }
    }

    /// A circle holding the footprint.
    pub fn bounding_circle(&self) -> (P2, f64) {
        match self {
            Self::Box(b) => b.bounding_circle(),
            Self::Prism(p) => p.bounding_circle(),
        }
    }

    /// Distance from `p` to the solid (m; 0 inside): `√(d_F² + d_z²)`.
    pub fn distance_3d(&self, p: &crate::math::Vec3, floor_m: f64) -> f64 {
        let dh = self.nearest(p.x, p.y).signed_m.max(0.0);
        let (lo, hi) = self.z_span(floor_m);
        let dz = (lo - p.z).max(p.z - hi).max(0.0);
        if dz == 0.0 { dh } else { dh.hypot(dz) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec3;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn a_box_is_exact_on_each_face_corner_and_edge() {
        // GIVEN a 4 × 2 × 3 m box centred at (1, 2, 1.5), turned 30°
        let b = ObstacleBox::new([1.0, 2.0, 1.5], [4.0, 2.0, 3.0], 30.0);
        let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        let at = |u: f64, w: f64| [1.0 + c * u - s * w, 2.0 + s * u + c * w];
        // WHEN points sit on each face, then 0.5 m out along its normal
        for (u, w, nu, nw) in
            [(2.0, 0.3, 1.0, 0.0), (-2.0, -0.4, -1.0, 0.0), (0.7, 1.0, 0.0, 1.0), (-1.1, -1.0, 0.0, -1.0)]
        {
            let on = at(u, w);
            let n = b.nearest(on[0], on[1]);
            assert!(n.signed_m.abs() < 1e-12 && n.surface_radius_m.is_infinite(), "on the face: {n:?}");
            let out = at(u + 0.5 * nu, w + 0.5 * nw);
            let n = b.nearest(out[0], out[1]);
            // THEN the distance is 0.5, the closest point the foot on the face, a flat surface
            assert!(close(n.signed_m, 0.5), "{n:?}");
            assert!(close(n.point[0], on[0]) && close(n.point[1], on[1]));
            let inside = at(u - 0.25 * nu, w - 0.25 * nw);
            assert!(close(b.nearest(inside[0], inside[1]).signed_m, -0.25));
        }
        // AND beyond a corner the corner is closest, at the diagonal distance, a point surface
        let out = at(2.0 + 0.3, 1.0 + 0.4);
        let n = b.nearest(out[0], out[1]);
        assert!(close(n.signed_m, 0.5) && n.surface_radius_m == 0.0, "{n:?}");
        let corner = at(2.0, 1.0);
        assert!(close(n.point[0], corner[0]) && close(n.point[1], corner[1]));
        // AND in 3-D: above a top edge by (0.3 out, 0.4 up) the distance is 0.5
        let e = at(0.5, 1.0 + 0.3);
        let shape = Shape::Box(&b);
        assert!(close(shape.distance_3d(&Vec3::new(e[0], e[1], 3.4), 0.0), 0.5));
        assert_eq!(shape.distance_3d(&Vec3::new(1.0, 2.0, 1.0), 0.0), 0.0, "inside");
        assert!(close(shape.distance_3d(&Vec3::new(1.0, 2.0, 3.25), 0.0), 0.25), "above the top face");
        // A wall between two points is the box along them.
        let w = ObstacleBox::wall([0.0, 0.0], [3.0, 4.0], 0.2, 0.0, 2.0);
        assert!(close(w.spec().size_m[0], 5.0) && close(w.z_span().1, 2.0));
        assert!(close(w.nearest(1.5, 2.0).signed_m, -0.1));
    }

    #[test]
    fn a_concave_prism_is_exact_on_its_faces_and_corners_and_knows_its_inside() {
        // GIVEN an L-shaped building, written clockwise
        let l = Prism::new(vec![[0.0, 0.0], [0.0, 3.0], [1.0, 3.0], [1.0, 1.0], [3.0, 1.0], [3.0, 0.0]], 4.0);
        assert!(l.check().is_ok());
        assert!(twice_area(l.footprint()) > 0.0, "stored counter-clockwise");
        // Faces, from outside, inside and in the notch.
        let n = l.nearest(-0.5, 1.5);
        assert!(close(n.signed_m, 0.5) && n.surface_radius_m.is_infinite() && close(n.point[0], 0.0));
        assert!(close(l.nearest(0.5, 2.0).signed_m, -0.5));
        let notch = l.nearest(2.0, 2.0);
        assert!(close(notch.signed_m, 1.0), "{notch:?}");
        // The outer corner (3, 1) beyond both its edges: a point surface.
        let c = l.nearest(3.3, 1.4);
        assert!(close(c.signed_m, 0.5) && c.surface_radius_m == 0.0 && c.point == [3.0, 1.0], "{c:?}");
        // The reflex corner (1, 1) from inside the notch diagonal is not a point surface.
        let r = l.nearest(1.6, 1.6);
        assert!(close(r.signed_m, 0.6) && r.surface_radius_m.is_infinite(), "{r:?}");
        assert!(close(Shape::Prism(&l).distance_3d(&Vec3::new(-0.3, 1.0, 4.4), 0.0), 0.5));
    }

    #[test]
    fn a_reflex_corners_two_faces_are_both_local_nearest_and_a_convex_footprint_has_one() {
        // GIVEN the L-shaped building of the test above
        let l = Prism::new(vec![[0.0, 0.0], [0.0, 3.0], [1.0, 3.0], [1.0, 1.0], [3.0, 1.0], [3.0, 0.0]], 4.0);
        assert!(!l.is_convex());
        let parts = |p: &Prism, x: f64, y: f64, max: f64| {
            let mut v = Vec::new();
            p.local_nearest(x, y, max, |k, n| v.push((k, n)));
            v
        };
        // WHEN a point sits in the notch, 0.6 m from both faces of the reflex corner (1, 1)
        let notch = parts(&l, 1.6, 1.6, 2.0);
        // THEN both faces are local minima, flat, at their feet
        assert_eq!(notch.len(), 2, "{notch:?}");
        let mut feet: Vec<P2> = notch.iter().map(|(_, n)| n.point).collect();
        feet.sort_by(|a, b| a[0].total_cmp(&b[0]));
        assert_eq!(feet, [[1.0, 1.6], [1.6, 1.0]]);
        assert!(notch.iter().all(|(_, n)| close(n.signed_m, 0.6) && n.surface_radius_m.is_infinite()));
        // AND beyond the range, none; in front of one face only that face; past an outer corner
        // that corner alone, a point surface
        assert!(parts(&l, 1.6, 1.6, 0.5).is_empty());
        let face = parts(&l, -0.5, 1.5, 2.0);
        assert_eq!(face.len(), 1);
        assert!(close(face[0].1.signed_m, 0.5) && face[0].1.point == [0.0, 1.5]);
        let corner = parts(&l, 3.3, 1.4, 2.0);
        assert_eq!(corner.len(), 1);
        assert!(corner[0].1.point == [3.0, 1.0] && corner[0].1.surface_radius_m == 0.0 && corner[0].0 >= 6);
        // AND around a convex hexagon, from every outside point of a grid, exactly one local
        // nearest, the nearest itself
        let hex: Vec<P2> = (0..6)
            .map(|k| {
                let a = f64::from(k) * std::f64::consts::FRAC_PI_3 + 0.2;
                [1.5 * a.cos(), 1.5 * a.sin()]
            })
            .collect();
        let h = Prism::new(hex, 3.0);
        assert!(h.is_convex());
        for i in -30..=30 {
            for j in -30..=30 {
                let (x, y) = (f64::from(i) * 0.1, f64::from(j) * 0.1);
                let n = h.nearest(x, y);
                if n.signed_m <= 1e-9 {
                    continue;
                }
                let all = parts(&h, x, y, 10.0);
                assert_eq!(all.len(), 1, "at ({x}, {y}): {all:?}");
                assert!((all[0].1.point[0] - n.point[0]).abs() < 1e-9 && (all[0].1.point[1] - n.point[1]).abs() < 1e-9);
                assert!((all[0].1.signed_m - n.signed_m).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn invalid_shapes_are_named() {
        assert!(ObstacleBox::new([0.0; 3], [1.0, 0.0, 1.0], 0.0).check().unwrap_err().contains("size_m"));
        assert!(ObstacleBox::new([0.0, f64::NAN, 0.0], [1.0; 3], 0.0).check().unwrap_err().contains("centre_m"));
        assert!(Prism::new(vec![[0.0, 0.0], [1.0, 0.0]], 1.0).check().unwrap_err().contains("at least 3"));
        let bow = Prism::new(vec![[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]], 1.0);
        assert!(bow.check().unwrap_err().contains("cross"), "a bow tie");
        let flat = Prism::new(vec![[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]], 1.0);
        assert!(flat.check().is_err());
        assert!(Prism::new(vec![[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], -1.0).check().unwrap_err().contains("height_m"));
    }

    /// The sector minimum by brute force: the first hits of `rays` + 1 rays spread across the
    /// sector (its two edges included) and of the rays through the polygon's corners inside it.
    /// Its error is provably small: the exact nearest point is a corner (its ray is cast), on a
    /// sector edge (cast), or the foot of the perpendicular from `o` on an edge, which a ray
    /// within half a spacing δ of it meets at ≤ e / cos(δ/2) — or passes a corner within that.
    fn brute(poly: &[P2], o: P2, a0: f64, a1: f64, rays: usize) -> Option<f64> {
        let spread = (0..=rays).map(|k| a0 + (a1 - a0) * k as f64 / rays as f64);
        let corners = poly
            .iter()
            .map(|v| libm::atan2(v[1] - o[1], v[0] - o[0]))
            .map(|a| a0 + crate::math::wrap_pi(a - a0).rem_euclid(std::f64::consts::TAU))
            .filter(|a| *a <= a1);
        spread
            .chain(corners)
            .filter_map(|a| ray_hit(poly, o, [a.cos(), a.sin()]))
            .fold(None, |m: Option<f64>, d| Some(m.map_or(d, |m| m.min(d))))
    }

    proptest::proptest! {
        #[test]
        fn box_distance_is_the_distance_to_its_boundary(
            c in (-3.0..3.0f64, -3.0..3.0f64), size in (0.05..4.0f64, 0.05..4.0f64), yaw in -400.0..400.0f64,
            p in (-6.0..6.0f64, -6.0..6.0f64),
        ) {
            let b = ObstacleBox::new([c.0, c.1, 1.0], [size.0, size.1, 2.0], yaw);
            let n = b.nearest(p.0, p.1);
            // |p - nearest| = |signed|, and the nearest point is on an edge of the footprint.
            let e = libm::hypot(p.0 - n.point[0], p.1 - n.point[1]);
            proptest::prop_assert!((e - n.signed_m.abs()).abs() < 1e-9);
            let as_prism = Prism::new(b.corners().to_vec(), 2.0);
            let m = as_prism.nearest(p.0, p.1);
            proptest::prop_assert!((m.signed_m - n.signed_m).abs() < 1e-9, "box {} vs polygon {}", n.signed_m, m.signed_m);
            proptest::prop_assert_eq!(n.signed_m < 0.0, point_in_polygon(b.corners(), [p.0, p.1]) || n.signed_m == 0.0);
        }

        #[test]
        fn the_sector_minimum_is_the_brute_force_ray_cast(
            c in (-2.0..2.0f64, -2.0..2.0f64), size in (0.1..3.0f64, 0.05..1.0f64), yaw in 0.0..360.0f64,
            o in (-4.0..4.0f64, -4.0..4.0f64), centre in -4.0..4.0f64,
        ) {
            let b = ObstacleBox::new([c.0, c.1, 1.0], [size.0, size.1, 2.0], yaw);
            let poly = b.corners();
            let half = 2.5f64.to_radians();
            let (a0, a1) = (centre - half, centre + half);
            let exact = sector_min(poly, [o.0, o.1], [a0.cos(), a0.sin()], [a1.cos(), a1.sin()]);
            let rays = brute(poly, [o.0, o.1], a0, a1, 200);
            let delta = (a1 - a0) / 200.0;
            match (exact, rays) {
                (Some(e), Some(r)) => {
                    // Never farther than any ray's hit, and within the brute force's own error.
                    proptest::prop_assert!(e <= r + 1e-9, "exact {e} > rays {r}");
                    proptest::prop_assert!(r <= e / (0.5 * delta).cos() + 1e-9, "exact {e}, rays {r}");
                }
                (None, None) => {}
                (e, r) => proptest::prop_assert!(false, "exact {e:?}, rays {r:?}"),
            }
        }
    }
}
