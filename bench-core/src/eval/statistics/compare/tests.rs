use super::*;
use crate::eval::run::outcome::Outcome;

/// 12 routes in each of two towns under two seeds; route `i` of town `t` completed
/// when `done(t, i)`.
fn run(done: impl Fn(usize, usize) -> bool) -> Vec<EpisodeRecord> {
    let mut out = Vec::new();
    for town in 0..2 {
        for route in 0..12 {
            for seed in 0..2 {
                let ok = done(town, route);
                let mut r = EpisodeRecord {
                    index: out.len(),
                    town: format!("t{town}"),
                    condition: format!("t{town}"),
                    route,
                    seed,
                    route_length_m: 400.0,
                    progress_m: if ok { 400.0 } else { 200.0 },
                    progress_unassisted_m: if ok { 400.0 } else { 200.0 },
                    distance_km: 0.4,
                    outcome: if ok {
                        Outcome::Completed
                    } else {
                        Outcome::Timeout
                    },
                    ..EpisodeRecord::default()
                };
                r.finish();
                out.push(r);
            }
        }
    }
    out
}

fn get<'a>(c: &'a Comparison, name: &str) -> &'a MetricComparison {
    c.overall.iter().find(|m| m.metric == name).unwrap()
}

#[test]
fn mcnemar_is_the_exact_binomial_test_of_discordant_pairs() {
    assert_eq!(mcnemar(0, 0), 1.0);
    // n = 5, none for A: 2 x (1/2)^5.
    assert!((mcnemar(0, 5) - 0.0625).abs() < 1e-12);
    // n = 10, k = 1: 2 x (C(10,0) + C(10,1)) / 2^10.
    assert!((mcnemar(1, 9) - 22.0 / 1024.0).abs() < 1e-12);
    assert!((mcnemar(9, 1) - mcnemar(1, 9)).abs() < 1e-15, "symmetric");
    assert_eq!(mcnemar(10, 10), 1.0);
    // Large n stays finite: 400 vs 600 is far from fair.
    let p = mcnemar(400, 600);
    assert!(p > 0.0 && p < 1e-9, "{p}");
}

#[test]
fn probability_of_improvement_is_mann_whitney_per_cluster() {
    // One cluster, A drove 0 and 1, B 1 and 1: pairs (1>0, 1=1, 1>0, 1=1) -> 0.75.
    let mk = |v: f64, seed| EpisodeRecord {
        town: "t".into(),
        seed,
        route_completion: v,
        ..EpisodeRecord::default()
    };
    let a = [mk(0.0, 0), mk(1.0, 1)];
    let b = [mk(1.0, 0), mk(1.0, 1)];
    let (ra, rb): (Vec<_>, Vec<_>) = (a.iter().collect(), b.iter().collect());
    let completion = summary::metric("route_completion").unwrap().statistic;
    let p = p_improvement(&Design::of(&ra), &Design::of(&rb), completion);
    assert_eq!(p, Some(0.75));
}

#[test]
fn a_run_compared_with_itself_differs_by_nothing() {
    let a = run(|_, i| i % 4 != 0);
    let c = compare(&a, &a).unwrap();
    assert_eq!((c.episodes, c.clusters), (48, 24));
    for m in &c.overall {
        assert_eq!((m.diff, m.diff_lo, m.diff_hi), (0.0, 0.0, 0.0), "{m:?}");
        assert!(!m.regresses(0.0), "{m:?}");
        assert!(
            m.detectable > 0.0,
            "{m:?}: what an independent run could show"
        );
    }
    let done = get(&c, "completed_rate");
    assert_eq!((done.mcnemar_p, done.p_improvement), (Some(1.0), Some(0.5)));
    assert_eq!(c.by_condition.len(), 2, "one row per town");
}

#[test]
fn a_paired_difference_rests_on_the_routes_that_changed() {
    // B completes 3 more routes per town (6 of 24 routes, 12 of 48 episodes).
    let a = run(|_, i| i % 2 == 0);
    let b = run(|_, i| i % 2 == 0 || i < 6);
    let c = compare(&a, &b).unwrap();
    let d = get(&c, "completed_rate");
    assert_eq!((d.a, d.b), (0.5, 0.75));
    assert!((d.diff - 0.25).abs() < 1e-12);
    assert!(d.diff_lo > 0.0 && d.diff_hi <= 0.5, "{d:?}");
    // 12 discordant episodes, all for B.
    assert!((d.mcnemar_p.unwrap() - 2.0 * 0.5f64.powi(12)).abs() < 1e-15);
    // P(B > A): 6 of 24 clusters B better (1), the rest ties (0.5).
    assert!((d.p_improvement.unwrap() - (6.0 + 18.0 * 0.5) / 24.0).abs() < 1e-12);
    assert!(!d.regresses(0.0));
    let back = compare(&b, &a).unwrap();
    assert!(
        get(&back, "completed_rate").regresses(0.1),
        "A is 0.25 worse than B"
    );
    assert!(get(&back, "route_completion").regresses(0.1));
    let gate = get(&back, "completed_rate").max_regression(0.1);
    assert!(!gate.passed);
    assert!(
        gate.line
            .starts_with("max-regression completed_rate: B - A = -0.2500")
            && gate
                .line
                .ends_with("must be >= -0.1: REGRESSION (not shown non-inferior)"),
        "{}",
        gate.line
    );
    let ok = d.max_regression(0.0);
    assert!(ok.passed && ok.line.ends_with(": ok"), "{}", ok.line);
}

#[test]
fn runs_of_other_episodes_are_refused_with_what_differs() {
    let a = run(|_, _| true);
    let e = compare(&a, &a[..40]).unwrap_err().to_string();
    assert!(e.contains("8 only in A"), "{e}");
    let mut b = a.clone();
    b[3].route = 7;
    let e = compare(&a, &b).unwrap_err().to_string();
    assert!(e.contains("episode 3"), "{e}");
}
