//! CI gates on a run's overall metrics: `--require 'collisions_per_km<=0.1'`, with a
//! direction, on the point estimate or on the interval's bound (`--gate-on bound`: the
//! whole interval must lie on the passing side, so a gate does not flip with noise).

use super::metrics::Estimate;
use super::summary::{self, Aggregate, METRICS, Statistic};

/// A comparison a gate makes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Op {
    /// `<=`
    Le,
    /// `<`
    Lt,
    /// `>=`
    Ge,
    /// `>`
    Gt,
}

impl Op {
    fn as_str(self) -> &'static str {
        match self {
            Self::Le => "<=",
            Self::Lt => "<",
            Self::Ge => ">=",
            Self::Gt => ">",
        }
    }

    fn holds(self, v: f64, x: f64) -> bool {
        match self {
            Self::Le => v <= x,
            Self::Lt => v < x,
            Self::Ge => v >= x,
            Self::Gt => v > x,
        }
    }
}

/// What a gate tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GateOn {
    /// The point estimate.
    #[default]
    Point,
    /// The interval's end on the failing side (the lower end for `>=`, the upper for
    /// `<=`).
    Bound,
}

/// One gate: `metric op value`.
#[derive(Debug, Clone, PartialEq)]
pub struct Gate {
    /// A metric of `summary.csv`.
    pub metric: &'static str,
    /// The comparison.
    pub op: Op,
    /// The threshold.
    pub value: f64,
}

/// A gate's verdict.
#[derive(Debug, Clone, PartialEq)]
pub struct GateResult {
    /// Whether it passed.
    pub passed: bool,
    /// A line saying what was tested against what.
    pub line: String,
}

impl Gate {
    /// Parse `metric<=x` (or `<`, `>=`, `>`); the error names the expression and what
    /// was expected.
    pub fn parse(expr: &str) -> Result<Self, String> {
        let bad = |why: String| format!("--require {expr:?}: {why}");
        // Two-character operators first, so `<=` is not read as `<` then `=x`.
        let (at, op) = [("<=", Op::Le), (">=", Op::Ge), ("<", Op::Lt), (">", Op::Gt)]
            .iter()
            .find_map(|(s, op)| expr.find(s).map(|i| ((i, s.len()), *op)))
            .ok_or_else(|| {
                bad("expected METRIC<=VALUE, METRIC>=VALUE, METRIC<VALUE or METRIC>VALUE, e.g. 'collisions_per_km<=0.1'".into())
            })?;
        let name = expr[..at.0].trim();
        let metric = summary::metric(name).ok_or_else(|| {
            bad(format!(
                "unknown metric {name:?}: expected one of {}",
                summary::metric_names()
            ))
        })?;
        let text = expr[at.0 + at.1..].trim();
        let value: f64 = text
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| bad(format!("{text:?} is not a finite number")))?;
        Ok(Self {
            metric: metric.name,
            op,
            value,
        })
    }

    /// `--fail-under metric=x`: the same as `metric>=x`, for metrics where more is
    /// better.
    pub fn fail_under(expr: &str) -> Result<Self, String> {
        let (k, v) = expr
            .split_once('=')
            .ok_or("expected metric=value, e.g. route_completion=0.9")?;
        let k = k.trim();
        let m = summary::metric(k).filter(|m| m.higher_is_better).ok_or_else(|| {
            let lower: Vec<&str> =
                METRICS.iter().filter(|m| m.higher_is_better).map(|m| m.name).collect();
            format!(
                "unknown metric {k:?}: expected one of {} (for an upper bound use --require '{k}<=x')",
                lower.join(", ")
            )
        })?;
        let value: f64 = v
            .trim()
            .parse()
            .ok()
            .filter(|x: &f64| x.is_finite())
            .ok_or_else(|| format!("{v:?} is not a finite number"))?;
        Ok(Self {
            metric: m.name,
            op: Op::Ge,
            value,
        })
    }

    /// Test the gate on `a`'s estimate; an error where the run has no such value (or no
    /// interval to gate a bound on).
    pub fn check(&self, a: &Aggregate, on: GateOn) -> Result<GateResult, String> {
        let e: Estimate = a.estimate(self.metric);
        let (m, op, x) = (self.metric, self.op.as_str(), self.value);
        if e.value.is_nan() {
            return Err(format!(
                "gate {m}{op}{x}: this protocol produces no {m} (a recovery rate needs a recovery protocol)"
            ));
        }
        let (tested, what) = match on {
            GateOn::Point => (e.value, "point"),
            GateOn::Bound => {
                let has_interval = summary::metric(m)
                    .is_some_and(|d| !matches!(d.statistic, Statistic::Median(_)));
                if !has_interval || e.lo.is_nan() {
                    return Err(format!(
                        "gate {m}{op}{x}: {m} has no interval to gate on (use --gate-on point)"
                    ));
                }
                match self.op {
                    Op::Ge | Op::Gt => (e.lo, "lower bound"),
                    Op::Le | Op::Lt => (e.hi, "upper bound"),
                }
            }
        };
        let passed = self.op.holds(tested, x);
        Ok(GateResult {
            passed,
            line: format!(
                "gate {m}{op}{x}: {what} {tested:.4} (value {:.4} [{:.4}, {:.4}]): {}",
                e.value,
                e.lo,
                e.hi,
                if passed { "ok" } else { "FAILED" }
            ),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::EpisodeRecord;

    #[test]
    fn expressions_parse_with_their_direction_and_bad_ones_name_themselves() {
        let g = Gate::parse("collisions_per_km<=0.1").unwrap();
        assert_eq!(
            (g.metric, g.op, g.value),
            ("collisions_per_km", Op::Le, 0.1)
        );
        assert_eq!(Gate::parse(" route_completion >= 0.9 ").unwrap().op, Op::Ge);
        assert_eq!(Gate::parse("recovery_rate>0.5").unwrap().op, Op::Gt);
        assert_eq!(Gate::parse("collisions_per_km<1").unwrap().op, Op::Lt);
        for (bad, says) in [
            ("route_completion=0.9", "expected METRIC<=VALUE"),
            ("speed<=3", "unknown metric \"speed\""),
            ("route_completion>=nan", "not a finite number"),
            ("route_completion>=", "not a finite number"),
            ("collisions_per_km<=0.1x", "\"0.1x\""),
        ] {
            let e = Gate::parse(bad).unwrap_err();
            assert!(
                e.contains(&format!("{bad:?}")) && e.contains(says),
                "{bad}: {e}"
            );
        }
        assert_eq!(Gate::fail_under("route_completion=0.9").unwrap().op, Op::Ge);
        assert!(
            Gate::fail_under("collisions_per_km=0.1")
                .unwrap_err()
                .contains("<=x")
        );
        assert!(Gate::fail_under("route_completion=inf").is_err());
    }

    #[test]
    fn a_bound_gate_needs_the_whole_interval_on_the_passing_side() {
        let mut r = EpisodeRecord {
            town: "t".into(),
            route_length_m: 100.0,
            progress_m: 100.0,
            progress_unassisted_m: 100.0,
            distance_km: 2.0,
            collisions_wall: 1,
            ..EpisodeRecord::default()
        };
        r.finish();
        let a = Aggregate::of(&[&r], true);
        // 1 collision in 2 km: 0.5/km, Garwood's interval [0.0127, 2.786].
        let g = Gate::parse("collisions_per_km<=1").unwrap();
        assert!(g.check(&a, GateOn::Point).unwrap().passed);
        let b = g.check(&a, GateOn::Bound).unwrap();
        assert!(
            !b.passed && b.line.contains("upper bound 2.78"),
            "{}",
            b.line
        );
        let lower = Gate::parse("collisions_per_km>=0.01").unwrap();
        assert!(lower.check(&a, GateOn::Bound).unwrap().passed);
        let none = Gate::parse("recovery_rate>=0.5").unwrap();
        assert!(
            none.check(&a, GateOn::Point)
                .unwrap_err()
                .contains("no recovery_rate")
        );
        let median = Gate::parse("time_to_recover_median_s<=3").unwrap();
        assert!(median.check(&a, GateOn::Bound).is_err());
    }
}
