//! A policy made worse on purpose (`evaluate --degrade`): white noise on its steering and
//! a delay before its commands reach the car. It answers "would this test notice a worse
//! policy?" — how often a lane flags a policy whose success dropped by a known amount —
//! without training one. The degradation is part of what acts, so a run records it with
//! the policy (`run.toml` `[policy] degrade`), never in the protocol.

use std::collections::VecDeque;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::policy::{Action, Inputs, Interrupt, Observation, Policy, PolicyError};
use super::route_context::gaussian_pair;

/// The largest steering noise accepted (steer is in [-1, 1]).
pub const MAX_STEER_NOISE_STD: f64 = 1.0;
/// The longest command delay accepted, steps (2 s at 20 Hz).
pub const MAX_LAG_STEPS: usize = 40;

/// How a policy is degraded; [`Degrade::parse`] reads `steer_noise_std=0.1,lag_steps=2,seed=3`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Degrade {
    /// Standard deviation of the Gaussian noise added to each step's steering command.
    pub steer_noise_std: f64,
    /// Steps each command waits before it acts (0: none).
    pub lag_steps: usize,
    /// Picks the noise: the same seed gives the same noise in every episode, whatever
    /// the jobs or shards; another seed, another draw of the same degradation.
    pub seed: u64,
}

impl Degrade {
    /// Parse `KEY=VALUE,...` (keys `steer_noise_std`, `lag_steps`, `seed`); an error says
    /// which key and what was expected.
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut d = Self::default();
        for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (key, value) = part
                .split_once('=')
                .ok_or_else(|| format!("{part:?}: expected KEY=VALUE"))?;
            let (key, value) = (key.trim(), value.trim());
            match key {
                "steer_noise_std" => {
                    d.steer_noise_std = value
                        .parse::<f64>()
                        .ok()
                        .filter(|v| (0.0..=MAX_STEER_NOISE_STD).contains(v))
                        .ok_or_else(|| {
                            format!(
                                "steer_noise_std = {value:?} is not in [0, {MAX_STEER_NOISE_STD}]"
                            )
                        })?;
                }
                "lag_steps" => {
                    d.lag_steps = value
                        .parse::<usize>()
                        .ok()
                        .filter(|v| *v <= MAX_LAG_STEPS)
                        .ok_or_else(|| {
                            format!("lag_steps = {value:?} is not in 0..={MAX_LAG_STEPS} steps")
                        })?;
                }
                "seed" => {
                    d.seed = value
                        .parse::<u64>()
                        .map_err(|_| format!("seed = {value:?} is not a whole number >= 0"))?;
                }
                other => {
                    return Err(format!(
                        "unknown key {other:?}: expected steer_noise_std, lag_steps or seed"
                    ));
                }
            }
        }
        if d.is_none() {
            return Err(format!(
                "{text:?} degrades nothing: give steer_noise_std > 0 or lag_steps > 0"
            ));
        }
        Ok(d)
    }

    /// Whether nothing is degraded.
    pub fn is_none(&self) -> bool {
        self.steer_noise_std == 0.0 && self.lag_steps == 0
    }

    /// The canonical text `run.toml` records (the same degradation reads the same).
    pub fn label(&self) -> String {
        format!(
            "steer_noise_std={},lag_steps={},seed={}",
            self.steer_noise_std, self.lag_steps, self.seed
        )
    }
}

/// `inner` with its commands degraded as `degrade` says.
pub struct Degraded {
    inner: Box<dyn Policy>,
    degrade: Degrade,
    rng: ChaCha8Rng,
    /// Commands not yet acting, oldest first (`lag_steps` of them once full).
    queue: VecDeque<Action>,
    spare: Option<f64>,
}

impl Degraded {
    /// Wrap `inner`.
    pub fn new(inner: Box<dyn Policy>, degrade: Degrade) -> Self {
        Self {
            inner,
            degrade,
            rng: ChaCha8Rng::seed_from_u64(degrade.seed),
            queue: VecDeque::new(),
            spare: None,
        }
    }

    fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let (a, b) = gaussian_pair(&mut self.rng);
        self.spare = Some(b);
        a
    }

    fn degrade(&mut self, mut action: Action) -> Action {
        if self.degrade.steer_noise_std > 0.0 {
            let z = self.normal();
            action.steer += (self.degrade.steer_noise_std * z) as f32;
        }
        if self.degrade.lag_steps == 0 {
            return action;
        }
        self.queue.push_back(action);
        if self.queue.len() <= self.degrade.lag_steps {
            // Before the first command arrives the car gets none: coast.
            return Action::default();
        }
        self.queue.pop_front().unwrap_or_default()
    }
}

impl Policy for Degraded {
    fn name(&self) -> String {
        format!("{} ({})", self.inner.name(), self.degrade.label())
    }
    fn inputs(&self) -> Inputs {
        self.inner.inputs()
    }
    fn knows_route(&self) -> bool {
        self.inner.knows_route()
    }
    fn history_k(&self) -> usize {
        self.inner.history_k()
    }
    fn start_episode(&mut self, episode_seed: u64) {
        // The noise of an episode follows from it alone, never from which worker or
        // which earlier episodes this instance drove.
        self.rng = ChaCha8Rng::seed_from_u64(episode_seed ^ self.degrade.seed.rotate_left(17));
        self.spare = None;
        self.queue.clear();
        self.inner.start_episode(episode_seed);
    }
    fn reset(&mut self, slot: usize) {
        // An intervention puts the car back at rest: commands in flight are dropped.
        self.queue.clear();
        self.inner.reset(slot);
    }
    fn act(&mut self, batch: &[&Observation]) -> Result<Vec<Action>, PolicyError> {
        let actions = self.inner.act(batch)?;
        Ok(actions.into_iter().map(|a| self.degrade(a)).collect())
    }
    fn interrupter(&self) -> Option<Interrupt> {
        self.inner.interrupter()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Never asked to act: the tests feed [`Degraded::degrade`] directly.
    struct Idle;
    impl Policy for Idle {
        fn name(&self) -> String {
            "idle".into()
        }
        fn inputs(&self) -> Inputs {
            Inputs::NONE
        }
        fn reset(&mut self, _: usize) {}
        fn act(&mut self, _: &[&Observation]) -> Result<Vec<Action>, PolicyError> {
            unreachable!("the tests call degrade()")
        }
    }

    fn degraded(spec: &str) -> Degraded {
        Degraded::new(Box::new(Idle), Degrade::parse(spec).unwrap())
    }

    /// The steering passed on over `n` steps of a policy that always steers `steer`.
    fn steers(p: &mut Degraded, steer: f32, n: usize) -> Vec<f32> {
        let a = Action {
            throttle: 0.5,
            brake: 0.0,
            steer,
        };
        (0..n).map(|_| p.degrade(a).steer).collect()
    }

    #[test]
    fn specs_parse_and_bad_ones_name_the_key() {
        let d = Degrade::parse("steer_noise_std=0.2, lag_steps=3,seed=7").unwrap();
        assert_eq!(
            d,
            Degrade {
                steer_noise_std: 0.2,
                lag_steps: 3,
                seed: 7
            }
        );
        assert_eq!(Degrade::parse(&d.label()).unwrap(), d);
        for (bad, names) in [
            ("steer_noise_std=-1", "steer_noise_std"),
            ("steer_noise_std=nan", "steer_noise_std"),
            ("lag_steps=41", "lag_steps"),
            ("seed=-3,lag_steps=1", "seed"),
            ("gain=2", "gain"),
            ("lag_steps", "KEY=VALUE"),
            ("seed=4", "degrades nothing"),
        ] {
            let e = Degrade::parse(bad).unwrap_err();
            assert!(e.contains(names), "{bad}: {e}");
        }
    }

    #[test]
    fn lag_delays_commands_by_whole_steps_and_restarts_at_rest() {
        let mut p = degraded("lag_steps=2");
        p.start_episode(1);
        assert_eq!(steers(&mut p, 0.3, 4), [0.0, 0.0, 0.3, 0.3]);
        p.reset(0);
        assert_eq!(steers(&mut p, 0.3, 3), [0.0, 0.0, 0.3]);
    }

    #[test]
    fn noise_has_its_spread_and_follows_the_episode_alone() {
        let mut p = degraded("steer_noise_std=0.1,seed=5");
        p.start_episode(42);
        let a = steers(&mut p, 0.0, 4000);
        let mean = a.iter().map(|&x| x as f64).sum::<f64>() / a.len() as f64;
        let var = a.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / a.len() as f64;
        assert!(
            mean.abs() < 0.01 && (var.sqrt() - 0.1).abs() < 0.005,
            "{mean} {var}"
        );
        // Another episode first, then 42 again: the same noise.
        p.start_episode(7);
        let other = steers(&mut p, 0.0, 10);
        p.start_episode(42);
        assert_eq!(steers(&mut p, 0.0, 4000), a);
        assert_ne!(other[..], a[..10]);
        // Another seed, another draw of the same spread.
        let mut q = degraded("steer_noise_std=0.1,seed=6");
        q.start_episode(42);
        assert_ne!(steers(&mut q, 0.0, 10)[..], a[..10]);
    }
}
