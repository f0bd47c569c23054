//! Known answers for the estimators across trained models.

use super::*;
use crate::eval::statistics::summary::metric;

#[test]
fn across_models_every_training_seed_weighs_the_same() {
    let trial = |i: usize, t: Option<f64>| EpisodeRecord {
        index: i,
        town: "a".into(),
        route: i,
        recovered: Some(t.is_some()),
        time_to_recover_s: t,
        ..EpisodeRecord::default()
    };
    let m = crate::eval::statistics::summary::any_metric("time_to_recover_mean_s").unwrap();
    let a = [trial(0, Some(2.0)), trial(1, Some(4.0)), trial(2, None)];
    let b = [trial(0, Some(1.0)), trial(1, None), trial(2, None)];
    // Model a's mean is 3, model b's 1: (3 + 1) / 2, not the pooled 7 / 3.
    let across = across_seeds(m, &[a.iter().collect(), b.iter().collect()], 7).unwrap();
    assert_eq!(across.value, 2.0);
    assert!(across.lo <= 2.0 && 2.0 <= across.hi, "{across:?}");
}

fn rec(town: &str, route: usize, completion: f64) -> EpisodeRecord {
    EpisodeRecord {
        town: town.into(),
        route,
        route_completion: completion,
        distance_km: 0.4,
        ..EpisodeRecord::default()
    }
}

fn model(completions: &[f64]) -> Vec<EpisodeRecord> {
    completions
        .iter()
        .enumerate()
        .map(|(i, &c)| EpisodeRecord {
            index: i,
            ..rec(if i % 2 == 0 { "a" } else { "b" }, i, c)
        })
        .collect()
}

fn refs(m: &[EpisodeRecord]) -> Vec<&EpisodeRecord> {
    m.iter().collect()
}

fn estimate(value: f64, lo: f64, hi: f64) -> SeedEstimate {
    SeedEstimate {
        value,
        lo,
        hi,
        seeds: 3,
        replicates: Vec::new(),
    }
}

#[test]
fn a_difference_recovers_its_interval_from_both_settings() {
    // d = 0.2; lo = 0.2 - hypot(0.05, 0.1); hi = 0.2 + hypot(0.1, 0.1).
    let d = difference(&estimate(0.5, 0.4, 0.6), &estimate(0.7, 0.65, 0.8));
    assert!((d.value - 0.2).abs() < 1e-12, "{d:?}");
    assert!((d.lo - 0.088_196_601_125_010_5).abs() < 1e-12, "{d:?}");
    assert!((d.hi - 0.341_421_356_237_309_5).abs() < 1e-12, "{d:?}");
    // Two perfect settings: no difference seen, but not a zero-width interval.
    let perfect = estimate(1.0, 0.931, 1.0);
    let d = difference(&perfect, &perfect);
    assert_eq!(d.value, 0.0);
    assert!(
        (d.lo + 0.069).abs() < 1e-12 && (d.hi - 0.069).abs() < 1e-12,
        "{d:?}"
    );
    // Swapping the settings mirrors the interval.
    let (a, b) = (estimate(0.3, 0.1, 0.4), estimate(0.9, 0.85, 0.99));
    let (ab, ba) = (difference(&a, &b), difference(&b, &a));
    assert!((ab.lo + ba.hi).abs() < 1e-12 && (ab.hi + ba.lo).abs() < 1e-12);
    assert!(
        difference(&estimate(f64::NAN, f64::NAN, f64::NAN), &a)
            .lo
            .is_nan()
    );
}

#[test]
fn the_estimate_weighs_each_training_seed_equally() {
    // Seed 1: 4 episodes averaging 0.5; seed 2: 2 episodes averaging 1.0. Pooled
    // episodes would give 2/3; the seeds' mean is 0.75.
    let a = model(&[0.0, 1.0, 0.0, 1.0]);
    let b = model(&[1.0, 1.0]);
    let rc = metric("route_completion").unwrap();
    let e = across_seeds(rc, &[refs(&a), refs(&b)], 0).unwrap();
    assert!((e.value - 0.75).abs() < 1e-12, "{}", e.value);
    assert_eq!(e.seeds, 2);
    assert!(e.lo <= e.value && e.value <= e.hi && e.lo < e.hi, "{e:?}");
    // Reproducible, and a different stream resamples differently.
    assert_eq!(across_seeds(rc, &[refs(&a), refs(&b)], 0).unwrap(), e);
    assert_ne!(
        across_seeds(rc, &[refs(&a), refs(&b)], 1)
            .unwrap()
            .replicates,
        e.replicates
    );
    // Every route completed in every model: not [1, 1], but at least the pooled
    // episodes' own interval (Wilson over their clusters).
    let all = model(&[1.0; 6]);
    let e = across_seeds(rc, &[refs(&all), refs(&all)], 0).unwrap();
    assert!(e.value == 1.0 && e.hi == 1.0 && e.lo < 0.9, "{e:?}");
    // A median is not a ratio of sums: no hierarchical estimate.
    assert!(across_seeds(metric("time_to_recover_median_s").unwrap(), &[refs(&a)], 0).is_none());
}

#[test]
fn seed_to_seed_spread_widens_the_interval() {
    // The same episode-level spread; in `apart` the two models disagree.
    let same = [model(&[0.5, 0.6].repeat(6)), model(&[0.5, 0.6].repeat(6))];
    let apart = [model(&[0.1, 0.2].repeat(6)), model(&[0.9, 1.0].repeat(6))];
    let rc = metric("route_completion").unwrap();
    let w = |ms: &[Vec<EpisodeRecord>; 2]| {
        let e = across_seeds(rc, &[refs(&ms[0]), refs(&ms[1])], 0).unwrap();
        e.hi - e.lo
    };
    assert!(w(&apart) > 5.0 * w(&same), "{} vs {}", w(&apart), w(&same));
}

#[test]
fn a_power_law_is_recovered_from_its_points() {
    // Shortfall 1 - completion = 0.4 * (minutes / 7)^-0.5.
    let xs = [7.0, 30.0, 60.0, 200.0];
    let shortfall = |x: f64| 0.4 * (x / 7.0f64).powf(-0.5);
    let ys: Vec<f64> = xs.iter().map(|&x| shortfall(x)).collect();
    assert!((log_log_slope(&xs, &ys).unwrap() + 0.5).abs() < 1e-12);
    assert!(
        log_log_slope(&[7.0, 7.0], &[0.1, 0.2]).is_none(),
        "one distinct x"
    );
    // Through settings with the same value in every replicate: a zero-width interval.
    let rc = metric("route_completion").unwrap();
    let settings: Vec<SeedEstimate> = xs
        .iter()
        .map(|&x| SeedEstimate {
            value: 1.0 - shortfall(x),
            lo: 0.0,
            hi: 1.0,
            seeds: 1,
            replicates: vec![1.0 - shortfall(x); 10],
        })
        .collect();
    let p = power_law(rc, &xs, &settings).unwrap();
    assert!(
        (p.slope + 0.5).abs() < 1e-9 && (p.lo + 0.5).abs() < 1e-9,
        "{p:?}"
    );
    assert!((p.per_doubling - 2f64.powf(-0.5)).abs() < 1e-9);
    assert_eq!((p.at_floor, p.points), (0, 4));
    assert!(!p.saturated());
    // A perfect score at every size is saturated, whatever slope the floor gives.
    let perfect = |v: f64| SeedEstimate {
        value: v,
        lo: v,
        hi: v,
        seeds: 3,
        replicates: vec![v; 10],
    };
    let flat = power_law(rc, &xs, &[1.0, 1.0, 1.0, 1.0].map(perfect)).unwrap();
    assert!(flat.saturated() && flat.slope == 0.0, "{flat:?}");
    let half = power_law(rc, &xs, &[0.8, 0.99, 1.0, 1.0].map(perfect)).unwrap();
    assert_eq!((half.at_floor, half.points), (2, 4));
    assert!(!half.saturated() && half.slope < 0.0);
    // A rate is fitted as itself; a perfect setting sits at the floor.
    let ipk = metric("interventions_per_km").unwrap();
    assert_eq!(fit_target(ipk, 0.3), 0.3);
    assert_eq!(fit_target(rc, 1.0), 0.0);
    let s = log_log_slope(&[10.0, 100.0], &[0.1, 0.0]).unwrap();
    assert!((s - (LOG_FLOOR / 0.1).log10()).abs() < 1e-9, "{s}");
}

#[test]
fn a_paired_effect_cancels_what_the_routes_share() {
    let rc = metric("route_completion").unwrap();
    // Routes differ a lot from each other; the change costs every route exactly 0.1.
    let spread = [0.2, 0.3, 0.9, 1.0, 0.25, 0.35, 0.95, 0.85];
    let a = model(&spread);
    let b = model(&spread.map(|c| c - 0.1));
    let e = paired_across_seeds(rc, &[refs(&a)], &[refs(&b)], 0)
        .unwrap()
        .unwrap();
    assert!((e.value + 0.1).abs() < 1e-12, "{e:?}");
    assert!(
        (e.lo + 0.1).abs() < 1e-9 && (e.hi + 0.1).abs() < 1e-9,
        "{e:?}"
    );
    assert_eq!((e.differing_clusters, e.clusters, e.seeds), (8, 8, 1));
    // Unpaired, each run's own interval is far wider than the shift.
    let ua = across_seeds(rc, &[refs(&a)], 0).unwrap();
    assert!(ua.hi - ua.lo > 0.2, "[{}, {}]", ua.lo, ua.hi);
}

#[test]
fn a_paired_effect_averages_training_seeds_and_counts_changed_clusters() {
    let rc = metric("route_completion").unwrap();
    // Seed 1: the change fails 2 of 6 routes (-1/3); seed 2: it changes nothing.
    let a1 = model(&[1.0; 6]);
    let b1 = model(&[1.0, 1.0, 1.0, 1.0, 0.0, 0.0]);
    let a2 = model(&[1.0; 6]);
    let e = paired_across_seeds(rc, &[refs(&a1), refs(&a2)], &[refs(&b1), refs(&a2)], 7)
        .unwrap()
        .unwrap();
    assert!((e.value + 1.0 / 6.0).abs() < 1e-12, "{e:?}");
    // The change never helps a cluster, so no replicate is above 0; some draw no
    // changed cluster at all.
    assert!(e.lo < e.value && e.hi == 0.0, "{e:?}");
    assert_eq!((e.differing_clusters, e.clusters, e.seeds), (2, 12, 2));
    // No change at all: exactly [0, 0], and the count says why.
    let same = paired_across_seeds(rc, &[refs(&a2)], &[refs(&a2)], 0)
        .unwrap()
        .unwrap();
    assert_eq!((same.value, same.lo, same.hi), (0.0, 0.0, 0.0));
    assert_eq!(same.differing_clusters, 0);
}

#[test]
fn a_paired_effect_refuses_runs_of_other_episodes() {
    let rc = metric("route_completion").unwrap();
    let a = model(&[1.0; 6]);
    let short = model(&[1.0; 5]);
    let err = paired_across_seeds(rc, &[refs(&a)], &[refs(&short)], 0).unwrap_err();
    assert!(err.to_string().contains("1 only in A"), "{err}");
    assert!(paired_across_seeds(rc, &[refs(&a)], &[], 0).is_err());
    let median = metric("time_to_recover_median_s").unwrap();
    assert!(
        paired_across_seeds(median, &[refs(&a)], &[refs(&a)], 0)
            .unwrap()
            .is_none()
    );
}
