//! The learning curve: prediction error against the number of pokes learned
//! from, for a data set of random pokes and one of actively chosen pokes.
//!
//! For each size `n` of [`CURVE_SIZES`] that a series has pokes for, the
//! architecture search ([`search`], no bootstrap ensemble) runs on the
//! first `n` training candidates of that series (in data-set order; the search
//! holds out its own validation part of those `n` for the architecture
//! choice), and the model is scored on one common held-out evaluation set:
//!
//! - if the random set has at least [`MIN_EVALUATION`] usable pokes after its
//!   first `max(CURVE_SIZES)` ones, the evaluation set is those later random
//!   pokes ([`EvaluationSet::RandomTail`]): uniform over the poke space and
//!   never trained on; the training candidates are the first
//!   `max(CURVE_SIZES)` random pokes and all active pokes;
//! - otherwise the union of both sets (random first, then active) is split by
//!   [`split_indices`] with [`UNION_EVALUATION_FRACTION`] and the seed, the
//!   held-out part is the evaluation set ([`EvaluationSet::UnionSplit`]), and
//!   the training candidates of each series are its remaining pokes in order.
//!
//! Only usable pokes (VALID, finite response) of the object are used.

use crate::dataset::split_indices;
use crate::evaluation::{evaluate, ResponseErrors};
use crate::record::PokeRecord;
use crate::report::{json_document, num, Table};
use crate::search::{search, SearchConfig, SearchError, MIN_POKES};
use serde::Serialize;
use std::time::Instant;

/// The training sizes of the curve (those a series has are used).
pub const CURVE_SIZES: [usize; 6] = [10, 20, 50, 100, 200, 400];

/// Least number of pokes in the evaluation set.
pub const MIN_EVALUATION: usize = 50;

/// Fraction of the union held out when the random set has no long enough tail.
pub const UNION_EVALUATION_FRACTION: f64 = 0.25;

/// Which pokes the curve is evaluated on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EvaluationSet {
    /// The usable random pokes after the first `after` ones.
    RandomTail {
        /// Random pokes reserved for training.
        after: usize,
    },
    /// A seeded split of the union of both sets.
    UnionSplit,
}

/// One point of a series.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurvePoint {
    /// Pokes learned from.
    pub n: usize,
    /// Errors on the evaluation set.
    pub errors: ResponseErrors,
    /// Wall time of the search, s.
    pub seconds: f64,
}

/// One data set's curve.
#[derive(Debug, Clone, PartialEq)]
pub struct CurveSeries {
    /// `random` or `active`.
    pub name: String,
    /// Usable pokes available for training.
    pub available: usize,
    /// The points, by increasing `n`.
    pub points: Vec<CurvePoint>,
}

/// Why the curve could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CurveError {
    /// A series has fewer training pokes than the smallest size.
    #[error("learning curve: {series} data set: {found} usable training pokes of the object: need at least {needed}")]
    TooFewPokes {
        /// The series (`random`, `active`).
        series: &'static str,
        /// Usable training pokes found.
        found: usize,
        /// Needed.
        needed: usize,
    },
    /// The evaluation set is too small.
    #[error("learning curve: evaluation set has {found} pokes: need at least {needed}")]
    EvaluationTooSmall {
        /// Pokes in it.
        found: usize,
        /// Needed.
        needed: usize,
    },
    /// A search failed.
    #[error("learning curve: {series}, n = {n}: {error}")]
    Search {
        /// The series.
        series: &'static str,
        /// The size.
        n: usize,
        /// The error.
        error: SearchError,
    },
}


/// The learning curves of random and active exploration.
#[derive(Debug, Clone, PartialEq)]
pub struct LearningCurve {
    /// The object.
    pub object: String,
    /// How the evaluation set was chosen.
    pub evaluation_set: EvaluationSet,
    /// Pokes in the evaluation set.
    pub n_evaluation: usize,
    /// Moving pokes in the evaluation set.
    pub n_evaluation_moving: usize,
    /// Range of neurons in hidden layer 1 searched.
    pub hidden1: [usize; 2],
    /// Range of neurons in hidden layer 2 searched.
    pub hidden2: [usize; 2],
    /// Seed of every search (and of the union split).
    pub seed: u64,
    /// Threshold of `|(vx, vy)|` above which a poke moves the object.
    pub moving_threshold: f64,
    /// The random series, then the active one.
    pub series: [CurveSeries; 2],
}

impl LearningCurve {
    /// Computes both curves (see the module docs). `cfg.ensemble_members` is
    /// ignored (no ensemble is trained for the curve).
    pub fn build(
        object: &str,
        random: &[PokeRecord],
        active: &[PokeRecord],
        cfg: &SearchConfig,
        moving_threshold: f64,
    ) -> Result<Self, CurveError> {
        let usable = |s: &[PokeRecord]| -> Vec<PokeRecord> {
            s.iter().filter(|r| r.object == object && r.is_valid()).cloned().collect()
        };
        let (r, a) = (usable(random), usable(active));
        let n_max = CURVE_SIZES[CURVE_SIZES.len() - 1];
        let (evaluation_set, eval, cand_r, cand_a) = if r.len() >= n_max + MIN_EVALUATION {
            (EvaluationSet::RandomTail { after: n_max }, r[n_max..].to_vec(), r[..n_max].to_vec(), a)
        } else {
            let union: Vec<&PokeRecord> = r.iter().chain(a.iter()).collect();
            let split = split_indices(union.len(), UNION_EVALUATION_FRACTION, cfg.seed);
            let eval: Vec<PokeRecord> = split.validation.iter().map(|&i| union[i].clone()).collect();
            let mut held = vec![false; union.len()];
            for &i in &split.validation {
                held[i] = true;
            }
            let cand_r: Vec<PokeRecord> = (0..r.len()).filter(|&i| !held[i]).map(|i| r[i].clone()).collect();
            let cand_a: Vec<PokeRecord> =
                (0..a.len()).filter(|&i| !held[r.len() + i]).map(|i| a[i].clone()).collect();
            (EvaluationSet::UnionSplit, eval, cand_r, cand_a)
        };
        if eval.len() < MIN_EVALUATION {
            return Err(CurveError::EvaluationTooSmall { found: eval.len(), needed: MIN_EVALUATION });
        }
        let c = SearchConfig { ensemble_members: 0, ..cfg.clone() };
        let needed = CURVE_SIZES[0].max(MIN_POKES);
        for (name, cand) in [("random", &cand_r), ("active", &cand_a)] {
            if cand.len() < needed {
                return Err(CurveError::TooFewPokes { series: name, found: cand.len(), needed });
            }
        }
        let mut series = Vec::new();
        for (name, cand) in [("random", &cand_r), ("active", &cand_a)] {
            let mut points = Vec::new();
            for &n in CURVE_SIZES.iter().filter(|&&n| n <= cand.len()) {
                let t0 = Instant::now();
                let res = search(object, &cand[..n], &c).map_err(|error| CurveError::Search { series: name, n, error })?;
                let errors = evaluate(&res.model, &eval, moving_threshold);
                points.push(CurvePoint { n, errors, seconds: t0.elapsed().as_secs_f64() });
            }
            series.push(CurveSeries { name: name.into(), available: cand.len(), points });
        }
        let n_evaluation_moving = evaluate(&ZeroModel, &eval, moving_threshold).n_moving;
        let [s_random, s_active]: [CurveSeries; 2] = match series.try_into() {
            Ok(s) => s,
            Err(_) => unreachable!("two series are built above"),
        };
        Ok(LearningCurve {
            object: object.into(),
            evaluation_set,
            n_evaluation: eval.len(),
            n_evaluation_moving,
            hidden1: cfg.hidden1,
            hidden2: cfg.hidden2,
            seed: cfg.seed,
            moving_threshold,
            series: [s_random, s_active],
        })
    }

    /// One sentence saying which pokes the curve is evaluated on.
    pub fn evaluation_description(&self) -> String {
        match self.evaluation_set {
            EvaluationSet::RandomTail { after } => format!(
                "the {} usable random pokes after the first {after} ({} moving); never trained on",
                self.n_evaluation, self.n_evaluation_moving
            ),
            EvaluationSet::UnionSplit => format!(
                "a seeded {:.0} % split of the union of both data sets ({} pokes, {} moving, seed {}); \
                 each series trains on its remaining pokes in data-set order",
                100.0 * UNION_EVALUATION_FRACTION,
                self.n_evaluation,
                self.n_evaluation_moving,
                self.seed
            ),
        }
    }

    fn table(&self) -> Table {
        let mut t = Table::new(&[
            "pokes",
            "random: dir. median (deg)",
            "active: dir. median (deg)",
            "random: speed median",
            "active: speed median",
            "random: omega RMSE",
            "active: omega RMSE",
        ]);
        let mut ns: Vec<usize> = self.series.iter().flat_map(|s| s.points.iter().map(|p| p.n)).collect();
        ns.sort_unstable();
        ns.dedup();
        for n in ns {
            let get = |k: usize| self.series[k].points.iter().find(|p| p.n == n).map(|p| p.errors);
            let (r, a) = (get(0), get(1));
            let f = |e: Option<ResponseErrors>, g: fn(&ResponseErrors) -> f64, prec| e.map_or("-".into(), |e| num(g(&e), prec));
            t.row(vec![
                n.to_string(),
                f(r, |e| e.direction_median_deg, 2),
                f(a, |e| e.direction_median_deg, 2),
                f(r, |e| e.speed_rel_median, 3),
                f(a, |e| e.speed_rel_median, 3),
                f(r, |e| e.omega_rmse, 3),
                f(a, |e| e.omega_rmse, 3),
            ]);
        }
        t
    }

    fn header(&self) -> String {
        format!(
            "Learning curve, object {:?}: grid h1 {}..{} x h2 {}..{}, no ensemble; evaluated on {}. \
             Direction and speed errors over moving pokes (|(vx, vy)| > {}), omega RMSE (rad/m) over all evaluation pokes.\n",
            self.object,
            self.hidden1[0],
            self.hidden1[1],
            self.hidden2[0],
            self.hidden2[1],
            self.evaluation_description(),
            self.moving_threshold
        )
    }

    /// The curve as an aligned text table (with a header line).
    pub fn format_table(&self) -> String {
        self.header() + &self.table().text()
    }

    /// The curve as a Markdown section.
    pub fn to_markdown(&self) -> String {
        format!("\n## Learning curve\n\n{}\n{}", self.header(), self.table().markdown())
    }

    /// The curve as one JSON document (`learning_curve.json`; non-finite numbers as `null`).
    pub fn to_json(&self) -> String {
        json_document(&CurveJson {
            object: &self.object,
            evaluation_set: match self.evaluation_set {
                EvaluationSet::RandomTail { .. } => "random_tail",
                EvaluationSet::UnionSplit => "union_split",
            },
            evaluation_description: self.evaluation_description(),
            n_evaluation: self.n_evaluation,
            n_evaluation_moving: self.n_evaluation_moving,
            hidden1: self.hidden1,
            hidden2: self.hidden2,
            seed: self.seed,
            moving_threshold: self.moving_threshold,
            series: self
                .series
                .iter()
                .map(|s| SeriesJson {
                    name: &s.name,
                    available: s.available,
                    points: s
                        .points
                        .iter()
                        .map(|p| PointJson {
                            n: p.n,
                            direction_median_deg: p.errors.direction_median_deg,
                            direction_p90_deg: p.errors.direction_p90_deg,
                            speed_rel_median: p.errors.speed_rel_median,
                            omega_rmse: p.errors.omega_rmse,
                            still_speed_mean: p.errors.still_speed_mean,
                            seconds: p.seconds,
                        })
                        .collect(),
                })
                .collect(),
        })
    }
}

/// A [`LearningCurve`] as written in `learning_curve.json`.
#[derive(Serialize)]
struct CurveJson<'a> {
    object: &'a str,
    evaluation_set: &'static str,
    evaluation_description: String,
    n_evaluation: usize,
    n_evaluation_moving: usize,
    hidden1: [usize; 2],
    hidden2: [usize; 2],
    seed: u64,
    moving_threshold: f64,
    series: Vec<SeriesJson<'a>>,
}

/// One [`CurveSeries`] in `learning_curve.json`.
#[derive(Serialize)]
struct SeriesJson<'a> {
    name: &'a str,
    available: usize,
    points: Vec<PointJson>,
}

/// One [`CurvePoint`] in `learning_curve.json`.
#[derive(Serialize)]
struct PointJson {
    n: usize,
    direction_median_deg: f64,
    direction_p90_deg: f64,
    speed_rel_median: f64,
    omega_rmse: f64,
    still_speed_mean: f64,
    seconds: f64,
}

/// Predicts no motion (used to count the moving evaluation pokes).
struct ZeroModel;

impl crate::response::ResponseModel for ZeroModel {
    fn predict(&self, _: f64, _: f64) -> [f64; 3] {
        [0.0; 3]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baseline::tests::baseline_pokes;
    use crate::baseline::QuasiStaticModel;
    use crate::footprint::Footprint;

    fn cfg() -> SearchConfig {
        SearchConfig { hidden1: [3, 6], hidden2: [2, 3], ..SearchConfig::default() }
    }

    #[test]
    fn union_split_is_used_without_a_long_random_tail_and_error_falls_with_pokes() {
        let truth = QuasiStaticModel::new(&Footprint::rectangle(0.09, 0.09), 0.3).unwrap();
        let random = baseline_pokes(&truth, "sq", 140, 1);
        // "Active": pokes concentrated on inward pushes (where the response is not zero).
        let active: Vec<PokeRecord> =
            baseline_pokes(&truth, "sq", 400, 2).into_iter().filter(|p| p.alpha.abs() < 1.4).take(140).collect();
        let c = LearningCurve::build("sq", &random, &active, &cfg(), 0.05).unwrap();
        assert_eq!(c.evaluation_set, EvaluationSet::UnionSplit);
        assert_eq!(c.n_evaluation, 70); // round(280 * 0.25)
        assert_eq!(c.series[0].available + c.series[1].available, 210);
        for s in &c.series {
            let ns: Vec<usize> = s.points.iter().map(|p| p.n).collect();
            let expect: Vec<usize> = CURVE_SIZES.iter().copied().filter(|&n| n <= s.available).collect();
            assert_eq!(ns, expect);
        }
        println!("{}", c.format_table());
        // Measured independently of the curve: the model trained on 100 pokes
        // beats the one trained on 10 pokes on the evaluation set.
        for s in &c.series {
            let first = s.points.first().unwrap().errors.direction_median_deg;
            let last = s.points.last().unwrap().errors.direction_median_deg;
            assert!(last < first, "{}: {first} -> {last}", s.name);
        }
        let js = c.to_json();
        assert!(js.contains("\"evaluation_set\": \"union_split\"") && !js.contains("NaN"), "{js}");
        let v: serde_json::Value = serde_json::from_str(&js).unwrap();
        let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(|k| k.as_str()).collect();
        keys.sort_unstable();
        assert_eq!(
            keys,
            [
                "evaluation_description", "evaluation_set", "hidden1", "hidden2", "moving_threshold", "n_evaluation",
                "n_evaluation_moving", "object", "seed", "series"
            ]
        );
        let s = &v["series"][1];
        assert_eq!((s["name"].as_str(), s["available"].as_u64()), (Some("active"), Some(c.series[1].available as u64)));
        let mut keys: Vec<&str> = s["points"][0].as_object().unwrap().keys().map(|k| k.as_str()).collect();
        keys.sort_unstable();
        assert_eq!(
            keys,
            ["direction_median_deg", "direction_p90_deg", "n", "omega_rmse", "seconds", "speed_rel_median", "still_speed_mean"]
        );
        assert!(c.to_markdown().contains("| 100 |"));
    }

    #[test]
    fn a_long_random_tail_is_the_evaluation_set() {
        let truth = QuasiStaticModel::new(&Footprint::rectangle(0.08, 0.05), 0.4).unwrap();
        let random = baseline_pokes(&truth, "b", 460, 3);
        let active = baseline_pokes(&truth, "b", 25, 4);
        let small = SearchConfig { hidden1: [2, 2], hidden2: [1, 1], ..SearchConfig::default() };
        let c = LearningCurve::build("b", &random, &active, &small, 0.05).unwrap();
        assert_eq!(c.evaluation_set, EvaluationSet::RandomTail { after: 400 });
        assert_eq!(c.n_evaluation, 60);
        assert_eq!(c.series[0].points.len(), 6);
        assert_eq!(c.series[1].points.iter().map(|p| p.n).collect::<Vec<_>>(), vec![10, 20]);
        assert!(c.evaluation_description().contains("after the first 400"));
    }

    #[test]
    fn too_few_pokes_are_refused_with_the_series_named() {
        let truth = QuasiStaticModel::new(&Footprint::rectangle(0.08, 0.05), 0.4).unwrap();
        let random = baseline_pokes(&truth, "b", 200, 3);
        let active = baseline_pokes(&truth, "b", 8, 4);
        let e = LearningCurve::build("b", &random, &active, &cfg(), 0.05).unwrap_err();
        assert!(matches!(e, CurveError::TooFewPokes { series: "active", .. }), "{e}");
        let e = LearningCurve::build("b", &random[..30], &active, &cfg(), 0.05).unwrap_err();
        assert!(e.to_string().contains("evaluation set has 10 pokes"), "{e}");
    }
}
