//! The training report of `poke train` (paper Sec. IV and VI): the architecture
//! search for one or both input encodings, and a comparison of the learned
//! networks with the quasi-static baseline on THE SAME validation pokes.
//!
//! The validation pokes are the ones [`search`] held out: the usable
//! (VALID, finite) pokes of the object, in data-set order, split by
//! [`split_indices`] with the search's `validation_fraction` and `seed`.
//!
//! Scores ([`ModelScore`]) on the validation pokes:
//! - *moving* pokes (true `|(vx, vy)| > moving_threshold`): direction error
//!   of `(vx, vy)` in degrees (median, 90th percentile), relative speed error
//!   (median), omega RMSE over the moving pokes (rad/m);
//! - *still* pokes (the rest, mostly pokes pointing away from the object):
//!   the mean predicted planar speed ratio and the fraction predicted still
//!   (predicted `|(vx, vy)| <= moving_threshold`).
//!
//! The report is written as text (terminal), Markdown and JSON; non-finite
//! numbers are written as `null` in JSON and `-` in the tables.

use crate::baseline::QuasiStaticModel;
use crate::dataset::split_indices;
use crate::encoding::Encoding;
use crate::evaluation::{evaluate, ResponseErrors};
use crate::record::PokeRecord;
use crate::response::ResponseModel;
use crate::search::{search, ArchitectureResult, SearchConfig, SearchError, SearchResult};
use serde::Serialize;
use std::fmt::Write as _;
use std::time::Instant;

/// Default threshold on the true planar speed ratio `|(vx, vy)|` above which
/// a poke counts as moving the object.
pub const MOVING_THRESHOLD: f64 = 0.05;

/// How well pokes that do not move the object are predicted.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StillStats {
    /// Still pokes (true `|(vx, vy)| <= threshold`, finite response).
    pub n: usize,
    /// Mean predicted planar speed ratio `|(vx, vy)|` on them (NaN if `n == 0`).
    pub mean_predicted_speed: f64,
    /// Fraction of them predicted still (predicted `|(vx, vy)| <= threshold`; NaN if `n == 0`).
    pub predicted_still_fraction: f64,
    /// RMS of the predicted omega on them, rad/m (NaN if `n == 0`).
    pub omega_rms_predicted: f64,
}

/// The scores of one response model on a set of pokes.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelScore {
    /// Name of the model (`network (periodic)`, `quasi-static baseline`).
    pub name: String,
    /// Direction and speed errors (moving pokes) and omega errors from [`evaluate`].
    pub errors: ResponseErrors,
    /// RMSE of omega over the moving pokes, rad/m.
    pub omega_rmse_moving: f64,
    /// RMS of the true omega over the moving pokes, rad/m (scale of `omega_rmse_moving`).
    pub omega_rms_moving: f64,
    /// The still pokes.
    pub still: StillStats,
}

impl ModelScore {
    /// Scores `model` on `pokes` (non-finite responses are skipped).
    pub fn of<M: ResponseModel>(name: &str, model: &M, pokes: &[PokeRecord], moving_threshold: f64) -> Self {
        let errors = evaluate(model, pokes, moving_threshold);
        let (mut se, mut sq, mut nm) = (0.0, 0.0, 0usize);
        let (mut sp_sum, mut still_ok, mut om2, mut ns) = (0.0, 0usize, 0.0, 0usize);
        for r in pokes {
            let t = r.response();
            if !t.iter().all(|v| v.is_finite()) {
                continue;
            }
            let p = model.predict(r.phi, r.alpha);
            let sp = p[0].hypot(p[1]);
            if t[0].hypot(t[1]) > moving_threshold {
                nm += 1;
                se += (p[2] - t[2]).powi(2);
                sq += t[2] * t[2];
            } else {
                ns += 1;
                sp_sum += sp;
                still_ok += (sp <= moving_threshold) as usize;
                om2 += p[2] * p[2];
            }
        }
        let mean = |s: f64, n: usize| if n > 0 { s / n as f64 } else { f64::NAN };
        ModelScore {
            name: name.into(),
            errors,
            omega_rmse_moving: mean(se, nm).sqrt(),
            omega_rms_moving: mean(sq, nm).sqrt(),
            still: StillStats {
                n: ns,
                mean_predicted_speed: mean(sp_sum, ns),
                predicted_still_fraction: mean(still_ok as f64, ns),
                omega_rms_predicted: mean(om2, ns).sqrt(),
            },
        }
    }

    /// The score as one JSON object (non-finite numbers as `null`).
    pub fn to_json(&self) -> String {
        serde_json::to_string(&ScoreJson::from(self)).expect("a score serializes to JSON")
    }
}

/// A [`ModelScore`] as written in JSON.
#[derive(Serialize)]
struct ScoreJson<'a> {
    name: &'a str,
    n: usize,
    n_moving: usize,
    direction_median_deg: f64,
    direction_p90_deg: f64,
    speed_rel_median: f64,
    speed_rel_p90: f64,
    omega_rmse_moving: f64,
    omega_rms_moving: f64,
    omega_rmse_all: f64,
    omega_rms_all: f64,
    still: &'a StillStats,
}

impl<'a> From<&'a ModelScore> for ScoreJson<'a> {
    fn from(s: &'a ModelScore) -> Self {
        let e = &s.errors;
        ScoreJson {
            name: &s.name,
            n: e.n,
            n_moving: e.n_moving,
            direction_median_deg: e.direction_median_deg,
            direction_p90_deg: e.direction_p90_deg,
            speed_rel_median: e.speed_rel_median,
            speed_rel_p90: e.speed_rel_p90,
            omega_rmse_moving: s.omega_rmse_moving,
            omega_rms_moving: s.omega_rms_moving,
            omega_rmse_all: e.omega_rmse,
            omega_rms_all: e.omega_rms,
            still: &s.still,
        }
    }
}

/// One encoding's architecture search and the score of its networks.
#[derive(Debug, Clone, PartialEq)]
pub struct EncodingRun {
    /// The input encoding.
    pub encoding: Encoding,
    /// The chosen architecture of vx, vy, omega.
    pub selected: [ArchitectureResult; 3],
    /// Architectures tried per output.
    pub grid_size: usize,
    /// Bootstrap members trained after the search.
    pub ensemble_members: usize,
    /// Wall time of the grid search, s.
    pub search_seconds: f64,
    /// Wall time of the ensemble training, s.
    pub ensemble_seconds: f64,
    /// The networks' score on the validation pokes.
    pub score: ModelScore,
}

/// How many pokes the data set had and how they were used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct PokeCounts {
    /// Records in the data set (every object).
    pub rows: usize,
    /// Records of this object.
    pub of_object: usize,
    /// Usable records of this object (VALID flag, finite response).
    pub usable: usize,
    /// Pokes used for training.
    pub train: usize,
    /// Pokes held out for validation (and scored).
    pub validation: usize,
}

/// Why [`TrainReport::train`] could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrainError {
    /// A setting is out of range.
    #[error("{field} = {value}: {allowed}")]
    Setting {
        /// The setting's name.
        field: &'static str,
        /// The value given.
        value: String,
        /// What is allowed.
        allowed: &'static str,
    },
    /// The search failed (configuration, too few pokes).
    #[error("{encoding} search: {error}")]
    Search {
        /// The encoding searched.
        encoding: Encoding,
        /// The search's error.
        error: SearchError,
    },
}


/// Everything `poke train` reports about one training.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainReport {
    /// The object's name.
    pub object: String,
    /// The data set (as given, for the report).
    pub data_set: String,
    /// Seed of the split, the initial weights and the bootstrap.
    pub seed: u64,
    /// Fraction of the usable pokes held out for validation.
    pub validation_fraction: f64,
    /// Range of neurons in hidden layer 1 searched.
    pub hidden1: [usize; 2],
    /// Range of neurons in hidden layer 2 searched.
    pub hidden2: [usize; 2],
    /// Threshold of `|(vx, vy)|` above which a poke moves the object.
    pub moving_threshold: f64,
    /// The pokes.
    pub counts: PokeCounts,
    /// One search per encoding; the first one is the saved model's.
    pub runs: Vec<EncodingRun>,
    /// The quasi-static baseline's score on the same validation pokes.
    pub baseline: ModelScore,
    /// The baseline's friction radius `c`, m.
    pub friction_radius: f64,
    /// The baseline's pusher friction coefficient.
    pub mu_pusher: f64,
    /// Wall time of all searches and scoring, s.
    pub total_seconds: f64,
}

/// The outcome of [`TrainReport::train`].
#[derive(Debug, Clone)]
pub struct Training {
    /// The report.
    pub report: TrainReport,
    /// The searches, in the order of the encodings given (the first is the saved model).
    pub results: Vec<SearchResult>,
    /// The usable pokes of the object, in data-set order.
    pub usable: Vec<PokeRecord>,
    /// The validation pokes (a subset of `usable`, in data-set order).
    pub validation: Vec<PokeRecord>,
}

fn output_label(i: usize) -> &'static str {
    ["velocity in x dir. / speed", "velocity in y dir. / speed", "angular velocity / speed (rad/m)"][i]
}

fn inputs_label(e: Encoding) -> &'static str {
    match e {
        Encoding::Raw => "phi, alpha (raw)",
        Encoding::Periodic => "sin/cos of phi, alpha",
        Encoding::Contact => "contact point, push direction",
    }
}

impl TrainReport {
    /// Runs the architecture search for each encoding (`encodings[0]` first: the
    /// saved model's) on the usable pokes of `object` in `records`, and scores
    /// every search's networks and `baseline` on the held-out validation pokes.
    /// `cfg.encoding` is ignored (each of `encodings` is used in turn).
    pub fn train(
        object: &str,
        data_set: &str,
        records: &[PokeRecord],
        baseline: &QuasiStaticModel,
        encodings: &[Encoding],
        cfg: &SearchConfig,
        moving_threshold: f64,
    ) -> Result<Training, TrainError> {
        if encodings.is_empty() || encodings.len() > 2 {
            return Err(TrainError::Setting {
                field: "encodings",
                value: format!("{} encodings", encodings.len()),
                allowed: "must be 1 or 2 encodings",
            });
        }
        if !(moving_threshold.is_finite() && moving_threshold >= 0.0) {
            return Err(TrainError::Setting {
                field: "moving_threshold",
                value: moving_threshold.to_string(),
                allowed: "must be finite and >= 0",
            });
        }
        let t0 = Instant::now();
        let of_object = records.iter().filter(|r| r.object == object).count();
        // The same selection and split as `search`.
        let usable: Vec<PokeRecord> = records.iter().filter(|r| r.object == object && r.is_valid()).cloned().collect();
        let split = split_indices(usable.len(), cfg.validation_fraction, cfg.seed);
        let validation: Vec<PokeRecord> = split.validation.iter().map(|&i| usable[i].clone()).collect();
        let mut results = Vec::new();
        let mut runs = Vec::new();
        for &encoding in encodings {
            let c = SearchConfig { encoding, ..cfg.clone() };
            let res = search(object, &usable, &c).map_err(|error| TrainError::Search { encoding, error })?;
            let score = ModelScore::of(&format!("networks ({encoding})"), &res.model, &validation, moving_threshold);
            runs.push(EncodingRun {
                encoding,
                selected: res.selected,
                grid_size: (cfg.hidden1[1] - cfg.hidden1[0] + 1) * (cfg.hidden2[1] - cfg.hidden2[0] + 1),
                ensemble_members: cfg.ensemble_members,
                search_seconds: res.search_seconds,
                ensemble_seconds: res.ensemble_seconds,
                score,
            });
            results.push(res);
        }
        let baseline_score = ModelScore::of("quasi-static baseline", baseline, &validation, moving_threshold);
        let report = TrainReport {
            object: object.into(),
            data_set: data_set.into(),
            seed: cfg.seed,
            validation_fraction: cfg.validation_fraction,
            hidden1: cfg.hidden1,
            hidden2: cfg.hidden2,
            moving_threshold,
            counts: PokeCounts {
                rows: records.len(),
                of_object,
                usable: usable.len(),
                train: split.train.len(),
                validation: split.validation.len(),
            },
            runs,
            baseline: baseline_score,
            friction_radius: baseline.friction_radius(),
            mu_pusher: baseline.mu_pusher(),
            total_seconds: t0.elapsed().as_secs_f64(),
        };
        Ok(Training { report, results, usable, validation })
    }

    fn architecture_table(&self) -> Table {
        let mut t = Table::new(&[
            "net",
            "encoding",
            "NN inputs",
            "neurons 1st hid. layer",
            "neurons 2nd hid. layer",
            "NN output",
            "train RMSE",
            "validation RMSE",
        ]);
        for run in &self.runs {
            for (i, s) in run.selected.iter().enumerate() {
                t.row(vec![
                    s.output.as_str().into(),
                    run.encoding.as_str().into(),
                    inputs_label(run.encoding).into(),
                    s.hidden1.to_string(),
                    s.hidden2.to_string(),
                    output_label(i).into(),
                    num(s.report.train_rmse, 5),
                    num(s.report.validation_rmse, 5),
                ]);
            }
        }
        t
    }

    fn comparison_table(&self) -> Table {
        let mut t = Table::new(&[
            "model",
            "direction err. median (deg)",
            "direction err. p90 (deg)",
            "speed err. median (rel.)",
            "omega RMSE moving (rad/m)",
            "still: mean pred. speed",
            "still: predicted still",
        ]);
        for s in self.runs.iter().map(|r| &r.score).chain(std::iter::once(&self.baseline)) {
            t.row(vec![
                s.name.clone(),
                num(s.errors.direction_median_deg, 2),
                num(s.errors.direction_p90_deg, 2),
                num(s.errors.speed_rel_median, 3),
                num(s.omega_rmse_moving, 3),
                num(s.still.mean_predicted_speed, 4),
                pct(s.still.predicted_still_fraction),
            ]);
        }
        t
    }

    fn timing_lines(&self) -> String {
        let mut s = String::new();
        for r in &self.runs {
            let _ = writeln!(
                s,
                "{}: search {:.2} s ({} architectures x 3 outputs), ensemble {:.2} s ({} members), total {:.2} s",
                r.encoding,
                r.search_seconds,
                r.grid_size,
                r.ensemble_seconds,
                r.ensemble_members,
                r.search_seconds + r.ensemble_seconds
            );
        }
        s
    }

    fn counts_line(&self) -> String {
        let c = &self.counts;
        format!(
            "{} rows, {} of object {:?}, {} usable (VALID); {} for training, {} for validation (seed {}, fraction {})",
            c.rows, c.of_object, self.object, c.usable, c.train, c.validation, self.seed, self.validation_fraction
        )
    }

    fn comparison_note(&self) -> String {
        let b = &self.baseline;
        format!(
            "{} validation pokes: {} moving (true |(vx, vy)| > {}), {} still. Direction, speed and omega errors over the \
             moving pokes; RMS of the true omega over them {} rad/m. Baseline: quasi-static, ellipsoidal limit surface, \
             uniform pressure, c = {:.4} m, mu_pusher = {}.",
            b.errors.n,
            b.errors.n_moving,
            self.moving_threshold,
            b.still.n,
            num(b.omega_rms_moving, 3),
            self.friction_radius,
            self.mu_pusher
        )
    }

    /// The report for the terminal: pokes, the paper-style architecture table,
    /// the comparison table and the timing.
    pub fn to_text(&self) -> String {
        let mut s = format!("poke train: object {:?}, data set {}\n{}\n\n", self.object, self.data_set, self.counts_line());
        s += &format!(
            "Selected networks (grid h1 {}..{} x h2 {}..{}, simplest within the tolerance of the best validation RMSE):\n",
            self.hidden1[0], self.hidden1[1], self.hidden2[0], self.hidden2[1]
        );
        s += &self.architecture_table().text();
        s += "\nNetworks vs quasi-static baseline on the same validation pokes:\n";
        s += &self.comparison_table().text();
        s += &self.comparison_note();
        s += "\n\nTraining time:\n";
        s += &self.timing_lines();
        s
    }

    /// The report as Markdown (`train_report.md`). `extra` is appended
    /// verbatim (files written, the learning curve).
    pub fn to_markdown(&self, extra: &str) -> String {
        let mut s = format!("# Training report: object `{}`\n\n", self.object);
        let _ = writeln!(s, "- data set: `{}`", self.data_set);
        let _ = writeln!(s, "- pokes: {}", self.counts_line());
        let _ = writeln!(
            s,
            "- architecture search: h1 {}..{} x h2 {}..{}, Levenberg-Marquardt, selection = fewest weights within the \
             tolerance of the best validation RMSE",
            self.hidden1[0], self.hidden1[1], self.hidden2[0], self.hidden2[1]
        );
        let _ = writeln!(s, "- saved model encoding: {}", self.runs.first().map_or("-", |r| r.encoding.as_str()));
        s += "\n## Selected networks (cf. the paper's table: x 11/3, y 12/6, phi 9/4)\n\n";
        s += &self.architecture_table().markdown();
        s += "\n## Networks vs quasi-static baseline (same validation pokes)\n\n";
        s += &self.comparison_table().markdown();
        s += "\n";
        s += &self.comparison_note();
        s += "\n\n## Training time\n\n";
        for l in self.timing_lines().lines() {
            let _ = writeln!(s, "- {l}");
        }
        let _ = writeln!(s, "- all searches and scoring: {:.2} s", self.total_seconds);
        s += extra;
        s
    }

    /// The report as one JSON document (`train_report.json`; non-finite numbers as `null`).
    /// `files` lists the files written.
    pub fn to_json(&self, files: &[String]) -> String {
        let encodings = self
            .runs
            .iter()
            .enumerate()
            .map(|(k, r)| EncodingJson {
                encoding: r.encoding,
                saved: k == 0,
                architectures_per_output: r.grid_size,
                ensemble_members: r.ensemble_members,
                search_seconds: r.search_seconds,
                ensemble_seconds: r.ensemble_seconds,
                nets: r
                    .selected
                    .iter()
                    .map(|a| NetJson {
                        output: a.output.as_str(),
                        hidden1: a.hidden1,
                        hidden2: a.hidden2,
                        n_params: a.n_params,
                        train_rmse: a.report.train_rmse,
                        validation_rmse: a.report.validation_rmse,
                        iterations: a.report.iterations,
                    })
                    .collect(),
                score: ScoreJson::from(&r.score),
            })
            .collect();
        json_document(&ReportJson {
            object: &self.object,
            data_set: &self.data_set,
            seed: self.seed,
            validation_fraction: self.validation_fraction,
            hidden1: self.hidden1,
            hidden2: self.hidden2,
            moving_threshold: self.moving_threshold,
            pokes: &self.counts,
            encodings,
            baseline: BaselineJson {
                friction_radius: self.friction_radius,
                mu_pusher: self.mu_pusher,
                score: ScoreJson::from(&self.baseline),
            },
            total_seconds: self.total_seconds,
            files,
        })
    }
}

/// A [`TrainReport`] as written in `train_report.json`.
#[derive(Serialize)]
struct ReportJson<'a> {
    object: &'a str,
    data_set: &'a str,
    seed: u64,
    validation_fraction: f64,
    hidden1: [usize; 2],
    hidden2: [usize; 2],
    moving_threshold: f64,
    pokes: &'a PokeCounts,
    encodings: Vec<EncodingJson<'a>>,
    baseline: BaselineJson<'a>,
    total_seconds: f64,
    files: &'a [String],
}

/// One [`EncodingRun`] in `train_report.json`.
#[derive(Serialize)]
struct EncodingJson<'a> {
    encoding: Encoding,
    saved: bool,
    architectures_per_output: usize,
    ensemble_members: usize,
    search_seconds: f64,
    ensemble_seconds: f64,
    nets: Vec<NetJson>,
    score: ScoreJson<'a>,
}

/// One selected network in `train_report.json`.
#[derive(Serialize)]
struct NetJson {
    output: &'static str,
    hidden1: usize,
    hidden2: usize,
    n_params: usize,
    train_rmse: f64,
    validation_rmse: f64,
    iterations: usize,
}

/// The baseline in `train_report.json`.
#[derive(Serialize)]
struct BaselineJson<'a> {
    friction_radius: f64,
    mu_pusher: f64,
    score: ScoreJson<'a>,
}

/// A JSON document of `value`: indented, with a final line end; non-finite
/// numbers are written as `null` (serde_json's rule).
pub(crate) fn json_document<T: Serialize>(value: &T) -> String {
    // The documents are structs of strings, integers, floats and sequences of
    // them: serializing cannot fail.
    serde_json::to_string_pretty(value).expect("a report serializes to JSON") + "\n"
}

/// A number for a table: `-` if not finite.
pub(crate) fn num(v: f64, prec: usize) -> String {
    if v.is_finite() {
        format!("{v:.prec$}")
    } else {
        "-".into()
    }
}

fn pct(v: f64) -> String {
    if v.is_finite() {
        format!("{:.1} %", 100.0 * v)
    } else {
        "-".into()
    }
}

/// A small table rendered as aligned text or as Markdown.
#[derive(Debug, Clone, Default)]
pub(crate) struct Table {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    pub(crate) fn new(header: &[&str]) -> Self {
        Table { header: header.iter().map(|h| h.to_string()).collect(), rows: Vec::new() }
    }

    pub(crate) fn row(&mut self, cells: Vec<String>) {
        self.rows.push(cells);
    }

    fn widths(&self) -> Vec<usize> {
        let mut w: Vec<usize> = self.header.iter().map(|h| h.chars().count()).collect();
        for r in &self.rows {
            for (i, c) in r.iter().enumerate() {
                if i < w.len() {
                    w[i] = w[i].max(c.chars().count());
                }
            }
        }
        w
    }

    /// True if every cell of column `i` is a number (or `-`, or a percentage).
    fn numeric(&self, i: usize) -> bool {
        self.rows.iter().all(|r| {
            r.get(i).is_none_or(|c| c == "-" || c.trim_end_matches(" %").parse::<f64>().is_ok())
        })
    }

    /// Aligned columns: numbers right-aligned, text left-aligned.
    pub(crate) fn text(&self) -> String {
        let w = self.widths();
        let right: Vec<bool> = (0..w.len()).map(|i| i > 0 && self.numeric(i)).collect();
        let line = |cells: &[String]| {
            let mut s = String::new();
            for (i, c) in cells.iter().enumerate() {
                let wi = w.get(i).copied().unwrap_or(0);
                if i > 0 {
                    s.push_str("  ");
                }
                if right.get(i).copied().unwrap_or(false) {
                    let _ = write!(s, "{c:>wi$}");
                } else {
                    let _ = write!(s, "{c:<wi$}");
                }
            }
            s.trim_end().to_string() + "\n"
        };
        let mut s = line(&self.header);
        for r in &self.rows {
            s += &line(r);
        }
        s
    }

    /// A GitHub-flavoured Markdown table.
    pub(crate) fn markdown(&self) -> String {
        let mut s = format!("| {} |\n|", self.header.join(" | "));
        for i in 0..self.header.len() {
            s += if i > 0 && self.numeric(i) { "---:|" } else { "---|" };
        }
        s.push('\n');
        for r in &self.rows {
            let _ = writeln!(s, "| {} |", r.join(" | "));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baseline::tests::baseline_pokes;
    use crate::footprint::Footprint;
    use crate::record::{quality, Source};

    fn poke(phi: f64, alpha: f64, r: [f64; 3]) -> PokeRecord {
        PokeRecord {
            object: "o".into(),
            phi,
            alpha,
            speed: 0.02,
            push_length: 0.02,
            vx: r[0],
            vy: r[1],
            omega: r[2],
            flags: quality::VALID,
            t_start_ns: 0,
            t_end_ns: 0,
            source: Source::Commanded,
        }
    }

    /// Predicts a constant response.
    struct Constant([f64; 3]);
    impl ResponseModel for Constant {
        fn predict(&self, _: f64, _: f64) -> [f64; 3] {
            self.0
        }
    }

    #[test]
    fn still_and_moving_pokes_are_scored_separately() {
        // Two moving pokes (omega 1 and 3), three still ones.
        let pokes = vec![
            poke(0.0, 0.0, [1.0, 0.0, 1.0]),
            poke(1.0, 0.0, [0.0, 2.0, 3.0]),
            poke(2.0, 2.0, [0.0, 0.0, 0.0]),
            poke(3.0, 2.5, [0.01, 0.0, 0.0]),
            poke(4.0, -2.0, [0.0, 0.0, 0.0]),
        ];
        let s = ModelScore::of("c", &Constant([0.03, 0.04, 2.0]), &pokes, 0.05);
        assert_eq!((s.errors.n_moving, s.still.n), (2, 3));
        // |(0.03, 0.04)| = 0.05 <= threshold: predicted still.
        assert!((s.still.mean_predicted_speed - 0.05).abs() < 1e-12);
        assert_eq!(s.still.predicted_still_fraction, 1.0);
        assert!((s.still.omega_rms_predicted - 2.0).abs() < 1e-12);
        // omega errors over the moving pokes: (2-1)^2, (2-3)^2 -> RMSE 1; RMS of truth sqrt(5).
        assert!((s.omega_rmse_moving - 1.0).abs() < 1e-12);
        assert!((s.omega_rms_moving - 5f64.sqrt()).abs() < 1e-12);
        let s = ModelScore::of("c", &Constant([0.3, 0.0, 0.0]), &pokes, 0.05);
        assert_eq!(s.still.predicted_still_fraction, 0.0);
        // No still pokes at all: NaN, written as null.
        let s = ModelScore::of("c", &Constant([0.3, 0.0, 0.0]), &pokes[..2], 0.05);
        assert!(s.still.mean_predicted_speed.is_nan());
        assert!(s.to_json().contains("\"mean_predicted_speed\":null"), "{}", s.to_json());
    }

    #[test]
    fn report_scores_the_networks_and_the_baseline_on_the_held_out_pokes() {
        let truth = QuasiStaticModel::new(&Footprint::rectangle(0.09, 0.09), 0.3).unwrap();
        let mut pokes = baseline_pokes(&truth, "square", 200, 31);
        // Other objects and invalid pokes are not used.
        pokes.extend(baseline_pokes(&truth, "other", 20, 32));
        let mut bad = baseline_pokes(&truth, "square", 10, 33);
        for p in &mut bad {
            p.flags = quality::MARKER_LOST;
            p.vx = f64::NAN;
        }
        pokes.extend(bad);
        let cfg = SearchConfig { hidden1: [4, 8], hidden2: [2, 4], ensemble_members: 0, ..SearchConfig::default() };
        let t = TrainReport::train("square", "x.csv", &pokes, &truth, &[Encoding::Periodic, Encoding::Raw], &cfg, 0.05)
            .unwrap();
        let r = &t.report;
        assert_eq!(r.counts, PokeCounts { rows: 230, of_object: 210, usable: 200, train: 140, validation: 60 });
        assert_eq!(t.validation.len(), 60);
        // The held-out pokes are the search's: it reports the same counts.
        assert_eq!(t.results[0].model.meta.n_validation, 60);
        assert_eq!(t.results[1].model.encoding, Encoding::Raw);
        // The baseline is the truth here: zero error.
        assert!(r.baseline.errors.direction_median_deg < 1e-6);
        assert!(r.baseline.omega_rmse_moving < 1e-9);
        assert_eq!(r.baseline.still.predicted_still_fraction, 1.0);
        // Independent recomputation of the network's omega RMSE over the moving pokes.
        let m = &t.results[0].model;
        let (mut se, mut n) = (0.0, 0);
        for p in &t.validation {
            if p.vx.hypot(p.vy) > 0.05 {
                se += (m.predict(p.phi, p.alpha)[2] - p.omega).powi(2);
                n += 1;
            }
        }
        assert_eq!(n, r.runs[0].score.errors.n_moving);
        assert!(((se / n as f64).sqrt() - r.runs[0].score.omega_rmse_moving).abs() < 1e-12);
        println!("{}", r.to_text());
        // 140 noise-free training pokes: the periodic nets get the direction within a few degrees.
        assert!(r.runs[0].score.errors.direction_median_deg < 6.0, "{}", r.runs[0].score.errors.direction_median_deg);
        let text = r.to_text();
        assert!(text.contains("validation RMSE") && text.contains("quasi-static baseline"), "{text}");
        let md = r.to_markdown("\nextra\n");
        assert_eq!(md.matches("\n| vx | ").count(), 2, "{md}");
        assert!(md.ends_with("\nextra\n"));
        let js = r.to_json(&["a.toml".into()]);
        assert!(js.contains("\"saved\": true") && js.contains("\"saved\": false") && !js.contains("NaN"), "{js}");
        // Every key of the report, at every level.
        let v: serde_json::Value = serde_json::from_str(&js).unwrap();
        let keys = |v: &serde_json::Value| -> Vec<String> {
            let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
            k.sort();
            k
        };
        let sorted = |k: &[&str]| -> Vec<String> {
            let mut k: Vec<String> = k.iter().map(|s| s.to_string()).collect();
            k.sort();
            k
        };
        assert_eq!(
            keys(&v),
            sorted(&[
                "object", "data_set", "seed", "validation_fraction", "hidden1", "hidden2", "moving_threshold", "pokes",
                "encodings", "baseline", "total_seconds", "files"
            ])
        );
        assert_eq!(keys(&v["pokes"]), sorted(&["rows", "of_object", "usable", "train", "validation"]));
        assert_eq!(v["pokes"]["validation"], 60);
        assert_eq!(v["hidden1"], serde_json::json!([4, 8]));
        assert_eq!(v["files"], serde_json::json!(["a.toml"]));
        let e = &v["encodings"][1];
        assert_eq!(
            keys(e),
            sorted(&[
                "encoding", "saved", "architectures_per_output", "ensemble_members", "search_seconds",
                "ensemble_seconds", "nets", "score"
            ])
        );
        assert_eq!((e["encoding"].as_str(), e["saved"].as_bool()), (Some("raw"), Some(false)));
        assert_eq!(
            keys(&e["nets"][2]),
            sorted(&["output", "hidden1", "hidden2", "n_params", "train_rmse", "validation_rmse", "iterations"])
        );
        assert_eq!(e["nets"][2]["output"], "omega");
        let score_keys = sorted(&[
            "name", "n", "n_moving", "direction_median_deg", "direction_p90_deg", "speed_rel_median", "speed_rel_p90",
            "omega_rmse_moving", "omega_rms_moving", "omega_rmse_all", "omega_rms_all", "still",
        ]);
        assert_eq!(keys(&e["score"]), score_keys);
        assert_eq!(keys(&v["baseline"]), sorted(&["friction_radius", "mu_pusher", "score"]));
        assert_eq!(keys(&v["baseline"]["score"]), score_keys);
        assert_eq!(
            keys(&v["baseline"]["score"]["still"]),
            sorted(&["n", "mean_predicted_speed", "predicted_still_fraction", "omega_rms_predicted"])
        );
        assert_eq!(v["baseline"]["score"]["omega_rmse_all"].as_f64(), Some(r.baseline.errors.omega_rmse));
    }

    #[test]
    fn bad_settings_are_refused() {
        let truth = QuasiStaticModel::new(&Footprint::rectangle(0.09, 0.09), 0.3).unwrap();
        let e = TrainReport::train("o", "x", &[], &truth, &[], &SearchConfig::default(), 0.05).unwrap_err();
        assert!(e.to_string().contains("encodings = 0 encodings"), "{e}");
        let e = TrainReport::train("o", "x", &[], &truth, &[Encoding::Raw], &SearchConfig::default(), -1.0)
            .unwrap_err();
        assert!(e.to_string().contains("moving_threshold = -1"), "{e}");
        let e = TrainReport::train("o", "x", &[], &truth, &[Encoding::Raw], &SearchConfig::default(), 0.05)
            .unwrap_err();
        assert!(e.to_string().contains("raw search: object \"o\": 0 usable pokes"), "{e}");
    }
}
