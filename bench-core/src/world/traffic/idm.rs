//! The Intelligent Driver Model (Treiber, Hennecke & Helbing 2000): a follower's
//! acceleration from its speed, the gap to its leader and the speed difference,
//!
//! a = a_max [1 - (v / v0)^delta - (s*(v, dv) / s)^2],
//! s*(v, dv) = s0 + max(0, v T + v dv / (2 sqrt(a_max b))),
//!
//! with desired speed v0, time headway T, minimum gap s0, maximum acceleration a_max and
//! comfortable deceleration b. Free road is a leader at infinity.

use serde::Deserialize;

/// One vehicle type's IDM parameters and body: the "vehicle-spec table" of the traffic.
/// In a protocol's `[traffic.vehicle]` table every key is optional (the default's value).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrafficVehicle {
    /// v0: the speed it drives at on a free road, m/s.
    pub desired_speed_mps: f64,
    /// T: time headway it keeps to its leader, s.
    pub time_headway_s: f64,
    /// s0: gap it keeps at standstill, bumper to bumper, m.
    pub min_gap_m: f64,
    /// a_max: maximum acceleration, m/s^2.
    pub max_accel_mps2: f64,
    /// b: comfortable deceleration, m/s^2.
    pub comfortable_decel_mps2: f64,
    /// The strongest deceleration its brakes give, m/s^2 (IDM may ask for more in an
    /// emergency; the vehicle cannot).
    pub max_decel_mps2: f64,
    /// Body box: length, width, height, m.
    pub length_m: f64,
    /// Body width, m.
    pub width_m: f64,
    /// Body height, m.
    pub height_m: f64,
}

/// IDM's acceleration exponent delta.
pub const DELTA: f64 = 4.0;

impl Default for TrafficVehicle {
    /// A town car: 30 km/h (the expert's 18 mph is 29 km/h), 1.5 s headway, 2 m at
    /// standstill, Treiber's city values for a_max (1.0) and b (1.5), 8 m/s^2 brakes, a
    /// 4.5 x 1.8 x 1.5 m body.
    fn default() -> Self {
        Self {
            desired_speed_mps: 8.33,
            time_headway_s: 1.5,
            min_gap_m: 2.0,
            max_accel_mps2: 1.0,
            comfortable_decel_mps2: 1.5,
            max_decel_mps2: 8.0,
            length_m: 4.5,
            width_m: 1.8,
            height_m: 1.5,
        }
    }
}

impl TrafficVehicle {
    /// The desired gap s*(v, dv), m, at speed `speed_mps` closing on the leader at
    /// `closing_mps` (v - v_leader).
    pub fn desired_gap_m(&self, speed_mps: f64, closing_mps: f64) -> f64 {
        let dynamic = speed_mps * self.time_headway_s
            + speed_mps * closing_mps
                / (2.0 * (self.max_accel_mps2 * self.comfortable_decel_mps2).sqrt());
        self.min_gap_m + dynamic.max(0.0)
    }

    /// IDM's acceleration, m/s^2, behind a leader `gap_m` ahead (bumper to bumper;
    /// `f64::INFINITY` for a free road) moving at `leader_speed_mps`; limited to the brakes'
    /// `max_decel_mps2`.
    pub fn accel_mps2(&self, speed_mps: f64, gap_m: f64, leader_speed_mps: f64) -> f64 {
        let free = 1.0 - (speed_mps / self.desired_speed_mps).powf(DELTA);
        let interaction = if gap_m.is_finite() {
            let s = self.desired_gap_m(speed_mps, speed_mps - leader_speed_mps) / gap_m.max(1e-3);
            s * s
        } else {
            0.0
        };
        (self.max_accel_mps2 * (free - interaction)).max(-self.max_decel_mps2)
    }

    /// The gap at which a follower at `speed_mps` behind a leader at the same speed holds
    /// its speed (a = 0): s_e = s*(v, 0) / sqrt(1 - (v / v0)^delta), m.
    pub fn equilibrium_gap_m(&self, speed_mps: f64) -> f64 {
        let free = 1.0 - (speed_mps / self.desired_speed_mps).powf(DELTA);
        self.desired_gap_m(speed_mps, 0.0) / free.sqrt()
    }

    /// Why a value is out of range, naming the field (None: all valid).
    pub fn invalid(&self) -> Option<String> {
        // Upper ends a road vehicle can have: a bus's length, a lane's width.
        let fields = [
            ("desired_speed_mps", self.desired_speed_mps, 40.0),
            ("time_headway_s", self.time_headway_s, 10.0),
            ("min_gap_m", self.min_gap_m, 50.0),
            ("max_accel_mps2", self.max_accel_mps2, 10.0),
            ("comfortable_decel_mps2", self.comfortable_decel_mps2, 10.0),
            ("max_decel_mps2", self.max_decel_mps2, 15.0),
            ("length_m", self.length_m, 20.0),
            ("width_m", self.width_m, 3.5),
            ("height_m", self.height_m, 5.0),
        ];
        fields
            .iter()
            .find(|(_, v, max)| !(v.is_finite() && *v > 0.0 && v <= max))
            .map(|(k, v, max)| format!("{k} = {v}: expected a positive number, at most {max}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::sim::STEP_S;

    #[test]
    fn free_road_accelerates_to_the_desired_speed_and_holds_it() {
        let car = TrafficVehicle::default();
        assert_eq!(car.accel_mps2(0.0, f64::INFINITY, 0.0), car.max_accel_mps2);
        assert!(
            car.accel_mps2(car.desired_speed_mps, f64::INFINITY, 0.0)
                .abs()
                < 1e-12
        );
        assert!(
            car.accel_mps2(12.0, f64::INFINITY, 0.0) < 0.0,
            "too fast slows"
        );
    }

    #[test]
    fn the_steady_state_gap_is_the_known_one() {
        // v0 = 10, v = 5: 1 - (1/2)^4 = 15/16, so s_e = (2 + 5 * 1.5) / sqrt(15/16).
        let car = TrafficVehicle {
            desired_speed_mps: 10.0,
            ..TrafficVehicle::default()
        };
        let s_e = car.equilibrium_gap_m(5.0);
        assert!((s_e - 9.5 / (15.0f64 / 16.0).sqrt()).abs() < 1e-12, "{s_e}");
        assert!((s_e - 9.8116).abs() < 1e-4, "{s_e}");
        assert!(
            car.accel_mps2(5.0, s_e, 5.0).abs() < 1e-12,
            "no acceleration there"
        );
        assert!(car.accel_mps2(5.0, s_e - 1.0, 5.0) < 0.0);
        assert!(car.accel_mps2(5.0, s_e + 1.0, 5.0) > 0.0);
        // A follower released at another gap settles at s_e behind a leader at 5 m/s.
        let (mut v, mut gap) = (5.0, 30.0);
        for _ in 0..(120.0 / STEP_S) as usize {
            let a = car.accel_mps2(v, gap, 5.0);
            v += a * STEP_S;
            gap += (5.0 - v) * STEP_S;
        }
        assert!(
            (gap - s_e).abs() < 0.05 && (v - 5.0).abs() < 0.01,
            "{gap} {v}"
        );
    }

    #[test]
    fn it_brakes_to_a_stop_behind_a_stopped_leader() {
        let car = TrafficVehicle::default();
        let (mut v, mut gap, mut hardest) = (car.desired_speed_mps, 25.0, 0.0f64);
        for _ in 0..(60.0 / STEP_S) as usize {
            let a = car.accel_mps2(v, gap, 0.0);
            hardest = hardest.min(a);
            v = (v + a * STEP_S).max(0.0);
            gap -= v * STEP_S;
            assert!(gap > 0.0, "no contact");
        }
        assert!(v < 0.01, "stopped: {v}");
        // It comes to rest at about the minimum gap, braking harder than b but within its
        // brakes (s* grows with v dv: 25 m at 8.3 m/s is a firm stop, not a crash).
        assert!((gap - car.min_gap_m).abs() < 0.3, "{gap}");
        assert!(
            hardest < -car.comfortable_decel_mps2 && hardest >= -car.max_decel_mps2,
            "{hardest}"
        );
    }

    #[test]
    fn a_bad_value_is_named() {
        let car = TrafficVehicle {
            time_headway_s: -1.0,
            ..TrafficVehicle::default()
        };
        assert!(car.invalid().unwrap().contains("time_headway_s"));
        assert_eq!(TrafficVehicle::default().invalid(), None);
        let wide = TrafficVehicle {
            width_m: 999.0,
            ..TrafficVehicle::default()
        };
        assert_eq!(
            wide.invalid().as_deref(),
            Some("width_m = 999: expected a positive number, at most 3.5")
        );
    }
}
