//! K-fold cross-validation of the learner: the honest, out-of-sample score.
//!
//! Each usable poke goes to fold `floor(K u)` with `u` = [`poke_unit`] of its
//! id (stable when rows are added or dropped). For each fold the learner runs
//! on the other folds only (its architecture selection, restarts and bootstrap
//! see none of the fold's pokes) and every model is scored on the fold with
//! the metrics of [`ModelScore`]:
//! - `networks`: the main networks of [`fit`], `ensemble`: its bootstrap mean
//!   ([`PokeModel::predict`]);
//! - optionally the previous learner ([`search`] with `previous`): its main
//!   networks and its ensemble;
//! - the quasi-static baseline (no training);
//! - k-nearest neighbours ([`KnnModel`], `k` by leave-one-out on the training folds).
//!
//! The result has every fold's scores, their mean and standard deviation
//! (the fold spread), and the scores of the pooled out-of-fold predictions.

use crate::baseline::QuasiStaticModel;
use crate::fit::{fit, poke_unit, FitConfig};
use crate::knn::KnnModel;
use crate::model::PokeModel;
use crate::record::PokeRecord;
use crate::report::ModelScore;
use crate::response::ResponseModel;
use crate::search::{search, SearchConfig, SearchError};
use serde::Serialize;
use std::collections::HashMap;
use std::time::Instant;

/// The fold of a poke among `k` folds.
pub fn fold_of(record: &PokeRecord, k: usize, seed: u64) -> usize {
    ((poke_unit(record, seed, 0xF01D) * k as f64) as usize).min(k.saturating_sub(1))
}

/// Largest `k` of the k-NN comparison.
pub const KNN_MAX: usize = 40;

/// Why cross-validation could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CrossValidationError {
    /// `k` is out of range.
    #[error("folds = {0}: must be in 2..=20")]
    Folds(usize),
    /// A training on a fold's training part failed.
    #[error("fold {fold}: {error}")]
    Fold {
        /// The fold.
        fold: usize,
        /// The error.
        error: SearchError,
    },
}

/// The headline numbers of a score, for the fold statistics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Headline {
    /// Direction error median, degrees (moving pokes).
    pub direction_median_deg: f64,
    /// Direction error 90th percentile, degrees.
    pub direction_p90_deg: f64,
    /// Relative speed error median.
    pub speed_rel_median: f64,
    /// Omega RMSE over all pokes, rad/m.
    pub omega_rmse: f64,
    /// Omega RMSE over the moving pokes, rad/m.
    pub omega_rmse_moving: f64,
}

impl Headline {
    fn of(s: &ModelScore) -> Self {
        Headline {
            direction_median_deg: s.errors.direction_median_deg,
            direction_p90_deg: s.errors.direction_p90_deg,
            speed_rel_median: s.errors.speed_rel_median,
            omega_rmse: s.errors.omega_rmse,
            omega_rmse_moving: s.omega_rmse_moving,
        }
    }

    fn values(&self) -> [f64; 5] {
        [self.direction_median_deg, self.direction_p90_deg, self.speed_rel_median, self.omega_rmse, self.omega_rmse_moving]
    }

    fn from_values(v: [f64; 5]) -> Self {
        Headline {
            direction_median_deg: v[0],
            direction_p90_deg: v[1],
            speed_rel_median: v[2],
            omega_rmse: v[3],
            omega_rmse_moving: v[4],
        }
    }
}

/// One model's cross-validated score.
#[derive(Debug, Clone, PartialEq)]
pub struct CvRow {
    /// The model's name.
    pub name: String,
    /// Its score on each fold.
    pub folds: Vec<ModelScore>,
    /// The mean over the folds.
    pub mean: Headline,
    /// The standard deviation over the folds.
    pub sd: Headline,
    /// The score of the pooled out-of-fold predictions.
    pub pooled: ModelScore,
}

impl CvRow {
    /// The table cells `mean ± sd [pooled]` of direction median, p90, speed median and omega RMSE.
    fn cells(&self) -> [String; 4] {
        let cell = |m: f64, sd: f64, p: f64, prec: usize| format!("{m:.prec$} ± {sd:.prec$} [{p:.prec$}]");
        let (m, sd, p) = (&self.mean, &self.sd, &self.pooled.errors);
        [
            cell(m.direction_median_deg, sd.direction_median_deg, p.direction_median_deg, 2),
            cell(m.direction_p90_deg, sd.direction_p90_deg, p.direction_p90_deg, 2),
            cell(m.speed_rel_median, sd.speed_rel_median, p.speed_rel_median, 3),
            cell(m.omega_rmse, sd.omega_rmse, p.omega_rmse, 2),
        ]
    }
}

/// The result of [`CrossValidation::run`].
#[derive(Debug, Clone, PartialEq)]
pub struct CrossValidation {
    /// Folds.
    pub k: usize,
    /// Seed of the fold assignment.
    pub seed: u64,
    /// Usable pokes in each fold.
    pub fold_sizes: Vec<usize>,
    /// One row per model.
    pub rows: Vec<CvRow>,
    /// Mean wall time of one training of the learner (selection + refit) on a fold's training part, s.
    pub fit_seconds_mean: f64,
    /// Mean wall time of one training of the previous learner, s (0 if not run).
    pub previous_seconds_mean: f64,
    /// Wall time of the whole cross-validation, s.
    pub total_seconds: f64,
}

/// Out-of-fold predictions looked up by the poke's `(phi, alpha)`.
struct OutOfFold(HashMap<(u64, u64), [f64; 3]>);

impl ResponseModel for OutOfFold {
    fn predict(&self, phi: f64, alpha: f64) -> [f64; 3] {
        self.0.get(&(phi.to_bits(), alpha.to_bits())).copied().unwrap_or([f64::NAN; 3])
    }
}

fn mean_sd(v: &[Headline]) -> (Headline, Headline) {
    let n = v.len().max(1) as f64;
    let mut m = [0.0; 5];
    let mut s = [0.0; 5];
    for h in v {
        for (a, x) in m.iter_mut().zip(h.values()) {
            *a += x / n;
        }
    }
    for h in v {
        for ((a, x), mu) in s.iter_mut().zip(h.values()).zip(m) {
            *a += (x - mu).powi(2) / (n - 1.0).max(1.0);
        }
    }
    (Headline::from_values(m), Headline::from_values(s.map(f64::sqrt)))
}

impl CrossValidation {
    /// Cross-validates the learner (`fit` with `cfg`), the baseline, k-NN and,
    /// with `previous`, the previous learner on the usable pokes of `object`.
    pub fn run(
        object: &str,
        records: &[PokeRecord],
        k: usize,
        cfg: &FitConfig,
        previous: Option<&SearchConfig>,
        baseline: &QuasiStaticModel,
        moving_threshold: f64,
    ) -> Result<Self, CrossValidationError> {
        if !(2..=20).contains(&k) {
            return Err(CrossValidationError::Folds(k));
        }
        let t0 = Instant::now();
        let usable: Vec<PokeRecord> = records.iter().filter(|r| r.object == object && r.is_valid()).cloned().collect();
        let fold: Vec<usize> = usable.iter().map(|r| fold_of(r, k, cfg.seed)).collect();
        let mut names: Vec<&str> = Vec::new();
        if previous.is_some() {
            names.extend(["previous networks", "previous ensemble"]);
        }
        names.extend(["networks", "ensemble", "quasi-static baseline", "k-NN"]);
        let mut per_fold: Vec<Vec<ModelScore>> = vec![Vec::new(); names.len()];
        let mut oof: Vec<HashMap<(u64, u64), [f64; 3]>> = vec![HashMap::new(); names.len()];
        let (mut fit_s, mut prev_s) = (0.0, 0.0);
        let mut fold_sizes = Vec::new();
        for f in 0..k {
            let train: Vec<PokeRecord> = usable.iter().zip(&fold).filter(|(_, &g)| g != f).map(|(r, _)| r.clone()).collect();
            let test: Vec<PokeRecord> = usable.iter().zip(&fold).filter(|(_, &g)| g == f).map(|(r, _)| r.clone()).collect();
            fold_sizes.push(test.len());
            let prev_model: Option<PokeModel> = match previous {
                Some(pc) => {
                    let t = Instant::now();
                    let m = search(object, &train, pc).map_err(|error| CrossValidationError::Fold { fold: f, error })?.model;
                    prev_s += t.elapsed().as_secs_f64();
                    Some(m)
                }
                None => None,
            };
            let t = Instant::now();
            let new_model = fit(object, &train, cfg).map_err(|error| CrossValidationError::Fold { fold: f, error })?.model;
            fit_s += t.elapsed().as_secs_f64();
            let knn = KnnModel::fit(&train, KNN_MAX);
            let mut models: Vec<Box<dyn Fn(f64, f64) -> [f64; 3] + '_>> = Vec::new();
            if let Some(pm) = &prev_model {
                models.push(Box::new(move |p, a| pm.predict_main(p, a)));
                models.push(Box::new(move |p, a| pm.predict(p, a)));
            }
            let nm = &new_model;
            models.push(Box::new(move |p, a| nm.predict_main(p, a)));
            models.push(Box::new(move |p, a| nm.predict(p, a)));
            models.push(Box::new(|p, a| baseline.response(p, a)));
            let kn = &knn;
            models.push(Box::new(move |p, a| kn.as_ref().map_or([f64::NAN; 3], |m| m.predict(p, a))));
            for (i, m) in models.iter().enumerate() {
                let table = OutOfFold(test.iter().map(|r| ((r.phi.to_bits(), r.alpha.to_bits()), m(r.phi, r.alpha))).collect());
                per_fold[i].push(ModelScore::of(names[i], &table, &test, moving_threshold));
                oof[i].extend(table.0);
            }
        }
        let rows = names
            .iter()
            .enumerate()
            .map(|(i, name)| {
                let heads: Vec<Headline> = per_fold[i].iter().map(Headline::of).collect();
                let (mean, sd) = mean_sd(&heads);
                let pooled = ModelScore::of(name, &OutOfFold(std::mem::take(&mut oof[i])), &usable, moving_threshold);
                CvRow { name: (*name).into(), folds: std::mem::take(&mut per_fold[i]), mean, sd, pooled }
            })
            .collect();
        Ok(CrossValidation {
            k,
            seed: cfg.seed,
            fold_sizes,
            rows,
            fit_seconds_mean: fit_s / k as f64,
            previous_seconds_mean: prev_s / k as f64,
            total_seconds: t0.elapsed().as_secs_f64(),
        })
    }

    /// The table: per model the fold mean ± sd of the headline numbers and the pooled scores.
    pub fn format_table(&self) -> String {
        let mut s = format!(
            "{}-fold cross-validation (folds by poke id, seed {}; {:?} pokes per fold); mean ± sd over folds [pooled out-of-fold]\n",
            self.k, self.seed, self.fold_sizes
        );
        s += &format!(
            "{:<22} {:>24} {:>24} {:>22} {:>22}\n",
            "model", "dir. median (deg)", "dir. p90 (deg)", "speed err. median", "omega RMSE (rad/m)"
        );
        for r in &self.rows {
            let c = r.cells();
            s += &format!("{:<22} {:>24} {:>24} {:>22} {:>22}\n", r.name, c[0], c[1], c[2], c[3]);
        }
        s
    }

    /// The table as Markdown.
    pub fn to_markdown(&self) -> String {
        let mut s = format!(
            "{}-fold cross-validation, folds by a hash of the poke id (seed {}), {:?} pokes per fold. Each fold's models \
             were selected and trained on the other folds only. Mean ± standard deviation over the folds; in brackets \
             the pooled out-of-fold predictions. Omega RMSE over all pokes.\n\n",
            self.k, self.seed, self.fold_sizes
        );
        s += "| model | direction err. median (deg) | direction err. p90 (deg) | speed err. median | omega RMSE (rad/m) |\n";
        s += "|---|---:|---:|---:|---:|\n";
        for r in &self.rows {
            s += &format!("| {} | {} |\n", r.name, r.cells().join(" | "));
        }
        s += &format!(
            "\nOne training of the learner on a fold's training part: {:.2} s (mean)",
            self.fit_seconds_mean
        );
        if self.previous_seconds_mean > 0.0 {
            s += &format!("; of the previous learner: {:.2} s", self.previous_seconds_mean);
        }
        s += &format!("; the whole cross-validation {:.1} s.\n", self.total_seconds);
        s
    }

    /// The cross-validation as a JSON value (non-finite numbers as `null`).
    pub fn to_json_value(&self) -> serde_json::Value {
        let rows: Vec<serde_json::Value> = self
            .rows
            .iter()
            .map(|r| {
                serde_json::json!({
                    "name": r.name,
                    "mean": r.mean,
                    "sd": r.sd,
                    "pooled": serde_json::from_str::<serde_json::Value>(&r.pooled.to_json()).unwrap_or_default(),
                    "folds": r.folds.iter().map(Headline::of).collect::<Vec<_>>(),
                })
            })
            .collect();
        serde_json::json!({
            "k": self.k,
            "seed": self.seed,
            "fold_sizes": self.fold_sizes,
            "models": rows,
            "fit_seconds_mean": self.fit_seconds_mean,
            "previous_seconds_mean": self.previous_seconds_mean,
            "total_seconds": self.total_seconds,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baseline::tests::baseline_pokes;
    use crate::footprint::Footprint;

    #[test]
    fn folds_follow_the_poke_not_its_row() {
        let truth = QuasiStaticModel::new(&Footprint::rectangle(0.09, 0.09), 0.3).unwrap();
        let pokes = baseline_pokes(&truth, "sq", 300, 4);
        let folds: Vec<usize> = pokes.iter().map(|r| fold_of(r, 5, 1)).collect();
        // Dropping a row moves no other poke to another fold.
        let dropped: Vec<usize> = pokes[1..].iter().map(|r| fold_of(r, 5, 1)).collect();
        assert_eq!(&folds[1..], &dropped[..]);
        for f in 0..5 {
            let n = folds.iter().filter(|&&g| g == f).count();
            assert!((35..=85).contains(&n), "fold {f}: {n} pokes");
        }
        assert_ne!(folds, pokes.iter().map(|r| fold_of(r, 5, 2)).collect::<Vec<_>>(), "the seed changes the folds");
    }

    #[test]
    fn every_poke_is_scored_once_by_models_that_never_saw_it() {
        let truth = QuasiStaticModel::new(&Footprint::rectangle(0.09, 0.09), 0.3).unwrap();
        let pokes = baseline_pokes(&truth, "sq", 150, 5);
        let cfg = FitConfig { hidden1: vec![4], hidden2: vec![2], ensemble_members: 2, ..FitConfig::default() };
        let cv = CrossValidation::run("sq", &pokes, 3, &cfg, None, &truth, 0.05).unwrap();
        assert_eq!(cv.fold_sizes.iter().sum::<usize>(), 150);
        let names: Vec<&str> = cv.rows.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(names, ["networks", "ensemble", "quasi-static baseline", "k-NN"]);
        for r in &cv.rows {
            assert_eq!(r.folds.len(), 3);
            assert_eq!(r.pooled.errors.n, 150, "{}", r.name);
        }
        // The data are the baseline's own answers: it is exact out of sample too.
        let b = &cv.rows[2];
        assert!(b.pooled.errors.direction_p90_deg < 1e-6 && b.pooled.errors.omega_rmse < 1e-9, "{:?}", b.pooled);
        // The learned models are scored on pokes they did not train on: not exact.
        assert!(cv.rows[0].pooled.errors.omega_rmse > 1e-3);
        assert!(cv.rows[1].pooled.errors.direction_median_deg < 30.0, "{:?}", cv.rows[1].pooled.errors);
        assert!(CrossValidation::run("sq", &pokes, 1, &cfg, None, &truth, 0.05).is_err());
        assert!(cv.to_markdown().contains("| k-NN |"));
    }
}
