//! Arming as PX4's commander keeps it: armed or not, crashed (no arming again), and the
//! auto-disarms — COM_DISARM_LAND after a landing, COM_DISARM_PRFLT when armed and never
//! taken off — plus the time armed, which drains the simulated battery.
//!
//! Pure: told the time and whether the vehicle is on the ground, it says when to disarm.

/// Why the vehicle disarms by itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum AutoDisarm {
    /// On the ground for COM_DISARM_LAND after having flown.
    Landed,
    /// Armed for COM_DISARM_PRFLT without taking off.
    NoTakeoff,
}

/// The auto-disarm settings, read from the parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct DisarmAfter {
    /// COM_DISARM_LAND (s; < 0 never).
    pub(super) landed_s: f64,
    /// COM_DISARM_PRFLT (s; ≤ 0 never).
    pub(super) preflight_s: f64,
    /// The mode takes off by itself (Takeoff, Mission, Offboard): no pre-flight disarm.
    pub(super) taking_off: bool,
}

/// Arming of one vehicle.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Arming {
    armed: bool,
    crashed: bool,
    /// Left the ground since arming.
    flew: bool,
    /// On the ground since (s), while armed.
    landed_since_s: Option<f64>,
    armed_at_s: f64,
    /// Time spent armed (s), for the battery model.
    armed_time_s: f64,
}

impl Arming {
    /// Disarmed on the ground, or armed and flying (`in_air`: a vehicle that starts airborne).
    pub(super) fn new(in_air: bool) -> Self {
        Self { armed: in_air, crashed: false, flew: in_air, landed_since_s: None, armed_at_s: 0.0, armed_time_s: 0.0 }
    }

    pub(super) fn armed(&self) -> bool {
        self.armed
    }

    pub(super) fn crashed(&self) -> bool {
        self.crashed
    }

    /// Armed and not crashed: the motors may run.
    pub(super) fn live(&self) -> bool {
        self.armed && !self.crashed
    }

    /// Arms at `t`: true when it was disarmed.
    pub(super) fn arm(&mut self, t: f64) -> bool {
        if self.armed {
            return false;
        }
        self.armed = true;
        self.armed_at_s = t;
        self.flew = false;
        self.landed_since_s = None;
        true
    }

    /// Disarms: true when it was armed.
    pub(super) fn disarm(&mut self) -> bool {
        std::mem::take(&mut self.armed)
    }

    /// A collision: disarmed, never armed again.
    pub(super) fn crash(&mut self) {
        self.crashed = true;
        self.armed = false;
    }

    /// A control period of `dt` armed.
    pub(super) fn fly(&mut self, dt: f64) {
        self.armed_time_s += dt;
    }

    /// After a physics step at `t`: the auto-disarm due, if any (the caller disarms).
    pub(super) fn after_step(&mut self, landed: bool, t: f64, after: &DisarmAfter) -> Option<AutoDisarm> {
        if !self.armed {
            self.landed_since_s = None;
            return None;
        }
        if !landed {
            self.flew = true;
            self.landed_since_s = None;
            return None;
        }
        let since = *self.landed_since_s.get_or_insert(t);
        if self.flew {
            (after.landed_s >= 0.0 && t - since >= after.landed_s).then_some(AutoDisarm::Landed)
        } else {
            (after.preflight_s > 0.0 && !after.taking_off && t - self.armed_at_s >= after.preflight_s)
                .then_some(AutoDisarm::NoTakeoff)
        }
    }

    /// A 1S LiPo drained linearly over 7 min of armed flight (the Crazyflie's endurance):
    /// (millivolts, percent). Display only; no battery failsafe.
    pub(super) fn battery(&self) -> (u16, i8) {
        let frac = (1.0 - self.armed_time_s / 420.0).clamp(0.0, 1.0);
        // 4.2 V full to 3.5 V empty.
        let mv = (3500.0 + 700.0 * frac).round() as u16;
        (mv, (frac * 100.0).round() as i8)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PX4: DisarmAfter = DisarmAfter { landed_s: 2.0, preflight_s: 10.0, taking_off: false };

    /// (time, landed) in → auto-disarm out, for one arming.
    fn run(a: &mut Arming, after: &DisarmAfter, steps: &[(f64, bool)]) -> Vec<Option<AutoDisarm>> {
        steps.iter().map(|&(t, landed)| a.after_step(landed, t, after)).collect()
    }

    #[test]
    fn a_landing_disarms_after_com_disarm_land() {
        let mut a = Arming::new(false);
        assert!(a.arm(0.0));
        let got = run(&mut a, &PX4, &[(1.0, false), (5.0, true), (6.9, true), (7.0, true)]);
        assert_eq!(got, [None, None, None, Some(AutoDisarm::Landed)]);
        // A bounce restarts the count.
        let got =
            run(&mut a, &PX4, &[(8.0, false), (9.0, true), (10.5, false), (11.0, true), (12.9, true), (13.0, true)]);
        assert_eq!(got, [None, None, None, None, None, Some(AutoDisarm::Landed)]);
    }

    #[test]
    fn armed_on_the_ground_disarms_after_com_disarm_prflt_unless_taking_off() {
        let mut a = Arming::new(false);
        a.arm(3.0);
        assert_eq!(run(&mut a, &PX4, &[(12.9, true), (13.0, true)]), [None, Some(AutoDisarm::NoTakeoff)]);
        let mut b = Arming::new(false);
        b.arm(3.0);
        let taking_off = DisarmAfter { taking_off: true, ..PX4 };
        assert_eq!(run(&mut b, &taking_off, &[(13.0, true), (60.0, true)]), [None, None]);
        let never = DisarmAfter { landed_s: -1.0, preflight_s: 0.0, taking_off: false };
        let mut c = Arming::new(false);
        c.arm(0.0);
        assert_eq!(run(&mut c, &never, &[(100.0, true), (101.0, false), (200.0, true), (300.0, true)]), [None; 4]);
    }

    #[test]
    fn arming_disarming_and_a_crash() {
        let mut a = Arming::new(true);
        assert!(a.live() && !a.arm(1.0), "an airborne start is armed");
        assert!(a.disarm() && !a.disarm());
        assert_eq!(a.after_step(true, 5.0, &PX4), None, "disarmed: nothing to do");
        a.arm(6.0);
        a.crash();
        assert!(!a.armed() && a.crashed() && !a.live());
    }

    #[test]
    fn the_battery_drains_over_seven_minutes_armed() {
        let mut a = Arming::new(true);
        assert_eq!(a.battery(), (4200, 100));
        a.fly(210.0);
        assert_eq!(a.battery(), (3850, 50));
        a.fly(1000.0);
        assert_eq!(a.battery(), (3500, 0));
    }
}
