//! The learned model of one object: three networks (vx, vy, omega), an
//! optional bootstrap ensemble for uncertainty, and training metadata,
//! stored as a self-describing, versioned TOML file.
//!
//! File format (version 1), every key required unless marked optional:
//! ```toml
//! format = "poke-model"        # fixed
//! version = 1
//! object = "square"            # the object's name
//! encoding = "periodic"        # "raw" (phi, alpha), "periodic" (sin/cos of both) or
//!                               # "contact" (contact point and push direction on the footprint)
//! footprint = [[x, y], ..]      # optional; required with encoding = "contact" (object frame, m)
//! [training]
//! seed = "0x0000000000000001"  # hex, 64 bit
//! n_pokes = 400                # usable pokes
//! n_train = 280
//! n_validation = 120
//! validation_rmse = [0.02, 0.03, 1.1]   # vx, vy, omega, physical units
//! selection_tolerance = 0.05
//! [vx]                          # and [vy], [omega]: one network each
//! inputs = 4                    # = encoding's input count
//! hidden1 = 11
//! hidden2 = 3
//! input_offset = [..]           # `inputs` values
//! input_scale = [..]            # `inputs` values, > 0
//! output_offset = 0.1
//! output_scale = 0.4            # > 0
//! weights = [..]                # layout of `Mlp`: W1, b1, W2, b2, w3, b3
//! [[ensemble]]                  # optional, repeated: members with vx, vy, omega
//! ```
//! No dates: the same training gives the same file.

use crate::encoding::Encoding;
use crate::mlp::{Mlp, MlpError};
use crate::response::ResponseModel;
use core::fmt;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Which response a network predicts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NetOutput {
    /// Object-frame x velocity / pusher speed.
    Vx = 0,
    /// Object-frame y velocity / pusher speed.
    Vy = 1,
    /// Angular velocity / pusher speed (rad/m).
    Omega = 2,
}

impl NetOutput {
    /// All three, in response order.
    pub const ALL: [NetOutput; 3] = [NetOutput::Vx, NetOutput::Vy, NetOutput::Omega];

    /// The file key: `vx`, `vy`, `omega`.
    pub fn as_str(self) -> &'static str {
        match self {
            NetOutput::Vx => "vx",
            NetOutput::Vy => "vy",
            NetOutput::Omega => "omega",
        }
    }

    /// Index into a response `[vx, vy, omega]`.
    pub fn index(self) -> usize {
        self as usize
    }
}

/// How a model was trained.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainingMeta {
    /// The seed of all randomness (split, initial weights, bootstrap).
    pub seed: u64,
    /// Usable pokes (valid, of this object).
    pub n_pokes: usize,
    /// Pokes used for training.
    pub n_train: usize,
    /// Pokes held out for validation.
    pub n_validation: usize,
    /// Validation RMSE of the vx, vy, omega networks (physical units).
    pub validation_rmse: [f64; 3],
    /// The architecture search's tolerance (fraction above the best error).
    pub selection_tolerance: f64,
}

/// A learned response model of one object.
#[derive(Debug, Clone, PartialEq)]
pub struct PokeModel {
    /// The object's name.
    pub object: String,
    /// The input encoding of every network.
    pub encoding: Encoding,
    /// The object's footprint (object frame, m) that [`Encoding::Contact`]
    /// encodes pokes on; empty for the other encodings.
    pub footprint: Vec<[f64; 2]>,
    /// The vx, vy and omega networks.
    pub nets: [Mlp; 3],
    /// Bootstrap members (each a vx, vy, omega triple) used by
    /// [`PokeModel::uncertainty`]; may be empty.
    pub ensemble: Vec<[Mlp; 3]>,
    /// Training metadata.
    pub meta: TrainingMeta,
}

/// The main networks of a [`PokeModel`], without its ensemble.
#[derive(Debug, Clone, Copy)]
pub struct MainNetworks<'a>(&'a PokeModel);

impl ResponseModel for MainNetworks<'_> {
    fn predict(&self, phi: f64, alpha: f64) -> [f64; 3] {
        self.0.predict_main(phi, alpha)
    }
}

/// Why a model file could not be saved or loaded.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// An operating-system error.
    #[error("{}: {op} failed: {source}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done.
        op: &'static str,
        /// The error.
        source: std::io::Error,
    },
    /// The text is not valid TOML or does not have the documented keys/types
    /// (the message names the key and the line).
    #[error("model file: {message}")]
    Parse {
        /// The parser's message.
        message: String,
    },
    /// A field has a wrong value.
    #[error("model file: {field} = {value}: {allowed}")]
    Field {
        /// The field path (`vx.weights[17]`, `version`, ...).
        field: String,
        /// The value found.
        value: String,
        /// What is allowed.
        allowed: String,
    },
}


#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct NetFile {
    inputs: u64,
    hidden1: u64,
    hidden2: u64,
    input_offset: Vec<f64>,
    input_scale: Vec<f64>,
    output_offset: f64,
    output_scale: f64,
    weights: Vec<f64>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct MetaFile {
    seed: String,
    n_pokes: u64,
    n_train: u64,
    n_validation: u64,
    validation_rmse: Vec<f64>,
    selection_tolerance: f64,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct MemberFile {
    vx: NetFile,
    vy: NetFile,
    omega: NetFile,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelFile {
    format: String,
    version: u32,
    object: String,
    encoding: String,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    footprint: Vec<[f64; 2]>,
    training: MetaFile,
    vx: NetFile,
    vy: NetFile,
    omega: NetFile,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    ensemble: Vec<MemberFile>,
}

#[derive(Deserialize)]
struct VersionProbe {
    format: Option<toml::Value>,
    version: Option<toml::Value>,
}

fn field_err(field: impl Into<String>, value: impl fmt::Display, allowed: impl Into<String>) -> ModelError {
    ModelError::Field { field: field.into(), value: value.to_string(), allowed: allowed.into() }
}

fn net_to_file(m: &Mlp) -> NetFile {
    NetFile {
        inputs: m.n_inputs() as u64,
        hidden1: m.hidden1() as u64,
        hidden2: m.hidden2() as u64,
        input_offset: m.input_offset().to_vec(),
        input_scale: m.input_scale().to_vec(),
        output_offset: m.output_offset(),
        output_scale: m.output_scale(),
        weights: m.weights().to_vec(),
    }
}

fn net_from_file(prefix: &str, f: &NetFile, encoding: Encoding) -> Result<Mlp, ModelError> {
    if f.inputs != encoding.n_inputs() as u64 {
        return Err(field_err(
            format!("{prefix}.inputs"),
            f.inputs,
            format!("must be {} for encoding \"{}\"", encoding.n_inputs(), encoding),
        ));
    }
    let to_usize = |name: &str, v: u64| -> Result<usize, ModelError> {
        usize::try_from(v).ok().filter(|&x| x <= 1 << 16).ok_or_else(|| field_err(format!("{prefix}.{name}"), v, "too large"))
    };
    Mlp::from_parts(
        to_usize("inputs", f.inputs)?,
        to_usize("hidden1", f.hidden1)?,
        to_usize("hidden2", f.hidden2)?,
        &f.weights,
        &f.input_offset,
        &f.input_scale,
        f.output_offset,
        f.output_scale,
    )
    .map_err(|MlpError { field, value, allowed }| ModelError::Field { field: format!("{prefix}.{field}"), value, allowed })
}

impl PokeModel {
    /// The `format` key of model files.
    pub const FORMAT: &'static str = "poke-model";
    /// The file format version this build reads and writes.
    pub const VERSION: u32 = 1;

    /// The predicted response `[vx, vy, omega]`: the mean of the bootstrap
    /// members, or the main networks when the model has no members. No heap allocation.
    pub fn predict(&self, phi: f64, alpha: f64) -> [f64; 3] {
        if self.ensemble.is_empty() {
            return self.predict_main(phi, alpha);
        }
        let x = self.encoding.encode_on(&self.footprint, phi, alpha);
        let mut sum = [0.0; 3];
        for m in &self.ensemble {
            for (s, net) in sum.iter_mut().zip(m) {
                *s += net.eval(x.as_slice());
            }
        }
        let k = self.ensemble.len() as f64;
        [sum[0] / k, sum[1] / k, sum[2] / k]
    }

    /// The response `[vx, vy, omega]` of the main networks alone. No heap allocation.
    pub fn predict_main(&self, phi: f64, alpha: f64) -> [f64; 3] {
        let x = self.encoding.encode_on(&self.footprint, phi, alpha);
        [self.nets[0].eval(x.as_slice()), self.nets[1].eval(x.as_slice()), self.nets[2].eval(x.as_slice())]
    }

    /// The main networks as a [`ResponseModel`] (to score them apart from the ensemble).
    pub fn main_networks(&self) -> MainNetworks<'_> {
        MainNetworks(self)
    }

    /// Disagreement of the bootstrap members at a poke: for each output the
    /// standard deviation of the members' predictions divided by that
    /// output's training standard deviation (`output_scale`), then the RMS over
    /// the three outputs. Dimensionless; large where the data say little.
    /// NaN when the model has fewer than 2 members. No heap allocation.
    pub fn uncertainty(&self, phi: f64, alpha: f64) -> f64 {
        let k = self.ensemble.len();
        if k < 2 {
            return f64::NAN;
        }
        let x = self.encoding.encode_on(&self.footprint, phi, alpha);
        let mut total = 0.0;
        for o in 0..3 {
            let (mut s, mut s2) = (0.0, 0.0);
            for m in &self.ensemble {
                let y = m[o].eval(x.as_slice());
                s += y;
                s2 += y * y;
            }
            let mean = s / k as f64;
            let var = (s2 / k as f64 - mean * mean).max(0.0);
            total += var / (self.nets[o].output_scale() * self.nets[o].output_scale());
        }
        (total / 3.0).sqrt()
    }

    /// The model as the documented TOML text.
    pub fn to_toml_string(&self) -> Result<String, ModelError> {
        let file = ModelFile {
            format: Self::FORMAT.into(),
            version: Self::VERSION,
            object: self.object.clone(),
            encoding: self.encoding.as_str().into(),
            footprint: self.footprint.clone(),
            training: MetaFile {
                seed: format!("{:#018x}", self.meta.seed),
                n_pokes: self.meta.n_pokes as u64,
                n_train: self.meta.n_train as u64,
                n_validation: self.meta.n_validation as u64,
                validation_rmse: self.meta.validation_rmse.to_vec(),
                selection_tolerance: self.meta.selection_tolerance,
            },
            vx: net_to_file(&self.nets[0]),
            vy: net_to_file(&self.nets[1]),
            omega: net_to_file(&self.nets[2]),
            ensemble: self
                .ensemble
                .iter()
                .map(|m| MemberFile { vx: net_to_file(&m[0]), vy: net_to_file(&m[1]), omega: net_to_file(&m[2]) })
                .collect(),
        };
        let body = toml::to_string(&file).map_err(|e| ModelError::Parse { message: e.to_string() })?;
        Ok(format!(
            "# poke learned response model (format documented in learner/src/model.rs)\n{body}"
        ))
    }

    /// Parses and validates a model from TOML text: format and version first,
    /// then shapes (against the encoding), finite values and positive scales.
    pub fn from_toml_str(text: &str) -> Result<Self, ModelError> {
        let probe: VersionProbe = toml::from_str(text).map_err(|e| ModelError::Parse { message: e.to_string() })?;
        match probe.format {
            Some(toml::Value::String(s)) if s == Self::FORMAT => {}
            Some(v) => return Err(field_err("format", v, format!("must be \"{}\"", Self::FORMAT))),
            None => return Err(field_err("format", "(missing)", format!("must be \"{}\"", Self::FORMAT))),
        }
        match probe.version {
            Some(toml::Value::Integer(v)) if v == Self::VERSION as i64 => {}
            Some(v) => return Err(field_err("version", v, format!("this build reads version {}", Self::VERSION))),
            None => return Err(field_err("version", "(missing)", format!("must be {}", Self::VERSION))),
        }
        let f: ModelFile = toml::from_str(text).map_err(|e| ModelError::Parse { message: e.to_string() })?;
        let encoding = Encoding::parse(&f.encoding)
            .ok_or_else(|| field_err("encoding", format!("{:?}", f.encoding), "must be \"raw\", \"periodic\" or \"contact\""))?;
        if encoding == Encoding::Contact {
            crate::footprint::Footprint::new(f.footprint.clone()).map_err(|e| field_err("footprint", format!("{} vertices", f.footprint.len()), format!("encoding \"contact\" needs the object's footprint: {e}")))?;
        }
        if f.object.is_empty() {
            return Err(field_err("object", "\"\"", "must not be empty"));
        }
        let t = &f.training;
        let seed_hex = t.seed.strip_prefix("0x").unwrap_or(&t.seed);
        let seed = u64::from_str_radix(seed_hex, 16)
            .map_err(|_| field_err("training.seed", format!("{:?}", t.seed), "must be a 64-bit hex number like \"0x2a\""))?;
        if t.validation_rmse.len() != 3 {
            return Err(field_err(
                "training.validation_rmse",
                format!("{} values", t.validation_rmse.len()),
                "must have 3 values (vx, vy, omega)",
            ));
        }
        if let Some(i) = t.validation_rmse.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(field_err(format!("training.validation_rmse[{i}]"), t.validation_rmse[i], "must be finite and >= 0"));
        }
        if !(t.selection_tolerance.is_finite() && t.selection_tolerance >= 0.0) {
            return Err(field_err("training.selection_tolerance", t.selection_tolerance, "must be finite and >= 0"));
        }
        let nets = [
            net_from_file("vx", &f.vx, encoding)?,
            net_from_file("vy", &f.vy, encoding)?,
            net_from_file("omega", &f.omega, encoding)?,
        ];
        let mut ensemble = Vec::with_capacity(f.ensemble.len());
        for (i, m) in f.ensemble.iter().enumerate() {
            ensemble.push([
                net_from_file(&format!("ensemble[{i}].vx"), &m.vx, encoding)?,
                net_from_file(&format!("ensemble[{i}].vy"), &m.vy, encoding)?,
                net_from_file(&format!("ensemble[{i}].omega"), &m.omega, encoding)?,
            ]);
        }
        Ok(PokeModel {
            object: f.object,
            encoding,
            footprint: if encoding == Encoding::Contact { f.footprint } else { Vec::new() },
            nets,
            ensemble,
            meta: TrainingMeta {
                seed,
                n_pokes: t.n_pokes as usize,
                n_train: t.n_train as usize,
                n_validation: t.n_validation as usize,
                validation_rmse: [t.validation_rmse[0], t.validation_rmse[1], t.validation_rmse[2]],
                selection_tolerance: t.selection_tolerance,
            },
        })
    }

    /// Writes the model file atomically (temporary file, fsync, rename).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), ModelError> {
        let path = path.as_ref();
        let text = self.to_toml_string()?;
        let tmp = path.with_extension("tmp");
        let io = |op: &'static str| move |source| ModelError::Io { path: path.to_path_buf(), op, source };
        let mut f = std::fs::File::create(&tmp).map_err(io("create"))?;
        f.write_all(text.as_bytes()).map_err(io("write"))?;
        f.sync_all().map_err(io("fsync"))?;
        drop(f);
        std::fs::rename(&tmp, path).map_err(io("rename"))?;
        Ok(())
    }

    /// Reads and validates a model file (see [`PokeModel::from_toml_str`]).
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ModelError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|source| ModelError::Io { path: path.to_path_buf(), op: "read", source })?;
        Self::from_toml_str(&text)
    }
}

impl ResponseModel for PokeModel {
    fn predict(&self, phi: f64, alpha: f64) -> [f64; 3] {
        PokeModel::predict(self, phi, alpha)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::random_model;

    #[test]
    fn save_and_load_round_trip_exactly() {
        let m = random_model(Encoding::Periodic, 3, 5);
        let dir = std::env::temp_dir().join(format!("poke_learner_model_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("square.model.toml");
        m.save(&p).unwrap();
        let back = PokeModel::load(&p).unwrap();
        assert_eq!(back, m, "bit-exact round trip");
        let y = back.predict(1.0, 0.2);
        assert_eq!(y, m.predict(1.0, 0.2));
        assert!(back.uncertainty(1.0, 0.2) > 0.0);
        let r = random_model(Encoding::Raw, 0, 6);
        assert_eq!(PokeModel::from_toml_str(&r.to_toml_string().unwrap()).unwrap(), r);
        assert!(r.uncertainty(0.0, 0.0).is_nan());
    }

    #[test]
    fn predict_is_the_mean_of_the_members_and_contact_models_keep_their_footprint() {
        let m = random_model(Encoding::Periodic, 3, 8);
        let x = Encoding::Periodic.encode(2.0, -0.4);
        let mean: f64 = m.ensemble.iter().map(|e| e[1].eval(x.as_slice())).sum::<f64>() / 3.0;
        assert!((m.predict(2.0, -0.4)[1] - mean).abs() < 1e-12);
        assert_ne!(m.predict(2.0, -0.4), m.predict_main(2.0, -0.4));
        assert_eq!(random_model(Encoding::Periodic, 0, 8).predict(2.0, -0.4), random_model(Encoding::Periodic, 0, 8).predict_main(2.0, -0.4));

        let mut c = random_model(Encoding::Contact, 2, 9);
        c.footprint = crate::footprint::Footprint::rectangle(0.09, 0.09).vertices;
        let text = c.to_toml_string().unwrap();
        let back = PokeModel::from_toml_str(&text).unwrap();
        assert_eq!(back, c);
        assert_eq!(back.predict(0.3, 0.1), c.predict(0.3, 0.1));
        let no_fp: String = text.lines().filter(|l| !l.starts_with("footprint =")).map(|l| format!("{l}\n")).collect();
        let e = PokeModel::from_toml_str(&no_fp).unwrap_err();
        assert!(e.to_string().contains("footprint = 0 vertices"), "{e}");
    }

    fn replace_key(text: &str, section: &str, key: &str, new_line: &str) -> String {
        let mut out = String::new();
        let mut in_section = section.is_empty();
        let mut done = false;
        for line in text.lines() {
            if line.starts_with('[') {
                in_section = line.trim() == format!("[{section}]");
            }
            if in_section && !done && line.starts_with(&format!("{key} =")) {
                out.push_str(new_line);
                done = true;
            } else {
                out.push_str(line);
            }
            out.push('\n');
        }
        assert!(done, "key {section}.{key} not found");
        out
    }

    #[test]
    fn corrupted_files_are_rejected_with_the_field_named() {
        let m = random_model(Encoding::Periodic, 0, 7);
        let text = m.to_toml_string().unwrap();
        // NaN weight.
        let mut w = m.nets[1].weights().to_vec();
        w[17] = f64::NAN;
        let nan_line = format!(
            "weights = [{}]",
            w.iter().map(|v| if v.is_nan() { "nan".to_string() } else { format!("{v:?}") }).collect::<Vec<_>>().join(", ")
        );
        let e = PokeModel::from_toml_str(&replace_key(&text, "vy", "weights", &nan_line)).unwrap_err();
        assert!(e.to_string().contains("vy.weights[17] = NaN"), "{e}");
        // Wrong shape: hidden1 does not match the weights.
        let e = PokeModel::from_toml_str(&replace_key(&text, "omega", "hidden1", "hidden1 = 8")).unwrap_err();
        assert!(e.to_string().contains("omega.weights"), "{e}");
        // Inputs that do not match the encoding.
        let e = PokeModel::from_toml_str(&replace_key(&text, "", "encoding", "encoding = \"raw\"")).unwrap_err();
        assert!(e.to_string().contains("vx.inputs = 4"), "{e}");
        // Wrong version.
        let e = PokeModel::from_toml_str(&replace_key(&text, "", "version", "version = 2")).unwrap_err();
        assert!(e.to_string().contains("version = 2"), "{e}");
        // Wrong format tag.
        let e = PokeModel::from_toml_str(&replace_key(&text, "", "format", "format = \"other\"")).unwrap_err();
        assert!(e.to_string().contains("format = \"other\""), "{e}");
        // Non-positive scale.
        let e = PokeModel::from_toml_str(&replace_key(&text, "vx", "output_scale", "output_scale = 0.0")).unwrap_err();
        assert!(e.to_string().contains("vx.output_scale = 0"), "{e}");
        // Missing key: the parser's message names it.
        let e = PokeModel::from_toml_str(&text.replace("hidden2 = ", "hidden_2 = ")).unwrap_err();
        assert!(matches!(e, ModelError::Parse { .. }) && e.to_string().contains("hidden"), "{e}");
        // Truncated file.
        assert!(PokeModel::from_toml_str(&text[..text.len() / 2]).is_err());
    }
}
