//! Proximity sensing: the ideal per-obstacle model the paper uses (closest point of each
//! obstacle within range) and a 72 × 5° horizontal scan carrying exactly what MAVLink's
//! OBSTACLE_DISTANCE carries.
//!
//! Both see the world's cylinders and the other vehicles; another vehicle is sensed as a
//! vertical cylinder of its collision radius around its position (the scan is horizontal,
//! so only horizontal geometry matters, as in the paper's d_i).

mod cluster;
mod proximity;
mod scan;

pub use cluster::{ClusterParams, scan_obstacles};
pub use proximity::{ObstacleId, ProximityReading, Vehicle2d, ideal_proximity, nearer_by, seen_by_estimate, seen_from};
pub use scan::{OBSTACLE_DISTANCE_UNKNOWN, Scan, ScanConfig, scan};
