//! The training of `poke train`: architecture selection on the pokes given,
//! then a refit on all of them, with Bayesian regularization ([`train_br`]).
//!
//! 1. The usable pokes are split by [`holdout`] (a hash of each poke's id, so
//!    the split is stable when rows are added or dropped) into a selection
//!    training part and a selection validation part.
//! 2. For each output (vx, vy, omega) every `(h1, h2)` of the grid is trained
//!    ([`fit_br_with_restarts`]) on the training part and scored by its RMSE on
//!    the validation part; the SIMPLEST architecture (fewest weights) within
//!    `tolerance` of the best is chosen.
//! 3. The chosen shapes are refitted on ALL the usable pokes (the main
//!    networks), and `ensemble_members` members on bootstrap resamples of all
//!    of them. [`PokeModel::predict`] averages the members.
//!
//! Only the pokes passed in are used: cross-validation ([`crate::crossval`])
//! calls this on each outer training part. Every job's random stream is derived
//! from `(seed, output, h1, h2, ...)`, so the result does not depend on the
//! number of threads.

use crate::bayes::{fit_br_with_restarts, BrConfig, BrReport};
use crate::encoding::Encoding;
use crate::mlp::{Mlp, MlpError, MAX_HIDDEN};
use crate::model::{NetOutput, PokeModel, TrainingMeta};
use crate::record::PokeRecord;
use crate::samples::Samples;
use crate::search::{SearchConfigError, SearchError, MIN_POKES};
use poke_numeric::SplitMix64;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// Parameters of [`fit`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FitConfig {
    /// Network input encoding.
    pub encoding: Encoding,
    /// Neurons in hidden layer 1 tried.
    pub hidden1: Vec<usize>,
    /// Neurons in hidden layer 2 tried.
    pub hidden2: Vec<usize>,
    /// Accept an architecture whose validation RMSE is at most `best * (1 + tolerance)`.
    pub tolerance: f64,
    /// Fraction of the pokes held out to select the architecture.
    pub validation_fraction: f64,
    /// Seed of the selection split, the initial weights and the bootstrap.
    pub seed: u64,
    /// Worker threads.
    pub threads: usize,
    /// Bootstrap members of the refit (0: the model predicts with the main networks).
    pub ensemble_members: usize,
    /// Training parameters.
    pub br: BrConfig,
    /// The object's footprint (object frame, m) for [`Encoding::Contact`];
    /// stored in the model.
    #[serde(skip)]
    pub footprint: Vec<[f64; 2]>,
}

impl Default for FitConfig {
    fn default() -> Self {
        FitConfig {
            encoding: Encoding::Periodic,
            hidden1: vec![4, 8, 12],
            hidden2: vec![2, 4, 6],
            tolerance: 0.02,
            validation_fraction: 0.25,
            seed: 1,
            threads: 2,
            ensemble_members: 8,
            br: BrConfig::default(),
            footprint: Vec::new(),
        }
    }
}

impl FitConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), SearchConfigError> {
        let err = |message: String| Err(SearchConfigError { message });
        for (name, r) in [("hidden1", &self.hidden1), ("hidden2", &self.hidden2)] {
            if r.is_empty() || r.iter().any(|&h| h < 1 || h > MAX_HIDDEN) {
                return err(format!("fit.{name} = {r:?}: must be a non-empty list of 1..={MAX_HIDDEN}"));
            }
        }
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return err(format!("fit.tolerance = {}: must be finite and >= 0", self.tolerance));
        }
        if !(self.validation_fraction > 0.0 && self.validation_fraction < 1.0) {
            return err(format!("fit.validation_fraction = {}: must be in (0, 1)", self.validation_fraction));
        }
        if !(1..=64).contains(&self.threads) {
            return err(format!("fit.threads = {}: must be in 1..=64", self.threads));
        }
        if self.encoding == Encoding::Contact && self.footprint.len() < 3 {
            return err(format!(
                "fit.footprint = {} vertices: encoding \"contact\" needs the object's footprint (>= 3 vertices)",
                self.footprint.len()
            ));
        }
        if self.ensemble_members > 100 {
            return err(format!("fit.ensemble_members = {}: must be <= 100", self.ensemble_members));
        }
        if self.br.max_iterations == 0 || !(1..=100).contains(&self.br.restarts) {
            return err(format!(
                "fit.br: max_iterations = {}, restarts = {}: must be >= 1 and in 1..=100",
                self.br.max_iterations, self.br.restarts
            ));
        }
        Ok(())
    }
}

/// The score of one architecture of one output in the selection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitArchitecture {
    /// The output.
    pub output: NetOutput,
    /// Neurons in hidden layer 1.
    pub hidden1: usize,
    /// Neurons in hidden layer 2.
    pub hidden2: usize,
    /// Weights and biases.
    pub n_params: usize,
    /// RMSE on the selection validation part, physical units.
    pub validation_rmse: f64,
    /// The training report on the selection training part.
    pub report: BrReport,
}

/// The outcome of [`fit`].
#[derive(Debug, Clone)]
pub struct FitResult {
    /// The model refitted on all the pokes given.
    pub model: PokeModel,
    /// The chosen architecture of vx, vy, omega.
    pub selected: [FitArchitecture; 3],
    /// The refit's training reports of the main vx, vy, omega networks.
    pub refit: [BrReport; 3],
    /// Every architecture tried.
    pub table: Vec<FitArchitecture>,
    /// Wall time of the selection, s.
    pub search_seconds: f64,
    /// Wall time of the refit (main networks and ensemble), s.
    pub refit_seconds: f64,
}

/// A number in `[0, 1)` fixed by the poke's id and a salt: the basis of every
/// split by poke (selection hold-out, cross-validation folds).
pub fn poke_unit(record: &PokeRecord, seed: u64, salt: u64) -> f64 {
    SplitMix64::derived(seed, &[salt, record.id()]).next_f64()
}

/// Whether a poke is in the selection validation part (`fraction` of the pokes on average).
pub fn holdout(record: &PokeRecord, fraction: f64, seed: u64) -> bool {
    poke_unit(record, seed, 0x5E1EC7) < fraction
}

/// Runs `f` on jobs `0..n` on `threads` workers, the jobs taken in `order`;
/// the results in job order.
pub(crate) fn parallel_map<T: Send>(n: usize, order: &[usize], threads: usize, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    let next = AtomicUsize::new(0);
    let mut results: Vec<Option<T>> = (0..n).map(|_| None).collect();
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads.min(n).max(1))
            .map(|_| {
                s.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let k = next.fetch_add(1, Ordering::Relaxed);
                        if k >= order.len() {
                            break;
                        }
                        done.push((order[k], f(order[k])));
                    }
                    done
                })
            })
            .collect();
        for h in handles {
            // A worker can only panic on a bug; re-raise it.
            for (j, r) in h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)) {
                results[j] = Some(r);
            }
        }
    });
    results.into_iter().flatten().collect()
}

fn samples(records: &[&PokeRecord], enc: Encoding, footprint: &[[f64; 2]], out: NetOutput) -> Samples {
    let mut s = Samples::new(enc.n_inputs());
    for r in records {
        s.push(enc.encode_on(footprint, r.phi, r.alpha).as_slice(), r.response()[out.index()]);
    }
    s
}

fn rmse(m: &Mlp, s: &Samples) -> f64 {
    if s.is_empty() {
        return f64::NAN;
    }
    let sse: f64 = (0..s.len()).map(|i| (m.eval(s.input(i)) - s.target(i)).powi(2)).sum();
    (sse / s.len() as f64).sqrt()
}

/// Trains the model of `object` on its usable pokes in `records` (see the module docs).
pub fn fit(object: &str, records: &[PokeRecord], cfg: &FitConfig) -> Result<FitResult, SearchError> {
    cfg.validate().map_err(SearchError::Config)?;
    let usable: Vec<&PokeRecord> = records.iter().filter(|r| r.object == object && r.is_valid()).collect();
    if usable.len() < MIN_POKES {
        return Err(SearchError::TooFewPokes { object: object.into(), found: usable.len(), needed: MIN_POKES });
    }
    let (val, train): (Vec<&PokeRecord>, Vec<&PokeRecord>) =
        usable.iter().partition(|r| holdout(r, cfg.validation_fraction, cfg.seed));
    let enc = cfg.encoding;
    let fp: &[[f64; 2]] = if enc == Encoding::Contact { &cfg.footprint } else { &[] };
    let ni = enc.n_inputs();
    let sel: Vec<(Samples, Samples)> =
        NetOutput::ALL.iter().map(|&o| (samples(&train, enc, fp, o), samples(&val, enc, fp, o))).collect();
    let all: Vec<Samples> = NetOutput::ALL.iter().map(|&o| samples(&usable, enc, fp, o)).collect();

    let mut jobs: Vec<(NetOutput, usize, usize)> = Vec::new();
    for &o in &NetOutput::ALL {
        for &h1 in &cfg.hidden1 {
            for &h2 in &cfg.hidden2 {
                jobs.push((o, h1, h2));
            }
        }
    }
    let mut order: Vec<usize> = (0..jobs.len()).collect();
    order.sort_by_key(|&j| std::cmp::Reverse(Mlp::param_count(ni, jobs[j].1, jobs[j].2)));
    let t0 = Instant::now();
    let results = parallel_map(jobs.len(), &order, cfg.threads, |j| -> Result<FitArchitecture, MlpError> {
        let (o, h1, h2) = jobs[j];
        let (tr, va) = &sel[o.index()];
        let seed = SplitMix64::derived(cfg.seed, &[0xF17, o.index() as u64]).next_u64();
        let (m, report) = fit_br_with_restarts(ni, h1, h2, tr, &cfg.br, seed)?;
        Ok(FitArchitecture { output: o, hidden1: h1, hidden2: h2, n_params: m.n_params(), validation_rmse: rmse(&m, va), report })
    });
    let table: Vec<FitArchitecture> = results.into_iter().collect::<Result<_, _>>().map_err(SearchError::Network)?;
    let search_seconds = t0.elapsed().as_secs_f64();

    let mut selected = Vec::with_capacity(3);
    for &o in &NetOutput::ALL {
        let cands: Vec<&FitArchitecture> = table.iter().filter(|a| a.output == o).collect();
        let score = |a: &FitArchitecture| if a.validation_rmse.is_finite() { a.validation_rmse } else { f64::INFINITY };
        let best = cands.iter().map(|a| score(a)).fold(f64::INFINITY, f64::min);
        let pick = cands
            .iter()
            .filter(|a| score(a) <= best * (1.0 + cfg.tolerance))
            .min_by(|a, b| a.n_params.cmp(&b.n_params).then(score(a).total_cmp(&score(b))))
            .or(cands.first())
            .copied()
            .ok_or_else(|| SearchError::Config(SearchConfigError { message: "fit: empty grid".into() }))?;
        selected.push(*pick);
    }

    // Refit on every poke: the main networks (job k = 0) and the bootstrap members (k >= 1).
    let t1 = Instant::now();
    let n = usable.len();
    let refit_jobs: Vec<(usize, NetOutput)> =
        (0..=cfg.ensemble_members).flat_map(|k| NetOutput::ALL.iter().map(move |&o| (k, o))).collect();
    let order: Vec<usize> = (0..refit_jobs.len()).collect();
    let member_cfg = BrConfig { restarts: 1, ..cfg.br.clone() };
    let fitted = parallel_map(refit_jobs.len(), &order, cfg.threads, |j| {
        let (k, o) = refit_jobs[j];
        let a = &selected[o.index()];
        let seed = SplitMix64::derived(cfg.seed, &[0x4EF17, k as u64, o.index() as u64]).next_u64();
        if k == 0 {
            fit_br_with_restarts(ni, a.hidden1, a.hidden2, &all[o.index()], &cfg.br, seed)
        } else {
            // The resample depends on k only: one resample per member.
            let mut rng = SplitMix64::derived(cfg.seed, &[0xB0075, k as u64]);
            let idx: Vec<usize> = (0..n).map(|_| rng.below(n)).collect();
            fit_br_with_restarts(ni, a.hidden1, a.hidden2, &all[o.index()].select(&idx), &member_cfg, seed)
        }
    });
    let fitted: Vec<(Mlp, BrReport)> = fitted.into_iter().collect::<Result<_, _>>().map_err(SearchError::Network)?;
    let refit_seconds = t1.elapsed().as_secs_f64();
    let nets = [fitted[0].0.clone(), fitted[1].0.clone(), fitted[2].0.clone()];
    let refit = [fitted[0].1, fitted[1].1, fitted[2].1];
    let ensemble: Vec<[Mlp; 3]> =
        fitted[3..].chunks_exact(3).map(|c| [c[0].0.clone(), c[1].0.clone(), c[2].0.clone()]).collect();
    let selected = [selected[0], selected[1], selected[2]];
    let model = PokeModel {
        object: object.into(),
        encoding: enc,
        footprint: fp.to_vec(),
        nets,
        ensemble,
        meta: TrainingMeta {
            seed: cfg.seed,
            n_pokes: n,
            n_train: n,
            n_validation: val.len(),
            validation_rmse: [selected[0].validation_rmse, selected[1].validation_rmse, selected[2].validation_rmse],
            selection_tolerance: cfg.tolerance,
        },
    };
    Ok(FitResult { model, selected, refit, table, search_seconds, refit_seconds })
}

impl FitResult {
    /// The table of the chosen networks (Markdown when `markdown`, else aligned text).
    pub fn format_table(&self, markdown: bool) -> String {
        let inputs = match self.model.encoding {
            Encoding::Raw => "phi, alpha (raw)",
            Encoding::Periodic => "sin/cos of phi, alpha",
            Encoding::Contact => "contact point, push dir.",
        };
        let header = ["net", "NN inputs", "L1", "L2", "selection val. RMSE", "refit train RMSE", "eff. params", "weight decay"];
        let rows: Vec<[String; 8]> = self
            .selected
            .iter()
            .zip(&self.refit)
            .map(|(a, r)| {
                [
                    a.output.as_str().to_string(),
                    inputs.to_string(),
                    a.hidden1.to_string(),
                    a.hidden2.to_string(),
                    format!("{:.5}", a.validation_rmse),
                    format!("{:.5}", r.train_rmse),
                    format!("{:.1} of {}", r.effective_params, a.n_params),
                    format!("{:.2e}", r.lambda),
                ]
            })
            .collect();
        let mut s = String::new();
        if markdown {
            s += &format!("| {} |\n|---|---|---:|---:|---:|---:|---:|---:|\n", header.join(" | "));
            for r in &rows {
                s += &format!("| {} |\n", r.join(" | "));
            }
        } else {
            s += &format!(
                "{:<6} {:<22} {:>3} {:>3} {:>20} {:>17} {:>14} {:>13}\n",
                header[0], header[1], header[2], header[3], header[4], header[5], header[6], header[7]
            );
            for r in &rows {
                s += &format!(
                    "{:<6} {:<22} {:>3} {:>3} {:>20} {:>17} {:>14} {:>13}\n",
                    r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7]
                );
            }
        }
        s
    }

    /// The chosen networks and timings as a JSON value.
    pub fn to_json_value(&self) -> serde_json::Value {
        let nets: Vec<serde_json::Value> = self
            .selected
            .iter()
            .zip(&self.refit)
            .map(|(a, r)| {
                serde_json::json!({
                    "output": a.output.as_str(),
                    "hidden1": a.hidden1,
                    "hidden2": a.hidden2,
                    "n_params": a.n_params,
                    "selection_validation_rmse": a.validation_rmse,
                    "refit_train_rmse": r.train_rmse,
                    "effective_params": r.effective_params,
                    "weight_decay": r.lambda,
                    "iterations": r.iterations,
                })
            })
            .collect();
        serde_json::json!({
            "encoding": self.model.encoding,
            "n_pokes": self.model.meta.n_pokes,
            "n_selection_validation": self.model.meta.n_validation,
            "architectures_per_output": self.table.len() / 3,
            "ensemble_members": self.model.ensemble.len(),
            "nets": nets,
            "search_seconds": self.search_seconds,
            "refit_seconds": self.refit_seconds,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baseline::tests::baseline_pokes;
    use crate::baseline::QuasiStaticModel;
    use crate::evaluation::evaluate;
    use crate::footprint::Footprint;

    #[test]
    fn the_model_is_refitted_on_every_poke_and_learns_the_baseline() {
        let truth = QuasiStaticModel::new(&Footprint::rectangle(0.09, 0.09), 0.3).unwrap();
        let pokes = baseline_pokes(&truth, "sq", 300, 21);
        let test = baseline_pokes(&truth, "sq", 1000, 22);
        let cfg = FitConfig { hidden1: vec![4, 8], hidden2: vec![2, 4], ensemble_members: 3, ..FitConfig::default() };
        let r = fit("sq", &pokes, &cfg).unwrap();
        assert_eq!(r.model.meta.n_pokes, 300);
        assert_eq!(r.model.meta.n_train, 300, "refit on all pokes");
        let held = pokes.iter().filter(|p| holdout(p, cfg.validation_fraction, cfg.seed)).count();
        assert_eq!(r.model.meta.n_validation, held);
        assert!((50..=100).contains(&held), "{held}");
        assert_eq!(r.model.ensemble.len(), 3);
        assert_eq!(r.table.len(), 3 * 4);
        let e = evaluate(&r.model, &test, 0.05);
        println!("fit on baseline pokes: {e:?}");
        assert!(e.direction_median_deg < 5.0 && e.speed_rel_median < 0.1, "{e:?}");
        let same = fit("sq", &pokes, &FitConfig { threads: 1, ..cfg.clone() }).unwrap();
        assert_eq!(same.model, r.model, "the thread count does not change the model");
        let bad = FitConfig { hidden1: vec![], ..cfg };
        assert!(fit("sq", &pokes, &bad).is_err());
    }
}
