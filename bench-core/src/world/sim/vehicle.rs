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

    fn validated(self, name: &str) -> Result<Self, ConfigError> {
        let positive = [
            ("mass_kg", self.mass_kg),
            ("length_m", self.length_m),
            ("width_m", self.width_m),
            ("height_m", self.height_m),
            ("cg_height_m", self.cg_height_m),
            ("wheelbase_m", self.wheelbase_m),
            ("track_m", self.track_m),
            ("wheel_radius_m", self.wheel_radius_m),
            ("max_steer_deg", self.max_steer_deg),
            ("max_engine_force_n", self.max_engine_force_n),
            ("max_brake_force_n", self.max_brake_force_n),
            ("suspension_stiffness", self.suspension_stiffness),
            ("suspension_rest_m", self.suspension_rest_m),
            ("tyre_friction", self.tyre_friction),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(ConfigError::value(
                    name,
                    field,
                    format!("must be {}, got {}", "a positive number", value),
                ));
            }
        }
        if self.max_steer_deg >= 80.0 {
            return Err(ConfigError::value(
                name,
                "max_steer_deg",
                format!("must be {}, got {}", "below 80 degrees", self.max_steer_deg),
            ));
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

    /// Front-wheel steering angle at full lock, radians.
    pub fn max_steer_rad(&self) -> f64 {
        self.max_steer_deg.to_radians()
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
        let text = std::fs::read_to_string(concat!(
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
}
