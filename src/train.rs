//! `poke train`: train the three response networks of one object on a poke
//! data set (paper Sec. IV), compare them with the quasi-static baseline,
//! save the model and write the report, Fig. 7 and (optionally) the learning
//! curve of random vs active exploration.

use crate::cli::UsageError;
use anyhow::{anyhow, Context as _};
use learner::curve::LearningCurve;
use learner::figures::{fig7_svg, learning_curve_svg, Fig7Options};
use learner::report::MOVING_THRESHOLD;
use learner::{
    fit, parse_row, CrossValidation, DatasetError, Encoding, FitConfig, Footprint, PokeDataset, PokeRecord, QuasiStaticModel,
    SearchConfig, MAX_HIDDEN,
};
use poke_runtime::process;
use poke_description::ObjectDescription;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// `poke train`: train the three response networks (vx, vy, omega) of one
/// object on a poke data set, compare them with the quasi-static baseline,
/// save the model and write the report and figures.
#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    /// The poke data set (CSV, learner/src/dataset.rs)
    #[arg(long, value_name = "FILE.csv")]
    data_set: PathBuf,
    /// The object: objects/NAME.toml or a description file [default: the data set's only object]
    #[arg(long, value_name = "NAME|FILE")]
    object: Option<String>,
    /// Output directory: model_<object>.toml, train_report.md, train_report.json, fig7_<object>.svg
    #[arg(long, value_name = "DIR", default_value = ".")]
    out: PathBuf,
    /// The networks' input encoding: contact point and push direction on the footprint, sin/cos of phi and alpha, or raw phi and alpha
    #[arg(long, value_name = "E", default_value = "contact", value_parser = ["contact", "periodic", "raw"])]
    encoding: String,
    /// Seed of the split, initial weights and bootstrap
    #[arg(long, value_name = "N", default_value_t = 1)]
    seed: u64,
    /// Architecture grid 1..H1MAX x 1..H2MAX of the previous learner (--compare-previous, the learning curve)
    #[arg(long, value_name = "H1MAX,H2MAX", default_value = "15,8", value_parser = grid)]
    grid: [usize; 2],
    /// Fraction of the pokes held out (by poke id) to select the architecture, in (0, 1)
    #[arg(long, value_name = "F", default_value_t = 0.25, value_parser = fraction)]
    validation: f64,
    /// Neurons in hidden layer 1 tried by the architecture selection
    #[arg(long, value_name = "H,..", default_value = "4,8,12", value_delimiter = ',', value_parser = hidden)]
    hidden1: Vec<usize>,
    /// Neurons in hidden layer 2 tried by the architecture selection
    #[arg(long, value_name = "H,..", default_value = "2,4,6", value_delimiter = ',', value_parser = hidden)]
    hidden2: Vec<usize>,
    /// Bootstrap members of the model (its prediction is their mean; 0: the main networks predict)
    #[arg(long, value_name = "N", default_value_t = 8, value_parser = clap::value_parser!(u16).range(0..=100))]
    members: u16,
    /// Folds of the cross-validation that scores the learner out of sample (0: none, else 2..=20)
    #[arg(long, value_name = "K", default_value_t = 5, value_parser = folds)]
    folds: usize,
    /// Also cross-validate the previous learner (early-stopped LM, one split, 1..H1MAX x 1..H2MAX grid)
    #[arg(long)]
    compare_previous: bool,
    /// Learning curve: data set of random pokes
    #[arg(long, value_name = "A.csv", requires = "curve_active")]
    curve_random: Option<PathBuf>,
    /// Learning curve: data set of actively chosen pokes; writes learning_curve.json and learning_curve.svg
    #[arg(long, value_name = "B.csv", requires = "curve_random")]
    curve_active: Option<PathBuf>,
    /// Architecture grid of the learning curve
    #[arg(long, value_name = "H1,H2", default_value = "8,4", value_parser = grid)]
    curve_grid: [usize; 2],
    /// Directory with objects/ [default: the checkout]
    #[arg(long, value_name = "DIR")]
    data: Option<String>,
}

/// An architecture grid `H1MAX,H2MAX`.
fn grid(v: &str) -> Result<[usize; 2], String> {
    let parsed: Vec<Option<usize>> = v.split(',').map(|p| p.trim().parse::<usize>().ok()).collect();
    match parsed.as_slice() {
        [Some(h1), Some(h2)] if (1..=MAX_HIDDEN).contains(h1) && (1..=MAX_HIDDEN).contains(h2) => Ok([*h1, *h2]),
        _ => Err(format!("allowed H1MAX,H2MAX with each in 1..={MAX_HIDDEN}, e.g. 15,8")),
    }
}

/// A hidden-layer size in 1..=MAX_HIDDEN.
fn hidden(v: &str) -> Result<usize, String> {
    match v.trim().parse::<usize>() {
        Ok(h) if (1..=MAX_HIDDEN).contains(&h) => Ok(h),
        _ => Err(format!("allowed neuron counts in 1..={MAX_HIDDEN}, e.g. 4,8,12")),
    }
}

/// A number of folds: 0 or 2..=20.
fn folds(v: &str) -> Result<usize, String> {
    match v.parse::<usize>() {
        Ok(k) if k == 0 || (2..=20).contains(&k) => Ok(k),
        _ => Err("allowed 0 (no cross-validation) or 2..=20".into()),
    }
}

/// A fraction in (0, 1).
fn fraction(v: &str) -> Result<f64, String> {
    match v.parse::<f64>() {
        Ok(f) if f > 0.0 && f < 1.0 => Ok(f),
        _ => Err("allowed a fraction in (0, 1)".into()),
    }
}

/// The training time `poke train` aims at for 400 pokes (selection and refit).
const TARGET_SECONDS: f64 = 30.0;

struct TrainOptions {
    data_set: PathBuf,
    object: Option<String>,
    out: PathBuf,
    encodings: Vec<Encoding>,
    seed: u64,
    grid: [usize; 2],
    validation: f64,
    folds: usize,
    compare_previous: bool,
    hidden1: Vec<usize>,
    hidden2: Vec<usize>,
    members: usize,
    curve: Option<(PathBuf, PathBuf)>,
    curve_grid: [usize; 2],
    data: Option<String>,
}

fn options(a: TrainArgs) -> TrainOptions {
    let encodings = match a.encoding.as_str() {
        "periodic" => vec![Encoding::Periodic],
        "raw" => vec![Encoding::Raw],
        _ => vec![Encoding::Contact],
    };
    let curve = a.curve_random.zip(a.curve_active);
    TrainOptions {
        data_set: a.data_set,
        object: a.object,
        out: a.out,
        encodings,
        seed: a.seed,
        grid: a.grid,
        validation: a.validation,
        folds: a.folds,
        compare_previous: a.compare_previous,
        hidden1: a.hidden1,
        hidden2: a.hidden2,
        members: usize::from(a.members),
        curve,
        curve_grid: a.curve_grid,
        data: a.data,
    }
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
fn load_data_set(path: &Path) -> anyhow::Result<Vec<PokeRecord>> {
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
            Err(e.into())
        }
        Err(e) => {
            let (listed, count) = bad_rows(path, 20);
            for l in &listed {
                eprintln!("poke train: bad row: {l}");
            }
            if count > listed.len() {
                eprintln!("poke train: ... and {} more bad rows", count - listed.len());
            }
            Err(anyhow!("{e} ({} bad rows in {}; nothing trained)", count.max(1), path.display()))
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

fn object_path(opts: &TrainOptions, records: &[PokeRecord]) -> anyhow::Result<PathBuf> {
    let data = process::data_root(opts.data.clone());
    let name = match &opts.object {
        Some(o) if o.ends_with(".toml") || o.contains('/') => return Ok(PathBuf::from(o)),
        Some(o) => o.clone(),
        None => {
            let names = object_names(records);
            match names.as_slice() {
                [one] => one.clone(),
                [] => {
                    return Err(anyhow!("{}: the data set has no pokes", opts.data_set.display()))
                }
                _ => {
                    return Err(UsageError(format!(
                        "{}: the data set has pokes of several objects {names:?}: choose one with --object",
                        opts.data_set.display()
                    ))
                    .into())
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

fn write(path: &Path, text: &str, files: &mut Vec<String>) -> anyhow::Result<()> {
    std::fs::write(path, text).with_context(|| format!("{}: write failed", path.display()))?;
    files.push(path.display().to_string());
    Ok(())
}

/// Entry point of `poke train` (exit 2 on usage errors, 1 on failures).
pub fn main(args: TrainArgs) -> anyhow::Result<()> {
    let opts = options(args);
    let t0 = Instant::now();
    let records = load_data_set(&opts.data_set)?;
    let obj_path = object_path(&opts, &records)?;
    let desc = ObjectDescription::load(&obj_path)?;
    let object = desc.name().to_string();
    if !records.iter().any(|r| r.object == object) {
        anyhow::bail!(
            "{}: no pokes of object {object:?} (objects in the data set: {:?})",
            opts.data_set.display(),
            object_names(&records)
        );
    }
    let footprint = Footprint::new(desc.vertices().to_vec())
        .with_context(|| obj_path.display().to_string())?;
    let baseline = QuasiStaticModel::new(&footprint, desc.mu_pusher())
        .with_context(|| obj_path.display().to_string())?;
    let fit_cfg = FitConfig {
        encoding: opts.encodings[0],
        validation_fraction: opts.validation,
        seed: opts.seed,
        footprint: desc.vertices().to_vec(),
        hidden1: opts.hidden1.clone(),
        hidden2: opts.hidden2.clone(),
        ensemble_members: opts.members,
        ..FitConfig::default()
    };
    let trained = fit(&object, &records, &fit_cfg).with_context(|| format!("object {object:?}"))?;
    let usable: Vec<PokeRecord> = records.iter().filter(|r| r.object == object && r.is_valid()).cloned().collect();
    let of_object = records.iter().filter(|r| r.object == object).count();
    let counts = format!(
        "{} rows, {} of object {:?}, {} usable (VALID); architecture selected on {} of them held out by poke id, then refitted on all {}",
        records.len(),
        of_object,
        object,
        usable.len(),
        trained.model.meta.n_validation,
        usable.len()
    );
    println!("poke train: object {object:?}, data set {}\n{counts}\n", opts.data_set.display());
    println!(
        "Selected networks (Bayesian-regularized Levenberg-Marquardt; grid h1 {:?} x h2 {:?}; simplest within {} of the best):",
        fit_cfg.hidden1, fit_cfg.hidden2, fit_cfg.tolerance
    );
    print!("{}", trained.format_table(false));
    let train_seconds = trained.search_seconds + trained.refit_seconds;
    let timing = format!(
        "training: selection {:.2} s ({} architectures x 3 outputs), refit on all pokes {:.2} s ({} bootstrap members), total {:.2} s",
        trained.search_seconds,
        trained.table.len() / 3,
        trained.refit_seconds,
        trained.model.ensemble.len(),
        train_seconds
    );
    println!("{timing}");
    if usable.len() <= 400 && train_seconds > TARGET_SECONDS {
        println!("poke train: note: training took {train_seconds:.1} s for {} pokes: above the {TARGET_SECONDS:.0} s target", usable.len());
    }

    // The previous learner as `poke train` ran it (periodic unless raw).
    let previous = SearchConfig {
        encoding: if opts.encodings[0] == Encoding::Raw { Encoding::Raw } else { Encoding::Periodic },
        hidden1: [1, opts.grid[0]],
        hidden2: [1, opts.grid[1]],
        seed: opts.seed,
        ..SearchConfig::default()
    };
    let cv = if opts.folds > 0 {
        let cv = CrossValidation::run(
            &object,
            &records,
            opts.folds,
            &fit_cfg,
            opts.compare_previous.then_some(&previous),
            &baseline,
            MOVING_THRESHOLD,
        )?;
        println!();
        print!("{}", cv.format_table());
        println!("cross-validation: {:.1} s", cv.total_seconds);
        Some(cv)
    } else {
        None
    };

    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("{}: cannot create", opts.out.display()))?;
    let stem = file_stem(&object);
    let mut files = Vec::new();
    let saved = &trained.model;
    let model_path = opts.out.join(format!("model_{stem}.toml"));
    saved.save(&model_path)?;
    files.push(model_path.display().to_string());

    let fig = fig7_svg(
        saved,
        &usable,
        &Fig7Options {
            title: format!(
                "Response of {object} to a poke: learned ({} networks) and measured ({} pokes)",
                saved.encoding,
                usable.len()
            ),
            model_label: format!("learned ({})", saved.encoding),
            ..Fig7Options::default()
        },
    );
    write(&opts.out.join(format!("fig7_{stem}.svg")), &fig, &mut files)?;

    let mut md = format!("# Training report: object `{object}`\n\n- data set: `{}`\n- pokes: {counts}\n", opts.data_set.display());
    md += &format!(
        "- learner: three MLPs (vx, vy, omega), inputs {}, Bayesian-regularized Levenberg-Marquardt; architecture grid \
         h1 {:?} x h2 {:?}; prediction = mean of {} bootstrap members refitted on all pokes\n",
        saved.encoding,
        fit_cfg.hidden1,
        fit_cfg.hidden2,
        saved.ensemble.len()
    );
    md += "\n## Selected networks (cf. the paper's table: x 11/3, y 12/6, phi 9/4)\n\n";
    md += &trained.format_table(true);
    md += "\n## Out-of-sample score\n\n";
    match &cv {
        Some(cv) => md += &cv.to_markdown(),
        None => md += "Not computed (`--folds 0`).\n",
    }
    md += &format!(
        "\nBaseline: quasi-static, ellipsoidal limit surface, uniform pressure, c = {:.4} m, mu_pusher = {}. Direction and \
         speed errors over the moving pokes (true |(vx, vy)| > {MOVING_THRESHOLD}).\n",
        baseline.friction_radius(),
        baseline.mu_pusher()
    );
    md += &format!("\n## Training time\n\n- {timing}\n");

    let mut curve_json = serde_json::Value::Null;
    if let Some((random_path, active_path)) = &opts.curve {
        let random = load_data_set(random_path)?;
        let active = load_data_set(active_path)?;
        let curve_cfg = SearchConfig { hidden1: [1, opts.curve_grid[0]], hidden2: [1, opts.curve_grid[1]], ..previous.clone() };
        let tc = Instant::now();
        let curve = LearningCurve::build(&object, &random, &active, &curve_cfg, MOVING_THRESHOLD)?;
        println!();
        print!("{}", curve.format_table());
        println!("learning curve: {:.1} s", tc.elapsed().as_secs_f64());
        write(&opts.out.join("learning_curve.json"), &curve.to_json(), &mut files)?;
        write(&opts.out.join("learning_curve.svg"), &learning_curve_svg(&curve), &mut files)?;
        md += &curve.to_markdown();
        md += &format!("\nRandom pokes: `{}`; active pokes: `{}`.\n", random_path.display(), active_path.display());
        curve_json = serde_json::json!({"random": random_path.display().to_string(), "active": active_path.display().to_string()});
    }
    let md_path = opts.out.join("train_report.md");
    let json_path = opts.out.join("train_report.json");
    let mut listed = files.clone();
    listed.push(md_path.display().to_string());
    listed.push(json_path.display().to_string());
    md += "\n## Files\n\n";
    for f in &listed {
        md += &format!("- `{f}`\n");
    }
    let json = serde_json::json!({
        "object": object,
        "data_set": opts.data_set.display().to_string(),
        "seed": opts.seed,
        "pokes": {"rows": records.len(), "of_object": of_object, "usable": usable.len()},
        "training": trained.to_json_value(),
        "baseline": {"friction_radius": baseline.friction_radius(), "mu_pusher": baseline.mu_pusher()},
        "cross_validation": cv.as_ref().map(|c| c.to_json_value()),
        "learning_curve": curve_json,
        "files": listed,
    });
    write(&md_path, &md, &mut files)?;
    write(&json_path, &(serde_json::to_string_pretty(&json)? + "\n"), &mut files)?;
    println!();
    for f in &files {
        println!("poke train: wrote {f}");
    }
    println!("poke train: done in {:.1} s", t0.elapsed().as_secs_f64());
    Ok(())
}
