//! The learner library of poke: the poke data set, the three response
//! networks trained by Levenberg-Marquardt, the architecture search, the
//! quasi-static physics baseline (the poke planner that uses them is the
//! `poke_planning` crate).
//!
//! Everything here is pure (no IPC); `main.rs` wires it to the process set.
//!
//! # Conventions (shared by every module)
//!
//! A *poke* is described by
//! - `phi` — the **point of contact**: the angle, counter-clockwise, between the
//!   object's x axis and the ray from the object's centre (the origin of the
//!   object frame) to the contact point on the boundary, in `[0, 2π)`;
//! - `alpha` — the **angle of contact**: the angle, counter-clockwise, from the
//!   *inward* boundary normal at the contact point to the pushing direction, in
//!   `(-π, π]`. `alpha = 0` pushes straight into the object along the normal;
//!   `|alpha| < π/2` has an inward component; `|alpha| > π/2` points away from
//!   the object. Positive `alpha` tilts the push towards decreasing `phi`.
//!   The paper defines the angle "between the pushing direction and the
//!   tangent"; with `beta` the counter-clockwise angle from the boundary
//!   tangent `t` (the direction of increasing `phi`) to the push, `alpha = beta - π/2`.
//!   The paper's own results (no motion for angles beyond ±π/2) match an angle
//!   measured from the normal, which is what `alpha` is;
//! - `speed` — the pusher speed (m/s) and `push_length` — its travel (m).
//!
//! The *response* is `[vx, vy, omega]`: the velocity of the object's centre in
//! the object frame at the start of the push, and its angular velocity, each
//! divided by the pusher speed: `vx`, `vy` are dimensionless and `omega` is in
//! rad/m (radians per metre of pusher travel). Pokes that point away from the
//! object give `[0, 0, 0]`; the networks are not told so and learn it.

#![deny(missing_docs)]

pub use poke_numeric::angles;
pub mod baseline;
pub mod bayes;
pub mod crossval;
pub mod curve;
pub mod dataset;
pub mod encoding;
pub mod evaluation;
pub mod figures;
pub mod fit;
pub mod footprint;
pub mod knn;
pub mod lm;
pub mod measure;
pub mod mlp;
pub mod model;
pub mod observed;
pub mod predictions;
pub mod record;
pub mod report;
pub mod response;
pub mod samples;
pub mod search;
#[cfg(any(test, feature = "test-util"))]
pub mod test_util;

pub use baseline::{BaselineError, ContactMode, QuasiStaticModel};
pub use bayes::{fit_br_with_restarts, train_br, BrConfig, BrReport};
pub use crossval::{fold_of, CrossValidation, CrossValidationError};
pub use fit::{fit, holdout, FitArchitecture, FitConfig, FitResult};
pub use knn::KnnModel;
pub use dataset::{
    format_row, parse_row, split_indices, DatasetError, LoadedDataset, PokeDataset, Split, TruncationRepair,
    COLUMNS,
};
pub use encoding::{EncodedInput, Encoding};
pub use evaluation::{evaluate, ResponseErrors};
pub use footprint::{boundary_point, BoundaryPoint, Footprint, FootprintError};
pub use lm::{fit_with_restarts, train_lm, LmConfig, LmConfigError, LmReport};
pub use mlp::{activation, Mlp, MlpError, MAX_HIDDEN, MAX_INPUTS};
pub use model::{MainNetworks, ModelError, NetOutput, PokeModel, TrainingMeta};
pub use predictions::{prediction_rows, write_predictions, PredictionRow};
pub use observed::{ObservedPokeDetector, ObserverConfig, StickSample};
pub use record::{quality, PokeRecord, RecordError, Source};
pub use response::ResponseModel;
pub use poke_numeric::SplitMix64;
pub use samples::Samples;
pub use search::{
    search, ArchitectureResult, SearchConfig, SearchConfigError, SearchError, SearchResult, MIN_POKES,
};
