//! Time limits for a policy: the protocol's `[limits]` table, and the clock an episode
//! keeps of its policy's time. A step that returns over its limit, or an episode whose
//! policy time passes its own, ends as a `policy-failure` naming the limit; a step that
//! does not return at all is the episode host's to end ([`super::host`]).

use std::time::{Duration, Instant};

use serde::Deserialize;

/// The `[limits]` table: wall-clock time a policy may take. The defaults are far beyond
/// what any model that runs at all needs; they exist so that one that does not cannot
/// hold a run (or a CI job) forever.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// Seconds one step (one call of the policy) may take.
    #[serde(default = "default_step_s")]
    pub step_s: f64,
    /// Seconds of policy time one episode may take, all its steps together.
    #[serde(default = "default_episode_s")]
    pub episode_s: f64,
}

fn default_step_s() -> f64 {
    30.0
}

fn default_episode_s() -> f64 {
    1800.0
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            step_s: default_step_s(),
            episode_s: default_episode_s(),
        }
    }
}

/// The most either limit may be set to: a day.
const MAX_LIMIT_S: f64 = 86_400.0;

impl Limits {
    /// The key at fault and why, if a limit is not a positive number of seconds (at most
    /// a day), or the step's exceeds the episode's.
    pub fn invalid(&self) -> Option<(&'static str, String)> {
        for (key, v) in [
            ("limits.step_s", self.step_s),
            ("limits.episode_s", self.episode_s),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= MAX_LIMIT_S) {
                return Some((key, format!("{v} is not in (0, {MAX_LIMIT_S}] seconds")));
            }
        }
        (self.step_s > self.episode_s).then(|| {
            (
                "limits.step_s",
                format!(
                    "{} s is longer than limits.episode_s {} s",
                    self.step_s, self.episode_s
                ),
            )
        })
    }

    /// The step limit.
    pub fn step(&self) -> Duration {
        Duration::from_secs_f64(self.step_s)
    }

    /// The episode limit.
    pub fn episode(&self) -> Duration {
        Duration::from_secs_f64(self.episode_s)
    }
}

/// Policy time spent in an episode, against the step and episode limits.
#[derive(Debug, Clone, Copy)]
pub struct PolicyClock {
    spent: Duration,
    step_limit: Duration,
    episode_limit: Duration,
}

impl PolicyClock {
    /// A clock for one episode under `limits`.
    pub fn new(limits: &Limits) -> Self {
        Self {
            spent: Duration::ZERO,
            step_limit: limits.step(),
            episode_limit: limits.episode(),
        }
    }

    /// Time `step` (one policy call) and add it; the reason the episode must end, if
    /// the call took longer than the step limit or the episode's policy time is now over
    /// its limit.
    pub fn time<T>(&mut self, step: impl FnOnce() -> T) -> (T, Option<String>) {
        let t0 = Instant::now();
        let out = step();
        let took = t0.elapsed();
        self.spent += took;
        let over = if took > self.step_limit {
            Some(format!(
                "a step took {:.6} s, longer than the step limit of {} s (limits.step_s)",
                took.as_secs_f64(),
                self.step_limit.as_secs_f64()
            ))
        } else {
            (self.spent > self.episode_limit).then(|| {
                format!(
                    "the policy took {:.1} s in this episode, over the episode limit of {} s (limits.episode_s)",
                    self.spent.as_secs_f64(),
                    self.episode_limit.as_secs_f64()
                )
            })
        };
        (out, over)
    }

    /// Policy time so far.
    pub fn spent(&self) -> Duration {
        self.spent
    }
}
