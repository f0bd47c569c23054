//! The ego vehicle's parameters: a mid-size sedan by default, overridable from TOML
//! (`scenarios/vehicles/sedan.toml` documents every field).

use std::path::Path;

use serde::Deserialize;

use crate::config::{self, ConfigError};

/// Physical parameters of the ego vehicle. Lengths in metres, masses in kg, forces in N.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleSpec {
    /// Mass.
    pub mass_kg: f64,
    /// Body box (the collision shape): length, width and height above its bottom.
    pub length_m: f64,
    /// Body width.
    pub width_m: f64,
    /// Body height above its bottom.
    pub height_m: f64,
    /// Height of the body box's bottom above the ground at rest.
    pub ground_clearance_m: f64,
    /// Height of the centre of mass above the ground at rest.
    pub cg_height_m: f64,
    /// Distance between the axles.
    pub wheelbase_m: f64,
    /// Distance between the wheels of an axle.
    pub track_m: f64,
    /// Wheel radius.
    pub wheel_radius_m: f64,
    /// Front-wheel steering angle at |steer| = 1.
    pub max_steer_deg: f64,
    /// Total drive force at throttle = 1 (front-wheel drive), and total brake force at
    /// brake = 1 (all wheels).
    pub max_engine_force_n: f64,
    /// Total brake force at brake = 1.
    pub max_brake_force_n: f64,
    /// Always-on rolling resistance (total), and aerodynamic drag F = c v^2.
    pub rolling_resistance_n: f64,
    /// Drag coefficient c of F = c v^2.
    pub drag_n_per_mps2: f64,
    /// Suspension (Bullet's ray-cast-vehicle units: stiffness and damping per kg of
    /// chassis mass), rest length and travel.
    pub suspension_stiffness: f64,
    /// Suspension damping in compression.
    pub suspension_compression: f64,
    /// Suspension damping in relaxation.
    pub suspension_relaxation: f64,
    /// Suspension rest length.
    pub suspension_rest_m: f64,
    /// Suspension travel.
    pub suspension_travel_m: f64,
    /// Tyre friction coefficient (longitudinal limit = mu * load) and side stiffness.
    pub tyre_friction: f64,
    /// Tyre side stiffness.
    pub tyre_side_stiffness: f64,
}

impl Default for VehicleSpec {
    /// A mid-size sedan (about a Tesla Model 3 / Toyota Camry).
    fn default() -> Self {
        Self {
            mass_kg: 1600.0,
            length_m: 4.7,
            width_m: 1.85,
            height_m: 1.25,
            ground_clearance_m: 0.2,
            cg_height_m: 0.55,
            wheelbase_m: 2.85,
            track_m: 1.6,
            wheel_radius_m: 0.33,
            max_steer_deg: 35.0,
            max_engine_force_n: 6400.0,
            max_brake_force_n: 14000.0,
            rolling_resistance_n: 240.0,
            drag_n_per_mps2: 0.36,
            suspension_stiffness: 40.0,
            suspension_compression: 3.8,
            suspension_relaxation: 6.3,
            suspension_rest_m: 0.3,
            suspension_travel_m: 0.2,
            tyre_friction: 1.2,
            tyre_side_stiffness: 1.0,
        }
    }
}

impl VehicleSpec {
    /// The `[vehicle]` table of a TOML file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        Self::from_toml(&path.display().to_string(), &config::read(path)?)
    }

    /// The `[vehicle]` table of TOML `text`; `name` names it in errors.
    pub fn from_toml(name: &str, text: &str) -> Result<Self, ConfigError> {
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct File {
            vehicle: VehicleSpec,
        }
        let file: File = config::parse(name, text)?;
        file.vehicle.validated(name)
    }

    /// Every key, each finite and within physical bounds (wide enough for anything from a
    /// small car to a truck), and the body long enough for its axles.
    fn validated(self, name: &str) -> Result<Self, ConfigError> {
        for (field, value, bounds) in self.keys() {
            if !bounds.holds(value) {
                return Err(ConfigError::value(
                    name,
                    field,
                    format!("must be a number in {bounds}, got {value}"),
                ));
            }
        }
        if self.wheelbase_m >= self.length_m {
            return Err(ConfigError::value(
                name,
                "wheelbase_m",
                format!(
                    "must be {}, got {}",
                    "shorter than length_m", self.wheelbase_m
                ),
            ));
        }
        Ok(self)
    }

    /// Each key with its value and the bounds it must be within.
    fn keys(&self) -> [(&'static str, f64, Bounds); 21] {
        use Bounds::{AtLeastZero as Z, Positive as P};
        [
            ("mass_kg", self.mass_kg, P(60_000.0)),
            ("length_m", self.length_m, P(30.0)),
            ("width_m", self.width_m, P(5.0)),
            ("height_m", self.height_m, P(6.0)),
            ("ground_clearance_m", self.ground_clearance_m, Z(2.0)),
            ("cg_height_m", self.cg_height_m, P(5.0)),
            ("wheelbase_m", self.wheelbase_m, P(25.0)),
            ("track_m", self.track_m, P(5.0)),
            ("wheel_radius_m", self.wheel_radius_m, P(2.0)),
            ("max_steer_deg", self.max_steer_deg, P(79.0)),
            ("max_engine_force_n", self.max_engine_force_n, P(1e6)),
            ("max_brake_force_n", self.max_brake_force_n, P(1e6)),
            ("rolling_resistance_n", self.rolling_resistance_n, Z(1e5)),
            ("drag_n_per_mps2", self.drag_n_per_mps2, Z(100.0)),
            ("suspension_stiffness", self.suspension_stiffness, P(1000.0)),
            (
                "suspension_compression",
                self.suspension_compression,
                Z(100.0),
            ),
            (
                "suspension_relaxation",
                self.suspension_relaxation,
                Z(100.0),
            ),
            ("suspension_rest_m", self.suspension_rest_m, P(2.0)),
            ("suspension_travel_m", self.suspension_travel_m, Z(2.0)),
            ("tyre_friction", self.tyre_friction, P(5.0)),
            ("tyre_side_stiffness", self.tyre_side_stiffness, P(100.0)),
        ]
    }

    /// Front-wheel steering angle at full lock, radians.
    pub fn max_steer_rad(&self) -> f64 {
        self.max_steer_deg.to_radians()
    }
}

/// The range a vehicle key must be in (its upper end included).
#[derive(Debug, Clone, Copy)]
enum Bounds {
    /// (0, max].
    Positive(f64),
    /// [0, max].
    AtLeastZero(f64),
}

impl Bounds {
    fn holds(self, v: f64) -> bool {
        match self {
            Self::Positive(max) => v.is_finite() && v > 0.0 && v <= max,
            Self::AtLeastZero(max) => v.is_finite() && v >= 0.0 && v <= max,
        }
    }
}

impl std::fmt::Display for Bounds {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Positive(max) => write!(f, "(0, {max}]"),
            Self::AtLeastZero(max) => write!(f, "[0, {max}]"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bundled_sedan_file_is_the_default() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scenarios/vehicles/sedan.toml"
        );
        assert_eq!(
            VehicleSpec::from_file(path).unwrap(),
            VehicleSpec::default()
        );
    }

    #[test]
    fn bad_values_name_the_field() {
        let text = crate::fsutil::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scenarios/vehicles/sedan.toml"
        ))
        .unwrap()
        .replace("mass_kg = 1600.0", "mass_kg = -3.0");
        let err = VehicleSpec::from_toml("x.toml", &text)
            .unwrap_err()
            .to_string();
        assert!(err.contains("x.toml") && err.contains("mass_kg"), "{err}");
        let err = VehicleSpec::from_toml("y.toml", "[vehicle]\nmass = 3\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("y.toml") && err.contains("mass"), "{err}");
    }

    #[test]
    fn every_key_is_checked_finite_and_within_bounds() {
        let text = crate::fsutil::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scenarios/vehicles/sedan.toml"
        ))
        .unwrap();
        let keys: Vec<&str> = VehicleSpec::default().keys().map(|k| k.0).to_vec();
        let settings = || {
            text.lines()
                .filter(|l| !l.starts_with('#') && l.contains(" = "))
        };
        let in_file: Vec<&str> = settings()
            .filter_map(|l| l.split_once(" = ").map(|(k, _)| k.trim()))
            .collect();
        assert_eq!(
            keys, in_file,
            "every key of the file is bounded, in its order"
        );
        for line in settings() {
            let (key, _) = line.split_once(" = ").unwrap();
            for bad in ["nan", "-1.0", "inf", "1e300"] {
                let edited = text.replace(line, &format!("{key} = {bad}"));
                let err = VehicleSpec::from_toml("v.toml", &edited)
                    .expect_err(&format!("{key} = {bad} is refused"))
                    .to_string();
                assert!(err.contains("v.toml") && err.contains(key), "{err}");
            }
        }
    }
}
