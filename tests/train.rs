//! `poke train` end to end: data sets generated from the quasi-static
//! baseline (with small noise, pokes pointing away included), written with the
//! library's `PokeDataset`, trained by the real `poke` binary.

use core::f64::consts::{PI, TAU};
use learner::{quality, Footprint, PokeDataset, PokeModel, PokeRecord, QuasiStaticModel, SplitMix64, Source};
use poke_description::ObjectDescription;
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

// ---- a minimal JSON reader (validates the documents the command writes) ----

#[derive(Debug, Clone, PartialEq)]
enum Json {
    Null,
    Bool(bool),
    Num(f64),
    Str(String),
    Arr(Vec<Json>),
    Obj(Vec<(String, Json)>),
}

impl Json {
    fn parse(text: &str) -> Json {
        let b = text.as_bytes();
        let mut i = 0;
        let v = Self::value(b, &mut i);
        Self::ws(b, &mut i);
        assert_eq!(i, b.len(), "trailing text after the JSON value");
        v
    }

    fn ws(b: &[u8], i: &mut usize) {
        while *i < b.len() && b[*i].is_ascii_whitespace() {
            *i += 1;
        }
    }

    fn value(b: &[u8], i: &mut usize) -> Json {
        Self::ws(b, i);
        match b[*i] {
            b'{' => {
                *i += 1;
                let mut fields = Vec::new();
                Self::ws(b, i);
                if b[*i] == b'}' {
                    *i += 1;
                    return Json::Obj(fields);
                }
                loop {
                    Self::ws(b, i);
                    let Json::Str(k) = Self::value(b, i) else { panic!("object key at {i}") };
                    Self::ws(b, i);
                    assert_eq!(b[*i], b':', "':' at {i}");
                    *i += 1;
                    fields.push((k, Self::value(b, i)));
                    Self::ws(b, i);
                    *i += 1;
                    match b[*i - 1] {
                        b',' => continue,
                        b'}' => return Json::Obj(fields),
                        c => panic!("unexpected {:?} at {i}", c as char),
                    }
                }
            }
            b'[' => {
                *i += 1;
                let mut items = Vec::new();
                Self::ws(b, i);
                if b[*i] == b']' {
                    *i += 1;
                    return Json::Arr(items);
                }
                loop {
                    items.push(Self::value(b, i));
                    Self::ws(b, i);
                    *i += 1;
                    match b[*i - 1] {
                        b',' => continue,
                        b']' => return Json::Arr(items),
                        c => panic!("unexpected {:?} at {i}", c as char),
                    }
                }
            }
            b'"' => {
                *i += 1;
                let mut s = String::new();
                while b[*i] != b'"' {
                    if b[*i] == b'\\' {
                        *i += 1;
                        match b[*i] {
                            b'n' => s.push('\n'),
                            b'u' => {
                                let h = std::str::from_utf8(&b[*i + 1..*i + 5]).unwrap();
                                s.push(char::from_u32(u32::from_str_radix(h, 16).unwrap()).unwrap());
                                *i += 4;
                            }
                            c => s.push(c as char),
                        }
                        *i += 1;
                    } else {
                        let start = *i;
                        while b[*i] != b'"' && b[*i] != b'\\' {
                            *i += 1;
                        }
                        s.push_str(std::str::from_utf8(&b[start..*i]).unwrap());
                    }
                }
                *i += 1;
                Json::Str(s)
            }
            b't' if b[*i..].starts_with(b"true") => {
                *i += 4;
                Json::Bool(true)
            }
            b'f' if b[*i..].starts_with(b"false") => {
                *i += 5;
                Json::Bool(false)
            }
            b'n' if b[*i..].starts_with(b"null") => {
                *i += 4;
                Json::Null
            }
            _ => {
                let start = *i;
                while *i < b.len() && matches!(b[*i], b'-' | b'+' | b'.' | b'e' | b'E' | b'0'..=b'9') {
                    *i += 1;
                }
                let t = std::str::from_utf8(&b[start..*i]).unwrap();
                Json::Num(t.parse().unwrap_or_else(|_| panic!("bad number {t:?} at {start}")))
            }
        }
    }

    fn get(&self, key: &str) -> &Json {
        match self {
            Json::Obj(f) => &f.iter().find(|(k, _)| k == key).unwrap_or_else(|| panic!("no key {key}")).1,
            _ => panic!("not an object looking for {key}"),
        }
    }

    fn at(&self, i: usize) -> &Json {
        match self {
            Json::Arr(a) => &a[i],
            _ => panic!("not an array"),
        }
    }

    fn len(&self) -> usize {
        match self {
            Json::Arr(a) => a.len(),
            _ => panic!("not an array"),
        }
    }

    /// A finite number (panics on null or anything else).
    fn num(&self) -> f64 {
        match self {
            Json::Num(v) if v.is_finite() => *v,
            other => panic!("not a finite number: {other:?}"),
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
        "--grid",
        "6,4",
        "--seed",
        "3",
    ]);
    println!("poke train took {:.1} s", t0.elapsed().as_secs_f64());
    assert_eq!(out.status.code(), Some(0));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("validation RMSE") && stdout.contains("quasi-static baseline"), "{stdout}");

    // The model loads and predicts the central normal push of the -x face
    // (phi = pi, alpha = 0): along +x at pusher speed. Measured (seed 3, 6x4
    // grid): [1.062, -0.112, 2.52], a direction error of 6 degrees.
    let model = PokeModel::load(out_dir.join("model_square.toml")).unwrap();
    assert_eq!(model.object, "square");
    assert_eq!(model.encoding, learner::Encoding::Periodic);
    assert_eq!(model.meta.n_pokes, 300);
    let p = model.predict(PI, 0.0);
    assert!(p[1].atan2(p[0]).abs() < 10f64.to_radians() && (p[0].hypot(p[1]) - 1.0).abs() < 0.15, "{p:?}");
    // A poke pointing away: (nearly) no motion.
    let p = model.predict(1.0, 2.8);
    assert!(p[0].hypot(p[1]) < 0.1, "{p:?}");

    let md = std::fs::read_to_string(out_dir.join("train_report.md")).unwrap();
    assert!(md.contains("| vx | periodic |") && md.contains("| omega | raw |"), "{md}");
    assert!(md.contains("| networks (periodic) |") && md.contains("| quasi-static baseline |"), "{md}");

    let js = Json::parse(&std::fs::read_to_string(out_dir.join("train_report.json")).unwrap());
    let pk = js.get("pokes");
    assert_eq!(pk.get("rows").num(), 335.0);
    assert_eq!(pk.get("of_object").num(), 315.0);
    assert_eq!(pk.get("usable").num(), 300.0);
    assert_eq!(pk.get("validation").num(), 90.0);
    assert_eq!(js.get("encodings").len(), 2);
    for k in 0..2 {
        let e = js.get("encodings").at(k);
        assert!(e.get("search_seconds").num() > 0.0);
        let s = e.get("score");
        for key in ["direction_median_deg", "direction_p90_deg", "speed_rel_median", "omega_rmse_moving", "omega_rms_moving"] {
            s.get(key).num();
        }
        for key in ["mean_predicted_speed", "predicted_still_fraction"] {
            s.get("still").get(key).num();
        }
        for net in 0..3 {
            assert!(e.get("nets").at(net).get("validation_rmse").num() >= 0.0);
        }
        let (n, moving, still) = (s.get("n").num(), s.get("n_moving").num(), s.get("still").get("n").num());
        assert_eq!(n, 90.0);
        assert_eq!(moving + still, 90.0);
        println!("{}: direction median {:.2} deg", e.get("encoding").num_or_str(), s.get("direction_median_deg").num());
    }
    let periodic = js.get("encodings").at(0).get("score");
    assert!(periodic.get("direction_median_deg").num() < 8.0, "direction error on baseline data");
    assert_eq!(js.get("encodings").at(0).get("saved"), &Json::Bool(true));
    // The baseline is the truth up to the noise: small errors, still pokes predicted still.
    let b = js.get("baseline").get("score");
    assert!(b.get("direction_median_deg").num() < 1.0);
    assert_eq!(b.get("still").get("predicted_still_fraction").num(), 1.0);

    let svg = std::fs::read_to_string(out_dir.join("fig7_square.svg")).unwrap();
    assert!(svg.starts_with("<svg ") && svg.trim_end().ends_with("</svg>"));
    assert_eq!(svg.matches("class=\"cell\"").count(), 3 * 60 * 40);
    assert_eq!(svg.matches("class=\"pt\"").count(), 3 * 300);
    let _ = std::fs::remove_dir_all(&dir);
}

impl Json {
    fn num_or_str(&self) -> String {
        match self {
            Json::Str(s) => s.clone(),
            Json::Num(v) => v.to_string(),
            other => format!("{other:?}"),
        }
    }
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
        "--curve-random",
        b.to_str().unwrap(),
        "--curve-active",
        c.to_str().unwrap(),
        "--curve-grid",
        "4,2",
    ]);
    assert_eq!(out.status.code(), Some(0));
    let js = Json::parse(&std::fs::read_to_string(out_dir.join("learning_curve.json")).unwrap());
    assert_eq!(js.get("evaluation_set"), &Json::Str("union_split".into()));
    assert_eq!(js.get("n_evaluation").num(), 80.0); // 25 % of 320
    let series = js.get("series");
    assert_eq!(series.len(), 2);
    for k in 0..2 {
        let pts = series.at(k).get("points");
        let ns: Vec<f64> = (0..pts.len()).map(|i| pts.at(i).get("n").num()).collect();
        assert_eq!(ns, vec![10.0, 20.0, 50.0, 100.0]);
        for i in 0..pts.len() {
            pts.at(i).get("direction_median_deg").num();
            pts.at(i).get("omega_rmse").num();
        }
    }
    let svg = std::fs::read_to_string(out_dir.join("learning_curve.svg")).unwrap();
    assert!(svg.starts_with("<svg "));
    assert_eq!(svg.matches("class=\"series\"").count(), 6);
    let md = std::fs::read_to_string(out_dir.join("train_report.md")).unwrap();
    assert!(md.contains("## Learning curve") && md.contains("| 100 |"), "{md}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The timing target: 400 pokes, the default 15 x 8 grid, one encoding, on this machine.
/// `cargo test --test train -- --nocapture`
#[test]
fn timing_400_pokes_default_grid() {
    let dir = tmp_dir("timing");
    let truth = square_baseline();
    let csv = dir.join("pokes.csv");
    write_data_set(&csv, &pokes(&truth, "square", 400, 5, false));
    let out_dir = dir.join("out");
    let out = poke_train(&["--data-set", csv.to_str().unwrap(), "--out", out_dir.to_str().unwrap(), "--encoding", "both"]);
    assert_eq!(out.status.code(), Some(0));
    let js = Json::parse(&std::fs::read_to_string(out_dir.join("train_report.json")).unwrap());
    for k in 0..2 {
        let e = js.get("encodings").at(k);
        let t = e.get("search_seconds").num() + e.get("ensemble_seconds").num();
        // A benchmark (target <= 60 s), printed, never asserted: this machine is noisy.
        println!(
            "{{\"bench\":\"train_400_pokes\",\"encoding\":\"{}\",\"seconds\":{t:.2},\"direction_median_deg\":{:.2}}}",
            e.get("encoding").num_or_str(),
            e.get("score").get("direction_median_deg").num()
        );
    }
}

/// The learning curve's cost with the default curve grid (8 x 4): 500 random
/// pokes (the 100 after the first 400 are the evaluation set) and 400 active ones.
/// `cargo test --test train -- --nocapture`
#[test]
fn timing_learning_curve_default_curve_grid() {
    let dir = tmp_dir("curve_timing");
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
        "--curve-random",
        r.to_str().unwrap(),
        "--curve-active",
        a.to_str().unwrap(),
    ]);
    println!("poke train with the learning curve: {:.1} s", t0.elapsed().as_secs_f64());
    assert_eq!(out.status.code(), Some(0));
    let js = Json::parse(&std::fs::read_to_string(out_dir.join("learning_curve.json")).unwrap());
    assert_eq!(js.get("evaluation_set"), &Json::Str("random_tail".into()));
    assert_eq!(js.get("n_evaluation").num(), 100.0);
    assert_eq!(js.get("series").at(0).get("points").len(), 6);
    assert_eq!(js.get("series").at(1).get("points").len(), 6);
}
