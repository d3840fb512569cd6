//! Where the autopilot's multi-step flights are: the mission item being flown and the return
//! in progress (their flight is in `mission_exec.rs` and `rtl.rs`).

use crate::math::Vec3;

/// Phases of RTL and of landing inside a mission.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Phase {
    /// Climbing to the return (or approach) altitude.
    Climb,
    /// Flying to the point above the landing spot.
    Transit,
    /// Descending to the loiter altitude over the destination (RTL_DESCEND_ALT).
    Descend,
    /// Waiting over the destination before landing (RTL_LAND_DELAY).
    Wait,
    /// Landing.
    Land,
}

/// The state of the item being flown.
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct Run {
    /// Where the current position item goes (resolved when it became current).
    pub(super) target: Option<Vec3>,
    /// The current item has no altitude: PX4 never marks it reached.
    pub(super) no_altitude: bool,
    /// The vertical takeoff that starts a mission on the ground.
    pub(super) takeoff: Option<Vec3>,
    /// The item's position was reached at this time (s).
    pub(super) reached_at: Option<f64>,
    /// Its heading was reached (or given up on) at this time (s).
    pub(super) heading_at: Option<f64>,
    /// A NAV_LAND item is descending.
    pub(super) landing: bool,
    /// NAV_DELAY's end (s).
    pub(super) delay_until: Option<f64>,
    /// DO_JUMP counts, by item index.
    pub(super) jumps: Vec<u16>,
}

impl Run {
    /// Forgets the current item's progress (a new item, or the mission moved).
    pub(super) fn next_item(&mut self) {
        let jumps = std::mem::take(&mut self.jumps);
        *self = Self { jumps, ..Self::default() };
    }
}

/// A return in progress.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Return {
    /// The destination on the ground (world ENU, m).
    pub(super) dest: Vec3,
    /// Return altitude (world z, m).
    pub(super) alt_z: f64,
    /// Where the climb goes straight up from.
    pub(super) start: Vec3,
    /// Phase.
    pub(super) phase: Phase,
    /// End of the wait over the destination (simulated s).
    pub(super) wait_until: Option<f64>,
}

/// What the auto modes are flying.
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct Auto {
    /// Progress of the mission item being flown.
    pub(super) run: Run,
    /// The return in progress (RTL mode, or a mission's RTL item).
    pub(super) rtl: Option<Return>,
    /// Where the next AUTO.TAKEOFF goes (set by NAV_TAKEOFF; `None`: MIS_TAKEOFF_ALT up).
    pub(super) takeoff_target: Option<Vec3>,
    /// The region of interest the vehicle faces in missions (world ENU).
    pub(super) roi: Option<Vec3>,
    /// The speed DO_CHANGE_SPEED set (m/s), if any.
    pub(super) cruise_mps: Option<f64>,
}
