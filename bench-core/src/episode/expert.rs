//! The expert autopilot, a privileged driver in the role of CARLA's autopilot: it
//! follows the planned route's lane centres (lane changes disabled; the route already
//! fixes the branch at every junction) with pure-pursuit steering plus a proportional
//! term on the lateral error, and a PI speed controller at a fixed 18 mph that slows
//! for the curvature ahead and stops at the route's end. In traffic it keeps its distance
//! to the car ahead on its route with IDM and waits before a junction that cars have
//! reserved. It reads only [`Observation::privileged`].

use crate::episode::policy::{Action, Inputs, Observation, Policy, PolicyError, TrafficAhead};
use crate::geom::{Point2, Pose2};
use crate::world::map::RoutePath;
use crate::world::sim::{STEP_S, VehicleSpec};
use crate::world::traffic::TrafficVehicle;

/// The paper's target speed: 18 mph.
pub const TARGET_SPEED_MPS: f64 = 18.0 * 0.44704;

/// Tuning of the expert; [`Default`] is the autopilot every protocol uses.
#[derive(Debug, Clone, PartialEq)]
pub struct ExpertConfig {
    /// Cruise speed, m/s.
    pub target_speed_mps: f64,
    /// Lateral acceleration the expert allows itself in curves.
    pub max_lateral_mps2: f64,
    /// Deceleration it plans with when slowing for a curve or the route's end.
    pub comfort_decel_mps2: f64,
    /// Shortest pure-pursuit look-ahead, metres.
    pub lookahead_min_m: f64,
    /// Look-ahead added per m/s of speed, seconds.
    pub lookahead_per_mps_s: f64,
    /// Steering (fraction of full lock) per metre of lateral error.
    pub lateral_gain_per_m: f64,
    /// Speed controller's proportional gain.
    pub speed_kp: f64,
    /// Speed controller's integral gain.
    pub speed_ki: f64,
}

impl Default for ExpertConfig {
    fn default() -> Self {
        Self {
            target_speed_mps: TARGET_SPEED_MPS,
            max_lateral_mps2: 2.0,
            comfort_decel_mps2: 1.5,
            lookahead_min_m: 3.0,
            lookahead_per_mps_s: 0.35,
            lateral_gain_per_m: 0.05,
            speed_kp: 0.35,
            speed_ki: 0.08,
        }
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct SlotState {
    speed_integral: f64,
}

/// How the expert keeps its distance in traffic: IDM with a firmer headway than the town's
/// cars (it must never be the one that hits).
fn expert_idm(desired_speed_mps: f64) -> TrafficVehicle {
    TrafficVehicle {
        desired_speed_mps: desired_speed_mps.max(0.1),
        time_headway_s: 1.5,
        min_gap_m: 3.0,
        max_accel_mps2: 1.5,
        comfortable_decel_mps2: 2.0,
        max_decel_mps2: 6.0,
        ..TrafficVehicle::default()
    }
}

/// The speed to aim for behind the traffic ahead: IDM's acceleration on the nearer of the
/// leader and the junction stop line (a stopped car), over half a second, capped by the
/// free-road speed `v_free`.
fn follow(v: f64, v_free: f64, traffic: &TrafficAhead) -> f64 {
    let stop = traffic.yield_at_m.map(|gap| (gap, 0.0));
    let nearest = [traffic.leader, stop]
        .into_iter()
        .flatten()
        .min_by(|a, b| a.0.total_cmp(&b.0));
    match nearest {
        None => v_free,
        Some((gap_m, leader_mps)) if gap_m <= 0.5 => {
            let _ = leader_mps;
            0.0
        }
        Some((gap_m, leader_mps)) => {
            let a = expert_idm(v_free).accel_mps2(v, gap_m, leader_mps);
            (v + 0.5 * a).clamp(0.0, v_free)
        }
    }
}

/// The privileged autopilot: route-following pure pursuit with a PI speed controller that slows for curves and the route's end.
pub struct Expert {
    /// Its tuning.
    pub config: ExpertConfig,
    wheelbase_m: f64,
    max_steer_rad: f64,
    slots: Vec<SlotState>,
}

impl Expert {
    /// An expert for `vehicle`.
    pub fn new(config: ExpertConfig, vehicle: &VehicleSpec) -> Self {
        Self {
            config,
            wheelbase_m: vehicle.wheelbase_m,
            max_steer_rad: vehicle.max_steer_rad(),
            slots: Vec::new(),
        }
    }

    /// The speed the expert wants at arc length `s_m`: the target, capped so that it
    /// can slow to each curve's limit (and to a stop at the route's end) in time.
    pub fn speed_limit(&self, route: &RoutePath, s_m: f64) -> f64 {
        let c = &self.config;
        let mut v = c.target_speed_mps;
        let horizon = c.target_speed_mps.powi(2) / (2.0 * c.comfort_decel_mps2) + 6.0;
        let mut d = 0.0;
        while d <= horizon {
            let k = route.max_curvature(s_m + d - 1.0, s_m + d + 3.0);
            if k > 1e-4 {
                let v_curve = (c.max_lateral_mps2 / k).sqrt();
                v = v.min((v_curve * v_curve + 2.0 * c.comfort_decel_mps2 * d).sqrt());
            }
            d += 2.0;
        }
        // Aim to stop at the very end, so the car passes the done mark still rolling.
        let remaining = route.length_m() - s_m;
        v.min((2.0 * c.comfort_decel_mps2 * remaining.max(0.0)).sqrt())
    }

    /// Steering in the internal convention (positive = left), as a fraction of full lock.
    fn steer_left(&self, route: &RoutePath, pose: &Pose2, s_m: f64, speed_mps: f64) -> f64 {
        let c = &self.config;
        let lookahead = c.lookahead_min_m + c.lookahead_per_mps_s * speed_mps;
        // Pure pursuit from the rear axle, whose path the bicycle model's curvature describes.
        let rear: Point2 = pose.from_local(-0.5 * self.wheelbase_m, 0.0);
        let rear_pose = Pose2 {
            position_m: rear,
            heading_rad: pose.heading_rad,
        };
        let target = route.pose_at(s_m - 0.5 * self.wheelbase_m + lookahead);
        let local = rear_pose.to_local(&target.position_m);
        let d2 = local.norm_squared().max(1.0);
        let curvature = 2.0 * local.y / d2;
        let delta = (curvature * self.wheelbase_m).atan();
        // The lateral-error term pulls back onto the centreline that pure pursuit cuts.
        let here = route.pose_at(s_m);
        let off = here.to_local(&pose.position_m).y;
        let correction = -c.lateral_gain_per_m * off;
        (delta / self.max_steer_rad + correction).clamp(-1.0, 1.0)
    }

    fn drive(&mut self, slot: usize, o: &Observation) -> Action {
        let p = &o.privileged;
        if self.slots.len() <= slot {
            self.slots.resize(slot + 1, SlotState::default());
        }
        let v = p.speed_mps;
        let v_free = self.speed_limit(&p.route, p.route_s_m);
        let v_want = follow(v, v_free, &p.traffic);
        let steer_left = self.steer_left(&p.route, &p.pose, p.route_s_m, v);
        let c = self.config.clone();
        let st = &mut self.slots[slot];
        let err = v_want - v;
        st.speed_integral = (st.speed_integral + err * STEP_S).clamp(-2.0, 4.0);
        // Feed-forward: rolling resistance and drag at the wanted speed.
        let feed_forward = 0.04 * (v_want / TARGET_SPEED_MPS).min(1.0);
        let u = feed_forward + c.speed_kp * err + c.speed_ki * st.speed_integral;
        let (throttle, brake) = if v_want < 0.05 && v < 0.5 {
            (0.0, 1.0)
        } else if u >= 0.0 {
            (u.min(0.75), 0.0)
        } else if err < -0.3 {
            (0.0, (-0.6 * err).min(1.0))
        } else {
            (0.0, 0.0)
        };
        Action {
            throttle: throttle as f32,
            brake: brake as f32,
            steer: crate::contract::steer_to_contract(steer_left) as f32,
        }
    }
}

impl Policy for Expert {
    fn name(&self) -> String {
        "expert".into()
    }

    fn inputs(&self) -> Inputs {
        Inputs::NONE
    }

    fn knows_route(&self) -> bool {
        true // it reads the planned route from the privileged state
    }

    fn reset(&mut self, slot: usize) {
        if let Some(s) = self.slots.get_mut(slot) {
            *s = SlotState::default();
        }
    }

    fn act(&mut self, batch: &[&Observation]) -> Result<Vec<Action>, PolicyError> {
        Ok(batch
            .iter()
            .enumerate()
            .map(|(slot, o)| self.drive(slot, o))
            .collect())
    }
}
