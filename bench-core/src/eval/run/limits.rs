//! Time limits for a policy: the protocol's `[limits]` table, and [`Guarded`], a policy
//! run on a thread of its own so that a step that overruns its limit ends the episode (a
//! `policy-failure` naming the limit) instead of hanging the run.
//!
//! An inference engine stuck in a model (an ONNX `Loop` of 10^15 iterations, say) cannot
//! be interrupted from outside; its thread is abandoned instead. It holds up nothing
//! after that, and ends when its step does or with the process.

use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::time::{Duration, Instant};

use serde::Deserialize;

use crate::episode::policy::{Action, Inputs, Observation, Policy, PolicyError};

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

enum Request {
    Act(Vec<Observation>),
    Reset(usize),
}

/// The actions, and the observations' buffers back for the next step.
type Reply = (Result<Vec<Action>, PolicyError>, Vec<Observation>);

/// A policy on its own thread, each step waited for at most the step limit.
pub struct Guarded {
    name: String,
    inputs: Inputs,
    knows_route: bool,
    history_k: usize,
    /// None once a step overran: the thread is abandoned.
    requests: Option<Sender<Request>>,
    replies: Receiver<Reply>,
    step_limit: Duration,
    /// The last step's observation buffers, refilled in place.
    spare: Vec<Observation>,
}

impl Guarded {
    /// Move `policy` onto a thread of its own; each step may take `step_limit`.
    pub fn new(policy: Box<dyn Policy>, step_limit: Duration) -> std::io::Result<Self> {
        let (name, inputs, knows_route, history_k) = (
            policy.name(),
            policy.inputs(),
            policy.knows_route(),
            policy.history_k(),
        );
        let (requests, work) = mpsc::channel::<Request>();
        let (answer, replies) = mpsc::channel::<Reply>();
        std::thread::Builder::new()
            .name("roadtest-policy".into())
            .spawn(move || serve(policy, &work, &answer))?;
        Ok(Self {
            name,
            inputs,
            knows_route,
            history_k,
            requests: Some(requests),
            replies,
            step_limit,
            spare: Vec::new(),
        })
    }
}

/// The policy's thread: one reply per `Act`, until the guard is dropped.
fn serve(mut policy: Box<dyn Policy>, work: &Receiver<Request>, answer: &Sender<Reply>) {
    for request in work {
        match request {
            Request::Reset(slot) => policy.reset(slot),
            Request::Act(batch) => {
                let refs: Vec<&Observation> = batch.iter().collect();
                let acted =
                    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| policy.act(&refs)));
                let actions = acted.unwrap_or_else(|panic| {
                    Err(PolicyError::Failed(format!(
                        "the policy panicked: {}",
                        crate::panic_text(&*panic)
                    )))
                });
                if answer.send((actions, batch)).is_err() {
                    return;
                }
            }
        }
    }
}

impl Policy for Guarded {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn inputs(&self) -> Inputs {
        self.inputs
    }

    fn knows_route(&self) -> bool {
        self.knows_route
    }

    fn history_k(&self) -> usize {
        self.history_k
    }

    fn reset(&mut self, slot: usize) {
        if let Some(requests) = &self.requests {
            let _ = requests.send(Request::Reset(slot));
        }
    }

    fn act(&mut self, batch: &[&Observation]) -> Result<Vec<Action>, PolicyError> {
        let gone = || PolicyError::Failed("the policy's thread has ended".into());
        let requests = self.requests.as_ref().ok_or_else(gone)?;
        let mut owned = std::mem::take(&mut self.spare);
        owned.truncate(batch.len());
        for (i, o) in batch.iter().enumerate() {
            match owned.get_mut(i) {
                Some(kept) => kept.clone_from(o),
                None => owned.push((*o).clone()),
            }
        }
        requests.send(Request::Act(owned)).map_err(|_| gone())?;
        match self.replies.recv_timeout(self.step_limit) {
            Ok((actions, buffers)) => {
                self.spare = buffers;
                actions
            }
            Err(RecvTimeoutError::Timeout) => {
                self.requests = None;
                Err(PolicyError::Failed(format!(
                    "a step took longer than the step limit of {} s (limits.step_s); the policy was abandoned",
                    self.step_limit.as_secs_f64()
                )))
            }
            Err(RecvTimeoutError::Disconnected) => Err(gone()),
        }
    }
}

/// Policy time spent in an episode, against the episode limit.
#[derive(Debug, Clone, Copy)]
pub struct PolicyClock {
    spent: Duration,
    limit: Duration,
}

impl PolicyClock {
    /// A clock for one episode under `limits`.
    pub fn new(limits: &Limits) -> Self {
        Self {
            spent: Duration::ZERO,
            limit: limits.episode(),
        }
    }

    /// Time `step` (one policy call) and add it; the reason the episode must end, if
    /// its policy time is now over the limit.
    pub fn time<T>(&mut self, step: impl FnOnce() -> T) -> (T, Option<String>) {
        let t0 = Instant::now();
        let out = step();
        self.spent += t0.elapsed();
        let over = (self.spent > self.limit).then(|| {
            format!(
                "the policy took {:.1} s in this episode, over the episode limit of {} s (limits.episode_s)",
                self.spent.as_secs_f64(),
                self.limit.as_secs_f64()
            )
        });
        (out, over)
    }

    /// Policy time so far.
    pub fn spent(&self) -> Duration {
        self.spent
    }
}
