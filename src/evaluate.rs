//! `poke evaluate`: score a saved model on a data set, the quasi-static
//! baseline beside it, and optionally write one prediction per poke.

use anyhow::Context as _;
use learner::report::{ModelScore, MOVING_THRESHOLD};
use learner::{prediction_rows, write_predictions, Footprint, PokeDataset, PokeModel, QuasiStaticModel};
use poke_description::ObjectDescription;
use poke_runtime::process;
use std::path::PathBuf;

/// `poke evaluate`: score a saved model on any data set of its object (the
/// metrics of `poke train`), with the quasi-static baseline beside it.
#[derive(clap::Args, Debug)]
pub struct EvaluateArgs {
    /// The model (from `poke train`)
    #[arg(long, value_name = "FILE")]
    model: PathBuf,
    /// The poke data set (CSV); its usable pokes of the model's object are scored
    #[arg(long, value_name = "FILE.csv")]
    data_set: PathBuf,
    /// Write one row per scored poke: poke id, phi, alpha, predicted vx, vy, omega, ensemble spread, measured response
    #[arg(long, value_name = "OUT.csv")]
    predictions: Option<PathBuf>,
    /// Write the scores as JSON
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// The object: objects/NAME.toml or a description file [default: the model's object]
    #[arg(long, value_name = "NAME|FILE")]
    object: Option<String>,
    /// Directory with objects/ [default: the checkout]
    #[arg(long, value_name = "DIR")]
    data: Option<String>,
}

/// Entry point of `poke evaluate`.
pub fn main(a: EvaluateArgs) -> anyhow::Result<()> {
    let model = PokeModel::load(&a.model)?;
    let records = PokeDataset::load(&a.data_set)?;
    let obj_path = match &a.object {
        Some(o) if o.ends_with(".toml") || o.contains('/') => PathBuf::from(o),
        Some(o) => process::data_root(a.data.clone()).join("objects").join(format!("{o}.toml")),
        None => process::data_root(a.data.clone()).join("objects").join(format!("{}.toml", model.object)),
    };
    let desc = ObjectDescription::load(&obj_path)?;
    let footprint = Footprint::new(desc.vertices().to_vec()).with_context(|| obj_path.display().to_string())?;
    let baseline = QuasiStaticModel::new(&footprint, desc.mu_pusher()).with_context(|| obj_path.display().to_string())?;
    let pokes: Vec<_> = records.into_iter().filter(|r| r.object == model.object && r.is_valid()).collect();
    if pokes.is_empty() {
        anyhow::bail!("{}: no usable pokes of object {:?}", a.data_set.display(), model.object);
    }
    let scores = [
        ModelScore::of("model (ensemble mean)", &model, &pokes, MOVING_THRESHOLD),
        ModelScore::of("model (main networks)", &model.main_networks(), &pokes, MOVING_THRESHOLD),
        ModelScore::of("quasi-static baseline", &baseline, &pokes, MOVING_THRESHOLD),
    ];
    println!(
        "poke evaluate: model {} ({} members) on {} ({} usable pokes of {:?}, {} moving)",
        a.model.display(),
        model.ensemble.len(),
        a.data_set.display(),
        pokes.len(),
        model.object,
        scores[0].errors.n_moving
    );
    println!(
        "{:<24} {:>18} {:>15} {:>18} {:>19} {:>19}",
        "model", "dir. median (deg)", "dir. p90 (deg)", "speed err. median", "omega RMSE (rad/m)", "omega RMSE moving"
    );
    for s in &scores {
        let e = &s.errors;
        println!(
            "{:<24} {:>18.2} {:>15.2} {:>18.3} {:>19.3} {:>19.3}",
            s.name, e.direction_median_deg, e.direction_p90_deg, e.speed_rel_median, e.omega_rmse, s.omega_rmse_moving
        );
    }
    if let Some(p) = &a.predictions {
        write_predictions(p, &prediction_rows(&model, &pokes)).with_context(|| format!("{}: write failed", p.display()))?;
        println!("poke evaluate: wrote {}", p.display());
    }
    if let Some(p) = &a.json {
        let scores: Vec<serde_json::Value> =
            scores.iter().map(|s| serde_json::from_str(&s.to_json())).collect::<Result<_, _>>()?;
        let doc = serde_json::json!({
            "model": a.model.display().to_string(),
            "data_set": a.data_set.display().to_string(),
            "object": model.object,
            "moving_threshold": MOVING_THRESHOLD,
            "scores": scores,
        });
        std::fs::write(p, serde_json::to_string_pretty(&doc)? + "\n").with_context(|| format!("{}: write failed", p.display()))?;
        println!("poke evaluate: wrote {}", p.display());
    }
    Ok(())
}
