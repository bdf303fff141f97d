//! Architecture search and training of the three response networks.
//!
//! For each output (vx, vy, omega) every hidden-layer pair `(h1, h2)` of the
//! grid is trained by Levenberg-Marquardt ([`fit_with_restarts`]) on the
//! training part and scored by its RMSE on the held-out validation part. The
//! chosen architecture is the SIMPLEST (fewest weights) whose validation RMSE
//! is within `tolerance` (a fraction) of the best one; ties go to the lower
//! error. Then `ensemble_members` extra networks of the chosen shapes are
//! trained on bootstrap resamples of the training part (for
//! [`PokeModel::uncertainty`]).
//!
//! Jobs run on `threads` worker threads (`std::thread::scope`); every job's
//! random stream is derived from `(seed, output, h1, h2, restart)`, so the
//! result does not depend on scheduling or on the number of threads.

use crate::dataset::split_indices;
use crate::encoding::Encoding;
use crate::lm::{fit_with_restarts, LmConfig, LmReport};
use crate::mlp::{Mlp, MlpError, MAX_HIDDEN};
use crate::model::{NetOutput, PokeModel, TrainingMeta};
use crate::record::PokeRecord;
use poke_numeric::SplitMix64;
use crate::samples::Samples;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// Search parameters (a TOML table; every key optional).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SearchConfig {
    /// Network input encoding.
    pub encoding: Encoding,
    /// Inclusive range `[min, max]` of neurons in hidden layer 1.
    pub hidden1: [usize; 2],
    /// Inclusive range `[min, max]` of neurons in hidden layer 2.
    pub hidden2: [usize; 2],
    /// Accept an architecture whose validation RMSE is at most
    /// `best * (1 + tolerance)`.
    pub tolerance: f64,
    /// Fraction of the usable pokes held out for validation.
    pub validation_fraction: f64,
    /// Seed of the split, the initial weights and the bootstrap.
    pub seed: u64,
    /// Worker threads.
    pub threads: usize,
    /// Bootstrap ensemble members trained after the search (0: none).
    pub ensemble_members: usize,
    /// Levenberg-Marquardt parameters.
    pub lm: LmConfig,
}

impl Default for SearchConfig {
    fn default() -> Self {
        SearchConfig {
            encoding: Encoding::Periodic,
            hidden1: [1, 15],
            hidden2: [1, 8],
            tolerance: 0.05,
            validation_fraction: 0.3,
            seed: 1,
            threads: 2,
            ensemble_members: 5,
            lm: LmConfig::default(),
        }
    }
}

/// A search configuration value out of range: the field, value and range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct SearchConfigError {
    /// The message (`search.tolerance = -1: must be >= 0`).
    pub message: String,
}


impl SearchConfig {
    /// Parses a TOML document (the keys of this struct, `[lm]` sub-table) and validates it.
    pub fn from_toml_str(text: &str) -> Result<Self, SearchConfigError> {
        let c: SearchConfig =
            toml::from_str(text).map_err(|e| SearchConfigError { message: format!("search config: {e}") })?;
        c.validate()?;
        Ok(c)
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), SearchConfigError> {
        let err = |message: String| Err(SearchConfigError { message });
        for (name, r) in [("hidden1", self.hidden1), ("hidden2", self.hidden2)] {
            if r[0] < 1 || r[0] > r[1] || r[1] > MAX_HIDDEN {
                return err(format!("search.{name} = {r:?}: must be [min, max] with 1 <= min <= max <= {MAX_HIDDEN}"));
            }
        }
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return err(format!("search.tolerance = {}: must be finite and >= 0", self.tolerance));
        }
        if !(self.validation_fraction > 0.0 && self.validation_fraction < 1.0) {
            return err(format!("search.validation_fraction = {}: must be in (0, 1)", self.validation_fraction));
        }
        if !(1..=64).contains(&self.threads) {
            return err(format!("search.threads = {}: must be in 1..=64", self.threads));
        }
        if self.ensemble_members > 100 {
            return err(format!("search.ensemble_members = {}: must be <= 100", self.ensemble_members));
        }
        self.lm.validate().map_err(|m| SearchConfigError { message: format!("search.{m}") })
    }
}

/// The score of one architecture for one output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArchitectureResult {
    /// The output.
    pub output: NetOutput,
    /// Neurons in hidden layer 1.
    pub hidden1: usize,
    /// Neurons in hidden layer 2.
    pub hidden2: usize,
    /// Weights and biases.
    pub n_params: usize,
    /// The best restart's training report.
    pub report: LmReport,
}

/// Why the search could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SearchError {
    /// The configuration is invalid.
    #[error("{0}")]
    Config(SearchConfigError),
    /// A network could not be built (not expected after validation).
    #[error("network: {0}")]
    Network(MlpError),
    /// Too few usable pokes of the object.
    #[error("object {object:?}: {found} usable pokes: need at least {needed}")]
    TooFewPokes {
        /// The object.
        object: String,
        /// Usable (valid, finite) pokes found.
        found: usize,
        /// Needed.
        needed: usize,
    },
}


/// The outcome of a search.
#[derive(Debug, Clone)]
pub struct SearchResult {
    /// The trained model (chosen architectures + ensemble).
    pub model: PokeModel,
    /// The chosen architecture of vx, vy, omega.
    pub selected: [ArchitectureResult; 3],
    /// Every architecture tried, grouped by output, then by `(h1, h2)`.
    pub table: Vec<ArchitectureResult>,
    /// Wall time of the grid search, s.
    pub search_seconds: f64,
    /// Wall time of the ensemble training, s.
    pub ensemble_seconds: f64,
}

/// Least number of usable pokes [`search`] accepts.
pub const MIN_POKES: usize = 10;

fn output_label(o: NetOutput) -> &'static str {
    match o {
        NetOutput::Vx => "velocity x / speed",
        NetOutput::Vy => "velocity y / speed",
        NetOutput::Omega => "angular velocity / speed",
    }
}

fn build_samples(records: &[&PokeRecord], idx: &[usize], enc: Encoding, out: NetOutput) -> Samples {
    let mut s = Samples::new(enc.n_inputs());
    for &i in idx {
        let r = records[i];
        s.push(enc.encode(r.phi, r.alpha).as_slice(), r.response()[out.index()]);
    }
    s
}

/// Runs the architecture search for one object on its valid pokes
/// (`records` of other objects and records without the VALID flag are skipped).
pub fn search(object: &str, records: &[PokeRecord], cfg: &SearchConfig) -> Result<SearchResult, SearchError> {
    cfg.validate().map_err(SearchError::Config)?;
    let usable: Vec<&PokeRecord> = records.iter().filter(|r| r.object == object && r.is_valid()).collect();
    if usable.len() < MIN_POKES {
        return Err(SearchError::TooFewPokes { object: object.into(), found: usable.len(), needed: MIN_POKES });
    }
    let split = split_indices(usable.len(), cfg.validation_fraction, cfg.seed);
    let enc = cfg.encoding;
    let ni = enc.n_inputs();
    let data: Vec<(Samples, Samples)> = NetOutput::ALL
        .iter()
        .map(|&o| (build_samples(&usable, &split.train, enc, o), build_samples(&usable, &split.validation, enc, o)))
        .collect();

    // Jobs: (output, h1, h2), largest first for load balance.
    let mut jobs: Vec<(NetOutput, usize, usize)> = Vec::new();
    for &o in &NetOutput::ALL {
        for h1 in cfg.hidden1[0]..=cfg.hidden1[1] {
            for h2 in cfg.hidden2[0]..=cfg.hidden2[1] {
                jobs.push((o, h1, h2));
            }
        }
    }
    let mut order: Vec<usize> = (0..jobs.len()).collect();
    order.sort_by_key(|&j| std::cmp::Reverse(Mlp::param_count(ni, jobs[j].1, jobs[j].2)));

    let t0 = Instant::now();
    let next = AtomicUsize::new(0);
    let run_job = |j: usize| -> Result<(Mlp, ArchitectureResult), MlpError> {
        let (o, h1, h2) = jobs[j];
        let (train, val) = &data[o.index()];
        let seed = SplitMix64::derived(cfg.seed, &[0x5EA7C4, o.index() as u64]).next_u64();
        let (m, report) = fit_with_restarts(ni, h1, h2, train, val, &cfg.lm, seed)?;
        let res = ArchitectureResult { output: o, hidden1: h1, hidden2: h2, n_params: m.n_params(), report };
        Ok((m, res))
    };
    let mut results: Vec<Option<Result<(Mlp, ArchitectureResult), MlpError>>> = vec![None; jobs.len()];
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..cfg.threads.min(jobs.len()).max(1))
            .map(|_| {
                s.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let k = next.fetch_add(1, Ordering::Relaxed);
                        if k >= order.len() {
                            break;
                        }
                        let j = order[k];
                        done.push((j, run_job(j)));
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
    let search_seconds = t0.elapsed().as_secs_f64();
    let results: Vec<(Mlp, ArchitectureResult)> =
        results.into_iter().flatten().collect::<Result<_, _>>().map_err(SearchError::Network)?;

    // Selection per output.
    let mut chosen: Vec<(Mlp, ArchitectureResult)> = Vec::with_capacity(3);
    for &o in &NetOutput::ALL {
        let cands: Vec<&(Mlp, ArchitectureResult)> = results.iter().filter(|(_, r)| r.output == o).collect();
        let best = cands.iter().map(|(_, r)| r.report.validation_rmse).fold(f64::INFINITY, f64::min);
        let limit = best * (1.0 + cfg.tolerance);
        let pick = cands
            .iter()
            .filter(|(_, r)| r.report.validation_rmse <= limit)
            .min_by(|a, b| {
                a.1.n_params
                    .cmp(&b.1.n_params)
                    .then(a.1.report.validation_rmse.total_cmp(&b.1.report.validation_rmse))
            })
            .map(|x| (*x).clone());
        match pick {
            Some(p) => chosen.push(p),
            // Only when every candidate's error is NaN.
            None => match cands.first() {
                Some(c) => chosen.push((*c).clone()),
                None => return Err(SearchError::Config(SearchConfigError { message: "search: empty grid".into() })),
            },
        }
    }

    // Bootstrap ensemble of the chosen shapes.
    let t1 = Instant::now();
    let ens_cfg = LmConfig { restarts: 1, ..cfg.lm.clone() };
    let n_train = split.train.len();
    let ensemble_jobs: Vec<(usize, NetOutput)> =
        (0..cfg.ensemble_members).flat_map(|k| NetOutput::ALL.iter().map(move |&o| (k, o))).collect();
    let next = AtomicUsize::new(0);
    let mut members: Vec<Option<Result<Mlp, MlpError>>> = vec![None; ensemble_jobs.len()];
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..cfg.threads.min(ensemble_jobs.len()).max(1))
            .map(|_| {
                s.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let j = next.fetch_add(1, Ordering::Relaxed);
                        if j >= ensemble_jobs.len() {
                            break;
                        }
                        let (k, o) = ensemble_jobs[j];
                        // The bootstrap resample depends on k only: one resample per member.
                        let mut rng = SplitMix64::derived(cfg.seed, &[0xB0075, k as u64]);
                        let idx: Vec<usize> = (0..n_train).map(|_| rng.below(n_train)).collect();
                        let (train, val) = &data[o.index()];
                        let boot = train.select(&idx);
                        let arch = &chosen[o.index()].1;
                        let seed = SplitMix64::derived(cfg.seed, &[0xE45E, k as u64, o.index() as u64]).next_u64();
                        let m = fit_with_restarts(ni, arch.hidden1, arch.hidden2, &boot, val, &ens_cfg, seed)
                            .map(|(m, _)| m);
                        done.push((j, m));
                    }
                    done
                })
            })
            .collect();
        for h in handles {
            for (j, m) in h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)) {
                members[j] = Some(m);
            }
        }
    });
    let members: Vec<Mlp> =
        members.into_iter().flatten().collect::<Result<_, _>>().map_err(SearchError::Network)?;
    let ensemble: Vec<[Mlp; 3]> =
        members.chunks_exact(3).map(|c| [c[0].clone(), c[1].clone(), c[2].clone()]).collect();
    let ensemble_seconds = t1.elapsed().as_secs_f64();

    let selected = [chosen[0].1, chosen[1].1, chosen[2].1];
    let model = PokeModel {
        object: object.into(),
        encoding: enc,
        footprint: Vec::new(),
        nets: [chosen[0].0.clone(), chosen[1].0.clone(), chosen[2].0.clone()],
        ensemble,
        meta: TrainingMeta {
            seed: cfg.seed,
            n_pokes: usable.len(),
            n_train: split.train.len(),
            n_validation: split.validation.len(),
            validation_rmse: [
                selected[0].report.validation_rmse,
                selected[1].report.validation_rmse,
                selected[2].report.validation_rmse,
            ],
            selection_tolerance: cfg.tolerance,
        },
    };
    let mut table: Vec<ArchitectureResult> = results.into_iter().map(|(_, r)| r).collect();
    table.sort_by_key(|r| (r.output.index(), r.hidden1, r.hidden2));
    Ok(SearchResult { model, selected, table, search_seconds, ensemble_seconds })
}

impl SearchResult {
    /// The paper-style table of the chosen networks.
    pub fn format_table(&self) -> String {
        let inputs = match self.model.encoding {
            Encoding::Raw => "phi, alpha (raw)",
            Encoding::Periodic => "sin/cos phi, alpha",
            Encoding::Contact => "contact point, push direction",
        };
        let mut s = format!(
            "{:<6} {:<20} {:>3} {:>3} {:<26} {:>15}\n",
            "net", "NN inputs", "L1", "L2", "NN output", "validation RMSE"
        );
        for r in &self.selected {
            s += &format!(
                "{:<6} {:<20} {:>3} {:>3} {:<26} {:>15.5}\n",
                r.output.as_str(),
                inputs,
                r.hidden1,
                r.hidden2,
                output_label(r.output),
                r.report.validation_rmse
            );
        }
        s
    }

    /// The validation RMSE of every `(h1, h2)` tried for one output, as a grid
    /// (rows h1, columns h2).
    pub fn format_grid(&self, output: NetOutput) -> String {
        let rows: Vec<&ArchitectureResult> = self.table.iter().filter(|r| r.output == output).collect();
        let mut h2s: Vec<usize> = rows.iter().map(|r| r.hidden2).collect();
        h2s.sort_unstable();
        h2s.dedup();
        let mut h1s: Vec<usize> = rows.iter().map(|r| r.hidden1).collect();
        h1s.sort_unstable();
        h1s.dedup();
        let mut s = format!("{} validation RMSE, rows h1, columns h2\n   h1", output.as_str());
        for h2 in &h2s {
            s += &format!(" {h2:>8}");
        }
        s.push('\n');
        for h1 in &h1s {
            s += &format!("{h1:>5}");
            for h2 in &h2s {
                match rows.iter().find(|r| r.hidden1 == *h1 && r.hidden2 == *h2) {
                    Some(r) => s += &format!(" {:>8.5}", r.report.validation_rmse),
                    None => s += &format!(" {:>8}", "-"),
                }
            }
            s.push('\n');
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baseline::tests::baseline_pokes;
    use crate::baseline::QuasiStaticModel;
    use crate::evaluation::evaluate;
    use crate::footprint::Footprint;

    fn run(enc: Encoding, cfg_mod: impl Fn(&mut SearchConfig)) -> (SearchResult, crate::evaluation::ResponseErrors) {
        let truth = QuasiStaticModel::new(&Footprint::rectangle(0.09, 0.09), 0.3).unwrap();
        let pokes = baseline_pokes(&truth, "square", 400, 2024);
        let test = baseline_pokes(&truth, "square", 2000, 77);
        let mut cfg = SearchConfig { encoding: enc, ..SearchConfig::default() };
        cfg_mod(&mut cfg);
        let res = search("square", &pokes, &cfg).unwrap();
        let err = evaluate(&res.model, &test, 0.05);
        (res, err)
    }

    /// Benchmark and quality check of the full search (minutes in a debug
    /// build; `cargo test --release -p learner -- --ignored --nocapture`).
    #[test]
    #[ignore = "benchmark: trains the full architecture grid"]
    fn learns_the_baseline_from_400_pokes() {
        for enc in [Encoding::Raw, Encoding::Periodic] {
            let (res, err) = run(enc, |_| {});
            println!("encoding {enc}: search {:.2} s, ensemble {:.2} s", res.search_seconds, res.ensemble_seconds);
            print!("{}", res.format_table());
            println!("{{\"bench\":\"learn_baseline_400\",\"encoding\":\"{enc}\",\"search_s\":{:.3},\"errors\":{}}}", res.search_seconds, err.to_json());
            assert_eq!(res.model.meta.n_pokes, 400);
            assert_eq!(res.table.len(), 3 * 15 * 8);
            assert!(err.direction_median_deg <= 5.0, "{enc}: direction median {:.2} deg", err.direction_median_deg);
            assert!(err.speed_rel_median <= 0.10, "{enc}: speed error median {:.3}", err.speed_rel_median);
            assert!(err.omega_rmse < 0.8 * err.omega_rms, "{enc}: omega rmse {:.3} vs rms {:.3}", err.omega_rmse, err.omega_rms);
            // The search time is a benchmark (target <= 60 s), printed above, not asserted.
            // Pokes pointing away were learned to leave the object (nearly) still.
            assert!(err.still_speed_mean < 0.05, "{enc}: still pokes predicted at {:.3}", err.still_speed_mean);
        }
    }

    fn small(cfg: &mut SearchConfig) {
        cfg.hidden1 = [1, 4];
        cfg.hidden2 = [1, 2];
        cfg.ensemble_members = 2;
    }

    /// The fast stand-in for [`learns_the_baseline_from_400_pokes`]: a small
    /// grid on the same pokes still learns the directions of the baseline.
    #[test]
    fn a_small_grid_learns_the_baseline_directions() {
        let (res, err) = run(Encoding::Periodic, |c| {
            small(c);
            c.ensemble_members = 0;
        });
        println!("small grid: direction median {:.2} deg, speed median {:.3}", err.direction_median_deg, err.speed_rel_median);
        assert_eq!(res.model.meta.n_pokes, 400);
        assert_eq!(res.table.len(), 3 * 4 * 2);
        assert!(err.direction_median_deg <= 15.0, "direction median {:.2} deg", err.direction_median_deg);
        assert!(err.speed_rel_median <= 0.15, "speed error median {:.3}", err.speed_rel_median);
    }

    #[test]
    fn search_is_deterministic_and_independent_of_the_thread_count() {
        let truth = QuasiStaticModel::new(&Footprint::rectangle(0.08, 0.05), 0.4).unwrap();
        let pokes = baseline_pokes(&truth, "box", 120, 3);
        let mut cfg = SearchConfig::default();
        small(&mut cfg);
        let a = search("box", &pokes, &cfg).unwrap();
        let b = search("box", &pokes, &cfg).unwrap();
        cfg.threads = 1;
        let c = search("box", &pokes, &cfg).unwrap();
        assert_eq!(a.model, b.model);
        assert_eq!(a.model, c.model);
        assert_eq!(a.model.ensemble.len(), 2);
        cfg.seed = 2;
        assert_ne!(search("box", &pokes, &cfg).unwrap().model, a.model);
    }

    #[test]
    fn selection_takes_the_simplest_net_within_the_tolerance() {
        let truth = QuasiStaticModel::new(&Footprint::rectangle(0.08, 0.05), 0.4).unwrap();
        let pokes = baseline_pokes(&truth, "box", 120, 4);
        let mut cfg = SearchConfig { ensemble_members: 0, ..SearchConfig::default() };
        small(&mut cfg);
        cfg.ensemble_members = 0;
        cfg.tolerance = 0.0;
        let strict = search("box", &pokes, &cfg).unwrap();
        for sel in &strict.selected {
            let best = strict
                .table
                .iter()
                .filter(|r| r.output == sel.output)
                .map(|r| r.report.validation_rmse)
                .fold(f64::INFINITY, f64::min);
            assert_eq!(sel.report.validation_rmse, best);
        }
        cfg.tolerance = 1e9;
        let loose = search("box", &pokes, &cfg).unwrap();
        for sel in &loose.selected {
            assert_eq!((sel.hidden1, sel.hidden2), (1, 1));
        }
        // Selected nets are the ones stored in the model.
        assert_eq!(loose.model.nets[2].hidden1(), 1);
        assert!(loose.model.ensemble.is_empty());
        let t = strict.format_table();
        assert!(t.contains("omega") && t.contains("validation RMSE"), "{t}");
        assert!(strict.format_grid(NetOutput::Vx).lines().count() == 6);
    }

    #[test]
    fn ensemble_uncertainty_is_higher_where_there_are_no_pokes() {
        let truth = QuasiStaticModel::new(&Footprint::rectangle(0.09, 0.09), 0.3).unwrap();
        // Pokes only on the half phi in [0, pi), pushing inwards.
        let pokes: Vec<PokeRecord> = baseline_pokes(&truth, "sq", 600, 8)
            .into_iter()
            .filter(|p| p.phi < core::f64::consts::PI && p.alpha.abs() < 1.2)
            .take(150)
            .collect();
        let cfg = SearchConfig { hidden1: [6, 6], hidden2: [3, 3], ensemble_members: 6, ..SearchConfig::default() };
        let model = search("sq", &pokes, &cfg).unwrap().model;
        assert_eq!(model.ensemble.len(), 6);
        let mean_u = |lo: f64| {
            let mut s = 0.0;
            for i in 0..60 {
                for a in [-0.8, -0.3, 0.0, 0.3, 0.8] {
                    s += model.uncertainty(lo + 0.15 + 2.84 * i as f64 / 60.0, a);
                }
            }
            s / 300.0
        };
        let (seen, unseen) = (mean_u(0.0), mean_u(core::f64::consts::PI));
        println!("uncertainty: seen half {seen:.4}, unseen half {unseen:.4}");
        // Measured: seen 0.35, unseen 0.70 (seed 1). The members disagree a lot
        // even on seen data (bootstrap of 105 training pokes, 55 weights).
        assert!(unseen > 1.5 * seen, "seen {seen}, unseen {unseen}");
    }

    #[test]
    fn too_few_pokes_and_bad_configs_are_refused() {
        let truth = QuasiStaticModel::new(&Footprint::rectangle(0.08, 0.05), 0.4).unwrap();
        let mut pokes = baseline_pokes(&truth, "box", 30, 5);
        for p in pokes.iter_mut().skip(5) {
            p.flags = crate::record::quality::MARKER_LOST;
        }
        let e = search("box", &pokes, &SearchConfig::default()).unwrap_err();
        assert_eq!(e, SearchError::TooFewPokes { object: "box".into(), found: 5, needed: MIN_POKES });
        let e = SearchConfig::from_toml_str("hidden1 = [3, 40]").unwrap_err();
        assert!(e.message.contains("search.hidden1 = [3, 40]"), "{}", e.message);
        let e = SearchConfig::from_toml_str("[lm]\nmu_decrease = 2.0").unwrap_err();
        assert!(e.message.contains("lm.mu_decrease = 2"), "{}", e.message);
        let e = SearchConfig::from_toml_str("encoding = \"polar\"").unwrap_err();
        assert!(e.message.contains("polar"), "{}", e.message);
        let c = SearchConfig::from_toml_str("encoding = \"raw\"\ntolerance = 0.1\n[lm]\nrestarts = 2").unwrap();
        assert_eq!((c.encoding, c.tolerance, c.lm.restarts, c.hidden1), (Encoding::Raw, 0.1, 2, [1, 15]));
    }
}
