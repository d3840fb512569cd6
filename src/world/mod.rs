//! Worlds: the room (floor, ceiling), vertical cylinders, oriented boxes and vertical prisms
//! ([`shape`], issue #28) and the vehicles' starts and targets, as data
//! (`missions/worlds/*.toml`) or from the seeded generators in [`scenario`] (the paper's)
//! and [`families`] (the real world's shapes).

mod collision;
pub mod families;
pub mod scenario;
pub mod shape;

pub use collision::{
    Hit, clearance_of_shape, collision_among, collision_of, horizontal_clearance, near_cylinders, shape_clearance_below,
};
pub use shape::{BoxSpec, Nearest, ObstacleBox, Prism, PrismSpec, Shape};

use crate::error::{DataError, check_finite, check_positive};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Floor and ceiling of the room (world z, m). The room is open horizontally; a ceiling of
/// `inf` (TOML `ceiling_m = inf`) is open sky over a ground plane.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Room {
    /// Height of the floor (m).
    pub floor_m: f64,
    /// Height of the ceiling (m; `f64::INFINITY` for open sky).
    pub ceiling_m: f64,
}

impl Room {
    /// Open sky over a ground plane at 0 m (PX4 SITL's world).
    pub fn open_sky() -> Self {
        Self { floor_m: 0.0, ceiling_m: f64::INFINITY }
    }

    /// True when there is a ceiling.
    pub fn has_ceiling(&self) -> bool {
        self.ceiling_m.is_finite()
    }
}

impl Default for Room {
    /// The paper's room (§5.2): floor at 0 m, ceiling at 5 m.
    fn default() -> Self {
        Self { floor_m: 0.0, ceiling_m: 5.0 }
    }
}

/// A vertical cylinder standing on the floor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cylinder {
    /// Axis x (m).
    pub x_m: f64,
    /// Axis y (m).
    pub y_m: f64,
    /// Radius (m).
    pub radius_m: f64,
    /// Height above the floor (m).
    pub height_m: f64,
}

/// A vehicle of the world: where it starts and where it must go.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleSpec {
    /// Name (unique in the world).
    pub name: String,
    /// Start position, world ENU (m).
    pub start_m: [f64; 3],
    /// Heading at the start (rad, from +x counter-clockwise).
    #[serde(default)]
    pub start_yaw_rad: f64,
    /// Target position, world ENU (m).
    pub target_m: [f64; 3],
    /// Heading to hold at the target (rad).
    #[serde(default)]
    pub target_yaw_rad: f64,
}

/// The conditions a world is flown in when the command line names none (issue #28): the state
/// estimate the controllers see and the wind. Absent = the truth in still air.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Environment {
    /// Estimate preset with overrides, as `--estimate` takes it (`"uwb:noise_m=0.2"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimate: Option<String>,
    /// Mean wind speed (m/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wind_mps: Option<f64>,
    /// Where the wind blows from, clockwise from north (deg; default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wind_from_deg: Option<f64>,
    /// The turbulence's rms along the wind σ_u (m/s; default: MIL-HDBK-1797's from the speed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gusts_mps: Option<f64>,
}

/// How a generated world was made (kept in the file so it can be made again).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// Scenario name (`crossing`, `trap`, `single`).
    pub scenario: String,
    /// Master seed.
    pub seed: u64,
    /// The command line that reproduces the file.
    pub command: String,
}

/// A complete world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct World {
    /// Must be `"fieldpilot-world"`.
    pub format: String,
    /// Schema version, currently 1.
    pub version: u32,
    /// Short name.
    pub name: String,
    /// Set when a generator made this world.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generated_by: Option<Provenance>,
    /// Floor and ceiling.
    #[serde(default)]
    pub room: Room,
    /// Vehicles (vehicle i is MAVLink system 1+i later on).
    #[serde(default)]
    pub vehicles: Vec<VehicleSpec>,
    /// Static obstacles: the paper's vertical cylinders.
    #[serde(default)]
    pub cylinders: Vec<Cylinder>,
    /// Oriented boxes (walls, shelves, crates); none in the paper's worlds.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub boxes: Vec<ObstacleBox>,
    /// Vertical prisms over polygon footprints (buildings); none in the paper's worlds.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub prisms: Vec<Prism>,
    /// The conditions to fly it in by default (estimate, wind); none in the paper's worlds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub environment: Option<Environment>,
}

impl World {
    /// An empty paper room with the given vehicles.
    pub fn new(name: &str, vehicles: Vec<VehicleSpec>, cylinders: Vec<Cylinder>) -> Self {
        Self {
            format: "fieldpilot-world".into(),
            version: 1,
            name: name.into(),
            generated_by: None,
            room: Room::default(),
            vehicles,
            cylinders,
            boxes: Vec::new(),
            prisms: Vec::new(),
            environment: None,
        }
    }

    /// The boxes and prisms, boxes first, each kind in file order (the order of [`Hit::Box`],
    /// [`Hit::Prism`] and the sensors' readings).
    pub fn shapes(&self) -> impl Iterator<Item = Shape<'_>> + Clone {
        self.boxes.iter().map(Shape::Box).chain(self.prisms.iter().map(Shape::Prism))
    }

    /// True when the world has obstacles other than cylinders.
    pub fn has_shapes(&self) -> bool {
        !(self.boxes.is_empty() && self.prisms.is_empty())
    }

    /// Parses and validates a world file's text; `what` names it in errors.
    ///
    /// # Errors
    /// [`DataError::Parse`] for malformed TOML or unknown keys, [`DataError::Invalid`]
    /// for values out of range.
    pub fn from_toml_str(text: &str, what: &str) -> Result<Self, DataError> {
        let w: Self = toml::from_str(text)
            .map_err(|e| DataError::Parse { what: format!("world file {what}"), source: Box::new(e) })?;
        w.validate().map_err(|reason| DataError::Invalid { what: format!("world file {what}"), reason })?;
        Ok(w)
    }

    /// Reads and validates a world file.
    ///
    /// # Errors
    /// As [`Self::from_toml_str`], plus [`DataError::Read`].
    pub fn from_file(path: &Path) -> Result<Self, DataError> {
        let text = std::fs::read_to_string(path).map_err(|source| DataError::Read { path: path.to_owned(), source })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// The world as TOML. Floats are written in shortest round-trip form, so parsing
    /// the text gives back the same bits.
    pub fn to_toml_string(&self) -> String {
        let body = toml::to_string(self).unwrap_or_else(|e| panic!("a World always serialises: {e}"));
        format!("# fieldpilot world (schema: missions/README.md)\n{body}")
    }

    /// Checks every value; the error names the item.
    ///
    /// # Errors
    /// A message naming the first invalid entry.
    pub fn validate(&self) -> Result<(), String> {
        if self.format != "fieldpilot-world" {
            return Err(format!("format must be \"fieldpilot-world\" (got {:?})", self.format));
        }
        if self.version != 1 {
            return Err(format!("version {} is not supported (this build reads 1)", self.version));
        }
        check_finite("room.floor_m", self.room.floor_m)?;
        if self.room.ceiling_m.is_nan() || self.room.ceiling_m == f64::NEG_INFINITY {
            return Err(format!("room.ceiling_m must be a height or inf (open sky), got {}", self.room.ceiling_m));
        }
        if self.room.ceiling_m <= self.room.floor_m {
            return Err("room.ceiling_m must be above room.floor_m".into());
        }
        for (i, c) in self.cylinders.iter().enumerate() {
            check_finite(&format!("cylinders[{i}].x_m"), c.x_m)?;
            check_finite(&format!("cylinders[{i}].y_m"), c.y_m)?;
            check_positive(&format!("cylinders[{i}].radius_m"), c.radius_m)?;
            check_positive(&format!("cylinders[{i}].height_m"), c.height_m)?;
        }
        for (i, b) in self.boxes.iter().enumerate() {
            b.check().map_err(|e| format!("boxes[{i}]: {e}"))?;
        }
        for (i, p) in self.prisms.iter().enumerate() {
            p.check().map_err(|e| format!("prisms[{i}]: {e}"))?;
        }
        if let Some(e) = &self.environment {
            for (k, v) in [("wind_mps", e.wind_mps), ("wind_from_deg", e.wind_from_deg), ("gusts_mps", e.gusts_mps)] {
                if let Some(v) = v {
                    check_finite(&format!("environment.{k}"), v)?;
                }
            }
            if e.wind_mps.is_none() && (e.wind_from_deg.is_some() || e.gusts_mps.is_some()) {
                return Err("environment: wind_from_deg and gusts_mps need wind_mps".into());
            }
        }
        for (i, v) in self.vehicles.iter().enumerate() {
            for (k, x) in v.start_m.iter().chain(v.target_m.iter()).enumerate() {
                check_finite(&format!("vehicles[{i}] ({}) coordinate {k}", v.name), *x)?;
            }
            check_finite(&format!("vehicles[{i}].start_yaw_rad"), v.start_yaw_rad)?;
            check_finite(&format!("vehicles[{i}].target_yaw_rad"), v.target_yaw_rad)?;
            for (what, p) in [("start_m", v.start_m), ("target_m", v.target_m)] {
                if p[2] <= self.room.floor_m || p[2] >= self.room.ceiling_m {
                    return Err(format!("vehicles[{i}].{what} z = {} is not inside the room", p[2]));
                }
            }
            if self.vehicles[..i].iter().any(|o| o.name == v.name) {
                return Err(format!("vehicles[{i}]: the name {:?} is used twice", v.name));
            }
        }
        Ok(())
    }

    /// The same world without its static obstacles (cylinders, boxes and prisms).
    pub fn without_obstacles(&self) -> Self {
        Self { cylinders: Vec::new(), boxes: Vec::new(), prisms: Vec::new(), ..self.clone() }
    }

    /// The same world with only vehicle `i`.
    pub fn only_vehicle(&self, i: usize) -> Self {
        Self { vehicles: self.vehicles.get(i).cloned().into_iter().collect(), ..self.clone() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_round_trip_is_bit_exact() {
        let w = scenario::crossing(&scenario::CrossingParams::paper(0.7, 12), 3).unwrap();
        let text = w.to_toml_string();
        let back = World::from_toml_str(&text, "t").unwrap();
        assert_eq!(back, w);
    }

    #[test]
    fn invalid_worlds_are_rejected_with_a_reason() {
        let w = World::new("x", vec![], vec![Cylinder { x_m: 0.0, y_m: 0.0, radius_m: -1.0, height_m: 5.0 }]);
        assert!(World::from_toml_str(&w.to_toml_string(), "t").unwrap_err().to_string().contains("radius_m"));
        let v = VehicleSpec {
            name: "a".into(),
            start_m: [0.0, 0.0, 7.0],
            start_yaw_rad: 0.0,
            target_m: [1.0, 0.0, 1.0],
            target_yaw_rad: 0.0,
        };
        let w = World::new("x", vec![v], vec![]);
        assert!(w.validate().unwrap_err().contains("inside the room"));
        assert!(
            World::from_toml_str("format = \"fieldpilot-world\"\nversion = 1\nname = \"x\"\nbogus = 3\n", "t").is_err()
        );
        assert!(World::from_toml_str("format = \"other\"\nversion = 1\nname = \"x\"\n", "t").is_err());
    }

    #[test]
    fn open_sky_is_an_infinite_ceiling_that_round_trips_and_collides_with_nothing() {
        let text = "format = \"fieldpilot-world\"\nversion = 1\nname = \"o\"\n[room]\nfloor_m = 0.0\nceiling_m = inf\n";
        let w = World::from_toml_str(text, "t").unwrap();
        assert_eq!(w.room, Room::open_sky());
        assert!(!w.room.has_ceiling());
        assert_eq!(World::from_toml_str(&w.to_toml_string(), "t").unwrap(), w);
        assert_eq!(collision_of(&w, &crate::math::Vec3::new(0.0, 0.0, 1.0e4), 0.1, std::iter::empty()), None);
        let nan = text.replace("inf", "nan");
        assert!(World::from_toml_str(&nan, "t").unwrap_err().to_string().contains("ceiling_m"));
    }
}
