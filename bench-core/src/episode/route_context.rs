//! Evaluation-time perturbations of the route context a policy reads — the inputs that
//! say where to go (`waypoints`, `route`, `command`) — for the input ablations of a
//! study: noise on every waypoint, a lag, or an input withheld. A protocol's `[perturb]`
//! table sets them (`route_noise_m`, `route_lag_frames`, `withhold`); any policy can be
//! run under them, and the expert (privileged: it reads the route itself) is unaffected.
//!
//! Noise is added to the waypoints' world positions before they are encoded, so it is
//! metres on the road whatever the encoding; the command comes from the route walk, not
//! from the points, and is never noised. A lag hands the policy the route context encoded
//! `route_lag_frames` frames earlier (relative to the pose it was encoded at, as a stale
//! message would be); a history restart (an episode, an intervention) starts the lag
//! again from the new first frame. A withheld input is zeros of its shape.

use std::borrow::Cow;
use std::collections::VecDeque;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::contract::COMMANDS;
use crate::geom::Point2;

/// The largest lag a protocol may ask for: 2 s at 20 Hz.
pub const MAX_LAG_FRAMES: usize = 40;
/// The largest per-waypoint noise a protocol may ask for, metres.
pub const MAX_NOISE_M: f64 = 10.0;

/// What to do to the route context (the default: nothing).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RouteContextPerturb {
    /// Standard deviation of Gaussian noise on each waypoint's x and y, metres.
    pub noise_std_m: f64,
    /// Frames the route context lags behind the other inputs.
    pub lag_frames: usize,
    /// `waypoints` are zeros.
    pub withhold_waypoints: bool,
    /// `route` is zeros.
    pub withhold_route: bool,
    /// `command` is zeros.
    pub withhold_command: bool,
}

impl RouteContextPerturb {
    /// Whether anything is perturbed.
    pub fn is_none(&self) -> bool {
        *self == Self::default()
    }
}

/// One frame's route context, encoded.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ContextFrame {
    /// The `waypoints` encoding (empty when not computed).
    pub waypoints: Vec<[f32; 3]>,
    /// The `route` encoding (empty when not computed).
    pub route: Vec<[f32; 3]>,
    /// The one-hot command (None when not computed).
    pub command: Option<[f32; COMMANDS]>,
}

/// The perturbation's state within one environment: its noise stream and lag queue.
#[derive(Debug, Clone)]
pub struct RouteContext {
    perturb: RouteContextPerturb,
    rng: ChaCha8Rng,
    queue: VecDeque<ContextFrame>,
}

impl RouteContext {
    /// A perturbation with its noise drawn from `seed`.
    pub fn new(perturb: RouteContextPerturb, seed: u64) -> Self {
        Self {
            perturb,
            rng: ChaCha8Rng::seed_from_u64(seed),
            queue: VecDeque::new(),
        }
    }

    /// A new episode: its own noise stream, an empty lag queue.
    pub fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.queue.clear();
    }

    /// A history restart (an intervention): the lag starts again from the next frame.
    pub fn restart(&mut self) {
        self.queue.clear();
    }

    /// `points` with the noise added (borrowed unchanged when there is none).
    pub fn noisy<'a>(&mut self, points: &'a [Point2]) -> Cow<'a, [Point2]> {
        let std = self.perturb.noise_std_m;
        if std == 0.0 {
            return Cow::Borrowed(points);
        }
        Cow::Owned(
            points
                .iter()
                .map(|p| {
                    let (dx, dy) = gaussian_pair(&mut self.rng);
                    Point2::new(p.x + std * dx, p.y + std * dy)
                })
                .collect(),
        )
    }

    /// The frame the policy reads in place of `newest`: the one `lag_frames` earlier (the
    /// oldest kept while the history is younger), with the withheld inputs zeroed.
    pub fn deliver(&mut self, newest: ContextFrame) -> ContextFrame {
        let lag = self.perturb.lag_frames;
        let mut out = if lag == 0 {
            newest
        } else {
            self.queue.push_back(newest);
            if self.queue.len() > lag + 1 {
                self.queue.pop_front();
            }
            self.queue.front().cloned().unwrap_or_default()
        };
        let p = &self.perturb;
        if p.withhold_waypoints {
            out.waypoints.iter_mut().for_each(|w| *w = [0.0; 3]);
        }
        if p.withhold_route {
            out.route.iter_mut().for_each(|w| *w = [0.0; 3]);
        }
        if p.withhold_command {
            out.command = out.command.map(|_| [0.0; COMMANDS]);
        }
        out
    }
}

/// Two independent standard normal draws (Box-Muller: the same numbers on every
/// platform, unlike a library whose algorithm may change between versions).
pub(crate) fn gaussian_pair(rng: &mut ChaCha8Rng) -> (f64, f64) {
    // 1 - u in (0, 1]: the logarithm stays finite.
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random::<f64>();
    let r = (-2.0 * u1.ln()).sqrt();
    let theta = std::f64::consts::TAU * u2;
    (r * theta.cos(), r * theta.sin())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(i: f32) -> ContextFrame {
        ContextFrame {
            waypoints: vec![[i, 0.5, 1.0]; 2],
            route: vec![[i, -0.5, 1.0]; 2],
            command: Some([i, 0.0, 0.0, 1.0]),
        }
    }

    #[test]
    fn no_perturbation_passes_every_frame_through() {
        let mut c = RouteContext::new(RouteContextPerturb::default(), 1);
        assert!(RouteContextPerturb::default().is_none());
        for i in 0..5 {
            assert_eq!(c.deliver(frame(i as f32)), frame(i as f32));
        }
        let pts = [Point2::new(1.0, 2.0)];
        assert!(matches!(c.noisy(&pts), Cow::Borrowed(_)));
    }

    #[test]
    fn a_lag_of_two_delivers_the_frame_two_before_and_restarts_with_the_history() {
        let p = RouteContextPerturb {
            lag_frames: 2,
            ..Default::default()
        };
        let mut c = RouteContext::new(p, 1);
        // Frames 0, 1 are younger than the lag: the oldest kept (frame 0) is delivered.
        let got: Vec<f32> = (0..6)
            .map(|i| c.deliver(frame(i as f32)).waypoints[0][0])
            .collect();
        assert_eq!(got, [0.0, 0.0, 0.0, 1.0, 2.0, 3.0]);
        c.restart();
        assert_eq!(c.deliver(frame(10.0)), frame(10.0));
        assert_eq!(c.deliver(frame(11.0)), frame(10.0));
    }

    #[test]
    fn withheld_inputs_are_zeros_of_their_shape_and_the_others_untouched() {
        let p = RouteContextPerturb {
            withhold_route: true,
            withhold_command: true,
            ..Default::default()
        };
        let mut c = RouteContext::new(p, 1);
        let out = c.deliver(frame(3.0));
        assert_eq!(out.waypoints, frame(3.0).waypoints);
        assert_eq!(out.route, vec![[0.0; 3]; 2]);
        assert_eq!(out.command, Some([0.0; COMMANDS]));
        // An input that was not computed stays absent.
        let mut none = frame(1.0);
        none.command = None;
        assert_eq!(c.deliver(none).command, None);
    }

    #[test]
    fn noise_has_the_asked_spread_and_is_the_same_for_the_same_seed() {
        let p = RouteContextPerturb {
            noise_std_m: 0.5,
            ..Default::default()
        };
        let pts = vec![Point2::new(10.0, -4.0); 20_000];
        let mut a = RouteContext::new(p.clone(), 7);
        let noisy = a.noisy(&pts).into_owned();
        let dx: Vec<f64> = noisy.iter().map(|q| q.x - 10.0).collect();
        let dy: Vec<f64> = noisy.iter().map(|q| q.y + 4.0).collect();
        for d in [&dx, &dy] {
            let n = d.len() as f64;
            let mean = d.iter().sum::<f64>() / n;
            let sd = (d.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
            assert!(mean.abs() < 0.02, "mean {mean}");
            assert!((sd - 0.5).abs() < 0.02, "sd {sd}");
        }
        let mut b = RouteContext::new(p.clone(), 7);
        assert_eq!(b.noisy(&pts).into_owned(), noisy);
        let mut c = RouteContext::new(p, 8);
        assert_ne!(c.noisy(&pts).into_owned(), noisy);
    }
}
