//! A local map of what proximity has shown (issue #29, item 1): occupied cells of a 2-D grid
//! in the world frame, each with the time it was last seen and the estimate's position σ at
//! that time. Pure: it is fed readings and the estimate's position, never a world.
//!
//! What a reading adds: a reading of a curved surface (a cylinder: finite `surface_radius_m`)
//! is the whole circle it lies on — its centre is `surface_radius_m` past the closest point,
//! away from the vehicle — rasterised along its boundary; a reading of a flat or unknown
//! surface (a box, a prism, a scan's cluster) is a segment of the plane through its closest
//! point facing the vehicle, `flat_half_m` either side (a convex obstacle lies wholly behind
//! that plane; how far it goes along it is a guess, which the free disk corrects). Other
//! vehicles move and are left to the field.
//!
//! What the readings clear: proximity reports every obstacle within its range, each at its
//! closest point, so nothing lies nearer the vehicle than the nearest reading (or the range,
//! with none): the cells within that disk are freed ([`LocalMap::clear_disk`]) — a guessed
//! segment that ran into a door is erased when the vehicle stands in the door.
//!
//! Memory and forgetting: the cells live in a dense window of `window` × `window` cells
//! (25.6 m square at the defaults, 0.5 MB) that moves with the vehicle — what falls out of it
//! is forgotten — and a cell not seen again for `forget_s` no longer counts (a moved obstacle
//! leaves the map). Lookups are array indexing: a control step's map update costs a few
//! microseconds.

use crate::math::Vec3;
use crate::sensors::{ObstacleId, ProximityReading};

/// The map's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapParams {
    /// Cell edge (m).
    pub cell_m: f64,
    /// A cell not seen again for this long is forgotten (s).
    pub forget_s: f64,
    /// The window's side in cells (it re-centres on the vehicle when the vehicle nears its
    /// edge; what falls out is forgotten).
    pub window: usize,
    /// Circles larger than this are taken as flat (m): a reading's radius of curvature says
    /// a circle only for cylinders of sane size.
    pub max_circle_m: f64,
    /// How far a flat reading's segment runs either side of its closest point (m).
    pub flat_half_m: f64,
}

impl Default for MapParams {
    fn default() -> Self {
        Self { cell_m: 0.1, forget_s: 60.0, window: 256, max_circle_m: 5.0, flat_half_m: 0.5 }
    }
}

/// One occupied cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cell {
    /// When it was last seen (s, the map's clock).
    pub seen_s: f64,
    /// The estimate's horizontal position σ when it was seen (m).
    pub std_m: f64,
}

type Key = (i32, i32);

/// A cell of the window: `seen_s` NaN when free.
#[derive(Debug, Clone, Copy)]
struct Slot {
    seen_s: f32,
    std_m: f32,
}

const FREE: Slot = Slot { seen_s: f32::NAN, std_m: 0.0 };

/// How long a circle drawn into the map is not drawn again while its obstacle is seen where it
/// was (s): its cells' "seen" times are that much older than they could be, nothing against
/// `forget_s`, and a forest's control step no longer redraws every cylinder in range.
const REDRAW_S: f64 = 0.5;

/// A circle drawn recently: obstacle, centre, radius and σ, and when.
#[derive(Debug, Clone, Copy)]
struct Drawn {
    id: ObstacleId,
    cx: f64,
    cy: f64,
    rad: f64,
    std_m: f64,
    at_s: f64,
}

/// The local map.
#[derive(Debug, Clone)]
pub struct LocalMap {
    params: MapParams,
    /// The key of the window's cell [0, 0].
    origin: Key,
    slots: Vec<Slot>,
    /// Cells set (some may have aged past `forget_s`: [`LocalMap::len`] counts only the live).
    set: usize,
    /// Bumped whenever a cell is added or dropped (a planner replans on a change).
    revision: u64,
    /// The largest σ of any cell ever set since the last clear (m): bounds a query's reach.
    max_std_m: f64,
    now_s: f64,
    /// When expired cells were last swept out.
    swept_s: f64,
    /// The circles drawn within the last [`REDRAW_S`] (emptied whenever cells are dropped, so
    /// a circle whose cells went is drawn again at once).
    drawn: Vec<Drawn>,
}

impl LocalMap {
    /// An empty map.
    pub fn new(params: MapParams) -> Self {
        let n = params.window.max(8);
        let params = MapParams { window: n, ..params };
        let half = (n / 2) as i32;
        Self {
            params,
            origin: (-half, -half),
            slots: vec![FREE; n * n],
            set: 0,
            revision: 0,
            max_std_m: 0.0,
            now_s: 0.0,
            swept_s: 0.0,
            drawn: Vec::new(),
        }
    }

    /// Forgets everything (start of a flight).
    pub fn clear(&mut self) {
        self.slots.fill(FREE);
        self.set = 0;
        self.revision += 1;
        self.max_std_m = 0.0;
        self.drawn.clear();
    }

    /// The settings.
    pub fn params(&self) -> &MapParams {
        &self.params
    }

    /// Number of cells set (those aged past `forget_s` count until the next sweep, at most
    /// `forget_s` later; queries never see them).
    pub fn len(&self) -> usize {
        self.set
    }

    /// Whether no cell is set.
    pub fn is_empty(&self) -> bool {
        self.set == 0
    }

    /// A counter that changes whenever a cell is added or dropped.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    fn live(&self, s: &Slot) -> bool {
        // (NaN compares false: a free slot is never live.)
        f64::from(s.seen_s) >= self.now_s - self.params.forget_s
    }

    fn key(&self, x: f64, y: f64) -> Key {
        ((x / self.params.cell_m).floor() as i32, (y / self.params.cell_m).floor() as i32)
    }

    /// The centre of a cell.
    fn centre(&self, k: Key) -> (f64, f64) {
        ((f64::from(k.0) + 0.5) * self.params.cell_m, (f64::from(k.1) + 0.5) * self.params.cell_m)
    }

    fn index(&self, k: Key) -> Option<usize> {
        let n = self.params.window as i64;
        let (i, j) = (i64::from(k.0) - i64::from(self.origin.0), i64::from(k.1) - i64::from(self.origin.1));
        (0..n).contains(&i).then_some(())?;
        (0..n).contains(&j).then_some(())?;
        Some((i * n + j) as usize)
    }

    fn slot(&self, k: Key) -> Option<&Slot> {
        self.index(k).map(|i| &self.slots[i]).filter(|s| self.live(s))
    }

    /// Moves the window so that (x, y) is in its middle half; what falls out is forgotten.
    fn follow(&mut self, x: f64, y: f64) {
        let n = self.params.window as i32;
        let k = self.key(x, y);
        let (i, j) = (k.0 - self.origin.0, k.1 - self.origin.1);
        if (n / 4..3 * n / 4).contains(&i) && (n / 4..3 * n / 4).contains(&j) {
            return;
        }
        let origin = (k.0 - n / 2, k.1 - n / 2);
        let mut slots = vec![FREE; self.slots.len()];
        for (idx, s) in self.slots.iter().enumerate() {
            if s.seen_s.is_nan() {
                continue;
            }
            let (a, b) = ((idx / n as usize) as i32 + self.origin.0, (idx % n as usize) as i32 + self.origin.1);
            let (ni, nj) = (a - origin.0, b - origin.1);
            if (0..n).contains(&ni) && (0..n).contains(&nj) {
                slots[(ni * n + nj) as usize] = *s;
            }
        }
        self.slots = slots;
        self.origin = origin;
        self.drawn.clear();
        self.set = self.slots.iter().filter(|s| !s.seen_s.is_nan()).count();
        self.revision += 1;
    }

    fn mark(&mut self, x: f64, y: f64, now_s: f64, std_m: f64) {
        if !(x.is_finite() && y.is_finite()) {
            return;
        }
        let Some(i) = self.index(self.key(x, y)) else { return };
        let was_live = self.live(&self.slots[i]);
        if self.slots[i].seen_s.is_nan() {
            self.set += 1;
        }
        self.slots[i] = Slot { seen_s: now_s as f32, std_m: std_m as f32 };
        self.max_std_m = self.max_std_m.max(std_m);
        if !was_live {
            self.revision += 1;
        }
    }

    /// Adds what `readings`, taken at estimated position `p` with horizontal position σ
    /// `std_m`, show at time `now_s`; then forgets what is too old.
    pub fn insert(&mut self, p: &Vec3, readings: &[ProximityReading], std_m: f64, now_s: f64) {
        let std_m = if std_m.is_finite() { std_m.max(0.0) } else { 0.0 };
        self.now_s = now_s;
        self.follow(p.x, p.y);
        for r in readings {
            if matches!(r.id, ObstacleId::Vehicle(_)) {
                continue;
            }
            let o = r.closest_point_m;
            let rad = r.surface_radius_m;
            let (dx, dy) = (o.x - p.x, o.y - p.y);
            let d = dx.hypot(dy);
            if rad.is_finite() && rad > 0.0 && rad <= self.params.max_circle_m && r.horizontal_distance_m > 0.0 {
                if d <= 0.0 {
                    continue;
                }
                let (cx, cy) = (o.x + rad * dx / d, o.y + rad * dy / d);
                if self.drawn_recently(r.id, cx, cy, rad, std_m, now_s) {
                    continue;
                }
                let n = ((std::f64::consts::TAU * rad / (0.5 * self.params.cell_m)).ceil() as usize).clamp(8, 4096);
                // The points by rotation: one sin_cos per circle, not per point.
                let (s, c) = (std::f64::consts::TAU / n as f64).sin_cos();
                let (mut ux, mut uy) = (rad, 0.0);
                for _ in 0..n {
                    self.mark(cx + ux, cy + uy, now_s, std_m);
                    (ux, uy) = (ux * c - uy * s, ux * s + uy * c);
                }
            } else {
                let h = self.params.flat_half_m;
                if d <= 0.0 || h <= 0.0 {
                    self.mark(o.x, o.y, now_s, std_m);
                    continue;
                }
                let (tx, ty) = (-dy / d, dx / d);
                let n = (2.0 * h / (0.5 * self.params.cell_m)).ceil() as usize;
                for k in 0..=n {
                    let s = -h + 2.0 * h * k as f64 / n as f64;
                    self.mark(o.x + s * tx, o.y + s * ty, now_s, std_m);
                }
            }
        }
        self.forget(now_s);
    }

    /// Whether obstacle `id`'s circle (centre, radius, σ) was drawn within [`REDRAW_S`] of
    /// `now_s` where it is now; if not, it is recorded as drawn now (the caller draws it).
    fn drawn_recently(&mut self, id: ObstacleId, cx: f64, cy: f64, rad: f64, std_m: f64, now_s: f64) -> bool {
        let tol = 0.25 * self.params.cell_m;
        self.drawn.retain(|d| (0.0..REDRAW_S).contains(&(now_s - d.at_s)));
        let same = |d: &Drawn| {
            d.id == id
                && (d.cx - cx).hypot(d.cy - cy) < tol
                && (d.rad - rad).abs() < tol
                && (d.std_m - std_m).abs() < tol
        };
        if self.drawn.iter().any(same) {
            return true;
        }
        self.drawn.retain(|d| d.id != id);
        self.drawn.push(Drawn { id, cx, cy, rad, std_m, at_s: now_s });
        false
    }

    /// Frees the cells whose centres are within `r_m` of (x, y): what the sensor shows empty.
    /// Row by row over the disk's chords, so the cost is a pass over contiguous memory.
    pub fn clear_disk(&mut self, x: f64, y: f64, r_m: f64) {
        if !(r_m > 0.0 && x.is_finite() && y.is_finite()) || self.set == 0 {
            return;
        }
        let (c, n) = (self.params.cell_m, self.params.window as i64);
        let (k0, k1) = (self.key(x - r_m, y - r_m), self.key(x + r_m, y + r_m));
        let mut dropped = false;
        for a in k0.0..=k1.0 {
            let i = i64::from(a) - i64::from(self.origin.0);
            if !(0..n).contains(&i) {
                continue;
            }
            // Cell centres (a + 0.5) c, (b + 0.5) c within r of (x, y): b in a chord.
            let dx = (f64::from(a) + 0.5) * c - x;
            let half = r_m * r_m - dx * dx;
            if half <= 0.0 {
                continue;
            }
            let half = half.sqrt();
            // Strictly inside: centres at exactly r stay (as `< r_m` kept them before).
            let b0 = ((y - half) / c - 0.5).floor() as i64 + 1;
            let b1 = ((y + half) / c - 0.5).ceil() as i64 - 1;
            let j0 = (b0 - i64::from(self.origin.1)).max(0);
            let j1 = (b1 - i64::from(self.origin.1)).min(n - 1);
            if j0 > j1 {
                continue;
            }
            let row = (i * n) as usize;
            let horizon = (self.now_s - self.params.forget_s) as f32;
            for slot in &mut self.slots[row + j0 as usize..=row + j1 as usize] {
                if !slot.seen_s.is_nan() {
                    dropped |= slot.seen_s >= horizon;
                    *slot = FREE;
                    self.set -= 1;
                }
            }
        }
        if dropped {
            self.drawn.clear();
            self.revision += 1;
        }
    }

    /// The clock moves to `now_s`: cells older than `forget_s` stop counting at once, and are
    /// swept out every `forget_s`.
    pub fn forget(&mut self, now_s: f64) {
        self.now_s = now_s;
        let horizon = now_s - self.params.forget_s;
        if self.set > 0 && now_s - self.swept_s >= self.params.forget_s {
            self.swept_s = now_s;
            let mut gone = 0;
            for s in &mut self.slots {
                if !s.seen_s.is_nan() && f64::from(s.seen_s) < horizon {
                    *s = FREE;
                    gone += 1;
                }
            }
            self.set -= gone;
            if gone > 0 {
                self.revision += 1;
            }
        }
    }

    /// Whether an occupied cell's centre lies within `r_m` of (x, y), horizontally; each
    /// cell's own σ (times `k_std`) is added to `r_m`.
    pub fn occupied_within(&self, x: f64, y: f64, r_m: f64, k_std: f64) -> bool {
        if self.set == 0 {
            return false;
        }
        let c = self.params.cell_m;
        // Bounded so that a query never scans more than a few metres.
        let reach = r_m + k_std * self.max_std_m.min(1.0) + c;
        let (k0, k1) = (self.key(x - reach, y - reach), self.key(x + reach, y + reach));
        for i in k0.0..=k1.0 {
            for j in k0.1..=k1.1 {
                if let Some(cell) = self.slot((i, j)) {
                    let (cx, cy) = self.centre((i, j));
                    let r = r_m + k_std * f64::from(cell.std_m);
                    if within(cx - x, cy - y, r) {
                        return true;
                    }
                }
            }
        }
        false
    }

    /// Every occupied cell whose key lies in the rectangle of `(x0, y0)` and `(x1, y1)` (m):
    /// its centre and σ, for what asks [`Self::occupied_within`] of a whole area at once.
    pub fn occupied_in(&self, (x0, y0): (f64, f64), (x1, y1): (f64, f64), mut f: impl FnMut(f64, f64, f64)) {
        if self.set == 0 {
            return;
        }
        let (k0, k1) = (self.key(x0, y0), self.key(x1, y1));
        for i in k0.0..=k1.0 {
            for j in k0.1..=k1.1 {
                if let Some(cell) = self.slot((i, j)) {
                    let (cx, cy) = self.centre((i, j));
                    f(cx, cy, f64::from(cell.std_m));
                }
            }
        }
    }

    /// The largest σ of the cells since the map was last emptied (m).
    pub fn max_std_m(&self) -> f64 {
        self.max_std_m
    }

    /// Every occupied cell's centre, in no particular order.
    pub fn occupied(&self) -> impl Iterator<Item = (f64, f64, Cell)> + '_ {
        let n = self.params.window;
        self.slots.iter().enumerate().filter(|(_, s)| self.live(s)).map(move |(idx, s)| {
            let k = ((idx / n) as i32 + self.origin.0, (idx % n) as i32 + self.origin.1);
            let (x, y) = self.centre(k);
            (x, y, Cell { seen_s: f64::from(s.seen_s), std_m: f64::from(s.std_m) })
        })
    }
}

/// `dx.hypot(dy) <= r`, exactly, without libm's `hypot` (a fifth of a walled-in search's
/// time) but where the squares cannot tell.
#[inline]
pub(crate) fn within(dx: f64, dy: f64, r: f64) -> bool {
    let d2 = dx * dx + dy * dy;
    // The squares' rounding is far inside 1e-9 m² at these scales (metres, cells of 0.1 m).
    if d2 > r * r + 1e-9 {
        false
    } else if d2 < r * r - 1e-9 {
        true
    } else {
        dx.hypot(dy) <= r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat(x: f64, y: f64, d: f64) -> ProximityReading {
        ProximityReading {
            id: ObstacleId::Box(0),
            closest_point_m: Vec3::new(x, y, 1.0),
            horizontal_distance_m: d,
            surface_radius_m: f64::INFINITY,
        }
    }

    #[test]
    fn a_flat_reading_is_a_segment_facing_the_vehicle_and_a_curved_one_its_whole_circle() {
        let mut m = LocalMap::new(MapParams::default());
        m.insert(&Vec3::new(0.0, 0.0, 1.0), &[flat(1.0, 0.0, 1.0)], 0.0, 0.0);
        assert!(m.occupied_within(1.0, 0.0, 0.1, 0.0));
        assert!(m.occupied_within(1.0, 0.45, 0.06, 0.0) && m.occupied_within(1.0, -0.45, 0.06, 0.0));
        assert!(!m.occupied_within(1.0, 0.7, 0.1, 0.0), "0.5 m either side");
        assert!(!m.occupied_within(0.0, 0.0, 0.5, 0.0));
        // A cylinder of radius 0.5 at (3, 0), seen from the origin at 2.5 m: its far side
        // (3.5, 0) is mapped too.
        let c = ProximityReading {
            id: ObstacleId::Cylinder(0),
            closest_point_m: Vec3::new(2.5, 0.0, 1.0),
            horizontal_distance_m: 2.5,
            surface_radius_m: 0.5,
        };
        m.insert(&Vec3::new(0.0, 0.0, 1.0), &[c], 0.0, 0.0);
        assert!(m.occupied_within(3.5, 0.0, 0.1, 0.0));
        assert!(m.occupied_within(3.0, 0.5, 0.1, 0.0));
        assert!(!m.occupied_within(3.0, 0.0, 0.3, 0.0), "the boundary, not the inside");
    }

    #[test]
    fn a_circle_seen_where_it_was_is_not_drawn_again_until_its_cells_go_or_it_moves() {
        let mut m = LocalMap::new(MapParams::default());
        let c = |x: f64| ProximityReading {
            id: ObstacleId::Cylinder(3),
            closest_point_m: Vec3::new(x, 0.0, 1.0),
            horizontal_distance_m: x,
            surface_radius_m: 0.5,
        };
        let p = Vec3::new(0.0, 0.0, 1.0);
        m.insert(&p, &[c(2.5)], 0.0, 0.0);
        let (n, r) = (m.len(), m.revision());
        assert!(n > 20);
        // Seen again where it was: nothing changes (the cells keep their time).
        m.insert(&p, &[c(2.5)], 0.0, 0.2);
        assert_eq!((m.len(), m.revision()), (n, r));
        // The free disk takes a cell of it: it is drawn again at once, whole.
        m.clear_disk(2.5, 0.0, 0.12);
        assert!(m.len() < n);
        m.insert(&p, &[c(2.5)], 0.0, 0.3);
        assert_eq!(m.len(), n);
        assert!(m.occupied_within(2.5, 0.0, 0.1, 0.0));
        // Seen 1 m farther (the estimate jumped): the new circle is drawn.
        m.insert(&p, &[c(3.5)], 0.0, 0.35);
        assert!(m.occupied_within(4.5, 0.0, 0.1, 0.0));
        // After REDRAW_S the cells' time is refreshed: at forget_s after the first sighting the
        // circle seen all along is still there.
        let f = m.params().forget_s;
        let mut t = 0.4;
        while t < f + 1.0 {
            m.insert(&p, &[c(3.5)], 0.0, t);
            t += 0.1;
        }
        assert!(m.occupied_within(4.5, 0.0, 0.1, 0.0));
    }

    #[test]
    fn other_vehicles_and_non_finite_readings_leave_no_trace() {
        let mut m = LocalMap::new(MapParams::default());
        let v = ProximityReading { id: ObstacleId::Vehicle(1), ..flat(1.0, 0.0, 1.0) };
        m.insert(&Vec3::zeros(), &[v, flat(f64::NAN, 0.0, 1.0)], 0.0, 0.0);
        assert!(m.is_empty());
    }

    #[test]
    fn cells_not_seen_again_are_forgotten() {
        let p = MapParams { forget_s: 10.0, flat_half_m: 0.0, ..MapParams::default() };
        let mut m = LocalMap::new(p);
        for k in 0..4 {
            m.insert(&Vec3::zeros(), &[flat(f64::from(k), 1.0, 1.0)], 0.0, f64::from(k));
        }
        assert_eq!(m.len(), 4);
        let r = m.revision();
        m.forget(12.5);
        assert_eq!(m.len(), 1, "seen at 0-3 s; only 3 s is within 10 s of 12.5 s");
        assert!(!m.occupied_within(0.0, 1.0, 0.1, 0.0) && m.occupied_within(3.0, 1.0, 0.1, 0.0));
        assert!(m.revision() > r);
        m.forget(13.1);
        assert!(!m.occupied_within(3.0, 1.0, 0.1, 0.0), "aged out between two sweeps: not seen");
    }

    #[test]
    fn the_window_follows_the_vehicle_and_keeps_what_stays_in_it() {
        let p = MapParams { window: 64, flat_half_m: 0.0, ..MapParams::default() };
        let mut m = LocalMap::new(p);
        m.insert(&Vec3::zeros(), &[flat(1.0, 0.0, 1.0)], 0.0, 0.0);
        // 2 m on: still in the 6.4 m window.
        m.insert(&Vec3::new(2.0, 0.0, 0.0), &[], 0.0, 0.1);
        assert!(m.occupied_within(1.0, 0.0, 0.1, 0.0));
        // 20 m on: re-centred, the old cell fell out.
        m.insert(&Vec3::new(20.0, 0.0, 0.0), &[flat(21.0, 0.0, 1.0)], 0.0, 0.2);
        assert!(!m.occupied_within(1.0, 0.0, 0.1, 0.0));
        assert!(m.occupied_within(21.0, 0.0, 0.1, 0.0));
        assert_eq!(m.len(), 1);
    }

    #[test]
    fn what_the_sensor_shows_empty_is_freed() {
        let mut m = LocalMap::new(MapParams::default());
        m.insert(&Vec3::zeros(), &[flat(1.0, 0.0, 1.0)], 0.0, 0.0);
        let r = m.revision();
        // Standing at (1.5, 0.4) with nothing nearer than 0.3 m: the segment's end near it goes.
        m.clear_disk(1.5, 0.4, 0.6);
        assert!(!m.occupied_within(1.0, 0.45, 0.06, 0.0));
        assert!(m.occupied_within(1.0, -0.45, 0.06, 0.0));
        assert!(m.revision() > r);
    }

    #[test]
    fn a_cells_sigma_widens_its_reach() {
        let mut m = LocalMap::new(MapParams { flat_half_m: 0.0, ..MapParams::default() });
        m.insert(&Vec3::zeros(), &[flat(1.05, 0.05, 1.0)], 0.3, 0.0);
        assert!(!m.occupied_within(1.55, 0.05, 0.3, 0.0));
        assert!(m.occupied_within(1.55, 0.05, 0.3, 1.0));
    }
}
