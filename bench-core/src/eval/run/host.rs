//! An episode host: a thread of its own that owns one worker's policy and drives that
//! worker's episodes with it, watched by the worker. The policy runs on the thread that
//! steps the simulator (no hand-over per step); the worker only wakes every so often to
//! see whether the current policy call has run past the protocol's step limit. If it has,
//! the worker records the episode as a policy failure from the snapshot the host left
//! before the call, and abandons the host: it stops the call where the engine can be
//! told to (ONNX Runtime), and otherwise (tract) the stuck thread holds up nothing and
//! ends when its call does or with the process.

use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::record::EpisodeRecord;
use crate::episode::policy::{Interrupt, Policy};

/// How a host drives one job (an episode, owned: the host's thread outlives any borrow)
/// with its policy, leaving a snapshot in the watch before each policy call; gives the
/// record and the policy's time.
pub type Drive<J> = fn(&J, &mut dyn Policy, &Watch) -> (EpisodeRecord, Duration);

/// What the watcher needs when a policy call does not return: when it started, and the
/// record the episode has if it ends there as a policy failure.
#[derive(Default)]
pub struct Watch {
    armed: Mutex<Option<(Instant, EpisodeRecord)>>,
}

impl Watch {
    /// A policy call starts; `failed_now` is the episode as it would end if the call
    /// never returned.
    pub fn arm(&self, failed_now: EpisodeRecord) {
        *self.armed.lock().unwrap_or_else(|p| p.into_inner()) = Some((Instant::now(), failed_now));
    }

    /// The call returned.
    pub fn disarm(&self) {
        *self.armed.lock().unwrap_or_else(|p| p.into_inner()) = None;
    }

    /// The failure record, if the current call has run longer than `limit`.
    fn overrun(&self, limit: Duration) -> Option<EpisodeRecord> {
        let armed = self.armed.lock().unwrap_or_else(|p| p.into_inner());
        armed
            .as_ref()
            .filter(|(started, _)| started.elapsed() > limit)
            .map(|(_, rec)| rec.clone())
    }
}

/// A host thread and the ends of its channels.
pub struct Host<J> {
    jobs: Sender<J>,
    done: Receiver<(EpisodeRecord, Duration)>,
    watch: Arc<Watch>,
    interrupt: Option<Interrupt>,
}

/// How a host's episode ended for its worker.
pub struct Hosted {
    /// The episode's record.
    pub record: EpisodeRecord,
    /// Its policy time.
    pub policy_time: Duration,
}

impl<J: Send + 'static> Host<J> {
    /// Start a host thread owning `policy`, driving each job it is given with `drive`.
    pub fn new(mut policy: Box<dyn Policy>, drive: Drive<J>) -> std::io::Result<Self> {
        let (jobs, inbox) = mpsc::channel::<J>();
        let (outbox, done) = mpsc::channel();
        let watch = Arc::new(Watch::default());
        let watched = watch.clone();
        let interrupt = policy.interrupter();
        std::thread::Builder::new()
            .name("roadtest-episode".into())
            .spawn(move || {
                for job in inbox {
                    let (rec, spent) = drive(&job, policy.as_mut(), &watched);
                    if outbox.send((rec, spent)).is_err() {
                        return;
                    }
                }
            })?;
        Ok(Self {
            jobs,
            done,
            watch,
            interrupt,
        })
    }

    /// Run `job` (`what` names it in errors) on the host, waiting for it while no policy
    /// call overruns the step `limit`.
    pub fn run(&self, job: J, limit: Duration, what: &str) -> Result<Hosted, String> {
        let gone = || format!("{what}: its thread ended without a record");
        self.jobs.send(job).map_err(|_| gone())?;
        // Looked at a few times per limit, and at least every 100 ms.
        let poll = (limit / 4).clamp(Duration::from_millis(1), Duration::from_millis(100));
        loop {
            match self.done.recv_timeout(poll) {
                Ok((record, policy_time)) => {
                    return Ok(Hosted {
                        record,
                        policy_time,
                    });
                }
                Err(RecvTimeoutError::Timeout) => {
                    if let Some(mut record) = self.watch.overrun(limit) {
                        // Its thread is abandoned either way; stopped, it stops spending a core.
                        let fate = match &self.interrupt {
                            Some(stop) => {
                                stop();
                                "stopped"
                            }
                            None => "abandoned",
                        };
                        record.failure_reason = format!(
                            "a step took longer than the step limit of {} s (limits.step_s); the policy was {fate}",
                            limit.as_secs_f64(),
                        );
                        return Ok(Hosted {
                            record,
                            policy_time: limit,
                        });
                    }
                }
                Err(RecvTimeoutError::Disconnected) => return Err(gone()),
            }
        }
    }
}
