//! PX4's flight modes as they travel in HEARTBEAT.custom_mode and DO_SET_MODE: the
//! `px4_custom_mode` union of `src/modules/commander/px4_custom_mode.h` (main mode in byte 2,
//! sub mode in byte 3 on a little-endian wire; DO_SET_MODE carries them as param2/param3).
//! One type for the simulator (which flies them) and the bridge (which reads and asks for
//! them), so the numbers are written once.

/// PX4 flight modes (main mode, sub mode of `px4_custom_mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Px4Mode {
    /// MANUAL (1, 0): needs RC, refused here.
    Manual,
    /// ALTCTL (2, 0): needs RC, refused here.
    Altctl,
    /// POSCTL (3, 0): needs RC, refused here.
    Posctl,
    /// OFFBOARD (6, 0).
    Offboard,
    /// STABILIZED (7, 0): needs RC, refused here.
    Stabilized,
    /// AUTO.TAKEOFF (4, 2).
    Takeoff,
    /// AUTO.LOITER, "Hold" (4, 3).
    Loiter,
    /// AUTO.MISSION (4, 4).
    Mission,
    /// AUTO.RTL (4, 5).
    Rtl,
    /// AUTO.LAND (4, 6).
    Land,
}

impl Px4Mode {
    /// (main, sub).
    pub fn px4(&self) -> (u8, u8) {
        match self {
            Self::Manual => (1, 0),
            Self::Altctl => (2, 0),
            Self::Posctl => (3, 0),
            Self::Offboard => (6, 0),
            Self::Stabilized => (7, 0),
            Self::Takeoff => (4, 2),
            Self::Loiter => (4, 3),
            Self::Mission => (4, 4),
            Self::Rtl => (4, 5),
            Self::Land => (4, 6),
        }
    }

    /// HEARTBEAT.custom_mode: main mode in byte 2, sub mode in byte 3.
    pub fn custom_mode(&self) -> u32 {
        let (main, sub) = self.px4();
        (u32::from(main) << 16) | (u32::from(sub) << 24)
    }

    /// From (main, sub); AUTO with sub 0 is AUTO.MISSION, as PX4 does.
    pub fn from_px4(main: u8, sub: u8) -> Option<Self> {
        Some(match (main, sub) {
            (1, _) => Self::Manual,
            (2, _) => Self::Altctl,
            (3, _) => Self::Posctl,
            (6, _) => Self::Offboard,
            (7, _) => Self::Stabilized,
            (4, 0 | 4) => Self::Mission,
            (4, 2) => Self::Takeoff,
            (4, 3) => Self::Loiter,
            (4, 5) => Self::Rtl,
            (4, 6) => Self::Land,
            _ => return None,
        })
    }

    /// From a packed custom_mode (SET_MODE).
    pub fn from_custom_mode(c: u32) -> Option<Self> {
        Self::from_px4(((c >> 16) & 0xFF) as u8, ((c >> 24) & 0xFF) as u8)
    }

    /// True for the AUTO modes (takeoff, hold, mission, return, land).
    pub fn is_auto(&self) -> bool {
        matches!(self, Self::Takeoff | Self::Loiter | Self::Mission | Self::Rtl | Self::Land)
    }

    /// Name as QGC shows it.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Manual => "Manual",
            Self::Altctl => "Altitude",
            Self::Posctl => "Position",
            Self::Offboard => "Offboard",
            Self::Stabilized => "Stabilized",
            Self::Takeoff => "Takeoff",
            Self::Loiter => "Hold",
            Self::Mission => "Mission",
            Self::Rtl => "Return",
            Self::Land => "Land",
        }
    }
}

/// The raw (main, sub) pair of a HEARTBEAT, for modes this code does not name (PX4 has more
/// than the simulator flies: ACRO, ORBIT, FOLLOW_TARGET, …).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Px4CustomMode {
    /// Main mode (byte 2).
    pub main: u8,
    /// Sub mode (byte 3).
    pub sub: u8,
}

impl Px4CustomMode {
    /// From HEARTBEAT.custom_mode.
    pub fn from_custom_mode(c: u32) -> Self {
        Self { main: ((c >> 16) & 0xFF) as u8, sub: ((c >> 24) & 0xFF) as u8 }
    }

    /// True when this is `mode` (AUTO with sub mode 0 counts as AUTO.MISSION, as PX4 reads it).
    pub fn is(&self, mode: Px4Mode) -> bool {
        Px4Mode::from_px4(self.main, self.sub) == Some(mode)
    }

    /// The named mode, if there is one.
    pub fn named(&self) -> Option<Px4Mode> {
        Px4Mode::from_px4(self.main, self.sub)
    }
}

impl std::fmt::Display for Px4CustomMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.named() {
            Some(m) => write!(f, "{}", m.name()),
            None => write!(f, "{}.{}", self.main, self.sub),
        }
    }
}

impl From<Px4Mode> for Px4CustomMode {
    fn from(m: Px4Mode) -> Self {
        let (main, sub) = m.px4();
        Self { main, sub }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn custom_mode_words_are_px4s() {
        // The numbers of MAVLINK.md 2.1 (PX4's px4_custom_mode.h on a little-endian host).
        assert_eq!(Px4Mode::Offboard.custom_mode(), 393_216);
        assert_eq!(Px4Mode::Loiter.custom_mode(), 50_593_792);
        assert_eq!(Px4Mode::Mission.custom_mode(), 67_371_008);
        assert_eq!(Px4Mode::Land.custom_mode(), 100_925_440);
        for m in [Px4Mode::Offboard, Px4Mode::Takeoff, Px4Mode::Loiter, Px4Mode::Mission, Px4Mode::Rtl, Px4Mode::Land] {
            assert_eq!(Px4Mode::from_custom_mode(m.custom_mode()), Some(m));
            assert!(Px4CustomMode::from_custom_mode(m.custom_mode()).is(m));
        }
        assert_eq!(Px4Mode::from_px4(4, 0), Some(Px4Mode::Mission), "AUTO with sub 0 is AUTO.MISSION");
        assert_eq!(Px4Mode::from_px4(4, 8), None);
        assert_eq!(Px4CustomMode { main: 4, sub: 8 }.to_string(), "4.8");
        assert_eq!(Px4CustomMode::from(Px4Mode::Loiter).to_string(), "Hold");
    }
}
