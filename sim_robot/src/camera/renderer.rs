//! The software renderer: ray-traces a [`SceneView`] into an RGB8 frame.
//!
//! Per pixel the colour is a weighted average of five rays (the centre with
//! weight 1/2 and the four corners with 1/8 each: anti-aliasing whose response
//! is symmetric, so marker centroids are not biased), times the per-run
//! lighting gain, then blurred by the optics filter, then the sensor adds
//! Gaussian noise and quantizes to 8 bits.
//!
//! The static part (table and floor) is rendered once (and again when the
//! table changes); per frame only image rectangles around the dynamic
//! elements (object, markers, occluders) are traced. All buffers are
//! allocated in [`Renderer::new`]: [`Renderer::render`] does not allocate.

use super::scene::{SceneError, SceneView, Surface, TableView};
use super::{splitmix64, Blur, CameraModel, Ray};
use core::fmt;
use nalgebra::Vector3;
use poke_contract::PixelFormat;

/// Description of a rendered frame (the fields of the contract's `FrameHeader`
/// except the stamp, which the caller sets).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameInfo {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Bytes per row (= width × 3: rows are packed).
    pub stride: u32,
    /// `PixelFormat` code (always `PixelFormat::Rgb8`).
    pub format: u32,
    /// Frames rendered by this renderer before this one (0, 1, 2, …).
    pub frame_index: u64,
    /// Number of pixels ray-traced for this frame (the rest is the cached background).
    pub traced_pixels: u64,
}

/// Why a frame could not be rendered.
#[derive(Debug, Clone, PartialEq)]
pub enum RenderError {
    /// The output buffer is smaller than width × height × 3 bytes.
    OutputBuffer {
        /// Length of the buffer given, bytes.
        len: usize,
        /// Bytes needed.
        required: usize,
    },
    /// The scene holds an invalid value.
    Scene(SceneError),
}

impl fmt::Display for RenderError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RenderError::OutputBuffer { len, required } => write!(
                f,
                "output buffer length = {len} bytes: must be >= {required} (width x height x 3)"
            ),
            RenderError::Scene(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for RenderError {}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Rect {
    x0: usize,
    y0: usize,
    x1: usize, // exclusive
    y1: usize, // exclusive
}

impl Rect {
    fn area(&self) -> usize {
        (self.x1 - self.x0) * (self.y1 - self.y0)
    }
    fn overlaps(&self, o: &Rect) -> bool {
        self.x0 < o.x1 && o.x0 < self.x1 && self.y0 < o.y1 && o.y0 < self.y1
    }
    fn union(&self, o: &Rect) -> Rect {
        Rect { x0: self.x0.min(o.x0), y0: self.y0.min(o.y0), x1: self.x1.max(o.x1), y1: self.y1.max(o.y1) }
    }
}

const MAX_RECTS: usize = 16;

/// Ray-traces frames of a [`SceneView`] as seen by a [`CameraModel`].
pub struct Renderer {
    model: CameraModel,
    gain: f32,
    w: usize,
    h: usize,
    /// World ray directions through pixel centres, row-major w × h.
    dir_centre: Vec<[f32; 3]>,
    /// World ray directions through pixel corners, (w+1) × (h+1); corner (i, j)
    /// is at pixel coordinate (i − 0.5, j − 0.5).
    dir_corner: Vec<[f32; 3]>,
    /// Unblurred background (table, floor), linear f32 RGB with gain.
    bg_lin: Vec<f32>,
    /// Blurred background.
    bg_blur: Vec<f32>,
    /// Blurred frame: bg_blur with the dynamic rectangles drawn in.
    frame: Vec<f32>,
    /// Unblurred scratch for the dynamic rectangles.
    work: Vec<f32>,
    /// Two rows of corner samples.
    corner_rows: [Vec<[f32; 3]>; 2],
    /// The table the background was rendered for.
    bg_table: Option<TableView>,
    rects: heapless::Vec<Rect, MAX_RECTS>,
    noise: [f32; 256],
    rng: u64,
    frame_index: u64,
}

fn rgb_f(c: [u8; 3], gain: f32) -> [f32; 3] {
    [c[0] as f32 * gain, c[1] as f32 * gain, c[2] as f32 * gain]
}

/// Inverse of the standard normal CDF (Acklam's rational approximation, |error| < 1.2e-9).
fn norm_inv(p: f64) -> f64 {
    const A: [f64; 6] = [-3.969683028665376e1, 2.209460984245205e2, -2.759285104469687e2, 1.383577518672690e2, -3.066479806614716e1, 2.506628277459239];
    const B: [f64; 5] = [-5.447609879822406e1, 1.615858368580409e2, -1.556989798598866e2, 6.680131188771972e1, -1.328068155288572e1];
    const C: [f64; 6] = [-7.784894002430293e-3, -3.223964580411365e-1, -2.400758277161838, -2.549732539343734, 4.374664141464968, 2.938163982698783];
    const D: [f64; 4] = [7.784695709041462e-3, 3.224671290700398e-1, 2.445134137142996, 3.754408661907416];
    let pl = 0.02425;
    if p < pl {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5]) / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - pl {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        -norm_inv(1.0 - p)
    }
}

impl Renderer {
    /// Builds the renderer: precomputes the ray of every pixel and allocates
    /// every buffer. Takes ~0.1 s for 640 × 480.
    pub fn new(model: CameraModel) -> Renderer {
        let w = model.width as usize;
        let h = model.height as usize;
        let gain = model.lighting_gain() as f32;
        let dir_of = |u: f64, v: f64| -> [f32; 3] {
            // The model was validated invertible at the corners; fall back to
            // the undistorted ray if Newton fails at a pixel.
            let ray = model.pixel_ray([u, v]).unwrap_or_else(|| {
                let d = Vector3::new((u - model.cx) / model.fx, (v - model.cy) / model.fy, 1.0).normalize();
                Ray { origin: model.centre, dir: model.rotation.transpose() * d }
            });
            [ray.dir.x as f32, ray.dir.y as f32, ray.dir.z as f32]
        };
        let mut dir_centre = Vec::with_capacity(w * h);
        for j in 0..h {
            for i in 0..w {
                dir_centre.push(dir_of(i as f64, j as f64));
            }
        }
        let mut dir_corner = Vec::with_capacity((w + 1) * (h + 1));
        for j in 0..=h {
            for i in 0..=w {
                dir_corner.push(dir_of(i as f64 - 0.5, j as f64 - 0.5));
            }
        }
        let mut noise = [0f32; 256];
        for (k, n) in noise.iter_mut().enumerate() {
            *n = (model.noise_sigma * norm_inv((k as f64 + 0.5) / 256.0)) as f32;
        }
        // Rescale so the table's standard deviation is exactly sigma.
        let var: f32 = noise.iter().map(|x| x * x).sum::<f32>() / 256.0;
        if var > 0.0 {
            let s = model.noise_sigma as f32 / var.sqrt();
            noise.iter_mut().for_each(|x| *x *= s);
        }
        let mut seed = model.seed;
        let rng = splitmix64(&mut seed) | 1;
        Renderer {
            gain,
            w,
            h,
            dir_centre,
            dir_corner,
            bg_lin: vec![0.0; w * h * 3],
            bg_blur: vec![0.0; w * h * 3],
            frame: vec![0.0; w * h * 3],
            work: vec![0.0; w * h * 3],
            corner_rows: [vec![[0.0; 3]; w + 1], vec![[0.0; 3]; w + 1]],
            bg_table: None,
            rects: heapless::Vec::new(),
            noise,
            rng,
            frame_index: 0,
            model,
        }
    }

    /// The camera model.
    pub fn model(&self) -> &CameraModel {
        &self.model
    }

    /// The per-run lighting gain in use.
    pub fn gain(&self) -> f64 {
        self.gain as f64
    }

    /// Bytes a frame needs: width × height × 3.
    pub fn frame_len(&self) -> usize {
        self.w * self.h * 3
    }

    /// Renders one frame of `scene` into `out` (RGB8, rows packed, stride =
    /// width × 3). Does not allocate. Advances the noise generator.
    pub fn render(&mut self, scene: &SceneView, out: &mut [u8]) -> Result<FrameInfo, RenderError> {
        let required = self.frame_len();
        if out.len() < required {
            return Err(RenderError::OutputBuffer { len: out.len(), required });
        }
        scene.validate().map_err(RenderError::Scene)?;
        if self.bg_table != Some(scene.table) {
            self.render_background(scene);
        }
        // Rectangles around the dynamic elements.
        self.rects.clear();
        let mut full = false;
        let model = &self.model;
        let (w, h) = (self.w, self.h);
        let mut rects: heapless::Vec<Rect, MAX_RECTS> = heapless::Vec::new();
        let limit_r2 = {
            // Normalized radius beyond which the distortion polynomial is not trusted.
            let mut m: f64 = 0.0;
            for &(u, v) in &[(-0.5, -0.5), (w as f64 - 0.5, -0.5), (-0.5, h as f64 - 0.5), (w as f64 - 0.5, h as f64 - 0.5)] {
                let xd = (u - model.cx) / model.fx;
                let yd = (v - model.cy) / model.fy;
                if let Some((x, y)) = model.distortion.undistort(xd, yd) {
                    m = m.max(x * x + y * y);
                }
            }
            m * 1.5
        };
        scene.for_each_dynamic_box(|lo, hi| {
            if full {
                return;
            }
            let (mut u0, mut v0, mut u1, mut v1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
            for k in 0..8 {
                let p = [
                    if k & 1 == 0 { lo.x } else { hi.x },
                    if k & 2 == 0 { lo.y } else { hi.y },
                    if k & 4 == 0 { lo.z } else { hi.z },
                ];
                let c = model.world_to_camera(p);
                if c.z < 1e-3 || (c.x * c.x + c.y * c.y) / (c.z * c.z) > limit_r2 {
                    full = true;
                    return;
                }
                let (xd, yd) = model.distortion.distort(c.x / c.z, c.y / c.z);
                let (u, v) = (model.fx * xd + model.cx, model.fy * yd + model.cy);
                u0 = u0.min(u);
                v0 = v0.min(v);
                u1 = u1.max(u);
                v1 = v1.max(v);
            }
            // Margin: lens curvature of box edges, the anti-aliasing footprint
            // and the blur.
            let m = 3.0 + 0.03 * (u1 - u0).max(v1 - v0);
            let x0 = (u0 - m).floor().max(0.0) as usize;
            let y0 = (v0 - m).floor().max(0.0) as usize;
            let x1 = ((u1 + m).ceil() + 1.0).min(w as f64).max(0.0) as usize;
            let y1 = ((v1 + m).ceil() + 1.0).min(h as f64).max(0.0) as usize;
            if x1 > x0 && y1 > y0 {
                let mut r = Rect { x0, y0, x1, y1 };
                // Merge with overlapping rectangles when that does not grow the work.
                let mut i = 0;
                while i < rects.len() {
                    let u = r.union(&rects[i]);
                    if r.overlaps(&rects[i]) && u.area() <= r.area() + rects[i].area() {
                        r = u;
                        rects.swap_remove(i);
                        i = 0;
                    } else {
                        i += 1;
                    }
                }
                if rects.push(r).is_err() {
                    full = true;
                }
            }
        });
        if full {
            rects.clear();
            let _ = rects.push(Rect { x0: 0, y0: 0, x1: w, y1: h });
        }
        self.rects = rects;
        let mut traced = 0u64;
        for k in 0..self.rects.len() {
            let r = self.rects[k];
            traced += r.area() as u64;
            self.draw_rect(scene, r);
        }
        self.emit(out);
        // Restore the background in the rectangles for the next frame.
        for k in 0..self.rects.len() {
            let r = self.rects[k];
            for y in r.y0..r.y1 {
                let a = (y * w + r.x0) * 3;
                let b = (y * w + r.x1) * 3;
                self.frame[a..b].copy_from_slice(&self.bg_blur[a..b]);
            }
        }
        let info = FrameInfo {
            width: self.w as u32,
            height: self.h as u32,
            stride: (self.w * 3) as u32,
            format: PixelFormat::Rgb8.code(),
            frame_index: self.frame_index,
            traced_pixels: traced,
        };
        self.frame_index += 1;
        Ok(info)
    }

    /// Colour of one ray (linear, gain applied).
    fn shade(&self, scene: &SceneView, d: &[f32; 3]) -> [f32; 3] {
        let ray = Ray { origin: self.model.centre, dir: Vector3::new(d[0] as f64, d[1] as f64, d[2] as f64) };
        let hit = scene.first_hit(&ray);
        let g = self.gain;
        match hit.surface {
            Surface::Background => rgb_f(self.model.background_rgb, g),
            Surface::Table => rgb_f(scene.table.rgb, g),
            Surface::ObjectTop => rgb_f(scene.object.as_ref().map_or([0; 3], |o| o.top_rgb), g),
            Surface::ObjectSide => rgb_f(scene.object.as_ref().map_or([0; 3], |o| o.side_rgb), g),
            Surface::ObjectMarker(i) => rgb_f(scene.object_markers[i as usize].rgb, g),
            Surface::PusherMarker => rgb_f(scene.pusher_marker.map_or([0; 3], |p| p.rgb), g),
            Surface::Occluder(i) => {
                // Lambert shading with a light from above, plus ambient.
                let l = [0.25f64, 0.15, 0.956];
                let n = hit.normal;
                let lam = (n[0] * l[0] + n[1] * l[1] + n[2] * l[2]).max(0.0);
                let s = (0.55 + 0.45 * lam) as f32;
                rgb_f(scene.occluders[i as usize].rgb, g * s)
            }
        }
    }

    /// Anti-aliased, unblurred colours of the pixels of `r` into `dst` (row-major w × h × 3).
    fn trace_rect(&mut self, scene: &SceneView, r: Rect, background_only: bool) {
        let w = self.w;
        let mut rows = core::mem::take(&mut self.corner_rows);
        let mut dst = if background_only { core::mem::take(&mut self.bg_lin) } else { core::mem::take(&mut self.work) };
        let shade = |s: &Self, d: &[f32; 3]| s.shade(scene, d);
        // Corner row y0.
        for i in r.x0..=r.x1 {
            rows[0][i] = shade(self, &self.dir_corner[r.y0 * (w + 1) + i]);
        }
        for y in r.y0..r.y1 {
            let (top, bottom) = rows.split_at_mut(1);
            let (top, bottom) = (&mut top[0], &mut bottom[0]);
            for i in r.x0..=r.x1 {
                bottom[i] = shade(self, &self.dir_corner[(y + 1) * (w + 1) + i]);
            }
            for x in r.x0..r.x1 {
                let c = shade(self, &self.dir_centre[y * w + x]);
                let o = (y * w + x) * 3;
                for ch in 0..3 {
                    dst[o + ch] = 0.5 * c[ch] + 0.125 * (top[x][ch] + top[x + 1][ch] + bottom[x][ch] + bottom[x + 1][ch]);
                }
            }
            rows.swap(0, 1);
        }
        self.corner_rows = rows;
        if background_only {
            self.bg_lin = dst;
        } else {
            self.work = dst;
        }
    }

    fn render_background(&mut self, scene: &SceneView) {
        let bg_scene = SceneView { table: scene.table, ..SceneView::default() };
        let all = Rect { x0: 0, y0: 0, x1: self.w, y1: self.h };
        self.trace_rect(&bg_scene, all, true);
        let (w, h, blur) = (self.w, self.h, self.model.blur);
        blur_rect(&self.bg_lin, &mut self.bg_blur, w, h, all_rect(w, h), blur);
        self.frame.copy_from_slice(&self.bg_blur);
        self.bg_table = Some(scene.table);
    }

    fn draw_rect(&mut self, scene: &SceneView, r: Rect) {
        // Trace one pixel more on each side than is blurred.
        let r1 = Rect {
            x0: r.x0.saturating_sub(1),
            y0: r.y0.saturating_sub(1),
            x1: (r.x1 + 1).min(self.w),
            y1: (r.y1 + 1).min(self.h),
        };
        self.trace_rect(scene, r1, false);
        let (w, h, blur) = (self.w, self.h, self.model.blur);
        blur_rect(&self.work, &mut self.frame, w, h, (r.x0, r.y0, r.x1, r.y1), blur);
    }

    /// Noise and quantization of `frame` into `out`.
    fn emit(&mut self, out: &mut [u8]) {
        let n = self.frame_len();
        let src = &self.frame[..n];
        let dst = &mut out[..n];
        let mut rng = self.rng;
        let noise = &self.noise;
        let sigma0 = self.model.noise_sigma == 0.0;
        for (dchunk, schunk) in dst.chunks_mut(8).zip(src.chunks(8)) {
            // xorshift64*
            rng ^= rng >> 12;
            rng ^= rng << 25;
            rng ^= rng >> 27;
            let mut bits = rng.wrapping_mul(0x2545_F491_4F6C_DD1D);
            for (d, s) in dchunk.iter_mut().zip(schunk) {
                let nz = if sigma0 { 0.0 } else { noise[(bits & 0xFF) as usize] };
                bits >>= 8;
                *d = (s + nz + 0.5).clamp(0.0, 255.0) as u8;
            }
        }
        self.rng = rng;
    }
}

fn all_rect(w: usize, h: usize) -> (usize, usize, usize, usize) {
    (0, 0, w, h)
}

/// Blurs `src` into `dst` over the rectangle (x0, y0, x1, y1), clamping at the
/// image border.
fn blur_rect(src: &[f32], dst: &mut [f32], w: usize, h: usize, r: (usize, usize, usize, usize), blur: Blur) {
    let (x0, y0, x1, y1) = r;
    let k: [f32; 3] = match blur {
        Blur::None => {
            for y in y0..y1 {
                let a = (y * w + x0) * 3;
                let b = (y * w + x1) * 3;
                dst[a..b].copy_from_slice(&src[a..b]);
            }
            return;
        }
        Blur::Box3 => [1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0],
        Blur::Gauss3 => [0.25, 0.5, 0.25],
    };
    for y in y0..y1 {
        let ys = [y.saturating_sub(1), y, (y + 1).min(h - 1)];
        for x in x0..x1 {
            let xs = [x.saturating_sub(1), x, (x + 1).min(w - 1)];
            let mut acc = [0f32; 3];
            for (jy, &yy) in ys.iter().enumerate() {
                for (jx, &xx) in xs.iter().enumerate() {
                    let wgt = k[jy] * k[jx];
                    let o = (yy * w + xx) * 3;
                    acc[0] += wgt * src[o];
                    acc[1] += wgt * src[o + 1];
                    acc[2] += wgt * src[o + 2];
                }
            }
            let o = (y * w + x) * 3;
            dst[o..o + 3].copy_from_slice(&acc);
        }
    }
}
