//! `poke train` end to end: data sets generated from the quasi-static
//! baseline (with small noise, pokes pointing away included), written with the
//! library's `PokeDataset`, trained by the real `poke` binary.
//!
//! The two timing benchmarks are ignored in the default run; every benchmark
//! of the workspace runs with
//! `cargo test --release --workspace -- --ignored --nocapture`.

mod common;

use common::read_json;
use core::f64::consts::{PI, TAU};
use learner::{quality, Footprint, PokeDataset, PokeModel, PokeRecord, QuasiStaticModel, SplitMix64, Source};
use poke_description::ObjectDescription;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("poke_train_test_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn square_baseline() -> QuasiStaticModel {
    let desc = ObjectDescription::load(data_dir().join("objects/square.toml")).unwrap();
    QuasiStaticModel::new(&Footprint::new(desc.vertices().to_vec()).unwrap(), desc.mu_pusher()).unwrap()
}

/// `n` pokes answered by the baseline plus Gaussian noise (sigma 0.005 on vx,
/// vy, 0.05 rad/m on omega). `inward_only` keeps |alpha| < 1.3 (a stand-in for
/// actively chosen pokes); otherwise alpha covers (-pi, pi], so about half the
/// pokes point away and leave the object still.
fn pokes(m: &QuasiStaticModel, object: &str, n: usize, seed: u64, inward_only: bool) -> Vec<PokeRecord> {
    let mut rng = SplitMix64::new(seed);
    let mut out = Vec::new();
    while out.len() < n {
        let phi = rng.uniform(0.0, TAU);
        let alpha = PI - rng.uniform(0.0, TAU); // (-pi, pi]
        if inward_only && alpha.abs() >= 1.3 {
            continue;
        }
        let r = m.response(phi, alpha);
        let i = out.len() as u64;
        out.push(PokeRecord {
            object: object.into(),
            phi,
            alpha,
            speed: 0.02,
            push_length: 0.02,
            vx: r[0] + 0.005 * rng.normal(),
            vy: r[1] + 0.005 * rng.normal(),
            omega: r[2] + 0.05 * rng.normal(),
            flags: quality::VALID,
            t_start_ns: i * 3_000_000_000,
            t_end_ns: i * 3_000_000_000 + 1_000_000_000,
            source: Source::Commanded,
        });
    }
    out
}

fn write_data_set(path: &Path, records: &[PokeRecord]) {
    let _ = std::fs::remove_file(path);
    let mut ds = PokeDataset::open_or_create(path).unwrap();
    for r in records {
        ds.append(r).unwrap();
    }
}

fn poke_train(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_poke")).arg("train").args(args).output().unwrap();
    println!("--- stdout\n{}--- stderr\n{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    out
}

// ---- reading the JSON documents the command writes (common::read_json) ----

/// Strict access to a document: a missing key, a wrong type or an index out
/// of range panics and names it.
trait Doc {
    /// The value of `key` of an object.
    fn field(&self, key: &str) -> &Value;
    /// Item `i` of an array.
    fn item(&self, i: usize) -> &Value;
    /// The length of an array.
    fn count(&self) -> usize;
    /// A number (JSON numbers are finite; `null` panics).
    fn num(&self) -> f64;
    /// A string or a number, as text.
    fn num_or_str(&self) -> String;
}

impl Doc for Value {
    fn field(&self, key: &str) -> &Value {
        let obj = self.as_object().unwrap_or_else(|| panic!("not an object looking for {key}: {self}"));
        obj.get(key).unwrap_or_else(|| panic!("no key {key} in {self}"))
    }
    fn item(&self, i: usize) -> &Value {
        let arr = self.as_array().unwrap_or_else(|| panic!("not an array: {self}"));
        arr.get(i).unwrap_or_else(|| panic!("no item {i} in {self}"))
    }
    fn count(&self) -> usize {
        self.as_array().unwrap_or_else(|| panic!("not an array: {self}")).len()
    }
    fn num(&self) -> f64 {
        self.as_f64().unwrap_or_else(|| panic!("not a number: {self}"))
    }
    fn num_or_str(&self) -> String {
        match self {
            Value::String(s) => s.clone(),
            other => other.to_string(),
        }
    }
}

#[test]
fn trains_on_baseline_data_and_writes_model_report_and_figure() {
    let dir = tmp_dir("main");
    let truth = square_baseline();
    let mut records = pokes(&truth, "square", 300, 11, false);
    // Pokes of another object and invalid pokes are not used.
    records.extend(pokes(&truth, "triangle", 20, 12, false));
    let mut lost = pokes(&truth, "square", 15, 13, false);
    for r in &mut lost {
        r.flags = quality::MARKER_LOST;
        r.vx = f64::NAN;
    }
    records.extend(lost);
    let csv = dir.join("pokes.csv");
    write_data_set(&csv, &records);
    let out_dir = dir.join("out");
    let t0 = std::time::Instant::now();
    let out = poke_train(&[
        "--data-set",
        csv.to_str().unwrap(),
        "--object",
        "square",
        "--out",
        out_dir.to_str().unwrap(),
        "--hidden1",
        "4,8",
        "--hidden2",
        "2",
        "--members",
        "3",
        "--folds",
        "3",
        "--seed",
        "3",
    ]);
    println!("poke train took {:.1} s", t0.elapsed().as_secs_f64());
    assert_eq!(out.status.code(), Some(0));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("selection val. RMSE") && stdout.contains("quasi-static baseline"), "{stdout}");

    // The model loads and predicts the central normal push of the -x face
    // (phi = pi, alpha = 0): along +x at pusher speed.
    let model = PokeModel::load(out_dir.join("model_square.toml")).unwrap();
    assert_eq!(model.object, "square");
    assert_eq!(model.encoding, learner::Encoding::Contact);
    assert_eq!(model.footprint.len(), 4);
    assert_eq!(model.meta.n_pokes, 300);
    assert_eq!(model.meta.n_train, 300, "refitted on every usable poke");
    assert_eq!(model.ensemble.len(), 3);
    let p = model.predict(PI, 0.0);
    assert!(p[1].atan2(p[0]).abs() < 10f64.to_radians() && (p[0].hypot(p[1]) - 1.0).abs() < 0.15, "{p:?}");
    // A poke pointing away: (nearly) no motion.
    let p = model.predict(1.0, 2.8);
    assert!(p[0].hypot(p[1]) < 0.1, "{p:?}");

    let md = std::fs::read_to_string(out_dir.join("train_report.md")).unwrap();
    assert!(md.contains("| vx | contact point, push dir. |") && md.contains("| omega |"), "{md}");
    assert!(md.contains("3-fold cross-validation") && md.contains("| ensemble |") && md.contains("| quasi-static baseline |"), "{md}");

    let js = read_json(&out_dir.join("train_report.json"));
    let pk = js.field("pokes");
    assert_eq!(pk.field("rows").num(), 335.0);
    assert_eq!(pk.field("of_object").num(), 315.0);
    assert_eq!(pk.field("usable").num(), 300.0);
    let t = js.field("training");
    assert!(t.field("search_seconds").num() > 0.0);
    assert_eq!(t.field("architectures_per_output").num(), 2.0);
    for net in 0..3 {
        assert!(t.field("nets").item(net).field("selection_validation_rmse").num() >= 0.0);
    }
    let cv = js.field("cross_validation");
    assert_eq!(cv.field("k").num(), 3.0);
    let sizes = cv.field("fold_sizes");
    assert_eq!((0..3).map(|i| sizes.item(i).num()).sum::<f64>(), 300.0);
    let models = cv.field("models");
    assert_eq!(models.count(), 4);
    let ens = models.item(1);
    assert_eq!(ens.field("name").as_str(), Some("ensemble"));
    let pooled = ens.field("pooled");
    assert_eq!(pooled.field("n").num(), 300.0);
    println!("ensemble out of sample: direction median {:.2} deg", pooled.field("direction_median_deg").num());
    assert!(pooled.field("direction_median_deg").num() < 8.0, "direction error on baseline data");
    // The baseline is the truth up to the noise: small errors, still pokes predicted still.
    let b = models.item(2).field("pooled");
    assert!(b.field("direction_median_deg").num() < 1.0);
    assert_eq!(b.field("still").field("predicted_still_fraction").num(), 1.0);

    let svg = std::fs::read_to_string(out_dir.join("fig7_square.svg")).unwrap();
    assert!(svg.starts_with("<svg ") && svg.trim_end().ends_with("</svg>"));
    assert_eq!(svg.matches("class=\"cell\"").count(), 3 * 60 * 40);
    assert_eq!(svg.matches("class=\"pt\"").count(), 3 * 300);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn corrupt_csv_fails_with_the_line_numbers() {
    let dir = tmp_dir("corrupt");
    let truth = square_baseline();
    let csv = dir.join("bad.csv");
    write_data_set(&csv, &pokes(&truth, "square", 6, 1, false));
    // Corrupt line 4 (the third row) and line 6.
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[3] = lines[3].replacen(",0.02,", ",fast,", 1);
    lines[5] = "square,1,2".into();
    std::fs::write(&csv, lines.join("\n") + "\n").unwrap();
    let out = poke_train(&["--data-set", csv.to_str().unwrap(), "--out", dir.join("o").to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("line 4, column 4 (speed) = \"fast\""), "{err}");
    assert!(err.contains("line 6: 3 columns"), "{err}");
    assert!(err.contains("2 bad rows"), "{err}");
    assert!(!dir.join("o").exists(), "nothing written");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn usage_errors_exit_2() {
    let out = poke_train(&["--data-set", "x.csv", "--frobnicate", "1"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unexpected argument '--frobnicate' found"));
    let out = poke_train(&["--out", "x"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("required arguments were not provided") && err.contains("--data-set <FILE.csv>"), "{err}");
    let out = poke_train(&["--data-set", "x.csv", "--grid", "40,2"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("invalid value '40,2' for '--grid <H1MAX,H2MAX>': allowed H1MAX,H2MAX with each in 1..=32"));
    let out = poke_train(&["--data-set", "x.csv", "--curve-random", "a.csv"]);
    assert_eq!(out.status.code(), Some(2));
    let out = poke_train(&["--data-set", "x.csv", "--encoding", "polar"]);
    assert_eq!(out.status.code(), Some(2));
    // A missing file is a failure, not a usage error.
    let out = poke_train(&["--data-set", "/nonexistent/x.csv"]);
    assert_eq!(out.status.code(), Some(1));
}

#[test]
fn learning_curve_of_random_and_active_pokes() {
    let dir = tmp_dir("curve");
    let truth = square_baseline();
    let (a, b, c) = (dir.join("train.csv"), dir.join("random.csv"), dir.join("active.csv"));
    write_data_set(&a, &pokes(&truth, "square", 60, 21, false));
    write_data_set(&b, &pokes(&truth, "square", 160, 22, false));
    write_data_set(&c, &pokes(&truth, "square", 160, 23, true));
    let out_dir = dir.join("out");
    let out = poke_train(&[
        "--data-set",
        a.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--grid",
        "3,2",
        "--encoding",
        "periodic",
        "--hidden1",
        "3",
        "--hidden2",
        "2",
        "--folds",
        "0",
        "--curve-random",
        b.to_str().unwrap(),
        "--curve-active",
        c.to_str().unwrap(),
        "--curve-grid",
        "4,2",
    ]);
    assert_eq!(out.status.code(), Some(0));
    let js = read_json(&out_dir.join("learning_curve.json"));
    assert_eq!(js.field("evaluation_set").as_str(), Some("union_split"));
    assert_eq!(js.field("n_evaluation").num(), 80.0); // 25 % of 320
    let series = js.field("series");
    assert_eq!(series.count(), 2);
    for k in 0..2 {
        let pts = series.item(k).field("points");
        let ns: Vec<f64> = (0..pts.count()).map(|i| pts.item(i).field("n").num()).collect();
        assert_eq!(ns, vec![10.0, 20.0, 50.0, 100.0]);
        for i in 0..pts.count() {
            pts.item(i).field("direction_median_deg").num();
            pts.item(i).field("omega_rmse").num();
        }
    }
    let svg = std::fs::read_to_string(out_dir.join("learning_curve.svg")).unwrap();
    assert!(svg.starts_with("<svg "));
    assert_eq!(svg.matches("class=\"series\"").count(), 6);
    let md = std::fs::read_to_string(out_dir.join("train_report.md")).unwrap();
    assert!(md.contains("## Learning curve") && md.contains("| 100 |"), "{md}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Benchmark: the timing target of `poke train`, 400 pokes, the default
/// grid and encoding, no cross-validation (target <= 30 s, printed, never
/// asserted). Runs with `cargo test --release --workspace -- --ignored --nocapture`.
#[test]
#[ignore = "benchmark: poke train on 400 pokes with the default grid"]
fn timing_400_pokes_default_grid() {
    let dir = tmp_dir("timing");
    let truth = square_baseline();
    let csv = dir.join("pokes.csv");
    write_data_set(&csv, &pokes(&truth, "square", 400, 5, false));
    let out_dir = dir.join("out");
    let out = poke_train(&["--data-set", csv.to_str().unwrap(), "--out", out_dir.to_str().unwrap(), "--folds", "0"]);
    assert_eq!(out.status.code(), Some(0));
    let js = read_json(&out_dir.join("train_report.json"));
    let t = js.field("training");
    let seconds = t.field("search_seconds").num() + t.field("refit_seconds").num();
    println!("{{\"bench\":\"train_400_pokes\",\"encoding\":\"{}\",\"seconds\":{seconds:.2}}}", t.field("encoding").num_or_str());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A learning curve of 500 random pokes (the 100 after the first 400 are the
/// evaluation set) and 400 active ones, with the curve architecture grid
/// `curve_grid`; returns the learning curve document and the wall time, s.
fn random_tail_curve(name: &str, curve_grid: &str) -> (Value, f64) {
    let dir = tmp_dir(name);
    let truth = square_baseline();
    let (r, a) = (dir.join("random.csv"), dir.join("active.csv"));
    write_data_set(&r, &pokes(&truth, "square", 500, 31, false));
    write_data_set(&a, &pokes(&truth, "square", 400, 32, true));
    let out_dir = dir.join("out");
    let t0 = std::time::Instant::now();
    let out = poke_train(&[
        "--data-set",
        r.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--encoding",
        "periodic",
        "--grid",
        "2,1",
        "--hidden1",
        "2",
        "--hidden2",
        "1",
        "--folds",
        "0",
        "--curve-grid",
        curve_grid,
        "--curve-random",
        r.to_str().unwrap(),
        "--curve-active",
        a.to_str().unwrap(),
    ]);
    let seconds = t0.elapsed().as_secs_f64();
    assert_eq!(out.status.code(), Some(0));
    let js = read_json(&out_dir.join("learning_curve.json"));
    assert_eq!(js.field("evaluation_set").as_str(), Some("random_tail"));
    assert_eq!(js.field("n_evaluation").num(), 100.0);
    assert_eq!(js.field("series").item(0).field("points").count(), 6);
    assert_eq!(js.field("series").item(1).field("points").count(), 6);
    let _ = std::fs::remove_dir_all(&dir);
    (js, seconds)
}

/// With more than 400 random pokes the learning curve is evaluated on the
/// random pokes after the first 400, and each series has its six sizes.
#[test]
fn a_long_random_set_makes_its_tail_the_evaluation_set() {
    random_tail_curve("curve_tail", "2,1");
}

/// Benchmark: the learning curve's cost with the default curve grid (8 x 4).
/// Runs with `cargo test --release --workspace -- --ignored --nocapture`.
#[test]
#[ignore = "benchmark: poke train's learning curve with the default curve grid"]
fn timing_learning_curve_default_curve_grid() {
    let (_, seconds) = random_tail_curve("curve_timing", "8,4");
    println!("{{\"bench\":\"learning_curve_default_curve_grid\",\"seconds\":{seconds:.2}}}");
}
