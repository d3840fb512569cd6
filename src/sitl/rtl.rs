//! Return mode as PX4's navigator flies it on a multicopter (`src/modules/navigator/rtl.cpp`,
//! `rtl_direct.cpp`, RTL_TYPE 0): the destination is the closest of home and the rally
//! points; the vehicle climbs to the return altitude (below: [`return_altitude`]), flies over
//! the destination, descends to RTL_DESCEND_ALT, waits RTL_LAND_DELAY (−1: for ever) and lands;
//! the land detector then disarms it (COM_DISARM_LAND). A room's ceiling caps the altitude.

use super::autopilot::Autopilot;
use super::flight::Tick;
use super::messages::{Event, say};
use super::progress::{Phase, Return};
use crate::math::Vec3;
use crate::mission::Geo;
use crate::vehicle::{MotorCommand, RigidBodyState};
use crate::wire::dialect::std_msgs as m;

/// The parameters of the return altitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Altitudes {
    /// RTL_RETURN_ALT (m above the destination).
    pub(super) return_m: f64,
    /// RTL_MIN_DIST (m).
    pub(super) min_dist_m: f64,
    /// RTL_CONE_ANG (deg; 0 = no cone).
    pub(super) cone_deg: f64,
    /// NAV_ACC_RAD (m).
    pub(super) acceptance_m: f64,
}

/// PX4's return altitude above the destination (`RTL::computeReturnAltitude`), for a vehicle
/// `d_m` from it horizontally and `now_m` above it. Without a cone: RTL_RETURN_ALT, or higher
/// if the vehicle is. With one: within the acceptance radius twice the distance; within
/// RTL_MIN_DIST what the cone of half-angle RTL_CONE_ANG over the destination needs
/// (d / tan(angle)), at least twice the acceptance radius; never above RTL_RETURN_ALT, and
/// never below where the vehicle is (it does not descend first).
pub(super) fn return_altitude(d_m: f64, now_m: f64, p: &Altitudes) -> f64 {
    if p.cone_deg <= 0.0 {
        return now_m.max(p.return_m);
    }
    let mut alt = p.return_m;
    if d_m <= p.acceptance_m {
        alt = 2.0 * d_m;
    } else {
        if d_m <= p.min_dist_m {
            alt = alt.min(d_m / p.cone_deg.clamp(1.0, 89.0).to_radians().tan());
        }
        alt = alt.max(2.0 * p.acceptance_m);
    }
    if alt < now_m { now_m } else { alt.min(p.return_m) }
}

impl Autopilot {
    /// The closest safe destination: home or a rally point (RTL_TYPE 0), on the ground.
    fn return_destination(&self, here: &Vec3, origin: &Geo) -> Vec3 {
        let rally = self.mission.rally.iter().map(|r| {
            let g = Geo { lat_deg: f64::from(r.x) * 1e-7, lon_deg: f64::from(r.y) * 1e-7, alt_m: origin.alt_m };
            let l = origin.local_of(&g);
            Vec3::new(l.x, l.y, self.home.z)
        });
        std::iter::once(self.home)
            .chain(rally)
            .min_by(|a, b| (a - here).xy().norm().total_cmp(&(b - here).xy().norm()))
            .unwrap_or(self.home)
    }

    /// Starts a return from state `s`.
    pub(super) fn start_return(&mut self, s: &RigidBodyState, origin: &Geo, ev: &mut Vec<Event>) -> Return {
        let dest = self.return_destination(&s.position_m, origin);
        let p = Altitudes {
            return_m: self.param("RTL_RETURN_ALT"),
            min_dist_m: self.param("RTL_MIN_DIST"),
            cone_deg: self.param("RTL_CONE_ANG"),
            acceptance_m: self.param("NAV_ACC_RAD"),
        };
        let above = return_altitude((s.position_m - dest).xy().norm(), s.position_m.z - dest.z, &p);
        let alt_z = self.limit_altitude(dest.z + above, ev);
        say(
            ev,
            m::MavSeverity::MAV_SEVERITY_INFO,
            &format!("Return: climb to {:.1} m above the destination, then return", alt_z - dest.z),
        );
        Return { dest, alt_z, start: s.position_m, phase: Phase::Climb, wait_until: None }
    }

    /// One control period of the return in force (`self.auto.rtl`, started if need be).
    pub(super) fn fly_return(&mut self, k: &Tick, ev: &mut Vec<Event>) -> MotorCommand {
        let s = k.state;
        if k.landed && self.auto.rtl.is_some_and(|r| r.phase == Phase::Land) {
            return MotorCommand::uniform_rpm(0.0);
        }
        let mut r = match self.auto.rtl {
            Some(r) => r,
            None => self.start_return(s, &k.origin, ev),
        };
        let alt_rad = self.param("NAV_MC_ALT_RAD");
        match r.phase {
            Phase::Climb => {
                self.go_to(Vec3::new(r.start.x, r.start.y, r.alt_z.max(s.position_m.z)), s, None);
                if s.position_m.z >= r.alt_z - alt_rad {
                    r.phase = Phase::Transit;
                }
            }
            Phase::Transit => {
                let over = Vec3::new(r.dest.x, r.dest.y, r.alt_z);
                let heading = self.heading_to(&over, s);
                self.go_to(over, s, heading);
                if self.arrived(s, self.param("NAV_ACC_RAD"), alt_rad) {
                    r.phase = Phase::Descend;
                }
            }
            Phase::Descend => {
                let loiter = r.dest.z + self.param("RTL_DESCEND_ALT");
                let z = loiter.min(r.alt_z);
                self.go_to(Vec3::new(r.dest.x, r.dest.y, z), s, None);
                if s.position_m.z <= z + alt_rad {
                    r.phase = Phase::Wait;
                }
            }
            Phase::Wait => {
                let delay = self.param("RTL_LAND_DELAY");
                let until = *r.wait_until.get_or_insert(k.time_s + delay.max(0.0));
                if delay >= 0.0 && k.time_s >= until {
                    r.phase = Phase::Land;
                    say(ev, m::MavSeverity::MAV_SEVERITY_INFO, "Return: land at destination");
                }
            }
            Phase::Land => {
                self.auto.rtl = Some(r);
                return self.land_at(Vec3::new(r.dest.x, r.dest.y, self.home.z), k);
            }
        }
        self.auto.rtl = Some(r);
        self.hold(k)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PX4: Altitudes = Altitudes { return_m: 60.0, min_dist_m: 10.0, cone_deg: 45.0, acceptance_m: 10.0 };

    #[test]
    fn px4s_return_altitude_cone() {
        // PX4 SIH near home (NAV_ACC_RAD 10 m): 2.6 m out at 2 m, RTL_RETURN_ALT 30 → 5.2 m.
        let p30 = Altitudes { return_m: 30.0, ..PX4 };
        assert!((return_altitude(2.6, 2.0, &p30) - 5.2).abs() < 1e-9);
        // Beyond RTL_MIN_DIST: the full return altitude; a vehicle above it keeps its height.
        assert_eq!(return_altitude(50.0, 5.0, &PX4), 60.0);
        assert_eq!(return_altitude(50.0, 80.0, &PX4), 80.0);
        // Inside RTL_MIN_DIST, past the acceptance radius: the cone, but at least 2 × NAV_ACC_RAD.
        let small = Altitudes { acceptance_m: 0.3, ..PX4 };
        assert!((return_altitude(5.0, 1.0, &small) - 5.0).abs() < 1e-9, "tan 45° = 1");
        assert!((return_altitude(0.5, 0.2, &small) - 0.6).abs() < 1e-9);
        // No cone: RTL_RETURN_ALT even right over home.
        assert_eq!(return_altitude(0.0, 1.0, &Altitudes { cone_deg: 0.0, ..PX4 }), 60.0);
    }
}
