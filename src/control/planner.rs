//! A planning layer above the paper's hierarchy (issue #29, item 2): it picks the subgoal the
//! APF + DRL layer flies to, from the [`LocalMap`] and the goal.
//!
//! The design is the free-space assumption of D* / TangentBug-style planners: what has not
//! been sensed is free, so the shortest path over the map goes around what is known, and the
//! vehicle learns the rest on the way; in a finite world with a way through, it is never
//! trapped (each replan removes a way that was not there). Concretely, every `replan_s` (and
//! whenever the map changed under the path):
//!
//! 1. **Direct** while the field makes progress (the distance to the goal shrank by
//!    `progress_m`, or `k_std` σ of the estimate if more, within the last `stall_s`) or the
//!    goal is within `near_goal_m`: the subgoal
//!    is the goal itself — the method as it was, to the bit, wherever it does not stall (the
//!    paper's forests).
//! 2. **Detour** once it stalls: an 8-connected A* over `cell_m` cells, keeping `inflate_m`
//!    (plus the cells' σ) from the map, and the subgoal is the farthest point of the path
//!    within `lookahead_m` that the vehicle sees in a straight line. A wall's door, the way
//!    out of a pocket, the way around a building.
//! 3. **Commitment**: a detour is kept while it stays free, unless a new one is shorter by
//!    `switch_gain_m`; so the vehicle does not dither between two ways round of about the same
//!    length. A detour ends, as a Bug algorithm leaves a boundary, once the vehicle is nearer
//!    the goal than it ever was before the detour and the straight way is free.
//!
//! With no path within `max_nodes` (the goal enclosed in what is known, or too far), the
//! layer goes Direct: the field alone is what it was before. A search expands at most
//! `nodes_per_step` cells per control step and goes on at the next ones (the vehicle keeps
//! flying what it flew meanwhile); the step that starts it checks the straight way, the next
//! marks the search box's blocked cells, the cells begin at the one after: no step waits for
//! a whole search, nor for two of its parts.

use super::local_map::{LocalMap, MapParams};
use crate::error::ConfigError;
use crate::math::Vec3;
use crate::sensors::ProximityReading;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// The planner's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanParams {
    /// The local map's.
    pub map: MapParams,
    /// Search cell edge (m).
    pub cell_m: f64,
    /// Clearance a path keeps from mapped cells (m), beyond the cells' σ × `k_std`.
    pub inflate_m: f64,
    /// Multiple of a cell's σ added to its clearance.
    pub k_std: f64,
    /// How far along the path the subgoal may be (m).
    pub lookahead_m: f64,
    /// Replan period (s).
    pub replan_s: f64,
    /// The field stalls when the distance to the goal has not shrunk by `progress_m` for this
    /// long (s).
    pub stall_s: f64,
    /// Progress that counts (m); at least `k_std` σ of the estimate.
    pub progress_m: f64,
    /// Within this of the goal, the field alone (m).
    pub near_goal_m: f64,
    /// A new detour replaces a free one only when shorter by this much (m).
    pub switch_gain_m: f64,
    /// Free space searched beyond the vehicle and the goal (m).
    pub margin_m: f64,
    /// At most this many cells expanded per search.
    pub max_nodes: usize,
    /// At most this many cells expanded per control step: a longer search goes on at the
    /// next steps (the vehicle keeps what it was doing meanwhile), so no step waits for a
    /// whole search; the step that starts a search (the straight-way check) and the next
    /// (the box's marking) expand none. 0 = a search runs to its end in the step it starts.
    pub nodes_per_step: usize,
}

impl Default for PlanParams {
    fn default() -> Self {
        Self {
            map: MapParams::default(),
            cell_m: 0.2,
            inflate_m: 0.3,
            k_std: 2.0,
            lookahead_m: 1.5,
            replan_s: 0.5,
            stall_s: 4.0,
            progress_m: 0.25,
            near_goal_m: 1.0,
            switch_gain_m: 1.0,
            margin_m: 4.0,
            max_nodes: 60_000,
            nodes_per_step: 500,
        }
    }
}

impl PlanParams {
    /// Checks every value.
    ///
    /// # Errors
    /// [`ConfigError`] naming the bad parameter.
    pub fn validate(&self) -> Result<(), ConfigError> {
        use crate::error::{check_non_negative, check_positive};
        let pos = |name: &str, v: f64| check_positive(name, v).map_err(ConfigError);
        let non_neg = |name: &str, v: f64| check_non_negative(name, v).map_err(ConfigError);
        pos("plan cell_m", self.cell_m)?;
        pos("plan map cell_m", self.map.cell_m)?;
        pos("plan forget_s", self.map.forget_s)?;
        pos("plan lookahead_m", self.lookahead_m)?;
        pos("plan replan_s", self.replan_s)?;
        non_neg("plan inflate_m", self.inflate_m)?;
        non_neg("plan k_std", self.k_std)?;
        pos("plan stall_s", self.stall_s)?;
        non_neg("plan progress_m", self.progress_m)?;
        non_neg("plan near_goal_m", self.near_goal_m)?;
        non_neg("plan switch_gain_m", self.switch_gain_m)?;
        non_neg("plan margin_m", self.margin_m)?;
        if self.max_nodes == 0 || self.map.window < 8 {
            return Err(ConfigError("plan max_nodes must be > 0 and the map's window ≥ 8 cells".into()));
        }
        Ok(())
    }
}

/// What the planner is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanMode {
    /// Flying at the goal itself (the field alone).
    Direct,
    /// Following a detour over the map.
    Detour,
}

/// The planner's state for status messages and plots.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanInfo {
    /// Direct or detour.
    pub mode: PlanMode,
    /// The subgoal flown to (world frame).
    pub subgoal_m: Vec3,
    /// Occupied map cells.
    pub map_cells: usize,
    /// Searches run since the start.
    pub replans: u32,
    /// Detours adopted since the start (a first one or a switch).
    pub detours: u32,
}

/// The planner of one vehicle.
#[derive(Debug, Clone)]
pub struct Planner {
    params: PlanParams,
    map: LocalMap,
    path: Vec<(f64, f64)>,
    along: usize,
    mode: PlanMode,
    time_s: f64,
    next_plan_s: f64,
    planned_revision: u64,
    replans: u32,
    detours: u32,
    /// The nearest the vehicle has been to the goal since the field last flew alone (m), and when.
    best_m: f64,
    best_s: f64,
    /// A detour ends nearer the goal than this (m).
    leave_m: f64,
    /// When the sensed-free disk was last cleared (s).
    cleared_s: f64,
    /// The goal planned for (x, y): a new one (a mission's next item) restarts the progress
    /// watch and drops the detour, and keeps the map.
    goal_xy: Option<(f64, f64)>,
    last: Option<PlanInfo>,
    scratch: Scratch,
    /// A search not finished yet, and the mode it was started in.
    pending: Option<PlanMode>,
}

/// How often what the sensor shows empty is freed in the map (s): 10 Hz, a range sensor's
/// rate; every 50 Hz step it was a fifth of the cost of a forest trial with the planner
/// (`perf`, Table 2), for cells that live at most this long more.
const CLEAR_PERIOD_S: f64 = 0.1;

impl Planner {
    /// A planner with validated settings.
    ///
    /// # Errors
    /// [`ConfigError`] for invalid settings.
    pub fn try_new(params: PlanParams) -> Result<Self, ConfigError> {
        params.validate()?;
        Ok(Self {
            params,
            map: LocalMap::new(params.map),
            path: Vec::new(),
            along: 0,
            mode: PlanMode::Direct,
            time_s: 0.0,
            next_plan_s: 0.0,
            planned_revision: u64::MAX,
            replans: 0,
            detours: 0,
            best_m: f64::INFINITY,
            best_s: 0.0,
            leave_m: 0.0,
            cleared_s: f64::NEG_INFINITY,
            goal_xy: None,
            last: None,
            scratch: Scratch::default(),
            pending: None,
        })
    }

    /// Forgets the map and the path (start of a flight).
    pub fn reset(&mut self) {
        *self = Self::try_new(self.params).expect("validated at construction");
    }

    /// [`Self::reset`] but for the map and its clock: what proximity showed is still where it
    /// was, in the world frame, for a mission's next goal or a take-over anew after a hold
    /// (the bridge had forgotten a mission's walls at each item).
    pub fn restart_keeping_map(&mut self) {
        let map = std::mem::replace(&mut self.map, LocalMap::new(self.params.map));
        let (time_s, cleared_s) = (self.time_s, self.cleared_s);
        self.reset();
        (self.map, self.time_s, self.cleared_s) = (map, time_s, cleared_s);
    }

    /// The map.
    pub fn map(&self) -> &LocalMap {
        &self.map
    }

    /// The state after the last step.
    pub fn last(&self) -> Option<&PlanInfo> {
        self.last.as_ref()
    }

    /// One control step at estimated position `p` (σ `std_m`) with the readings sensed now
    /// by a sensor of range `range_m` that reports every obstacle within it: the subgoal to
    /// fly to instead of `goal`.
    pub fn step(
        &mut self,
        p: &Vec3,
        readings: &[ProximityReading],
        std_m: f64,
        range_m: f64,
        goal: &Vec3,
        dt: f64,
    ) -> Vec3 {
        self.time_s += dt;
        // Nothing is nearer than the nearest reading: free (less a cell, so the reading's own
        // cell stays).
        let nearest = readings
            .iter()
            .filter(|r| !matches!(r.id, crate::sensors::ObstacleId::Vehicle(_)))
            .map(|r| r.horizontal_distance_m)
            .fold(range_m, f64::min);
        if self.time_s - self.cleared_s >= CLEAR_PERIOD_S - 1e-9 {
            self.map.clear_disk(p.x, p.y, nearest - 1.5 * self.params.map.cell_m);
            self.cleared_s = self.time_s;
        }
        self.map.insert(p, readings, std_m, self.time_s);
        let dist = (goal.x - p.x).hypot(goal.y - p.y);
        let moved = self.goal_xy.is_none_or(|(x, y)| (goal.x - x).hypot(goal.y - y) > 0.25 * self.params.cell_m);
        if moved {
            // Progress towards the old goal says nothing of the new one.
            self.goal_xy = Some((goal.x, goal.y));
            self.go_direct(dist);
            self.next_plan_s = self.time_s;
        }
        // Progress is measured beyond the estimate's own wander: PX4 SIH's 0.21 m σ kept
        // setting new bests 0.25 m nearer while the vehicle stood at a wall, and a stall of
        // 13 s went unplanned (issue #29, the door mission on PX4 SIH).
        let progress = self.params.progress_m.max(self.params.k_std * std_m);
        if dist < self.best_m - progress || !self.best_m.is_finite() {
            self.best_m = dist;
            self.best_s = self.time_s;
        }
        let changed = self.map.revision() != self.planned_revision;
        if self.pending.is_some() {
            self.go_on(p, goal);
        } else if self.time_s >= self.next_plan_s || (changed && self.mode == PlanMode::Detour && !self.path_free(p)) {
            self.plan(p, goal);
        }
        let sub = match self.mode {
            PlanMode::Direct => *goal,
            PlanMode::Detour => self.subgoal(p, goal),
        };
        self.last = Some(PlanInfo {
            mode: self.mode,
            subgoal_m: sub,
            map_cells: self.map.len(),
            replans: self.replans,
            detours: self.detours,
        });
        sub
    }

    fn blocked(&self, x: f64, y: f64) -> bool {
        self.map.occupied_within(x, y, self.params.inflate_m, self.params.k_std)
    }

    /// Whether the straight segment from `a` to `b` keeps `r_m` (plus the cells' σ) from
    /// the map, but for its part within the clearance of `a`, where the field, not the
    /// planner, keeps the vehicle off what it is near.
    fn clear(&self, a: (f64, f64), b: (f64, f64), r_m: f64) -> bool {
        let len = (b.0 - a.0).hypot(b.1 - a.1);
        let skip = self.params.inflate_m;
        let n = (len / (0.5 * self.params.map.cell_m)).ceil().max(1.0) as usize;
        (0..=n).all(|k| {
            let t = k as f64 / n as f64;
            let r = if t * len < skip { HARD_M } else { r_m };
            !self.map.occupied_within(a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1), r, self.params.k_std)
        })
    }

    /// Whether the path ahead still keeps its clearance (but for its points within the
    /// clearance of `p`, which may be near what the vehicle passes).
    fn path_free(&self, p: &Vec3) -> bool {
        let near = self.params.inflate_m + self.params.cell_m;
        self.path[self.along.min(self.path.len())..]
            .iter()
            .all(|&(x, y)| (x - p.x).hypot(y - p.y) <= near || !self.blocked(x, y))
    }

    fn remaining_m(&self, p: &Vec3) -> f64 {
        let Some(&first) = self.path.get(self.along) else { return f64::INFINITY };
        let mut len = (first.0 - p.x).hypot(first.1 - p.y);
        for w in self.path[self.along..].windows(2) {
            len += (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1);
        }
        len
    }

    fn plan(&mut self, p: &Vec3, goal: &Vec3) {
        self.next_plan_s = self.time_s + self.params.replan_s;
        self.planned_revision = self.map.revision();
        let (a, b) = ((p.x, p.y), (goal.x, goal.y));
        let dist = (b.0 - a.0).hypot(b.1 - a.1);
        match self.mode {
            PlanMode::Direct => {
                let stalled = self.time_s - self.best_s >= self.params.stall_s && dist > self.params.near_goal_m;
                // Nothing known on the straight way: nothing to plan around.
                if !stalled || self.clear(a, b, self.params.inflate_m) {
                    return;
                }
            }
            PlanMode::Detour => {
                if (dist < self.leave_m && self.clear(a, b, self.params.inflate_m)) || dist <= self.params.near_goal_m {
                    self.go_direct(dist);
                    return;
                }
            }
        }
        self.replans += 1;
        self.start_search(a, b);
        self.pending = Some(self.mode);
        // The step that starts a search has paid for the straight-way check: with a budget
        // per step, the box is marked at the next step and its cells begin at the one after.
        if self.params.nodes_per_step == 0 {
            self.go_on(p, goal);
        }
    }

    /// The pending search, for at most `nodes_per_step` more cells; once it ends, what it
    /// found decides (with the vehicle where it is now).
    fn go_on(&mut self, p: &Vec3, goal: &Vec3) {
        let Some(started_in) = self.pending else { return };
        if !self.scratch.box_.marked {
            self.mark_blocked();
            self.scratch.box_.marked = true;
            if self.params.nodes_per_step != 0 {
                return;
            }
        }
        let budget = if self.params.nodes_per_step == 0 { usize::MAX } else { self.params.nodes_per_step };
        let Some(found) = self.run_search(budget) else { return };
        self.pending = None;
        let (a, dist) = ((p.x, p.y), (goal.x - p.x).hypot(goal.y - p.y));
        match (started_in, found) {
            (PlanMode::Direct, Some(path)) => {
                self.leave_m = self.best_m - self.params.progress_m;
                self.adopt(path);
            }
            (PlanMode::Direct, None) => {}
            (PlanMode::Detour, None) if self.path_free(p) => {}
            (PlanMode::Detour, None) => self.go_direct(dist),
            (PlanMode::Detour, Some(path)) => {
                let keep = self.path_free(p) && self.remaining_m(p) <= length(a, &path) + self.params.switch_gain_m;
                if !keep {
                    self.adopt(path);
                }
            }
        }
    }

    fn adopt(&mut self, path: Vec<(f64, f64)>) {
        self.mode = PlanMode::Detour;
        self.detours += 1;
        self.path = path;
        self.along = 0;
    }

    /// Back to the field alone, its progress measured afresh from here.
    fn go_direct(&mut self, dist: f64) {
        self.pending = None;
        self.mode = PlanMode::Direct;
        self.path.clear();
        self.along = 0;
        self.best_m = dist;
        self.best_s = self.time_s;
    }

    /// The farthest point of the path within the lookahead that is in sight (at least the
    /// nearest one ahead); the goal itself once that is the path's end.
    fn subgoal(&mut self, p: &Vec3, goal: &Vec3) -> Vec3 {
        let a = (p.x, p.y);
        // Progress along the path: the nearest point from the current one on.
        let mut best = (self.along, f64::INFINITY);
        for (k, q) in self.path.iter().enumerate().skip(self.along) {
            let d = (q.0 - a.0).hypot(q.1 - a.1);
            if d < best.1 {
                best = (k, d);
            }
            if d > best.1 + 2.0 * self.params.lookahead_m {
                break;
            }
        }
        self.along = best.0;
        let Some(&first) = self.path.get((self.along + 1).min(self.path.len().saturating_sub(1))) else {
            return *goal;
        };
        // The farthest in sight, tried from the far end (usually the first tried is in sight).
        let ahead = self.path[self.along..]
            .iter()
            .take_while(|q| (q.0 - a.0).hypot(q.1 - a.1) <= self.params.lookahead_m)
            .count();
        let pick = self.path[self.along..self.along + ahead]
            .iter()
            .rev()
            .find(|q| self.clear(a, **q, 0.5 * self.params.inflate_m))
            .copied()
            .unwrap_or(first);
        if self.path.last() == Some(&pick) { *goal } else { Vec3::new(pick.0, pick.1, goal.z) }
    }

    /// Starts an A* over `cell_m` cells from `a` to `b` ([`Self::run_search`] runs it),
    /// unknown cells free; the start's and the goal's own cells are free whatever the map
    /// says (the field keeps the vehicle off the obstacle it is near). The search box (the
    /// two points' bounding box widened by `margin_m`) is held in flat arrays reused from one
    /// search to the next.
    fn start_search(&mut self, a: (f64, f64), b: (f64, f64)) {
        let c = self.params.cell_m;
        let key = |x: f64, y: f64| ((x / c).round() as i32, (y / c).round() as i32);
        let (s, g) = (key(a.0, a.1), key(b.0, b.1));
        let m = (self.params.margin_m / c).ceil() as i32;
        let lo = (s.0.min(g.0) - m, s.1.min(g.1) - m);
        let hi = (s.0.max(g.0) + m, s.1.max(g.1) + m);
        let rows = (hi.1 - lo.1 + 1) as usize;
        let sc = &mut self.scratch;
        sc.clear((hi.0 - lo.0 + 1) as usize * rows);
        sc.box_ = SearchBox { s, g, lo, hi, rows, goal: b, expanded: 0, marked: false };
        let i = sc.box_.idx(s);
        sc.cost[i] = 0.0;
        sc.open.push(Reverse((Ord64(octile(s, g) * c), s)));
    }

    /// Which cells of the search box keep less than the clearance from the map: each
    /// occupied cell marks the search cells within `inflate_m` + `k_std` σ of it, the test
    /// [`Self::blocked`] makes of one cell (the same for every cell when no σ exceeds 1 m,
    /// the bound of [`LocalMap::occupied_within`]'s own scan; above, more is blocked), once
    /// for the whole box instead of once per cell asked.
    fn mark_blocked(&mut self) {
        let c = self.params.cell_m;
        let (inflate, k_std) = (self.params.inflate_m, self.params.k_std);
        let sc = &mut self.scratch;
        let bx = sc.box_;
        let reach = inflate + k_std * self.map.max_std_m() + 2.0 * self.params.map.cell_m;
        let lo_m = (f64::from(bx.lo.0) * c - reach, f64::from(bx.lo.1) * c - reach);
        let hi_m = (f64::from(bx.hi.0) * c + reach, f64::from(bx.hi.1) * c + reach);
        let blocked = &mut sc.blocked;
        self.map.occupied_in(lo_m, hi_m, |cx, cy, std| {
            let r = inflate + k_std * std;
            let i0 = (((cx - r) / c).floor() as i32 - 1).max(bx.lo.0);
            let i1 = (((cx + r) / c).ceil() as i32 + 1).min(bx.hi.0);
            let j0 = (((cy - r) / c).floor() as i32 - 1).max(bx.lo.1);
            let j1 = (((cy + r) / c).ceil() as i32 + 1).min(bx.hi.1);
            for i in i0..=i1 {
                for j in j0..=j1 {
                    let (x, y) = (f64::from(i) * c, f64::from(j) * c);
                    if super::local_map::within(cx - x, cy - y, r) {
                        blocked[bx.idx((i, j))] = true;
                    }
                }
            }
        });
    }

    /// The started search, for at most `budget` more expanded cells: `None` while it goes
    /// on, then its path (of cell centres, the goal last) or `Some(None)` when there is none
    /// within `max_nodes`.
    fn run_search(&mut self, budget: usize) -> Option<Option<Vec<(f64, f64)>>> {
        let c = self.params.cell_m;
        let at = |k: (i32, i32)| (f64::from(k.0) * c, f64::from(k.1) * c);
        let mut sc = std::mem::take(&mut self.scratch);
        let bx = sc.box_;
        let (s, g) = (bx.s, bx.g);
        let h = |k: (i32, i32)| octile(k, g) * c;
        // Near the start the vehicle may already be within the clearance: it may leave.
        let escape = ((self.params.inflate_m + c) / c).ceil() as i32;
        let mut left = budget;
        let mut outcome = None;
        loop {
            let Some(Reverse((Ord64(f), k))) = sc.open.pop() else {
                outcome = Some(None);
                break;
            };
            // A cell pushed again at a lower cost was expanded at that one: this is stale.
            if f > sc.cost[bx.idx(k)] + h(k) + 1e-9 {
                continue;
            }
            if k == g {
                let mut path = vec![bx.goal];
                let mut cur = bx.idx(k);
                while let Some(prev) = sc.from[cur].checked_sub(1) {
                    let pk = bx.cell(prev as usize);
                    if pk != s {
                        path.push(at(pk));
                    }
                    cur = prev as usize;
                }
                path.reverse();
                outcome = Some(Some(path));
                break;
            }
            sc.box_.expanded += 1;
            if sc.box_.expanded > self.params.max_nodes {
                outcome = Some(None);
                break;
            }
            let ck = sc.cost[bx.idx(k)];
            for (dx, dy) in NEIGHBOURS {
                let n = (k.0 + dx, k.1 + dy);
                if n.0 < bx.lo.0 || n.1 < bx.lo.1 || n.0 > bx.hi.0 || n.1 > bx.hi.1 {
                    continue;
                }
                let ni = bx.idx(n);
                let near_start = (n.0 - s.0).abs().max((n.1 - s.1).abs()) <= escape;
                if n != g {
                    let (x, y) = at(n);
                    // Near the start only what is within HARD_M stops a move (never through a
                    // wall); elsewhere the whole clearance.
                    let stop = if near_start { self.map.occupied_within(x, y, HARD_M, 0.0) } else { sc.blocked[ni] };
                    if stop {
                        continue;
                    }
                }
                let step = if dx != 0 && dy != 0 { std::f64::consts::SQRT_2 } else { 1.0 } * c;
                let nc = ck + step;
                if nc < sc.cost[ni] - 1e-12 {
                    sc.cost[ni] = nc;
                    sc.from[ni] = bx.idx(k) as u32 + 1;
                    sc.open.push(Reverse((Ord64(nc + h(n)), n)));
                }
            }
            left -= 1;
            if left == 0 {
                break;
            }
        }
        self.scratch = sc;
        outcome
    }
}

/// A search's box of cells and where it is.
#[derive(Debug, Clone, Copy, Default)]
struct SearchBox {
    s: (i32, i32),
    g: (i32, i32),
    lo: (i32, i32),
    hi: (i32, i32),
    rows: usize,
    /// The goal itself (m), the path's last point.
    goal: (f64, f64),
    /// Cells expanded so far.
    expanded: usize,
    /// Whether `Scratch::blocked` has been marked from the map (`Planner::mark_blocked`).
    marked: bool,
}

impl SearchBox {
    fn idx(&self, k: (i32, i32)) -> usize {
        (k.0 - self.lo.0) as usize * self.rows + (k.1 - self.lo.1) as usize
    }

    fn cell(&self, i: usize) -> (i32, i32) {
        ((i / self.rows) as i32 + self.lo.0, (i % self.rows) as i32 + self.lo.1)
    }
}

/// A search's memory over its box, kept between steps while it goes on and between searches
/// (its allocation: each search starts it afresh).
#[derive(Debug, Clone, Default)]
struct Scratch {
    box_: SearchBox,
    /// Cost from the start per cell (∞: not reached).
    cost: Vec<f64>,
    /// The cell each was reached from, plus one (0: none).
    from: Vec<u32>,
    /// Whether each keeps less than the clearance from the map (`Planner::mark_blocked`).
    blocked: Vec<bool>,
    open: BinaryHeap<Reverse<(Ord64, (i32, i32))>>,
}

impl Scratch {
    fn clear(&mut self, cells: usize) {
        self.cost.clear();
        self.cost.resize(cells, f64::INFINITY);
        self.from.clear();
        self.from.resize(cells, 0);
        self.blocked.clear();
        self.blocked.resize(cells, false);
        self.open.clear();
    }
}

/// What no path may pass however near the vehicle is (m): a thin wall's cells are 0.1 m
/// apart, so nothing passes between them.
const HARD_M: f64 = 0.15;

const NEIGHBOURS: [(i32, i32); 8] = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)];

fn octile(a: (i32, i32), b: (i32, i32)) -> f64 {
    let (dx, dy) = (f64::from((a.0 - b.0).abs()), f64::from((a.1 - b.1).abs()));
    dx.max(dy) + (std::f64::consts::SQRT_2 - 1.0) * dx.min(dy)
}

fn length(a: (f64, f64), path: &[(f64, f64)]) -> f64 {
    let mut prev = a;
    let mut len = 0.0;
    for q in path {
        len += (q.0 - prev.0).hypot(q.1 - prev.1);
        prev = *q;
    }
    len
}

/// A total order on finite costs, for the heap.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Ord64(f64);
impl Eq for Ord64 {}
impl PartialOrd for Ord64 {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Ord64 {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&o.0)
    }
}

#[cfg(test)]
mod tests;
