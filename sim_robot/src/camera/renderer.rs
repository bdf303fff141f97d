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

use super::scene::{Element, SceneError, SceneView, Surface, TableView};
use super::{splitmix64, Blur, CameraModel, Ray};
use core::fmt;
use nalgebra::Vector3;
use poke_contract::{FrameHeader, PixelFormat, Stamp};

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

impl FrameInfo {
    /// The contract's frame header for this frame, with the caller's stamp
    /// (exposure time and sequence number).
    pub fn header(&self, stamp: Stamp) -> FrameHeader {
        FrameHeader { stamp, width: self.width, height: self.height, stride: self.stride, format: self.format }
    }
}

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
    fn expand(&self, m: usize, w: usize, h: usize) -> Rect {
        Rect { x0: self.x0.saturating_sub(m), y0: self.y0.saturating_sub(m), x1: (self.x1 + m).min(w), y1: (self.y1 + m).min(h) }
    }
    fn union(&self, o: &Rect) -> Rect {
        Rect { x0: self.x0.min(o.x0), y0: self.y0.min(o.y0), x1: self.x1.max(o.x1), y1: self.y1.max(o.y1) }
    }
}

const MAX_RECTS: usize = 16;

/// Where a world box falls in the image.
enum BoxRect {
    /// Entirely outside the image.
    Empty,
    /// Inside this rectangle (clipped to the image).
    Rect(Rect),
    /// Cannot be bounded (behind the camera): trace the whole image.
    Full,
}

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
    /// Scratch of the separable blur.
    tmp: Vec<f32>,
    /// Two rows of corner samples (colour and surface).
    corner_rows: [Vec<([f32; 3], Surface)>; 2],
    /// The table the background was rendered for.
    bg_table: Option<TableView>,
    rects: heapless::Vec<Rect, MAX_RECTS>,
    noise: [f32; 256],
    rng: u64,
    frame_index: u64,
    /// Normalized radius² beyond which the distortion polynomial is not trusted.
    limit_r2: f64,
}

fn rgb_f(c: [u8; 3], gain: f32) -> [f32; 3] {
    [c[0] as f32 * gain, c[1] as f32 * gain, c[2] as f32 * gain]
}

/// Inverse of the standard normal CDF (Acklam's rational approximation, |error| < 1.2e-9).
fn norm_inv(p: f64) -> f64 {
    const A: [f64; 6] = [-3.969_683_028_665_376e1, 2.209_460_984_245_205e2, -2.759_285_104_469_687e2, 1.383_577_518_672_69e2, -3.066_479_806_614_716e1, 2.506_628_277_459_239];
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
        let mut limit_r2: f64 = 0.0;
        for &(u, v) in &[(-0.5, -0.5), (w as f64 - 0.5, -0.5), (-0.5, h as f64 - 0.5), (w as f64 - 0.5, h as f64 - 0.5)] {
            if let Some((x, y)) = model.distortion.undistort((u - model.cx) / model.fx, (v - model.cy) / model.fy) {
                limit_r2 = limit_r2.max(x * x + y * y);
            }
        }
        let limit_r2 = limit_r2 * 1.5;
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
            tmp: vec![0.0; w * h * 3],
            corner_rows: [vec![([0.0; 3], Surface::Background); w + 1], vec![([0.0; 3], Surface::Background); w + 1]],
            bg_table: None,
            rects: heapless::Vec::new(),
            noise,
            rng,
            frame_index: 0,
            limit_r2,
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
        // Image rectangles around the dynamic elements.
        let mut full = false;
        let mut elems: heapless::Vec<(Element, Rect), MAX_RECTS> = heapless::Vec::new();
        scene.for_each_dynamic_box(|lo, hi, e| match self.box_rect(lo, hi) {
            BoxRect::Empty => {}
            BoxRect::Rect(r) => {
                if elems.push((e, r)).is_err() {
                    full = true;
                }
            }
            BoxRect::Full => full = true,
        });
        let (w, h) = (self.w, self.h);
        let mut rects: heapless::Vec<Rect, MAX_RECTS> = heapless::Vec::new();
        if full {
            let _ = rects.push(Rect { x0: 0, y0: 0, x1: w, y1: h });
        } else {
            for &(_, r0) in &elems {
                // Merge with overlapping rectangles when that does not grow the work.
                let mut r = r0;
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
                let _ = rects.push(r);
            }
        }
        self.rects = rects;
        let mut traced = 0u64;
        for k in 0..self.rects.len() {
            let r = self.rects[k];
            traced += r.area() as u64;
            if full {
                self.draw_rect(scene, r);
            } else {
                // Only the elements whose rectangles meet this one can show in it.
                let r1 = r.expand(1, w, h);
                let mut sub = SceneView { table: scene.table, ..SceneView::default() };
                for &(e, er) in &elems {
                    if er.overlaps(&r1) {
                        sub.add_element(scene, e);
                    }
                }
                self.draw_rect(&sub, r);
            }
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

    /// The image rectangle (with margins for lens curvature, anti-aliasing
    /// and blur) that contains the projection of a world box.
    fn box_rect(&self, lo: Vector3<f64>, hi: Vector3<f64>) -> BoxRect {
        let m = &self.model;
        let (w, h) = (self.w as f64, self.h as f64);
        let (mut u0, mut v0, mut u1, mut v1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        let mut grow = |u: f64, v: f64| {
            u0 = u0.min(u);
            v0 = v0.min(v);
            u1 = u1.max(u);
            v1 = v1.max(v);
        };
        let mut beyond = false;
        for k in 0..8 {
            let p = [
                if k & 1 == 0 { lo.x } else { hi.x },
                if k & 2 == 0 { lo.y } else { hi.y },
                if k & 4 == 0 { lo.z } else { hi.z },
            ];
            let c = m.world_to_camera(p);
            if c.z < 1e-3 {
                return BoxRect::Full;
            }
            let (x, y) = (c.x / c.z, c.y / c.z);
            if x * x + y * y > self.limit_r2 {
                beyond = true;
            } else {
                let (xd, yd) = m.distortion.distort(x, y);
                grow(m.fx * xd + m.cx, m.fy * yd + m.cy);
            }
            // The undistorted projection: with barrel distortion the observed
            // point lies between it and the principal point.
            grow(m.fx * x + m.cx, m.fy * y + m.cy);
        }
        if beyond {
            grow(m.cx, m.cy);
        }
        let margin = 3.0 + 0.03 * (u1 - u0).max(v1 - v0).min(w.max(h));
        let (u0, v0, u1, v1) = (u0 - margin, v0 - margin, u1 + margin, v1 + margin);
        if u1 < 0.0 || v1 < 0.0 || u0 > w - 1.0 || v0 > h - 1.0 {
            return BoxRect::Empty;
        }
        let x0 = u0.floor().max(0.0) as usize;
        let y0 = v0.floor().max(0.0) as usize;
        let x1 = (u1.ceil() + 1.0).min(w) as usize;
        let y1 = (v1.ceil() + 1.0).min(h) as usize;
        if x1 > x0 && y1 > y0 {
            BoxRect::Rect(Rect { x0, y0, x1, y1 })
        } else {
            BoxRect::Empty
        }
    }

    /// Colour of one ray (linear, gain applied).
    fn shade(&self, scene: &SceneView, d: &[f32; 3]) -> ([f32; 3], Surface) {
        let c = &self.model.centre;
        let hit = scene.first_hit_raw([c.x, c.y, c.z], [d[0] as f64, d[1] as f64, d[2] as f64]);
        let g = self.gain;
        let colour = match hit.surface {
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
        };
        (colour, hit.surface)
    }

    /// Anti-aliased, unblurred colours of the pixels of `r` into `dst`
    /// (row-major w × h × 3): the pixel centre's ray with weight 1/2 and the
    /// four corners' with 1/8 each; where all four corners see the same
    /// surface the centre is taken as their mean (one ray per pixel).
    #[allow(clippy::needless_range_loop)] // indices shared by several rows
    fn trace_rect(&mut self, scene: &SceneView, r: Rect, background_only: bool) {
        let w = self.w;
        let mut rows = core::mem::take(&mut self.corner_rows);
        let mut dst = if background_only { core::mem::take(&mut self.bg_lin) } else { core::mem::take(&mut self.work) };
        // Corner row y0.
        for i in r.x0..=r.x1 {
            rows[0][i] = self.shade(scene, &self.dir_corner[r.y0 * (w + 1) + i]);
        }
        for y in r.y0..r.y1 {
            let (top, bottom) = rows.split_at_mut(1);
            let (top, bottom) = (&mut top[0], &mut bottom[0]);
            for i in r.x0..=r.x1 {
                bottom[i] = self.shade(scene, &self.dir_corner[(y + 1) * (w + 1) + i]);
            }
            for x in r.x0..r.x1 {
                let (a, b, c, d) = (top[x], top[x + 1], bottom[x], bottom[x + 1]);
                let o = (y * w + x) * 3;
                let px = &mut dst[o..o + 3];
                if a.1 == b.1 && a.1 == c.1 && a.1 == d.1 {
                    for ch in 0..3 {
                        px[ch] = 0.25 * (a.0[ch] + b.0[ch] + c.0[ch] + d.0[ch]);
                    }
                } else {
                    let m = self.shade(scene, &self.dir_centre[y * w + x]).0;
                    for ch in 0..3 {
                        px[ch] = 0.5 * m[ch] + 0.125 * (a.0[ch] + b.0[ch] + c.0[ch] + d.0[ch]);
                    }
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
        blur_rect(&self.bg_lin, &mut self.bg_blur, &mut self.tmp, w, h, all_rect(w, h), blur);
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
        blur_rect(&self.work, &mut self.frame, &mut self.tmp, w, h, (r.x0, r.y0, r.x1, r.y1), blur);
    }

    /// Noise and quantization of `frame` into `out`.
    fn emit(&mut self, out: &mut [u8]) {
        let n = self.frame_len();
        let src = &self.frame[..n];
        let dst = &mut out[..n];
        let mut rng = self.rng;
        let noise = &self.noise;
        let sigma0 = self.model.noise_sigma == 0.0;
        let next = |rng: &mut u64| {
            // xorshift64*
            *rng ^= *rng >> 12;
            *rng ^= *rng << 25;
            *rng ^= *rng >> 27;
            rng.wrapping_mul(0x2545_F491_4F6C_DD1D)
        };
        let mut dchunks = dst.chunks_exact_mut(8);
        let mut schunks = src.chunks_exact(8);
        for (d, s) in (&mut dchunks).zip(&mut schunks) {
            let bits = if sigma0 { 0 } else { next(&mut rng) };
            // `as u8` saturates (and maps NaN to 0): no clamp needed.
            d[0] = (s[0] + noise[(bits & 0xFF) as usize] + 0.5) as u8;
            d[1] = (s[1] + noise[((bits >> 8) & 0xFF) as usize] + 0.5) as u8;
            d[2] = (s[2] + noise[((bits >> 16) & 0xFF) as usize] + 0.5) as u8;
            d[3] = (s[3] + noise[((bits >> 24) & 0xFF) as usize] + 0.5) as u8;
            d[4] = (s[4] + noise[((bits >> 32) & 0xFF) as usize] + 0.5) as u8;
            d[5] = (s[5] + noise[((bits >> 40) & 0xFF) as usize] + 0.5) as u8;
            d[6] = (s[6] + noise[((bits >> 48) & 0xFF) as usize] + 0.5) as u8;
            d[7] = (s[7] + noise[(bits >> 56) as usize] + 0.5) as u8;
        }
        let bits = next(&mut rng);
        for (k, (d, s)) in dchunks.into_remainder().iter_mut().zip(schunks.remainder()).enumerate() {
            let nz = if sigma0 { 0.0 } else { noise[((bits >> (8 * k)) & 0xFF) as usize] };
            *d = (s + nz + 0.5) as u8;
        }
        self.rng = rng;
    }
}

fn all_rect(w: usize, h: usize) -> (usize, usize, usize, usize) {
    (0, 0, w, h)
}

/// Blurs `src` into `dst` over the rectangle (x0, y0, x1, y1), clamping at the
/// image border; separable, through the scratch `tmp` (same size as `src`).
fn blur_rect(src: &[f32], dst: &mut [f32], tmp: &mut [f32], w: usize, h: usize, r: (usize, usize, usize, usize), blur: Blur) {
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
    let row = w * 3;
    // Horizontal pass over the rows the vertical pass needs.
    let (ya, yb) = (y0.saturating_sub(1), (y1 + 1).min(h));
    for y in ya..yb {
        let s = &src[y * row..(y + 1) * row];
        let t = &mut tmp[y * row..(y + 1) * row];
        for x in x0..x1 {
            let l = if x == 0 { 0 } else { x - 1 } * 3;
            let c = x * 3;
            let rr = if x + 1 == w { x } else { x + 1 } * 3;
            let (sl, sc, sr) = (&s[l..l + 3], &s[c..c + 3], &s[rr..rr + 3]);
            let o = &mut t[c..c + 3];
            o[0] = k[0] * sl[0] + k[1] * sc[0] + k[2] * sr[0];
            o[1] = k[0] * sl[1] + k[1] * sc[1] + k[2] * sr[1];
            o[2] = k[0] * sl[2] + k[1] * sc[2] + k[2] * sr[2];
        }
    }
    // Vertical pass.
    for y in y0..y1 {
        let yu = if y == 0 { 0 } else { y - 1 };
        let yd = if y + 1 == h { y } else { y + 1 };
        let (a, b) = (x0 * 3, x1 * 3);
        let up = &tmp[yu * row + a..yu * row + b];
        let mid = &tmp[y * row + a..y * row + b];
        let down = &tmp[yd * row + a..yd * row + b];
        let out = &mut dst[y * row + a..y * row + b];
        for (((o, u), m), d) in out.iter_mut().zip(up).zip(mid).zip(down) {
            *o = k[0] * u + k[1] * m + k[2] * d;
        }
    }
}
