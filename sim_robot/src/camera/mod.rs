//! The simulated camera: a calibrated pinhole model with lens distortion
//! ([`CameraModel`], loaded from `config/camera.toml`), a fixed-capacity
//! scene description ([`SceneView`]), a software ray tracer that draws RGB8
//! frames into a caller-provided buffer ([`Renderer`]) and ray/plane helpers
//! ([`Ray`]) for visibility checks.
//!
//! The camera's pose and intrinsics are the simulator's secret: perception
//! never reads `config/camera.toml`; it calibrates from images, as on the
//! real robot.
//!
//! Conventions:
//! - `world` is the table frame (origin at the table centre on its surface,
//!   x away from the robot, y left, z up), metres.
//! - Camera frame: z along the optical axis, x to the image's right, y down.
//! - Pixel coordinates `[u, v]`: u to the right, v down, and the *centre* of
//!   pixel (column i, row j) is at `[i, j]` (pixel i covers `i-0.5 .. i+0.5`).
//!
//! This module is self-contained (it uses only nalgebra, heapless, serde and
//! toml), so perception's tests can include it to render test images.

#![warn(missing_docs)]

pub mod geometry;
pub mod renderer;
pub mod scene;
pub mod workers;

pub use geometry::{capsule_raw, point_in_polygon, ray_capsule, Ray};
pub use renderer::{FrameInfo, RenderError, RenderStats, Renderer};
pub use scene::{
    Capsule, DiscMarker, Element, Hit, ObjectView, SceneError, SceneView, Surface, TableMarks, TableView, MAX_DISCS,
    MAX_OCCLUDERS, MAX_POLYGON_VERTICES, MAX_TABLE_MARKS, OCCLUDER_GREY,
};

use nalgebra::{Matrix3, Vector3};
use serde::Deserialize;
use std::path::Path;

/// The only configuration file version this build reads.
pub const CAMERA_CONFIG_VERSION: u32 = 1;

/// How the optics blur the image before the sensor adds noise.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Blur {
    /// No blur.
    None,
    /// 3×3 box filter (all weights 1/9).
    Box3,
    /// 3×3 binomial filter (weights 1 2 1 ⊗ 1 2 1, / 16).
    Gauss3,
}

/// Brown–Conrady lens distortion in normalized camera coordinates
/// (x = X/Z, y = Y/Z), as OpenCV defines k1, k2, p1, p2.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Distortion {
    /// Radial coefficient of r².
    pub k1: f64,
    /// Radial coefficient of r⁴.
    pub k2: f64,
    /// First tangential coefficient.
    pub p1: f64,
    /// Second tangential coefficient.
    pub p2: f64,
}

impl Distortion {
    /// Distorts a normalized point: `(x, y)` ideal → `(xd, yd)` observed.
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + self.k1 * r2 + self.k2 * r2 * r2;
        let xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
        (xd, yd)
    }

    /// Inverts [`Distortion::distort`] by Newton's method (fixed 12 iterations,
    /// no allocation). Returns `None` if it does not converge to 1e-12.
    pub fn undistort(&self, xd: f64, yd: f64) -> Option<(f64, f64)> {
        let (mut x, mut y) = (xd, yd);
        for _ in 0..12 {
            let (fx, fy) = self.distort(x, y);
            let (ex, ey) = (fx - xd, fy - yd);
            if ex * ex + ey * ey < 1e-26 {
                return Some((x, y));
            }
            // Jacobian of distort at (x, y).
            let r2 = x * x + y * y;
            let radial = 1.0 + self.k1 * r2 + self.k2 * r2 * r2;
            let dradial = 2.0 * self.k1 + 4.0 * self.k2 * r2; // d radial / d(r2) * 2
            let j11 = radial + x * dradial * x + 2.0 * self.p1 * y + 6.0 * self.p2 * x;
            let j12 = x * dradial * y + 2.0 * self.p1 * x + 2.0 * self.p2 * y;
            let j21 = y * dradial * x + 2.0 * self.p1 * x + 2.0 * self.p2 * y;
            let j22 = radial + y * dradial * y + 6.0 * self.p1 * y + 2.0 * self.p2 * x;
            let det = j11 * j22 - j12 * j21;
            if det.abs() < 1e-12 {
                return None;
            }
            x -= (j22 * ex - j12 * ey) / det;
            y -= (-j21 * ex + j11 * ey) / det;
        }
        let (fx, fy) = self.distort(x, y);
        ((fx - xd).powi(2) + (fy - yd).powi(2) < 1e-20).then_some((x, y))
    }
}

/// The simulated camera: pose, intrinsics, distortion and imaging settings.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraModel {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length along u, pixels.
    pub fx: f64,
    /// Focal length along v, pixels.
    pub fy: f64,
    /// Principal point u, pixels.
    pub cx: f64,
    /// Principal point v, pixels.
    pub cy: f64,
    /// Lens distortion (also centred on the principal point).
    pub distortion: Distortion,
    /// Rotation world → camera: `p_cam = rotation * (p_world - centre)`.
    pub rotation: Matrix3<f64>,
    /// Camera centre (optical centre) in `world`, m.
    pub centre: Vector3<f64>,
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// Standard deviation of the per-channel sensor noise, grey levels.
    pub noise_sigma: f64,
    /// Optical blur.
    pub blur: Blur,
    /// Range `[min, max]` of the per-run lighting gain.
    pub gain_range: [f64; 2],
    /// Seed of the noise generator and of the per-run gain.
    pub seed: u64,
    /// Colour of everything that is not the table (the floor), RGB.
    pub background_rgb: [u8; 3],
}

/// How the text of a camera configuration is named in errors when it did not
/// come from a file.
const CAMERA_CONFIG_ORIGIN: &str = "camera config";

/// Why `config/camera.toml` was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraConfigError {
    /// The file could not be read, its text is not valid TOML for this
    /// schema (toml's message names the key and line), or its `version` is
    /// not [`CAMERA_CONFIG_VERSION`].
    #[error(transparent)]
    File(#[from] poke_description::ConfigError),
    /// A value is outside its allowed range.
    #[error("camera config {field} = {value}: must be {allowed}")]
    Value {
        /// Dotted field name, e.g. `intrinsics.fx`.
        field: &'static str,
        /// The offending value.
        value: f64,
        /// The allowed range, in words.
        allowed: &'static str,
    },
    /// `imaging.blur` is not one of `none`, `box3`, `gauss3`.
    #[error("camera config imaging.blur = {found:?}: must be \"none\", \"box3\" or \"gauss3\"")]
    Blur {
        /// The value found.
        found: String,
    },
    /// The pose is degenerate (look_at = position, or looking along `up`).
    #[error("camera config pose: {reason}")]
    Pose {
        /// What is wrong.
        reason: &'static str,
    },
}


#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileConfig {
    version: u32,
    pose: FilePose,
    intrinsics: FileIntrinsics,
    #[serde(default)]
    distortion: FileDistortion,
    #[serde(default)]
    imaging: FileImaging,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FilePose {
    position: [f64; 3],
    look_at: [f64; 3],
    #[serde(default)]
    roll_deg: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileIntrinsics {
    #[serde(default = "default_width")]
    width: u32,
    #[serde(default = "default_height")]
    height: u32,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
}

fn default_width() -> u32 {
    640
}
fn default_height() -> u32 {
    480
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct FileDistortion {
    #[serde(default)]
    k1: f64,
    #[serde(default)]
    k2: f64,
    #[serde(default)]
    p1: f64,
    #[serde(default)]
    p2: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileImaging {
    #[serde(default = "default_rate")]
    rate_hz: f64,
    #[serde(default = "default_noise")]
    noise_sigma: f64,
    #[serde(default = "default_blur")]
    blur: String,
    #[serde(default = "default_gain_range")]
    gain_range: [f64; 2],
    #[serde(default)]
    seed: u64,
    #[serde(default = "default_background")]
    background_rgb: [u8; 3],
}

fn default_rate() -> f64 {
    30.0
}
fn default_noise() -> f64 {
    2.0
}
fn default_blur() -> String {
    "gauss3".into()
}
fn default_gain_range() -> [f64; 2] {
    [1.0, 1.0]
}
fn default_background() -> [u8; 3] {
    [35, 35, 40]
}

impl Default for FileImaging {
    fn default() -> Self {
        FileImaging {
            rate_hz: default_rate(),
            noise_sigma: default_noise(),
            blur: default_blur(),
            gain_range: default_gain_range(),
            seed: 0,
            background_rgb: default_background(),
        }
    }
}

fn check(field: &'static str, value: f64, ok: bool, allowed: &'static str) -> Result<(), CameraConfigError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(CameraConfigError::Value { field, value, allowed })
    }
}

impl CameraModel {
    /// Reads and validates a camera configuration file.
    pub fn load(path: impl AsRef<Path>) -> Result<CameraModel, CameraConfigError> {
        let (text, origin) = poke_description::read_toml_text(path.as_ref())?;
        Self::parse(&text, &origin)
    }

    /// Parses and validates a camera configuration (the format of `config/camera.toml`).
    pub fn from_toml_str(text: &str) -> Result<CameraModel, CameraConfigError> {
        Self::parse(text, CAMERA_CONFIG_ORIGIN)
    }

    /// Parses and validates the text; `origin` names it in errors of the file.
    fn parse(text: &str, origin: &str) -> Result<CameraModel, CameraConfigError> {
        let file: FileConfig = poke_description::parse_toml(text, origin)?;
        poke_description::check_version(origin, file.version, CAMERA_CONFIG_VERSION)?;
        let i = &file.intrinsics;
        check("intrinsics.width", i.width as f64, (16..=8192).contains(&i.width), "in 16..=8192 px")?;
        check("intrinsics.height", i.height as f64, (16..=8192).contains(&i.height), "in 16..=8192 px")?;
        check("intrinsics.fx", i.fx, i.fx > 1.0 && i.fx < 1e5, "in 1..1e5 px")?;
        check("intrinsics.fy", i.fy, i.fy > 1.0 && i.fy < 1e5, "in 1..1e5 px")?;
        check("intrinsics.cx", i.cx, i.cx >= 0.0 && i.cx <= i.width as f64, "inside the image (0..=width)")?;
        check("intrinsics.cy", i.cy, i.cy >= 0.0 && i.cy <= i.height as f64, "inside the image (0..=height)")?;
        let d = &file.distortion;
        for (field, v) in [
            ("distortion.k1", d.k1),
            ("distortion.k2", d.k2),
            ("distortion.p1", d.p1),
            ("distortion.p2", d.p2),
        ] {
            check(field, v, v.abs() <= 1.0, "in -1..=1")?;
        }
        let im = &file.imaging;
        check("imaging.rate_hz", im.rate_hz, im.rate_hz > 0.0 && im.rate_hz <= 1000.0, "in (0, 1000] Hz")?;
        check("imaging.noise_sigma", im.noise_sigma, (0.0..=50.0).contains(&im.noise_sigma), "in 0..=50 grey levels")?;
        let [g0, g1] = im.gain_range;
        check("imaging.gain_range[0]", g0, g0 > 0.0 && g0 <= 4.0, "in (0, 4]")?;
        check("imaging.gain_range[1]", g1, g1 >= g0 && g1 <= 4.0, "in [gain_range[0], 4]")?;
        let blur = match im.blur.as_str() {
            "none" => Blur::None,
            "box3" => Blur::Box3,
            "gauss3" => Blur::Gauss3,
            other => return Err(CameraConfigError::Blur { found: other.into() }),
        };
        let p = &file.pose;
        for (k, v) in p.position.iter().chain(p.look_at.iter()).enumerate() {
            let field = if k < 3 { "pose.position" } else { "pose.look_at" };
            check(field, *v, v.abs() < 100.0, "finite, |v| < 100 m")?;
        }
        check("pose.roll_deg", p.roll_deg, p.roll_deg.abs() <= 180.0, "in -180..=180 deg")?;
        let centre = Vector3::from(p.position);
        let forward = Vector3::from(p.look_at) - centre;
        if forward.norm() < 1e-6 {
            return Err(CameraConfigError::Pose { reason: "look_at equals position" });
        }
        let z = forward.normalize();
        let x0 = z.cross(&Vector3::z());
        if x0.norm() < 1e-6 {
            return Err(CameraConfigError::Pose { reason: "looking straight up or down: roll is undefined" });
        }
        let x0 = x0.normalize();
        let y0 = z.cross(&x0);
        let (s, c) = p.roll_deg.to_radians().sin_cos();
        let x = x0 * c + y0 * s;
        let y = z.cross(&x);
        let rotation = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
        let model = CameraModel {
            width: i.width,
            height: i.height,
            fx: i.fx,
            fy: i.fy,
            cx: i.cx,
            cy: i.cy,
            distortion: Distortion { k1: d.k1, k2: d.k2, p1: d.p1, p2: d.p2 },
            rotation,
            centre,
            rate_hz: im.rate_hz,
            noise_sigma: im.noise_sigma,
            blur,
            gain_range: im.gain_range,
            seed: im.seed,
            background_rgb: im.background_rgb,
        };
        // The distortion must be invertible (monotonic) over the whole image.
        for &(u, v) in &[
            (0.0, 0.0),
            (model.width as f64 - 1.0, 0.0),
            (0.0, model.height as f64 - 1.0),
            (model.width as f64 - 1.0, model.height as f64 - 1.0),
        ] {
            if model.pixel_ray([u, v]).is_none() {
                return Err(CameraConfigError::Value {
                    field: "distortion.k1",
                    value: d.k1,
                    allowed: "such that the distortion is invertible at every image corner",
                });
            }
        }
        Ok(model)
    }

    /// Frame period in ns (1e9 / rate_hz, rounded).
    pub fn frame_period_ns(&self) -> u64 {
        (1e9 / self.rate_hz).round() as u64
    }

    /// The per-run lighting gain, drawn uniformly from `gain_range` with `seed`.
    pub fn lighting_gain(&self) -> f64 {
        let mut s = self.seed ^ 0x9E37_79B9_7F4A_7C15;
        let r = splitmix64(&mut s);
        let unit = (r >> 11) as f64 / (1u64 << 53) as f64;
        self.gain_range[0] + unit * (self.gain_range[1] - self.gain_range[0])
    }

    /// A world point in camera coordinates.
    pub fn world_to_camera(&self, p: [f64; 3]) -> Vector3<f64> {
        self.rotation * (Vector3::from(p) - self.centre)
    }

    /// Projects a world point to a (distorted) pixel, or `None` if it is behind
    /// the camera (depth < 1 mm). The pixel may lie outside the image.
    pub fn project_unclipped(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        let c = self.world_to_camera(p);
        if c.z < 1e-3 {
            return None;
        }
        let (xd, yd) = self.distortion.distort(c.x / c.z, c.y / c.z);
        Some([self.fx * xd + self.cx, self.fy * yd + self.cy])
    }

    /// Projects a world point to a pixel with distortion; `None` if it is behind
    /// the camera or falls outside the image (`-0.5 ..= width-0.5`, same for v).
    /// Points far outside the field of view, where the distortion polynomial
    /// folds back, are also `None`.
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        let c = self.world_to_camera(p);
        if c.z < 1e-3 {
            return None;
        }
        let (x, y) = (c.x / c.z, c.y / c.z);
        // Beyond the image corner's undistorted radius the model is not trusted.
        let r2 = x * x + y * y;
        if r2 > self.max_ideal_r2() * 1.0001 {
            return None;
        }
        let (xd, yd) = self.distortion.distort(x, y);
        let (u, v) = (self.fx * xd + self.cx, self.fy * yd + self.cy);
        (self.in_image([u, v])).then_some([u, v])
    }

    /// True if the pixel coordinate lies on the image.
    pub fn in_image(&self, px: [f64; 2]) -> bool {
        px[0] >= -0.5
            && px[1] >= -0.5
            && px[0] <= self.width as f64 - 0.5
            && px[1] <= self.height as f64 - 0.5
    }

    fn max_ideal_r2(&self) -> f64 {
        let mut m: f64 = 0.0;
        for &(u, v) in &[
            (-0.5, -0.5),
            (self.width as f64 - 0.5, -0.5),
            (-0.5, self.height as f64 - 0.5),
            (self.width as f64 - 0.5, self.height as f64 - 0.5),
        ] {
            let xd = (u - self.cx) / self.fx;
            let yd = (v - self.cy) / self.fy;
            if let Some((x, y)) = self.distortion.undistort(xd, yd) {
                m = m.max(x * x + y * y);
            }
        }
        m
    }

    /// The ray from the camera centre through a (distorted) pixel coordinate,
    /// in `world`, with a unit direction. `None` if the distortion cannot be
    /// inverted there.
    pub fn pixel_ray(&self, px: [f64; 2]) -> Option<Ray> {
        let xd = (px[0] - self.cx) / self.fx;
        let yd = (px[1] - self.cy) / self.fy;
        let (x, y) = self.distortion.undistort(xd, yd)?;
        let dir_cam = Vector3::new(x, y, 1.0).normalize();
        Some(Ray { origin: self.centre, dir: self.rotation.transpose() * dir_cam })
    }

    /// True if the world point projects into the image and nothing of the
    /// scene (table, object, occluders, discs) lies between it and the camera
    /// (surfaces within 1 mm of the point do not count).
    pub fn is_visible(&self, scene: &SceneView, p: [f64; 3]) -> bool {
        if self.project(p).is_none() {
            return false;
        }
        let d = Vector3::from(p) - self.centre;
        let dist = d.norm();
        let ray = Ray { origin: self.centre, dir: d / dist };
        let hit = scene.first_hit(&ray);
        hit.t >= dist - 1e-3
    }

    /// Fraction (0..1) of a disc marker's area that is visible from the camera,
    /// sampled on a polar grid of 64 points; for checks and test oracles.
    pub fn visible_fraction(&self, scene: &SceneView, disc: &DiscMarker) -> f64 {
        let mut seen = 0;
        let mut total = 0;
        for ring in 0..4 {
            let r = disc.radius * (ring as f64 + 0.5) / 4.0;
            for k in 0..16 {
                let a = (k as f64 + 0.5 * ring as f64) * core::f64::consts::TAU / 16.0;
                let p = [disc.centre[0] + r * a.cos(), disc.centre[1] + r * a.sin(), disc.centre[2]];
                total += 1;
                if self.is_visible(scene, p) {
                    seen += 1;
                }
            }
        }
        seen as f64 / total as f64
    }
}

/// SplitMix64 step: the seeding generator of the renderer.
pub(crate) fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests;
