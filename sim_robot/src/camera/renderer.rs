//! The software renderer: ray-traces a [`SceneView`] into an RGB8 frame.
//!
//! Per pixel the colour is a weighted average of five rays (the centre with
//! weight 1/2 and the four corners with 1/8 each: anti-aliasing whose response
//! is symmetric, so marker centroids are not biased), times the per-run
//! lighting gain, then blurred by the optics filter, then the sensor adds
//! Gaussian noise and quantizes to 8 bits.
//!
//! The sensor noise comes from a table of `width × height × 3` independent
//! Gaussian samples (σ = `noise_sigma`, drawn once in [`Renderer::new`] from
//! the seed, rescaled to mean 0 and σ, stored in 16-bit fixed point with a
//! step of max|sample| / 32767, 3·10⁻⁴ grey levels at σ = 2). Each frame
//! reads it from a fresh uniformly random offset, cyclically: every pixel
//! channel of a frame gets a different sample (no repetition within a
//! frame), and one pixel gets unrelated samples in successive frames. What
//! repeats is the whole pattern, shifted by a random amount from frame to
//! frame (the difference of two frames is correlated with itself at that one
//! shift); the per-pixel distribution and σ are those of independent
//! Gaussian noise. This costs a load and an add per channel instead of a
//! random number per 8 channels; the quantization (round to nearest, ties to
//! even, saturating) is written so that it vectorizes.
//!
//! The static part (table and floor) is rendered once (and again when the
//! table changes). Per frame the image is cut into 16 × 16 pixel tiles; a
//! conservative test of each dynamic element (object, markers, occluder
//! capsules; the object bounded by a vertical capsule) against the cone
//! holding a tile's rays decides which elements a tile can show, and only
//! tiles that can show one are traced, each against only those elements (the
//! image equals tracing everything everywhere: [`Renderer::render_reference`]).
//! What the rays' tests share (every ray starts at the camera centre) is
//! computed once per sub-scene ([`SceneView::seen_from`]), and the ray
//! directions are stored tile by tile, in the order they are traced. The
//! bands of tiles (each shades its own corners) are traced, and the noise is
//! added, by a pool of threads ([`Renderer::with_threads`]): every frame is
//! the same for any number of threads. All buffers and threads are made in
//! [`Renderer::with_threads`]: [`Renderer::render`] does not allocate.

use super::scene::{DiscMarker, Element, ObjectView, RayOrigin, SceneError, SceneView, Surface, TableView};
use super::workers::{DisjointMut, Workers};
use super::{splitmix64, Blur, CameraModel, Ray};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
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
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RenderError {
    /// The output buffer is smaller than width × height × 3 bytes.
    #[error("output buffer length = {len} bytes: must be >= {required} (width x height x 3)")]
    OutputBuffer {
        /// Length of the buffer given, bytes.
        len: usize,
        /// Bytes needed.
        required: usize,
    },
    /// The scene holds an invalid value.
    #[error(transparent)]
    Scene(SceneError),
}


/// Where the time of the last [`Renderer::render`] went (for benchmarks).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RenderStats {
    /// Pixels inside the traced rectangles.
    pub traced_pixels: u64,
    /// Rays cast (corner and centre rays).
    pub rays: u64,
    /// Rays cast through pixel centres (where the corners disagree).
    pub centre_rays: u64,
    /// Ray–element tests: per ray, the dynamic elements it was tested against.
    pub element_tests: u64,
    /// Time spent culling: deciding per tile which elements can show, ns.
    pub cull_ns: u64,
    /// Time spent tracing (and everything not counted elsewhere), ns.
    pub trace_ns: u64,
    /// Time spent blurring the rectangles, ns.
    pub blur_ns: u64,
    /// Time spent adding noise and quantizing the frame, ns.
    pub emit_ns: u64,
}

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
}

/// Side of the square image tiles the dynamic elements are culled in, pixels.
const TILE: usize = 16;
/// Distinct per-tile element sets (sub-scenes) one frame can use; tiles
/// beyond that are traced against the whole scene.
const MAX_SLOTS: usize = 32;
/// Dynamic elements one scene can have: the object, the pusher markers, the
/// demonstrator's marker and the occluders (at most 32: element masks are u32).
const MAX_ELEMENTS: usize = 2 + super::scene::MAX_PUSHER_MARKERS + super::scene::MAX_OCCLUDERS;
const _: () = assert!(MAX_ELEMENTS <= 32);
/// Parts of a frame the sensor noise is added to one at a time.
const EMIT_PARTS: usize = 16;
/// Slack of the tile culling tests, m (covers rounding of the f32 ray directions).
const CULL_MARGIN: f64 = 2e-4;

/// The cone, apex at the camera centre, that holds every ray (corner and
/// centre) of one tile's pixels.
#[derive(Debug, Clone, Copy)]
struct TileCone {
    axis: [f64; 3],
    cos: f64,
    sin: f64,
}

/// A conservative bound of a dynamic element for the tile culling.
#[derive(Debug, Clone, Copy)]
enum Bound {
    Sphere { c: [f64; 3], r: f64 },
    Capsule { a: [f64; 3], b: [f64; 3], r: f64 },
}

/// One per-frame sub-scene: the elements some tiles can see.
struct Slot {
    /// Bit k set: element k of the frame's element list is in `scene`.
    mask: u32,
    scene: SceneView,
    /// `scene` as met by rays from the camera centre.
    origin: RayOrigin,
    /// Index in the full scene of each occluder of `scene`.
    global: [u8; super::scene::MAX_OCCLUDERS],
    /// Number of dynamic elements in `scene` (for the statistics).
    n_elements: u32,
}

impl TileCone {
    /// Lower bound of the distance from point `p - apex = d` to the cone
    /// (≤ 0 inside): the distance to the generator line in the plane of the
    /// axis and the point.
    #[inline(always)]
    fn sphere_hits(&self, d: [f64; 3], r: f64) -> bool {
        let dd = dot3(self.axis, d);
        let perp = (dot3(d, d) - dd * dd).max(0.0).sqrt();
        perp * self.cos - dd * self.sin <= r + CULL_MARGIN
    }

    /// Whether the capsule (segment `d0`→`d0 + e` relative to the apex,
    /// radius `r`) can meet the cone: the same lower bound is convex along
    /// the segment; its minimum is found in closed form.
    fn capsule_hits(&self, d0: [f64; 3], e: [f64; 3], r: f64) -> bool {
        let (k0, k1) = (dot3(self.axis, d0), dot3(self.axis, e));
        let p0 = [d0[0] - k0 * self.axis[0], d0[1] - k0 * self.axis[1], d0[2] - k0 * self.axis[2]];
        let p1 = [e[0] - k1 * self.axis[0], e[1] - k1 * self.axis[1], e[2] - k1 * self.axis[2]];
        let (qa, qb, qc) = (dot3(p1, p1), dot3(p0, p1), dot3(p0, p0));
        let g = |s: f64| (qa * s * s + 2.0 * qb * s + qc).max(0.0).sqrt() * self.cos - (k0 + s * k1) * self.sin;
        let limit = r + CULL_MARGIN;
        if g(0.0) <= limit || g(1.0) <= limit {
            return true;
        }
        if qa < 1e-18 {
            return false; // g is linear: its minimum is at an end
        }
        // g(s) = cos·sqrt(qa·u² + dq) − sin·k1·u + const, u = s + qb/qa.
        let dq = (qc - qb * qb / qa).max(0.0);
        let m = self.sin * k1;
        let den = qa * (self.cos * self.cos * qa - m * m);
        if den <= 0.0 {
            return false; // monotone: the minimum is at an end
        }
        let u = m.signum() * (m * m * dq / den).sqrt();
        let s = (u - qb / qa).clamp(0.0, 1.0);
        g(s) <= limit
    }
}

/// A vertical capsule (axis ends and radius) holding the object's prism and
/// its markers, which lie between heights `z0` and `z1`: the axis through the
/// mean of the polygon's vertices, the radius reaching the farthest vertex or
/// marker edge. Tighter than the sphere around their box (a turned polygon's
/// box is up to twice its area, and the sphere is wider still).
fn object_capsule(ob: &ObjectView, markers: &[DiscMarker], z0: f64, z1: f64) -> ([f64; 3], [f64; 3], f64) {
    let n = ob.vertices.len() as f64;
    let c = ob.vertices.iter().fold([0.0, 0.0], |c, v| [c[0] + v[0] / n, c[1] + v[1] / n]);
    let reach = |p: &[f64], extra: f64| (p[0] - c[0]).hypot(p[1] - c[1]) + extra;
    let vertices = ob.vertices.iter().map(|v| reach(v, 0.0));
    let r = vertices.chain(markers.iter().map(|m| reach(&m.centre, m.radius))).fold(0.0, f64::max);
    ([c[0], c[1], z0], [c[0], c[1], z1], r)
}

#[inline(always)]
fn dot3(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The world ray directions through the pixel centres and corners (corner
/// (i, j) is at pixel coordinate (i − 0.5, j − 0.5)), stored tile by tile:
/// each tile's rays are contiguous, row after row, so that tracing a tile
/// reads memory in order. The corners on a tile's border are stored with
/// every tile that has them.
struct RayDirs {
    tiles_x: usize,
    tiles_y: usize,
    /// Per tile, its TILE × TILE pixel centres (the unused ones of the
    /// image's partial tiles are zero).
    centre: Vec<[f32; 3]>,
    /// Per tile, its (TILE + 1) × (TILE + 1) corners.
    corner: Vec<[f32; 3]>,
}

/// Corners stored per tile.
const TILE_CORNERS: usize = (TILE + 1) * (TILE + 1);

impl RayDirs {
    /// Reorders the row-major directions through the w × h pixel centres
    /// and the (w + 1) × (h + 1) corners.
    fn new(w: usize, h: usize, centre_rows: &[[f32; 3]], corner_rows: &[[f32; 3]]) -> RayDirs {
        let (tiles_x, tiles_y) = (w.div_ceil(TILE), h.div_ceil(TILE));
        let mut centre = vec![[0.0; 3]; tiles_x * tiles_y * TILE * TILE];
        let mut corner = vec![[0.0; 3]; tiles_x * tiles_y * TILE_CORNERS];
        for ty in 0..tiles_y {
            for tx in 0..tiles_x {
                let t = ty * tiles_x + tx;
                for j in ty * TILE..=((ty + 1) * TILE).min(h) {
                    for i in tx * TILE..=((tx + 1) * TILE).min(w) {
                        let (di, dj) = (i - tx * TILE, j - ty * TILE);
                        corner[t * TILE_CORNERS + dj * (TILE + 1) + di] = corner_rows[j * (w + 1) + i];
                        if i < w && j < h && di < TILE && dj < TILE {
                            centre[t * TILE * TILE + dj * TILE + di] = centre_rows[j * w + i];
                        }
                    }
                }
            }
        }
        RayDirs { tiles_x, tiles_y, centre, corner }
    }

    /// Tile (tx, ty)'s corners of image row j (its TILE + 1 corners i from tx × TILE on).
    #[inline(always)]
    fn corner_row(&self, tx: usize, ty: usize, j: usize) -> &[[f32; 3]] {
        let start = (ty * self.tiles_x + tx) * TILE_CORNERS + (j - ty * TILE) * (TILE + 1);
        &self.corner[start..start + TILE + 1]
    }

    /// Tile (tx, ty)'s pixel centres of image row y (its TILE pixels from tx × TILE on).
    #[inline(always)]
    fn centre_row(&self, tx: usize, ty: usize, y: usize) -> &[[f32; 3]] {
        let start = (ty * self.tiles_x + tx) * TILE * TILE + (y - ty * TILE) * TILE;
        &self.centre[start..start + TILE]
    }

    /// The direction through corner (i, j), from whichever tile has it.
    fn corner_at(&self, i: usize, j: usize) -> &[f32; 3] {
        let (tx, ty) = ((i / TILE).min(self.tiles_x - 1), (j / TILE).min(self.tiles_y - 1));
        &self.corner_row(tx, ty, j)[i - tx * TILE]
    }

    /// The direction through the centre of pixel (x, y).
    fn centre_at(&self, x: usize, y: usize) -> &[f32; 3] {
        &self.centre_row(x / TILE, y / TILE, y)[x % TILE]
    }
}

/// Ray-traces frames of a [`SceneView`] as seen by a [`CameraModel`].
pub struct Renderer {
    model: CameraModel,
    gain: f32,
    w: usize,
    h: usize,
    /// World ray directions through the pixel centres and corners.
    dirs: RayDirs,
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
    /// Tiles per image row and column.
    tiles_x: usize,
    tiles_y: usize,
    /// The ray cone of each tile, row-major.
    tile_cones: Vec<TileCone>,
    /// Per tile this frame: 0 = no dynamic element can show, else 1 + slot index.
    tile_slot: Vec<u8>,
    /// Per-frame sub-scenes; the last one is the whole scene.
    slots: Vec<Slot>,
    /// Slots in use this frame (the whole-scene slot not counted).
    n_slots: usize,
    /// The threads that trace the tile bands and add the sensor noise.
    workers: Workers,
    /// Per participant of `workers`, its band-tracing scratch.
    scratch: Vec<Mutex<BandScratch>>,
    /// (traced, blurred) rectangles of this frame, restored to the
    /// background for the next one.
    runs: Vec<(Rect, Rect)>,
    /// Sensor noise samples, one per channel of a frame (empty if σ = 0).
    noise: NoiseTable,
    /// Draws each frame's offset into `noise`.
    rng: u64,
    frame_index: u64,
    stats: RenderStats,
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

/// What one participant needs to trace a band of tiles: two rows of corner
/// samples (colour and surface), whether each is computed for the current
/// rows, and its counts of rays for the frame's statistics.
struct BandScratch {
    rows: [Vec<([f32; 3], Surface)>; 2],
    valid: [Vec<bool>; 2],
    rays: u64,
    centre_rays: u64,
    tests: u64,
}

impl BandScratch {
    /// Scratch for an image `w` pixels wide.
    fn new(w: usize) -> BandScratch {
        BandScratch {
            rows: [vec![([0.0; 3], Surface::Background); w + 1], vec![([0.0; 3], Surface::Background); w + 1]],
            valid: [vec![false; w + 1], vec![false; w + 1]],
            rays: 0,
            centre_rays: 0,
            tests: 0,
        }
    }
}

impl Renderer {
    /// Builds the renderer that renders on the calling thread only: see
    /// [`Renderer::with_threads`].
    pub fn new(model: CameraModel) -> Renderer {
        Renderer::with_threads(model, 1)
    }

    /// Builds the renderer: precomputes the ray of every pixel and allocates
    /// every buffer. Takes ~0.1 s for 640 × 480. Each frame is rendered by
    /// `threads` threads (the caller's and `threads - 1` of the renderer's
    /// own; at least 1): they trace the bands of tiles and add the noise to
    /// parts of the frame. The frames are the same, byte for byte, for every
    /// number of threads.
    pub fn with_threads(model: CameraModel, threads: usize) -> Renderer {
        let threads = threads.max(1);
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
        let noise = noise_table(w * h * 3, model.noise_sigma, model.seed);
        let (tiles_x, tiles_y) = (w.div_ceil(TILE), h.div_ceil(TILE));
        let mut tile_cones = Vec::with_capacity(tiles_x * tiles_y);
        let unit = |d: &[f32; 3]| {
            let d = [d[0] as f64, d[1] as f64, d[2] as f64];
            let n = dot3(d, d).sqrt().max(1e-300);
            [d[0] / n, d[1] / n, d[2] / n]
        };
        for ty in 0..tiles_y {
            for tx in 0..tiles_x {
                let (x0, x1) = (tx * TILE, ((tx + 1) * TILE).min(w));
                let (y0, y1) = (ty * TILE, ((ty + 1) * TILE).min(h));
                let corners = (y0..=y1).flat_map(|j| (x0..=x1).map(move |i| j * (w + 1) + i));
                let centres = (y0..y1).flat_map(|j| (x0..x1).map(move |i| j * w + i));
                let mut axis = [0.0; 3];
                for k in corners.clone() {
                    let d = unit(&dir_corner[k]);
                    axis = [axis[0] + d[0], axis[1] + d[1], axis[2] + d[2]];
                }
                let axis = unit(&[axis[0] as f32, axis[1] as f32, axis[2] as f32]);
                let mut cos_min: f64 = 1.0;
                for d in corners.map(|k| &dir_corner[k]).chain(centres.map(|k| &dir_centre[k])) {
                    cos_min = cos_min.min(dot3(axis, unit(d)));
                }
                let angle = cos_min.clamp(-1.0, 1.0).acos() + 1e-6;
                tile_cones.push(TileCone { axis, cos: angle.cos(), sin: angle.sin() });
            }
        }
        let slots = (0..=MAX_SLOTS)
            .map(|_| Slot {
                mask: 0,
                scene: SceneView::default(),
                origin: RayOrigin::default(),
                global: [0; super::scene::MAX_OCCLUDERS],
                n_elements: 0,
            })
            .collect();
        let mut seed = model.seed;
        let rng = splitmix64(&mut seed);
        Renderer {
            gain,
            w,
            h,
            dirs: RayDirs::new(w, h, &dir_centre, &dir_corner),
            bg_lin: vec![0.0; w * h * 3],
            bg_blur: vec![0.0; w * h * 3],
            frame: vec![0.0; w * h * 3],
            work: vec![0.0; w * h * 3],
            tmp: vec![0.0; w * h * 3],
            corner_rows: [vec![([0.0; 3], Surface::Background); w + 1], vec![([0.0; 3], Surface::Background); w + 1]],
            bg_table: None,
            tiles_x,
            tiles_y,
            tile_cones,
            tile_slot: vec![0; tiles_x * tiles_y],
            slots,
            n_slots: 0,
            workers: Workers::new(threads),
            scratch: (0..threads.max(1)).map(|_| Mutex::new(BandScratch::new(w))).collect(),
            runs: Vec::with_capacity(tiles_x * tiles_y),
            noise,
            rng,
            frame_index: 0,
            stats: RenderStats::default(),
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

    /// Counters and timings of the last frame rendered.
    pub fn last_stats(&self) -> RenderStats {
        self.stats
    }

    /// Renders one frame of `scene` into `out` (RGB8, rows packed, stride =
    /// width × 3). Does not allocate. Advances the noise generator.
    pub fn render(&mut self, scene: &SceneView, out: &mut [u8]) -> Result<FrameInfo, RenderError> {
        self.render_with(scene, out, false)
    }

    /// The reference for [`Renderer::render`] (slow): traces every pixel of
    /// the frame against every element of `scene`, with no culling and no
    /// background cache. Same output format; advances the noise generator.
    pub fn render_reference(&mut self, scene: &SceneView, out: &mut [u8]) -> Result<FrameInfo, RenderError> {
        self.render_with(scene, out, true)
    }

    fn render_with(&mut self, scene: &SceneView, out: &mut [u8], reference: bool) -> Result<FrameInfo, RenderError> {
        let t_start = std::time::Instant::now();
        self.stats = RenderStats::default();
        let required = self.frame_len();
        if out.len() < required {
            return Err(RenderError::OutputBuffer { len: out.len(), required });
        }
        scene.validate().map_err(RenderError::Scene)?;
        if self.bg_table != Some(scene.table) {
            self.render_background(scene);
        }
        let (w, h) = (self.w, self.h);
        let all = Rect { x0: 0, y0: 0, x1: w, y1: h };
        let mut blur_ns = 0;
        if reference {
            self.trace_rect(scene, all, false);
            let t_blur = std::time::Instant::now();
            blur_rect(&self.work, &mut self.frame, &mut self.tmp, w, h, all_rect(w, h), self.model.blur);
            blur_ns += t_blur.elapsed().as_nanos() as u64;
            self.stats.traced_pixels = all.area() as u64;
        } else {
            let t_cull = std::time::Instant::now();
            self.cull_tiles(scene);
            self.stats.cull_ns = t_cull.elapsed().as_nanos() as u64;
            self.trace_tiles();
            let t_blur = std::time::Instant::now();
            self.blur_runs();
            blur_ns += t_blur.elapsed().as_nanos() as u64;
        }
        let t_emit = std::time::Instant::now();
        self.emit(out);
        self.stats.emit_ns = t_emit.elapsed().as_nanos() as u64;
        // Restore the background where this frame drew, for the next frame.
        if reference {
            self.frame.copy_from_slice(&self.bg_blur);
            self.work.copy_from_slice(&self.bg_lin);
        } else {
            for k in 0..self.runs.len() {
                let (traced, blurred) = self.runs[k];
                copy_rect(&self.bg_lin, &mut self.work, w, traced);
                copy_rect(&self.bg_blur, &mut self.frame, w, blurred);
            }
        }
        let info = FrameInfo {
            width: self.w as u32,
            height: self.h as u32,
            stride: (self.w * 3) as u32,
            format: PixelFormat::Rgb8.code(),
            frame_index: self.frame_index,
            traced_pixels: self.stats.traced_pixels,
        };
        self.frame_index += 1;
        self.stats.blur_ns = blur_ns;
        let total = t_start.elapsed().as_nanos() as u64;
        self.stats.trace_ns = total.saturating_sub(blur_ns + self.stats.emit_ns + self.stats.cull_ns);
        Ok(info)
    }

    /// Decides per tile which dynamic elements its rays can meet (a cone
    /// test per tile and element) and builds the sub-scenes of the frame.
    fn cull_tiles(&mut self, scene: &SceneView) {
        let o = self.camera_centre();
        let rel = |p: &[f64; 3]| [p[0] - o[0], p[1] - o[1], p[2] - o[2]];
        let mut elems: heapless::Vec<(Element, Bound), MAX_ELEMENTS> = heapless::Vec::new();
        scene.for_each_dynamic_box(|lo, hi, e| {
            let bound = match e {
                Element::Occluder(i) => match scene.occluders.get(i as usize) {
                    Some(c) => Bound::Capsule { a: rel(&c.a), b: rel(&c.b), r: c.radius },
                    None => return,
                },
                Element::Object => match &scene.object {
                    Some(ob) => {
                        let (a, b, r) = object_capsule(ob, &scene.object_markers, lo.z, hi.z);
                        Bound::Capsule { a: rel(&a), b: rel(&b), r }
                    }
                    None => return,
                },
                _ => {
                    let c = (lo + hi) * 0.5;
                    Bound::Sphere { c: rel(&[c.x, c.y, c.z]), r: (hi - lo).norm() * 0.5 }
                }
            };
            let _ = elems.push((e, bound));
        });
        // The whole-scene slot, for tiles beyond MAX_SLOTS distinct sets.
        let full = &mut self.slots[MAX_SLOTS];
        full.mask = u32::MAX;
        full.scene.clone_from(scene);
        full.origin = scene.seen_from(o);
        for (k, g) in full.global.iter_mut().enumerate() {
            *g = k as u8;
        }
        full.n_elements = elems.len() as u32;
        self.n_slots = 0;
        for t in 0..self.tile_slot.len() {
            let cone = self.tile_cones[t];
            let mut mask = 0u32;
            for (k, (_, bound)) in elems.iter().enumerate() {
                let hit = match *bound {
                    Bound::Sphere { c, r } => cone.sphere_hits(c, r),
                    Bound::Capsule { a, b, r } => cone.capsule_hits(a, [b[0] - a[0], b[1] - a[1], b[2] - a[2]], r),
                };
                if hit {
                    mask |= 1 << k;
                }
            }
            self.tile_slot[t] = if mask == 0 { 0 } else { self.slot_of(scene, &elems, mask) };
        }
    }

    /// 1 + the index of the slot holding the elements of `mask` (built on first use).
    fn slot_of(&mut self, scene: &SceneView, elems: &[(Element, Bound)], mask: u32) -> u8 {
        if let Some(k) = self.slots[..self.n_slots].iter().position(|s| s.mask == mask) {
            return k as u8 + 1;
        }
        if self.n_slots == MAX_SLOTS {
            return MAX_SLOTS as u8 + 1;
        }
        let o = self.camera_centre();
        let slot = &mut self.slots[self.n_slots];
        slot.mask = mask;
        let sub = &mut slot.scene;
        sub.table = scene.table;
        sub.object = None;
        sub.object_markers.clear();
        sub.pusher_markers.clear();
        sub.demonstrator_marker = None;
        sub.occluders.clear();
        for (k, (e, _)) in elems.iter().enumerate() {
            if mask & (1 << k) != 0 {
                if let Element::Occluder(i) = e {
                    slot.global[sub.occluders.len()] = *i;
                }
                sub.add_element(scene, *e);
            }
        }
        slot.origin = sub.seen_from(o);
        slot.n_elements = mask.count_ones();
        self.n_slots += 1;
        self.n_slots as u8
    }

    /// Shades one ray against a slot's scene; occluder surfaces carry their
    /// index in the whole scene (so corners shaded in different tiles compare).
    #[inline(always)]
    fn shade_slot(&self, slot: usize, d: &[f32; 3]) -> ([f32; 3], Surface) {
        let s = &self.slots[slot];
        let (c, surface) = self.shade(&s.scene, &s.origin, d);
        match surface {
            Surface::Occluder(i) => (c, Surface::Occluder(s.global[i as usize])),
            other => (c, other),
        }
    }

    /// Traces the pixels of the tiles with dynamic elements into `work`
    /// (the same five-ray anti-aliasing as [`Renderer::trace_rect`]) and
    /// records the rectangles to blur and restore. The bands of tiles are
    /// independent (a band shades its own corners), so the participants of
    /// the pool take them one at a time.
    fn trace_tiles(&mut self) {
        let (w, h, tx_n) = (self.w, self.h, self.tiles_x);
        let mut dst = core::mem::take(&mut self.work);
        let next_band = AtomicUsize::new(0);
        {
            let out = DisjointMut::new(&mut dst);
            let this = &*self;
            self.workers.run(&|k| {
                let mut scratch = this.scratch[k].lock().unwrap_or_else(|e| e.into_inner());
                loop {
                    let ty = next_band.fetch_add(1, Ordering::Relaxed);
                    if ty >= this.tiles_y {
                        break;
                    }
                    let band = &this.tile_slot[ty * tx_n..(ty + 1) * tx_n];
                    if band.iter().all(|&s| s == 0) {
                        continue;
                    }
                    let (ya, yb) = (ty * TILE, ((ty + 1) * TILE).min(h));
                    // SAFETY: band ty's rows are taken by this participant
                    // only (it alone drew ty from `next_band`).
                    let rows = unsafe { out.part(ya * w * 3..yb * w * 3) };
                    this.trace_band(ty, rows, &mut scratch);
                }
            });
        }
        self.work = dst;
        let (mut rays, mut centre_rays, mut tests) = (0u64, 0u64, 0u64);
        for s in &self.scratch {
            let mut s = s.lock().unwrap_or_else(|e| e.into_inner());
            rays += core::mem::take(&mut s.rays);
            centre_rays += core::mem::take(&mut s.centre_rays);
            tests += core::mem::take(&mut s.tests);
        }
        // Runs of consecutive traced tiles: blurred one pixel wider.
        self.runs.clear();
        let mut traced = 0u64;
        for ty in 0..self.tiles_y {
            let band = &self.tile_slot[ty * tx_n..(ty + 1) * tx_n];
            let (ya, yb) = (ty * TILE, ((ty + 1) * TILE).min(h));
            let mut tx = 0;
            while tx < tx_n {
                if band[tx] == 0 {
                    tx += 1;
                    continue;
                }
                let start = tx;
                while tx < tx_n && band[tx] != 0 {
                    tx += 1;
                }
                let t = Rect { x0: start * TILE, y0: ya, x1: (tx * TILE).min(w), y1: yb };
                let b = Rect { x0: t.x0.saturating_sub(1), y0: ya.saturating_sub(1), x1: (t.x1 + 1).min(w), y1: (yb + 1).min(h) };
                traced += t.area() as u64;
                self.runs.push((t, b));
            }
        }
        self.stats.rays = rays;
        self.stats.centre_rays = centre_rays;
        self.stats.element_tests = tests;
        self.stats.traced_pixels = traced;
    }

    /// Traces the tiles of band `ty` that can show a dynamic element into
    /// `dst`, the band's rows of `work`; counts its rays in `scratch`.
    #[allow(clippy::needless_range_loop)] // indices shared by several rows
    fn trace_band(&self, ty: usize, dst: &mut [f32], scratch: &mut BandScratch) {
        let (w, h, tx_n) = (self.w, self.h, self.tiles_x);
        let band = &self.tile_slot[ty * tx_n..(ty + 1) * tx_n];
        let BandScratch { rows, valid, rays, centre_rays, tests } = scratch;
        let (ya, yb) = (ty * TILE, ((ty + 1) * TILE).min(h));
        valid[0].fill(false);
        valid[1].fill(false);
        for y in ya..yb {
            let (top, bottom) = rows.split_at_mut(1);
            let (top, bottom) = (&mut top[0], &mut bottom[0]);
            let (vtop, vbottom) = valid.split_at_mut(1);
            let (vtop, vbottom) = (&mut vtop[0], &mut vbottom[0]);
            for (tx, &s) in band.iter().enumerate() {
                if s == 0 {
                    continue;
                }
                let slot = s as usize - 1;
                let n_el = self.slots[slot].n_elements as u64;
                let (xa, xb) = (tx * TILE, ((tx + 1) * TILE).min(w));
                let (dir_top, dir_bottom) = (self.dirs.corner_row(tx, ty, y), self.dirs.corner_row(tx, ty, y + 1));
                let dir_centre = self.dirs.centre_row(tx, ty, y);
                let mut n = 0u64;
                for i in xa..=xb {
                    if !vtop[i] {
                        top[i] = self.shade_slot(slot, &dir_top[i - xa]);
                        vtop[i] = true;
                        n += 1;
                    }
                    if !vbottom[i] {
                        bottom[i] = self.shade_slot(slot, &dir_bottom[i - xa]);
                        vbottom[i] = true;
                        n += 1;
                    }
                }
                for x in xa..xb {
                    let (a, b, c, d) = (top[x], top[x + 1], bottom[x], bottom[x + 1]);
                    let o = ((y - ya) * w + x) * 3;
                    let (px, centred) = pixel_colour([a, b, c, d], || self.shade_slot(slot, &dir_centre[x - xa]).0);
                    dst[o..o + 3].copy_from_slice(&px);
                    *centre_rays += centred as u64;
                    n += centred as u64;
                }
                *rays += n;
                *tests += n * n_el;
            }
            rows.swap(0, 1);
            valid.swap(0, 1);
            valid[1].fill(false);
        }
    }

    /// Blurs the traced runs (one pixel wider: the blur reaches that far)
    /// from `work` into `frame`; `work` holds the unblurred background elsewhere.
    fn blur_runs(&mut self) {
        let (w, h, blur) = (self.w, self.h, self.model.blur);
        for k in 0..self.runs.len() {
            let b = self.runs[k].1;
            blur_rect(&self.work, &mut self.frame, &mut self.tmp, w, h, (b.x0, b.y0, b.x1, b.y1), blur);
        }
    }

    /// The camera centre, the origin of every ray.
    fn camera_centre(&self) -> [f64; 3] {
        let c = &self.model.centre;
        [c.x, c.y, c.z]
    }

    /// Colour of one ray (linear, gain applied) of `scene`, whose terms for
    /// rays from the camera centre are `from`.
    #[inline(always)]
    fn shade(&self, scene: &SceneView, from: &RayOrigin, d: &[f32; 3]) -> ([f32; 3], Surface) {
        let hit = scene.first_hit_from(from, [d[0] as f64, d[1] as f64, d[2] as f64]);
        let g = self.gain;
        let colour = match hit.surface {
            Surface::Background => rgb_f(self.model.background_rgb, g),
            Surface::Table => rgb_f(scene.table.rgb, g),
            Surface::TableMark => rgb_f(scene.table.marks.rgb, g),
            Surface::ObjectTop => rgb_f(scene.object.as_ref().map_or([0; 3], |o| o.top_rgb), g),
            Surface::ObjectSide => rgb_f(scene.object.as_ref().map_or([0; 3], |o| o.side_rgb), g),
            Surface::ObjectMarker(i) => rgb_f(scene.object_markers[i as usize].rgb, g),
            Surface::PusherMarker(i) => rgb_f(scene.pusher_markers[i as usize].rgb, g),
            Surface::DemonstratorMarker => rgb_f(scene.demonstrator_marker.map_or([0; 3], |p| p.rgb), g),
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
        let mut centre_rays = 0u64;
        let from = scene.seen_from(self.camera_centre());
        // Corner row y0.
        for i in r.x0..=r.x1 {
            rows[0][i] = self.shade(scene, &from, self.dirs.corner_at(i, r.y0));
        }
        for y in r.y0..r.y1 {
            let (top, bottom) = rows.split_at_mut(1);
            let (top, bottom) = (&mut top[0], &mut bottom[0]);
            for i in r.x0..=r.x1 {
                bottom[i] = self.shade(scene, &from, self.dirs.corner_at(i, y + 1));
            }
            for x in r.x0..r.x1 {
                let (a, b, c, d) = (top[x], top[x + 1], bottom[x], bottom[x + 1]);
                let o = (y * w + x) * 3;
                let (px, centred) = pixel_colour([a, b, c, d], || self.shade(scene, &from, self.dirs.centre_at(x, y)).0);
                dst[o..o + 3].copy_from_slice(&px);
                centre_rays += centred as u64;
            }
            rows.swap(0, 1);
        }
        self.corner_rows = rows;
        if !background_only {
            let rays = ((r.x1 - r.x0 + 1) * (r.y1 - r.y0 + 1)) as u64 + centre_rays;
            let elements = scene.occluders.len()
                + usize::from(scene.object.is_some())
                + scene.object_markers.len()
                + scene.pusher_markers.len()
                + usize::from(scene.demonstrator_marker.is_some());
            self.stats.rays += rays;
            self.stats.centre_rays += centre_rays;
            self.stats.element_tests += rays * elements as u64;
        }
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
        self.work.copy_from_slice(&self.bg_lin);
        self.bg_table = Some(scene.table);
    }

    /// Noise and quantization of `frame` into `out`: the noise table is
    /// read cyclically from this frame's random offset. The participants of
    /// the pool take the frame's `EMIT_PARTS` parts one at a time.
    fn emit(&mut self, out: &mut [u8]) {
        let n = self.frame_len();
        let (src, dst) = (&self.frame[..n], &mut out[..n]);
        if self.noise.is_empty() {
            dst.iter_mut().zip(src).for_each(|(d, s)| *d = quantize(*s));
            return;
        }
        let offset = (splitmix64(&mut self.rng) % n as u64) as usize;
        let (table, step) = (&self.noise.samples[..n], self.noise.step);
        let part = n.div_ceil(EMIT_PARTS);
        let dst = DisjointMut::new(dst);
        let next_part = AtomicUsize::new(0);
        self.workers.run(&|_| loop {
            let k = next_part.fetch_add(1, Ordering::Relaxed);
            if k >= EMIT_PARTS {
                break;
            }
            let (a, b) = ((k * part).min(n), ((k + 1) * part).min(n));
            // SAFETY: part k is taken by this participant only (it alone
            // drew k from `next_part`).
            let d = unsafe { dst.part(a..b) };
            // Element i of the frame gets noise sample (offset + i) mod n.
            let start = (offset + a) % n;
            let first = (n - start).min(b - a);
            let (d0, d1) = d.split_at_mut(first);
            let (s0, s1) = src[a..b].split_at(first);
            add_noise_and_quantize(d0, s0, &table[start..], step);
            add_noise_and_quantize(d1, s1, table, step);
        });
    }
}

/// `dst = round(src + noise)`, saturated to 0..=255 (a loop the compiler vectorizes).
#[inline]
fn add_noise_and_quantize(dst: &mut [u8], src: &[f32], noise: &[i16], step: f32) {
    for ((d, s), z) in dst.iter_mut().zip(src).zip(noise) {
        *d = quantize(s + *z as f32 * step);
    }
}

/// A grey level: `x` clamped to 0..=255 (NaN to 0) and rounded to the
/// nearest integer (ties to even). Adding 2^23 to a value in 0..=255 leaves
/// its rounded integer part in the low mantissa bits: unlike `as u8`, this
/// vectorizes.
#[inline(always)]
fn quantize(x: f32) -> u8 {
    (x.max(0.0).min(255.0) + 8_388_608.0).to_bits() as u8
}

/// Gaussian noise samples in fixed point (half the memory of f32, which the
/// emit loop streams through every frame): sample k is `samples[k] × step`
/// grey levels; `step` is the largest sample / 32767 (3·10⁻⁴ grey levels at
/// σ = 2), far below the 8-bit quantization that follows.
struct NoiseTable {
    samples: Vec<i16>,
    step: f32,
}

impl NoiseTable {
    fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }
}

/// `n` independent Gaussian samples of standard deviation `sigma` (inverse-CDF
/// of SplitMix64 uniforms), shifted and scaled to mean 0 and standard
/// deviation `sigma`; empty if `sigma` is 0.
fn noise_table(n: usize, sigma: f64, seed: u64) -> NoiseTable {
    if sigma == 0.0 || n == 0 {
        return NoiseTable { samples: Vec::new(), step: 0.0 };
    }
    let mut state = seed ^ 0xD1B5_4A32_D192_ED03;
    let mut table: Vec<f64> = (0..n)
        .map(|_| {
            let unit = ((splitmix64(&mut state) >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
            norm_inv(unit)
        })
        .collect();
    let mean = table.iter().sum::<f64>() / n as f64;
    let var = table.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n as f64;
    let scale = if var > 0.0 { sigma / var.sqrt() } else { 0.0 };
    table.iter_mut().for_each(|x| *x = (*x - mean) * scale);
    let max = table.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let step = if max > 0.0 { max / 32767.0 } else { 1.0 };
    NoiseTable { samples: table.into_iter().map(|x| (x / step).round() as i16).collect(), step: step as f32 }
}

/// Colour of a pixel from its four corner samples: their mean where they
/// see the same surface, else the centre ray's colour (from `centre`) with
/// weight 1/2 and the corners' with 1/8 each. Also says whether `centre` ran.
#[inline(always)]
fn pixel_colour(k: [([f32; 3], Surface); 4], centre: impl FnOnce() -> [f32; 3]) -> ([f32; 3], bool) {
    let [a, b, c, d] = k;
    let sum = [a.0[0] + b.0[0] + c.0[0] + d.0[0], a.0[1] + b.0[1] + c.0[1] + d.0[1], a.0[2] + b.0[2] + c.0[2] + d.0[2]];
    if a.1 == b.1 && a.1 == c.1 && a.1 == d.1 {
        ([0.25 * sum[0], 0.25 * sum[1], 0.25 * sum[2]], false)
    } else {
        let m = centre();
        ([0.5 * m[0] + 0.125 * sum[0], 0.5 * m[1] + 0.125 * sum[1], 0.5 * m[2] + 0.125 * sum[2]], true)
    }
}

fn all_rect(w: usize, h: usize) -> (usize, usize, usize, usize) {
    (0, 0, w, h)
}

/// Copies the rectangle `r` of `src` into `dst` (both w × h × 3).
fn copy_rect(src: &[f32], dst: &mut [f32], w: usize, r: Rect) {
    for y in r.y0..r.y1 {
        let a = (y * w + r.x0) * 3;
        let b = (y * w + r.x1) * 3;
        dst[a..b].copy_from_slice(&src[a..b]);
    }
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
        blur_row(s, t, x0, x1, k);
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

/// One row of [`blur_rect`]'s horizontal pass: pixels x0..x1 of `t` are
/// those of `s` (a row of `s.len() / 3` RGB pixels) filtered with the taps
/// `k`, the end pixels repeated beyond the border. The pixels with both
/// neighbours in the row in one loop over channels (which vectorizes), the
/// two border pixels alone.
fn blur_row(s: &[f32], t: &mut [f32], x0: usize, x1: usize, k: [f32; 3]) {
    let w = s.len() / 3;
    let tap = |l: f32, c: f32, r: f32| k[0] * l + k[1] * c + k[2] * r;
    let (a, b) = (x0.max(1) * 3, x1.min(w.saturating_sub(1)) * 3);
    if a < b {
        for (((o, l), c), r) in t[a..b].iter_mut().zip(&s[a - 3..b - 3]).zip(&s[a..b]).zip(&s[a + 3..b + 3]) {
            *o = tap(*l, *c, *r);
        }
    }
    for x in [0, w.saturating_sub(1)] {
        if x < x0 || x >= x1 {
            continue;
        }
        let (l, c, r) = (x.saturating_sub(1) * 3, x * 3, (x + 1).min(w - 1) * 3);
        for ch in 0..3 {
            t[c + ch] = tap(s[l + ch], s[c + ch], s[r + ch]);
        }
    }
}

#[cfg(test)]
mod noise_tests {
    use super::noise_table;

    #[test]
    fn quantize_rounds_and_saturates() {
        use super::quantize;
        for (x, q) in [(-3.0, 0), (-0.4, 0), (0.4, 0), (0.6, 1), (41.49, 41), (41.51, 42), (254.6, 255), (300.0, 255)] {
            assert_eq!(quantize(x), q, "{x}");
        }
        assert_eq!(quantize(f32::NAN), 0);
    }

    #[test]
    fn noise_table_is_gaussian_with_sigma() {
        let table = noise_table(200_000, 2.0, 7);
        assert!(table.step < 1e-3, "step {}", table.step);
        let t: Vec<f32> = table.samples.iter().map(|&q| q as f32 * table.step).collect();
        let n = t.len() as f64;
        let mean = t.iter().map(|&x| x as f64).sum::<f64>() / n;
        let std = (t.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / n).sqrt();
        assert!(mean.abs() < 1e-6, "mean {mean}");
        assert!((std - 2.0).abs() < 1e-4, "std {std}");
        // P(|z| > 2 sigma) = 4.55 % for a Gaussian.
        let tail = t.iter().filter(|x| x.abs() > 4.0).count() as f64 / n;
        assert!((tail - 0.0455).abs() < 0.003, "tail fraction {tail}");
        assert!(noise_table(1000, 2.0, 8).samples != noise_table(1000, 2.0, 7).samples, "the seed changes the table");
        assert!(noise_table(1000, 0.0, 7).is_empty());
    }
}
