//! The world a policy drives in, built once per town: the map layer ([`map`]: OpenDRIVE
//! through `xodr`, repaired, with travel-ordered lane queries, spawn points, maneuvers and
//! routes), the built-in procedural towns ([`towns`]), deterministic route sets
//! ([`routes`]), what `towns check` reports ([`report`]), the static [`scene`] (props,
//! ground texture), the physics ([`sim`]: the rapier3d vehicle), the other vehicles
//! ([`traffic`]: IDM cars on the lane graph with junction reservations) and the sensor
//! rig ([`sensors`]: camera, LiDAR).

pub mod map;
pub mod report;
pub mod routes;
pub mod scene;
pub mod sensors;
pub mod sim;
pub mod towns;
pub mod traffic;
