//! A model's predictions of the pokes of a data set, one row per poke
//! (`poke evaluate --predictions`).

use crate::model::PokeModel;
use crate::record::PokeRecord;
use serde::Serialize;
use std::path::Path;

/// One poke and what a model predicts for it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PredictionRow {
    /// The poke's id ([`PokeRecord::id`]), 16 hex digits.
    pub poke_id: String,
    /// Point of contact, rad.
    pub phi: f64,
    /// Angle of contact, rad.
    pub alpha: f64,
    /// Predicted vx / speed.
    pub vx: f64,
    /// Predicted vy / speed.
    pub vy: f64,
    /// Predicted omega / speed, rad/m.
    pub omega: f64,
    /// Disagreement of the bootstrap members ([`PokeModel::uncertainty`]; NaN with fewer than 2).
    pub spread: f64,
    /// The measured vx / speed.
    pub true_vx: f64,
    /// The measured vy / speed.
    pub true_vy: f64,
    /// The measured omega / speed, rad/m.
    pub true_omega: f64,
}

/// The model's prediction of every poke, in data-set order.
pub fn prediction_rows(model: &PokeModel, pokes: &[PokeRecord]) -> Vec<PredictionRow> {
    pokes
        .iter()
        .map(|r| {
            let p = model.predict(r.phi, r.alpha);
            PredictionRow {
                poke_id: format!("{:016x}", r.id()),
                phi: r.phi,
                alpha: r.alpha,
                vx: p[0],
                vy: p[1],
                omega: p[2],
                spread: model.uncertainty(r.phi, r.alpha),
                true_vx: r.vx,
                true_vy: r.vy,
                true_omega: r.omega,
            }
        })
        .collect()
}

/// Writes the rows as CSV with a header (`poke_id,phi,alpha,vx,vy,omega,spread,true_vx,true_vy,true_omega`).
pub fn write_predictions(path: &Path, rows: &[PredictionRow]) -> Result<(), csv::Error> {
    let mut w = csv::Writer::from_path(path)?;
    for r in rows {
        w.serialize(r)?;
    }
    w.flush()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::random_model;
    use crate::Encoding;

    #[test]
    fn one_row_per_poke_with_the_model_prediction() {
        let model = random_model(Encoding::Periodic, 3, 7);
        let truth = crate::QuasiStaticModel::new(&crate::Footprint::rectangle(0.09, 0.09), 0.3).unwrap();
        let pokes = crate::baseline::tests::baseline_pokes(&truth, "square", 5, 1);
        let rows = prediction_rows(&model, &pokes);
        assert_eq!(rows.len(), 5);
        assert_eq!(rows[2].vy, model.predict(pokes[2].phi, pokes[2].alpha)[1]);
        assert!(rows[2].spread > 0.0);
        assert_ne!(rows[0].poke_id, rows[1].poke_id);
        let path = std::env::temp_dir().join(format!("poke_predictions_{}.csv", std::process::id()));
        write_predictions(&path, &rows).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("poke_id,phi,alpha,vx,vy,omega,spread,"), "{text}");
        assert_eq!(text.lines().count(), 6);
        let _ = std::fs::remove_file(&path);
    }
}
