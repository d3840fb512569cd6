//! Counters of what the simulator handled and refused.

/// Counters of what the simulator refused.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SitlStats {
    /// Frames handled.
    pub handled: u64,
    /// Frames for other systems (ignored, not acted on).
    pub other_system: u64,
    /// Frames forwarded to the vehicle's other link.
    pub forwarded: u64,
    /// Setpoints refused (non-unit quaternion, NaN, out of range, bad mask).
    pub rejected_setpoints: u64,
    /// Setpoints ignored because they were older than the one in force (reordered).
    pub stale_setpoints: u64,
    /// Commands answered UNSUPPORTED / DENIED / TEMPORARILY_REJECTED / FAILED.
    pub refused_commands: u64,
    /// Mission items refused with a MISSION_ACK error.
    pub refused_mission_items: u64,
    /// PARAM_SET refused.
    pub refused_params: u64,
    /// Lockstep re-sends of a tick's state to a vehicle that had not answered it.
    pub lockstep_resends: u64,
    /// Commands with an id the dialect does not know, answered MAV_RESULT_UNSUPPORTED.
    pub unknown_commands: u64,
}

impl SitlStats {
    /// Adds `o` to these counters (summing runs).
    pub fn add(&mut self, o: &SitlStats) {
        self.handled += o.handled;
        self.other_system += o.other_system;
        self.forwarded += o.forwarded;
        self.rejected_setpoints += o.rejected_setpoints;
        self.stale_setpoints += o.stale_setpoints;
        self.refused_commands += o.refused_commands;
        self.refused_mission_items += o.refused_mission_items;
        self.refused_params += o.refused_params;
        self.lockstep_resends += o.lockstep_resends;
        self.unknown_commands += o.unknown_commands;
    }
}
