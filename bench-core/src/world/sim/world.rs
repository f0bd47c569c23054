//! One episode's physics: the ego sedan as a rapier3d rigid body driven by rapier's
//! ray-cast vehicle controller, on a flat ground slab (z = 0) that extends past the
//! map, so a car that leaves the road keeps driving beside it, among the scene's props
//! as static colliders. Built fresh for every episode, so an episode's trajectory
//! depends only on its own inputs, never on what a worker ran before.

use std::collections::BTreeSet;
use std::sync::Arc;

use rapier3d::control::{DynamicRayCastVehicleController, WheelTuning};
use rapier3d::prelude::*;

use super::VehicleSpec;
use crate::geom::{Frame3, Matrix3, Point2, Pose2, Vector2, Vector3};
use crate::world::scene::{PropKind, Scene};

/// The simulation step (20 Hz, synchronous), and physics substeps per step.
pub const STEP_S: f64 = 0.05;
/// Physics substeps per 50 ms step.
pub const PHYSICS_SUBSTEPS: usize = 4;

/// Actuator commands in the internal convention: steer positive = LEFT. The contract's
/// actions (steer positive = right) are converted in [`crate::contract`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Control {
    /// Throttle in [0, 1].
    pub throttle: f64,
    /// Brake in [0, 1].
    pub brake: f64,
    /// Steering in [-1, 1], positive to the left.
    pub steer_left: f64,
}

/// Kinematic state of the ego vehicle after a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleState {
    /// Vehicle centre on the ground and heading.
    pub pose: Pose2,
    /// The vehicle frame: origin on the ground below the centre of mass, axes of the body.
    pub frame: Frame3,
    /// Velocity of the centre, m/s.
    pub velocity_mps: Vector2,
    /// Acceleration of the centre, m/s^2.
    pub acceleration_mps2: Vector2,
    /// Yaw rate, rad/s, counter-clockwise.
    pub yaw_rate_rad_s: f64,
    /// Speed, m/s.
    pub speed_mps: f64,
}

/// What happened during a step.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepEvents {
    /// Props the body started touching this step (index into `Scene::props`, kind).
    pub collisions: Vec<(usize, PropKind)>,
    /// Other vehicles the body started touching this step.
    pub vehicle_collisions: Vec<VehicleCollision>,
}

/// A contact start between the ego and another vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleCollision {
    /// Which car (index into the traffic's cars).
    pub car: usize,
    /// Who drove into whom.
    pub striker: Striker,
}

/// Who drove into whom, from the closing speeds at the contact's start: each vehicle's
/// velocity along the line towards the other; the faster closer struck.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Striker {
    /// The ego drove into the car (a car ahead, one it turned into).
    Ego,
    /// The car drove into the ego.
    Car,
}

/// Another vehicle's body where the traffic puts it at the end of the coming step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarPlacement {
    /// Centre on the ground and heading.
    pub pose: Pose2,
    /// Speed along the heading, m/s.
    pub speed_mps: f64,
}

/// The body of the other vehicles: a box, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarBody {
    /// Half the length.
    pub half_length_m: f64,
    /// Half the width.
    pub half_width_m: f64,
    /// Height of the box's bottom above the ground.
    pub bottom_m: f64,
    /// Height of its top.
    pub top_m: f64,
}

/// One car's kinematic body and the step it is moving through.
#[derive(Debug, Clone)]
struct Car {
    body: RigidBodyHandle,
    from: Pose2,
    to: CarPlacement,
}

/// One episode's rapier3d world: the ego vehicle (ray-cast wheels) on flat ground among the scene's static props.
pub struct World {
    scene: Arc<Scene>,
    spec: VehicleSpec,
    phys: PhysicsWorld,
    chassis: RigidBodyHandle,
    body_collider: ColliderHandle,
    vehicle: DynamicRayCastVehicleController,
    touching: BTreeSet<u32>,
    last_velocity: Vector2,
    acceleration: Vector2,
    car_body: Option<CarBody>,
    cars: Vec<Car>,
    touching_cars: BTreeSet<u32>,
}

const GROUND_USER_DATA: u128 = 0;
/// A car's collider carries this bit and its index.
const CAR_USER_DATA: u128 = 1 << 64;

fn v3(v: Vector) -> Vector3 {
    Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// The ground (the map's extent and 500 m around it) and every prop's boxes as fixed
/// colliders, in the scene's order (a prop's collider carries its index + 1).
fn insert_scene(phys: &mut PhysicsWorld, scene: &Scene) {
    let (lo, hi) = scene.map.bounds();
    let centre = Point2::new(0.5 * (lo.x + hi.x), 0.5 * (lo.y + hi.y));
    let half = 0.5 * (hi - lo) + Vector2::new(500.0, 500.0);
    phys.insert_collider(
        ColliderBuilder::cuboid(half.x as f32, half.y as f32, 1.0)
            .translation(Vector::new(centre.x as f32, centre.y as f32, -1.0))
            .friction(1.0)
            .user_data(GROUND_USER_DATA),
        None,
    );
    for (i, prop) in scene.props.iter().enumerate() {
        for b in &prop.boxes {
            let half_h = 0.5 * (b.top_m - b.bottom_m);
            phys.insert_collider(
                ColliderBuilder::cuboid(
                    b.half_length_m as f32,
                    b.half_width_m as f32,
                    half_h as f32,
                )
                .translation(Vector::new(
                    b.center_m.x as f32,
                    b.center_m.y as f32,
                    (b.bottom_m + half_h) as f32,
                ))
                .rotation(Vector::new(0.0, 0.0, b.heading_rad as f32))
                .friction(0.6)
                .user_data(i as u128 + 1),
                None,
            );
        }
    }
}

/// The four wheels of `s` on the ray-cast vehicle, with their suspension and tyres.
fn add_wheels(vehicle: &mut DynamicRayCastVehicleController, s: &VehicleSpec) {
    let m = s.mass_kg;
    let tuning = WheelTuning {
        suspension_stiffness: s.suspension_stiffness as f32,
        suspension_compression: s.suspension_compression as f32,
        suspension_damping: s.suspension_relaxation as f32,
        max_suspension_travel: s.suspension_travel_m as f32,
        side_friction_stiffness: s.tyre_side_stiffness as f32,
        friction_slip: s.tyre_friction as f32,
        max_suspension_force: (4.0 * m * 9.81) as f32,
    };
    // Hard points sit where a rest-length suspension puts the wheel on the ground
    // with the static sag taken up.
    let sag = 9.81 / (4.0 * s.suspension_stiffness);
    let hard_z = s.wheel_radius_m + s.suspension_rest_m - sag - s.cg_height_m;
    for (fx, fy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
        vehicle.add_wheel(
            Vector::new(
                (0.5 * fx * s.wheelbase_m) as f32,
                (0.5 * fy * s.track_m) as f32,
                hard_z as f32,
            ),
            Vector::new(0.0, 0.0, -1.0),
            Vector::new(0.0, -1.0, 0.0),
            s.suspension_rest_m as f32,
            s.wheel_radius_m as f32,
            &tuning,
        );
    }
}

impl World {
    /// A world with the vehicle resting at `start` (on the ground, level) and moving
    /// forward at `speed_mps`.
    pub fn new(scene: Arc<Scene>, spec: &VehicleSpec, start: &Pose2, speed_mps: f64) -> Self {
        let mut phys = PhysicsWorld::new();
        phys.gravity = Vector::new(0.0, 0.0, -9.81);
        phys.integration_parameters.dt = (STEP_S / PHYSICS_SUBSTEPS as f64) as f32;
        insert_scene(&mut phys, &scene);
        let s = spec;
        let (l, w, h) = (s.length_m, s.width_m, s.height_m);
        let m = s.mass_kg;
        let inertia = Vector::new(
            (m / 12.0 * (w * w + h * h)) as f32,
            (m / 12.0 * (l * l + h * h)) as f32,
            (m / 12.0 * (l * l + w * w)) as f32,
        );
        let (c, sn) = (start.heading_rad.cos(), start.heading_rad.sin());
        let body = RigidBodyBuilder::dynamic()
            .translation(Vector::new(
                start.position_m.x as f32,
                start.position_m.y as f32,
                s.cg_height_m as f32,
            ))
            .rotation(Vector::new(0.0, 0.0, start.heading_rad as f32))
            .linvel(Vector::new(
                (speed_mps * c) as f32,
                (speed_mps * sn) as f32,
                0.0,
            ))
            .additional_mass_properties(MassProperties::new(Vector::ZERO, m as f32, inertia))
            .can_sleep(false);
        // Body box from the clearance to the roof, relative to the centre of mass.
        let box_mid = s.ground_clearance_m + 0.5 * h - s.cg_height_m;
        let (chassis, body_collider) = phys.insert(
            body,
            ColliderBuilder::cuboid((0.5 * l) as f32, (0.5 * w) as f32, (0.5 * h) as f32)
                .translation(Vector::new(0.0, 0.0, box_mid as f32))
                .density(0.0)
                .friction(0.5),
        );
        let mut vehicle = DynamicRayCastVehicleController::new(chassis);
        vehicle.index_up_axis = 2;
        vehicle.index_forward_axis = 0;
        add_wheels(&mut vehicle, s);
        let v0 = Vector2::new(speed_mps * c, speed_mps * sn);
        Self {
            scene,
            spec: spec.clone(),
            phys,
            chassis,
            body_collider,
            vehicle,
            touching: BTreeSet::new(),
            last_velocity: v0,
            acceleration: Vector2::zeros(),
            car_body: None,
            cars: Vec::new(),
            touching_cars: BTreeSet::new(),
        }
    }

    /// Where the other vehicles will be at the end of the next step (their bodies move
    /// there through its substeps). The first call places them.
    pub fn move_cars(&mut self, body: &CarBody, to: &[CarPlacement]) {
        if self.cars.len() != to.len() || self.car_body != Some(*body) {
            for c in self.cars.drain(..) {
                self.phys.remove_body(c.body);
            }
            self.car_body = Some(*body);
            let half_h = 0.5 * (body.top_m - body.bottom_m);
            for (i, p) in to.iter().enumerate() {
                let rb = RigidBodyBuilder::kinematic_position_based()
                    .pose(pose3(&p.pose, body.bottom_m + half_h));
                let collider = ColliderBuilder::cuboid(
                    body.half_length_m as f32,
                    body.half_width_m as f32,
                    half_h as f32,
                )
                .friction(0.5)
                .user_data(CAR_USER_DATA | i as u128);
                let (handle, _) = self.phys.insert(rb, collider);
                self.cars.push(Car {
                    body: handle,
                    from: p.pose,
                    to: *p,
                });
            }
            return;
        }
        for (c, p) in self.cars.iter_mut().zip(to) {
            c.from = c.to.pose;
            c.to = *p;
        }
    }

    /// The scene the world was built from.
    pub fn scene(&self) -> &Arc<Scene> {
        &self.scene
    }

    /// Advance one 50 ms step under `control` (each command clamped to its range; a
    /// non-finite command counts as zero).
    pub fn step(&mut self, control: &Control) -> StepEvents {
        let finite = |v: f64, lo: f64, hi: f64| if v.is_finite() { v.clamp(lo, hi) } else { 0.0 };
        let throttle = finite(control.throttle, 0.0, 1.0);
        let brake = finite(control.brake, 0.0, 1.0);
        let steer = finite(control.steer_left, -1.0, 1.0) * self.spec.max_steer_rad();
        let dt = STEP_S / PHYSICS_SUBSTEPS as f64;
        let s = &self.spec;
        let drive = (throttle * s.max_engine_force_n - s.rolling_resistance_n).max(0.0);
        let brake_impulse =
            ((brake * s.max_brake_force_n + s.rolling_resistance_n) * dt / 4.0) as f32;
        for (k, wheel) in self.vehicle.wheels_mut().iter_mut().enumerate() {
            let front = k < 2;
            wheel.steering = if front { steer as f32 } else { 0.0 };
            wheel.engine_force = if front && drive > 0.0 {
                (0.5 * drive) as f32
            } else {
                0.0
            };
            wheel.brake = brake_impulse;
        }
        let drag_c = s.drag_n_per_mps2;
        let mut events = StepEvents::default();
        for k in 0..PHYSICS_SUBSTEPS {
            if let Some(body) = self.car_body {
                let t = (k + 1) as f64 / PHYSICS_SUBSTEPS as f64;
                let z = 0.5 * (body.bottom_m + body.top_m);
                for c in &self.cars {
                    let at = lerp_pose(&c.from, &c.to.pose, t);
                    self.phys.bodies[c.body].set_next_kinematic_position(pose3(&at, z));
                }
            }
            let body = &mut self.phys.bodies[self.chassis];
            let v = body.linvel();
            let drag = -v * v.length() * (drag_c * dt) as f32;
            body.apply_impulse(Vector::new(drag.x, drag.y, 0.0), true);
            let filter = QueryFilter::default().exclude_rigid_body(self.chassis);
            let queries = self.phys.broad_phase.as_query_pipeline_mut(
                self.phys.narrow_phase.query_dispatcher(),
                &mut self.phys.bodies,
                &mut self.phys.colliders,
                filter,
            );
            self.vehicle.update_vehicle(dt as f32, queries);
            self.phys.step();
            self.collect_contacts(&mut events);
        }
        let v = self.phys.bodies[self.chassis].linvel();
        let velocity = Vector2::new(v.x as f64, v.y as f64);
        self.acceleration = (velocity - self.last_velocity) / STEP_S;
        self.last_velocity = velocity;
        events
    }

    fn collect_contacts(&mut self, events: &mut StepEvents) {
        let mut now = BTreeSet::new();
        let mut cars_now = BTreeSet::new();
        for pair in self
            .phys
            .narrow_phase
            .contact_pairs_with(self.body_collider)
        {
            if !pair.has_any_active_contact() {
                continue;
            }
            let other = if pair.collider1 == self.body_collider {
                pair.collider2
            } else {
                pair.collider1
            };
            let data = self.phys.colliders[other].user_data;
            if data & CAR_USER_DATA != 0 {
                cars_now.insert((data & !CAR_USER_DATA) as u32);
            } else if data != GROUND_USER_DATA {
                now.insert((data - 1) as u32);
            }
        }
        for &c in cars_now.difference(&self.touching_cars) {
            if !events
                .vehicle_collisions
                .iter()
                .any(|v| v.car == c as usize)
            {
                let striker = self.striker(c as usize);
                events.vehicle_collisions.push(VehicleCollision {
                    car: c as usize,
                    striker,
                });
            }
        }
        self.touching_cars = cars_now;
        for &p in now.difference(&self.touching) {
            let kind = self.scene.props[p as usize].kind;
            if !events.collisions.iter().any(|&(q, _)| q == p as usize) {
                events.collisions.push((p as usize, kind));
            }
        }
        self.touching = now;
    }

    /// Who struck whom as the ego touches car `c`.
    fn striker(&self, c: usize) -> Striker {
        let body = &self.phys.bodies[self.chassis];
        let ego_at = Point2::new(body.translation().x as f64, body.translation().y as f64);
        let ego_v = {
            let v = body.linvel();
            Vector2::new(v.x as f64, v.y as f64)
        };
        let car = &self.cars[c].to;
        let car_v =
            Vector2::new(car.pose.heading_rad.cos(), car.pose.heading_rad.sin()) * car.speed_mps;
        let u = (car.pose.position_m - ego_at)
            .try_normalize(1e-9)
            .unwrap_or(Vector2::x());
        if ego_v.dot(&u) >= car_v.dot(&-u) {
            Striker::Ego
        } else {
            Striker::Car
        }
    }

    /// Whether the body touches any prop or vehicle right now.
    pub fn in_contact(&self) -> bool {
        !self.touching.is_empty() || !self.touching_cars.is_empty()
    }

    /// The vehicle's state now.
    pub fn state(&self) -> VehicleState {
        let body = &self.phys.bodies[self.chassis];
        let pose = body.position();
        let rot = pose.rotation;
        let (ax, ay, az) = (
            v3(rot * Vector::X),
            v3(rot * Vector::Y),
            v3(rot * Vector::Z),
        );
        let axes = Matrix3::from_columns(&[ax, ay, az]);
        let com = v3(pose.translation);
        let ground_origin = com - az * self.spec.cg_height_m;
        let heading = ax.y.atan2(ax.x);
        let velocity = self.last_velocity;
        VehicleState {
            pose: Pose2 {
                position_m: Point2::new(com.x, com.y),
                heading_rad: heading,
            },
            frame: Frame3 {
                origin_m: ground_origin,
                axes,
            },
            velocity_mps: velocity,
            acceleration_mps2: self.acceleration,
            yaw_rate_rad_s: body.angvel().z as f64,
            speed_mps: velocity.norm(),
        }
    }

    /// Put the car back at `pose`, at rest or moving at `speed_mps` (a safety driver's
    /// intervention). Contacts are forgotten, so touching a prop again counts anew.
    pub fn teleport(&mut self, pose: &Pose2, speed_mps: f64) {
        let scene = self.scene.clone();
        let cars: Vec<CarPlacement> = self.cars.iter().map(|c| c.to).collect();
        let body = self.car_body;
        *self = World::new(scene, &self.spec.clone(), pose, speed_mps);
        if let Some(body) = body {
            self.move_cars(&body, &cars);
        }
    }
}

/// A rapier pose on the ground plane at height `z_m`.
fn pose3(p: &Pose2, z_m: f64) -> Pose {
    Pose::from_parts(
        Vector::new(p.position_m.x as f32, p.position_m.y as f32, z_m as f32),
        Rotation::from_rotation_z(p.heading_rad as f32),
    )
}

/// The pose a fraction `t` of the way from `a` to `b` (heading the short way round).
fn lerp_pose(a: &Pose2, b: &Pose2, t: f64) -> Pose2 {
    let turn = crate::geom::wrap_angle_rad(b.heading_rad - a.heading_rad);
    Pose2 {
        position_m: a.position_m + (b.position_m - a.position_m) * t,
        heading_rad: a.heading_rad + turn * t,
    }
}
