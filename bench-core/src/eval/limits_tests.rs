//! A policy's time limits: a step that never ends, and a policy far slower than its
//! episode may take, each end their episode as a policy failure naming the limit, and
//! the run goes on to its end.

use std::sync::Mutex;
use std::time::{Duration, Instant};

use super::tests::{ROUTES, town};
use super::*;
use crate::episode::policy::{Action, Inputs, Observation, Policy, PolicyError};
use crate::world::sim::VehicleSpec;

/// Drives gently on; from step `from` each step sleeps `ms`.
struct Sleeper {
    ms: u64,
    from: usize,
    steps: usize,
}

impl Policy for Sleeper {
    fn name(&self) -> String {
        "sleeper".into()
    }
    fn inputs(&self) -> Inputs {
        Inputs::default()
    }
    fn reset(&mut self, _slot: usize) {}
    fn act(&mut self, batch: &[&Observation]) -> Result<Vec<Action>, PolicyError> {
        self.steps += 1;
        if self.steps > self.from {
            std::thread::sleep(Duration::from_millis(self.ms));
        }
        let a = Action {
            throttle: 0.3,
            brake: 0.0,
            steer: 0.0,
        };
        Ok(vec![a; batch.len()])
    }
}

fn run(protocol: &Protocol, policy: impl Fn() -> Sleeper + Sync) -> Vec<EpisodeRecord> {
    run_two(protocol, 2, &|| Ok(Box::new(policy()) as Box<dyn Policy>))
}

/// The protocol's first two episodes on `jobs` workers, each a policy from `make`.
fn run_two(protocol: &Protocol, jobs: usize, make: &PolicyFactory<'_>) -> Vec<EpisodeRecord> {
    let specs = protocol.episodes(&["t".into()]);
    let done = Mutex::new(Vec::new());
    run_all(
        protocol,
        &[town(protocol)],
        &specs[..2],
        jobs,
        make,
        &VehicleSpec::default(),
        &|r| {
            done.lock().unwrap().push(r);
            Ok(())
        },
    )
    .unwrap();
    done.into_inner().unwrap()
}

#[test]
fn a_step_over_the_limit_or_an_episode_over_its_time_fails_the_episode_not_the_run() {
    let limited = format!("{ROUTES}\n[limits]\nstep_s = 0.2\nepisode_s = 0.6\n");
    let p = Protocol::from_toml("t.toml", &limited).unwrap();
    assert_eq!((p.limits.step_s, p.limits.episode_s), (0.2, 0.6));
    // A step that would take an hour: abandoned after 0.2 s.
    let t0 = Instant::now();
    let hung = run(&p, || Sleeper {
        ms: 3_600_000,
        from: 3,
        steps: 0,
    });
    assert!(t0.elapsed() < Duration::from_secs(30), "{:?}", t0.elapsed());
    assert_eq!(hung.len(), 2);
    for r in &hung {
        assert_eq!(r.outcome, Outcome::PolicyFailure, "{r:?}");
        assert!(
            r.failure_reason.contains("limits.step_s"),
            "{}",
            r.failure_reason
        );
        assert_eq!(
            r.steps, 3,
            "the three steps before the hung one were driven"
        );
    }
    // 50 ms a step, each under the step limit: the episode's 0.6 s run out by step 13.
    let slow = run(&p, || Sleeper {
        ms: 50,
        from: 0,
        steps: 0,
    });
    for r in &slow {
        assert_eq!(r.outcome, Outcome::PolicyFailure, "{r:?}");
        assert!(
            r.failure_reason.contains("limits.episode_s"),
            "{}",
            r.failure_reason
        );
        assert!(r.steps <= 13, "{}", r.steps);
    }
    // A protocol without [limits] has the defaults; a bad limit names its key.
    let plain = Protocol::from_toml("t.toml", ROUTES).unwrap();
    assert_eq!(plain.limits, limits::Limits::default());
    for bad in [
        "step_s = 0.0",
        "episode_s = nan",
        "step_s = 10.0\nepisode_s = 5.0",
    ] {
        let text = format!("{ROUTES}\n[limits]\n{bad}\n");
        let e = Protocol::from_toml("t.toml", &text)
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.toml") && e.contains("limits."), "{bad}: {e}");
    }
}

/// Spins in its first call until interrupted; counts the calls that ended.
struct Spinner {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    ended: std::sync::Arc<std::sync::atomic::AtomicUsize>,
}

impl Policy for Spinner {
    fn name(&self) -> String {
        "spinner".into()
    }
    fn inputs(&self) -> Inputs {
        Inputs::default()
    }
    fn reset(&mut self, _slot: usize) {}
    fn act(&mut self, _batch: &[&Observation]) -> Result<Vec<Action>, PolicyError> {
        use std::sync::atomic::Ordering;
        while !self.stop.load(Ordering::SeqCst) {
            std::hint::spin_loop();
        }
        self.ended.fetch_add(1, Ordering::SeqCst);
        Err(PolicyError::Failed("terminated".into()))
    }
    fn interrupter(&self) -> Option<crate::episode::policy::Interrupt> {
        let stop = self.stop.clone();
        Some(std::sync::Arc::new(move || {
            stop.store(true, std::sync::atomic::Ordering::SeqCst)
        }))
    }
}

/// A policy whose engine can be interrupted is stopped at the limit, not left spinning.
#[test]
fn an_interruptible_policy_is_stopped_at_the_step_limit() {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    let limited = format!("{ROUTES}\n[limits]\nstep_s = 0.2\n");
    let p = Protocol::from_toml("t.toml", &limited).unwrap();
    let ended = Arc::new(AtomicUsize::new(0));
    let make = || {
        Ok(Box::new(Spinner {
            stop: Arc::new(AtomicBool::new(false)),
            ended: ended.clone(),
        }) as Box<dyn Policy>)
    };
    let records = run_two(&p, 1, &make);
    assert_eq!(records.len(), 2);
    assert!(
        records
            .iter()
            .all(|r| r.failure_reason.contains("limits.step_s"))
    );
    let t0 = Instant::now();
    while ended.load(Ordering::SeqCst) < 2 && t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_eq!(
        ended.load(Ordering::SeqCst),
        2,
        "both stuck calls were stopped"
    );
}
