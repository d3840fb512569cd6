//! Who sends and who is addressed: a MAVLink system id with one of its component ids.

/// One MAVLink component: the system id of its vehicle (or ground station) and its component
/// id within it (`MAV_COMP_ID_*`). Named fields so a system id and a component id cannot be
/// swapped where both are `u8`: a message's sender (its header) and its target
/// (`target_system`, `target_component`) are both one of these.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct MavId {
    /// The system id (1–255; 0 addresses every system).
    pub system: u8,
    /// The component id within the system (0 addresses every component).
    pub component: u8,
}

impl MavId {
    /// System `system`, component `component`.
    pub const fn new(system: u8, component: u8) -> Self {
        Self { system, component }
    }
}

impl std::fmt::Display for MavId {
    /// `system:component`, as MAVProxy and QGC's MAVLink inspector print a sender.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}", self.system, self.component)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prints_as_system_colon_component_and_orders_by_system_first() {
        assert_eq!(MavId::new(1, 191).to_string(), "1:191");
        assert!(MavId::new(1, 200) < MavId::new(2, 1));
    }
}
