//! `poke train`: train the three response networks of one object on a poke
//! data set (paper Sec. IV), compare them with the quasi-static baseline,
//! save the model and write the report, Fig. 7 and (optionally) the learning
//! curve of random vs active exploration.

use crate::run::CommandError;
use learner::curve::LearningCurve;
use learner::figures::{fig7_svg, learning_curve_svg, Fig7Options};
use learner::report::{TrainReport, MOVING_THRESHOLD};
use learner::{parse_row, DatasetError, Encoding, Footprint, PokeDataset, PokeRecord, QuasiStaticModel, SearchConfig, MAX_HIDDEN};
use poke_runtime::process::{self, ArgError, Args};
use poke_description::ObjectDescription;
use std::path::{Path, PathBuf};
use std::time::Instant;

const USAGE: &str = "\
poke train: train the three response networks (vx, vy, omega) of one object on a poke data set,
compare them with the quasi-static baseline, save the model and write the report and figures

usage: poke train --data-set FILE.csv [options]

  --data-set FILE       the poke data set (CSV, learner/src/dataset.rs); required
  --object NAME|FILE    the object: objects/NAME.toml or a description file
                        (default: the data set's only object)
  --out DIR             output directory (default: .); writes model_<object>.toml,
                        train_report.md, train_report.json, fig7_<object>.svg
  --encoding E          periodic, raw or both (default: both; the model saved is periodic
                        unless --encoding raw)
  --seed N              seed of the split, initial weights and bootstrap (default: 1)
  --grid H1MAX,H2MAX    architecture grid 1..H1MAX x 1..H2MAX (default: 15,8)
  --validation F        fraction of the pokes held out for validation, in (0, 1) (default: 0.3)
  --curve-random A.csv  learning curve: data set of random pokes (needs --curve-active)
  --curve-active B.csv  learning curve: data set of actively chosen pokes (needs --curve-random);
                        writes learning_curve.json and learning_curve.svg
  --curve-grid H1,H2    architecture grid of the learning curve (default: 8,4)
  --data DIR            directory with objects/ (default: the checkout)
";

/// The search time `poke train` aims at for 400 pokes (one encoding).
const TARGET_SECONDS: f64 = 60.0;

struct TrainOptions {
    data_set: PathBuf,
    object: Option<String>,
    out: PathBuf,
    encodings: Vec<Encoding>,
    seed: u64,
    grid: [usize; 2],
    validation: f64,
    curve: Option<(PathBuf, PathBuf)>,
    curve_grid: [usize; 2],
    data: Option<String>,
}

fn parse_grid(a: &mut Args, name: &str, default: [usize; 2]) -> Result<[usize; 2], ArgError> {
    let Some(v) = a.value(name) else { return Ok(default) };
    let parsed: Vec<Option<usize>> = v.split(',').map(|p| p.trim().parse::<usize>().ok()).collect();
    match parsed.as_slice() {
        [Some(h1), Some(h2)] if (1..=MAX_HIDDEN).contains(h1) && (1..=MAX_HIDDEN).contains(h2) => Ok([*h1, *h2]),
        _ => Err(ArgError::Invalid {
            option: name.into(),
            value: v,
            allowed: format!("H1MAX,H2MAX with each in 1..={MAX_HIDDEN}, e.g. 15,8"),
        }),
    }
}

fn parse(argv: Vec<String>) -> Result<TrainOptions, String> {
    let mut a = Args::parse(argv, &[]).map_err(|e| e.to_string())?;
    let data_set = a.value("--data-set").map(PathBuf::from);
    let object = a.value("--object");
    let out = PathBuf::from(a.value("--out").unwrap_or_else(|| ".".into()));
    let encodings = match a.value("--encoding").as_deref() {
        None | Some("both") => vec![Encoding::Periodic, Encoding::Raw],
        Some("periodic") => vec![Encoding::Periodic],
        Some("raw") => vec![Encoding::Raw],
        Some(other) => {
            return Err(ArgError::Invalid {
                option: "--encoding".into(),
                value: other.into(),
                allowed: "periodic, raw or both".into(),
            }
            .to_string())
        }
    };
    let seed = a.parsed("--seed", 1u64, "an integer in 0..=18446744073709551615", |_| true).map_err(|e| e.to_string())?;
    let grid = parse_grid(&mut a, "--grid", [15, 8]).map_err(|e| e.to_string())?;
    let curve_grid = parse_grid(&mut a, "--curve-grid", [8, 4]).map_err(|e| e.to_string())?;
    let validation = a
        .parsed("--validation", 0.3f64, "a fraction in (0, 1)", |v: f64| v > 0.0 && v < 1.0)
        .map_err(|e| e.to_string())?;
    let curve = match (a.value("--curve-random"), a.value("--curve-active")) {
        (None, None) => None,
        (Some(r), Some(x)) => Some((PathBuf::from(r), PathBuf::from(x))),
        (Some(_), None) => return Err("--curve-random needs --curve-active (the learning curve compares both)".into()),
        (None, Some(_)) => return Err("--curve-active needs --curve-random (the learning curve compares both)".into()),
    };
    let data = a.value("--data");
    a.finish().map_err(|e| e.to_string())?;
    let data_set = data_set.ok_or("--data-set FILE.csv is required (see poke train --help)")?;
    Ok(TrainOptions { data_set, object, out, encodings, seed, grid, validation, curve, curve_grid, data })
}

/// Every bad row of a data-set file (at most `limit` listed), and how many there are.
fn bad_rows(path: &Path, limit: usize) -> (Vec<String>, usize) {
    let Ok(content) = std::fs::read(path) else { return (Vec::new(), 0) };
    let mut lines: Vec<&[u8]> = content.split(|&b| b == b'\n').collect();
    lines.pop(); // the part after the last '\n': empty, or a truncated row (reported separately)
    let (mut listed, mut count) = (Vec::new(), 0);
    for (i, raw) in lines.iter().enumerate().skip(1) {
        let line = i + 1;
        let err = match std::str::from_utf8(raw) {
            Err(_) => Some(DatasetError::Utf8 { path: path.into(), line }.to_string()),
            Ok(t) => parse_row(path, line, t.trim_end_matches('\r')).err().map(|e| e.to_string()),
        };
        if let Some(e) = err {
            count += 1;
            if listed.len() < limit {
                listed.push(e);
            }
        }
    }
    (listed, count)
}

/// Loads a data set; bad rows are listed on stderr and fail the command.
fn load_data_set(path: &Path) -> Result<Vec<PokeRecord>, CommandError> {
    match PokeDataset::read(path) {
        Ok(d) => {
            if let Some(t) = d.truncated {
                eprintln!(
                    "poke train: warning: {} line {}: truncated last row (no line end, a crash's remains) ignored: {:?}",
                    path.display(),
                    t.line,
                    t.fragment
                );
            }
            Ok(d.records)
        }
        Err(e @ (DatasetError::Io { .. } | DatasetError::Header { .. } | DatasetError::Record(_))) => {
            Err(CommandError::Failed(e.to_string()))
        }
        Err(e) => {
            let (listed, count) = bad_rows(path, 20);
            for l in &listed {
                eprintln!("poke train: bad row: {l}");
            }
            if count > listed.len() {
                eprintln!("poke train: ... and {} more bad rows", count - listed.len());
            }
            Err(CommandError::Failed(format!("{e} ({} bad rows in {}; nothing trained)", count.max(1), path.display())))
        }
    }
}

fn object_names(records: &[PokeRecord]) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for r in records {
        if !names.contains(&r.object) {
            names.push(r.object.clone());
        }
    }
    names
}

fn object_path(opts: &TrainOptions, records: &[PokeRecord]) -> Result<PathBuf, CommandError> {
    let data = process::data_root(opts.data.clone());
    let name = match &opts.object {
        Some(o) if o.ends_with(".toml") || o.contains('/') => return Ok(PathBuf::from(o)),
        Some(o) => o.clone(),
        None => {
            let names = object_names(records);
            match names.as_slice() {
                [one] => one.clone(),
                [] => {
                    return Err(CommandError::Failed(format!("{}: the data set has no pokes", opts.data_set.display())))
                }
                _ => {
                    return Err(CommandError::Usage(format!(
                        "{}: the data set has pokes of several objects {names:?}: choose one with --object",
                        opts.data_set.display()
                    )))
                }
            }
        }
    };
    Ok(data.join("objects").join(format!("{name}.toml")))
}

/// The object's name as a file-name part.
fn file_stem(name: &str) -> String {
    name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '_' || c == '-' { c } else { '_' }).collect()
}

fn write(path: &Path, text: &str, files: &mut Vec<String>) -> Result<(), CommandError> {
    std::fs::write(path, text).map_err(|e| CommandError::Failed(format!("{}: write failed: {e}", path.display())))?;
    files.push(path.display().to_string());
    Ok(())
}

/// Entry point of `poke train` (exit 2 on usage errors, 1 on failures).
pub fn main(argv: Vec<String>) -> Result<(), CommandError> {
    if crate::run::print_help_if_asked(&argv, USAGE) {
        return Ok(());
    }
    let opts = parse(argv).map_err(CommandError::Usage)?;
    let t0 = Instant::now();
    let records = load_data_set(&opts.data_set)?;
    let obj_path = object_path(&opts, &records)?;
    let desc = ObjectDescription::load(&obj_path).map_err(|e| CommandError::Failed(e.to_string()))?;
    let object = desc.name().to_string();
    if !records.iter().any(|r| r.object == object) {
        return Err(CommandError::Failed(format!(
            "{}: no pokes of object {object:?} (objects in the data set: {:?})",
            opts.data_set.display(),
            object_names(&records)
        )));
    }
    let footprint = Footprint::new(desc.vertices().to_vec())
        .map_err(|e| CommandError::Failed(format!("{}: {e}", obj_path.display())))?;
    let baseline = QuasiStaticModel::new(&footprint, desc.mu_pusher())
        .map_err(|e| CommandError::Failed(format!("{}: {e}", obj_path.display())))?;
    let cfg = SearchConfig {
        hidden1: [1, opts.grid[0]],
        hidden2: [1, opts.grid[1]],
        validation_fraction: opts.validation,
        seed: opts.seed,
        ..SearchConfig::default()
    };
    let training = TrainReport::train(
        &object,
        &opts.data_set.display().to_string(),
        &records,
        &baseline,
        &opts.encodings,
        &cfg,
        MOVING_THRESHOLD,
    )
    .map_err(|e| CommandError::Failed(e.to_string()))?;
    let report = &training.report;
    print!("{}", report.to_text());
    for r in &report.runs {
        let t = r.search_seconds + r.ensemble_seconds;
        if report.counts.usable <= 400 && t > TARGET_SECONDS {
            println!(
                "poke train: note: {} training took {t:.1} s for {} pokes: above the {TARGET_SECONDS:.0} s target",
                r.encoding, report.counts.usable
            );
        }
    }

    std::fs::create_dir_all(&opts.out)
        .map_err(|e| CommandError::Failed(format!("{}: cannot create: {e}", opts.out.display())))?;
    let stem = file_stem(&object);
    let mut files = Vec::new();
    let saved = &training.results[0].model;
    let model_path = opts.out.join(format!("model_{stem}.toml"));
    saved.save(&model_path).map_err(|e| CommandError::Failed(e.to_string()))?;
    files.push(model_path.display().to_string());

    let fig = fig7_svg(
        saved,
        &training.usable,
        &Fig7Options {
            title: format!(
                "Response of {object} to a poke: learned ({} networks) and measured ({} pokes)",
                saved.encoding, report.counts.usable
            ),
            model_label: format!("learned ({})", saved.encoding),
            ..Fig7Options::default()
        },
    );
    write(&opts.out.join(format!("fig7_{stem}.svg")), &fig, &mut files)?;

    let mut extra = String::new();
    if let Some((random_path, active_path)) = &opts.curve {
        let random = load_data_set(random_path)?;
        let active = load_data_set(active_path)?;
        let curve_cfg = SearchConfig { hidden1: [1, opts.curve_grid[0]], hidden2: [1, opts.curve_grid[1]], ..cfg.clone() };
        let tc = Instant::now();
        let curve = LearningCurve::build(&object, &random, &active, &curve_cfg, MOVING_THRESHOLD)
            .map_err(|e| CommandError::Failed(e.to_string()))?;
        println!();
        print!("{}", curve.format_table());
        println!("learning curve: {:.1} s", tc.elapsed().as_secs_f64());
        write(&opts.out.join("learning_curve.json"), &curve.to_json(), &mut files)?;
        write(&opts.out.join("learning_curve.svg"), &learning_curve_svg(&curve), &mut files)?;
        extra += &curve.to_markdown();
        extra += &format!(
            "\nRandom pokes: `{}`; active pokes: `{}`.\n",
            random_path.display(),
            active_path.display()
        );
    }
    let md_path = opts.out.join("train_report.md");
    let json_path = opts.out.join("train_report.json");
    let mut listed = files.clone();
    listed.push(md_path.display().to_string());
    listed.push(json_path.display().to_string());
    extra += "\n## Files\n\n";
    for f in &listed {
        extra += &format!("- `{f}`\n");
    }
    write(&md_path, &report.to_markdown(&extra), &mut files)?;
    write(&json_path, &report.to_json(&listed), &mut files)?;
    println!();
    for f in &files {
        println!("poke train: wrote {f}");
    }
    println!("poke train: done in {:.1} s", t0.elapsed().as_secs_f64());
    Ok(())
}
