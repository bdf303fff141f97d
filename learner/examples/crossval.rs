//! Cross-validates the learner on a data set: `cargo run --release -p learner --example crossval -- DATA.csv OBJECT.toml [previous]`.
use learner::{CrossValidation, FitConfig, Footprint, PokeDataset, QuasiStaticModel, SearchConfig};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let records = PokeDataset::load(&args[1])?;
    let desc = poke_description::ObjectDescription::load(std::path::Path::new(&args[2]))?;
    let fp = Footprint::new(desc.vertices().to_vec())?;
    let baseline = QuasiStaticModel::new(&fp, desc.mu_pusher())?;
    let mut cfg = FitConfig::default();
    if let Ok(v) = std::env::var("FIT") {
        cfg = toml::from_str(&v)?;
    }
    cfg.footprint = desc.vertices().to_vec();
    let prev = SearchConfig::default();
    let previous = args.get(3).map(|_| &prev);
    let cv = CrossValidation::run(desc.name(), &records, 5, &cfg, previous, &baseline, 0.05)?;
    print!("{}", cv.format_table());
    println!("fit {:.2} s per fold, previous {:.2} s, total {:.1} s", cv.fit_seconds_mean, cv.previous_seconds_mean, cv.total_seconds);
    Ok(())
}
