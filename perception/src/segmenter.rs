//! Colour segmentation and connected components.
//!
//! Each pixel is classified through a 2¹⁸-entry lookup table (6 bits per
//! channel) built once from the HSV boxes of the colour classes; pixels of a
//! class form runs (row segments), runs are joined into connected components
//! by union-find, and each component's area, centroid, second moments and
//! bounding box are accumulated in closed form per run. All storage is
//! allocated in [`Segmenter::new`]; [`Segmenter::segment`] does not allocate.
//!
//! Pixel coordinates: the centre of pixel (column i, row j) is at (i, j).

use crate::config::{ColourClass, SegmenterConfig, MAX_CLASSES};

const LUT_BITS: u32 = 6;
const LUT_SIZE: usize = 1 << (3 * LUT_BITS);

/// One row segment of pixels of one class.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Run {
    /// Row.
    pub y: u32,
    /// First column.
    pub x0: u32,
    /// One past the last column.
    pub x1: u32,
    /// Class index + 1 (0 is "no class").
    pub label: u8,
}

/// A connected component of one colour class.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Blob {
    /// Class index + 1 (see [`Segmenter::label_of`]).
    pub label: u8,
    /// Number of pixels.
    pub area: u32,
    /// Centroid (u, v), pixels.
    pub centroid: [f64; 2],
    /// Covariance of the blob as a continuous region (pixel-centre
    /// covariance + 1/12 per axis): `[σuu, σvv, σuv]`, px².
    pub cov: [f64; 3],
    /// Bounding box `[u0, v0, u1, v1]`, inclusive, pixels.
    pub bbox: [u32; 4],
    /// Area / area of the ellipse with the same second moments (≈1 for a
    /// whole ellipse, smaller for notched or irregular shapes).
    pub fill: f64,
    /// True if the blob touches the image border.
    pub touches_border: bool,
}

/// A frame the segmenter cannot read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SegmentError {
    /// Width or height is zero or larger than the segmenter was built for.
    #[error("frame size = {width}x{height}: must be 1..={max_width} x 1..={max_height}")]
    Size {
        /// Width given.
        width: usize,
        /// Height given.
        height: usize,
        /// Largest width accepted.
        max_width: usize,
        /// Largest height accepted.
        max_height: usize,
    },
    /// stride < width × 3.
    #[error("frame stride = {stride} bytes: must be >= {min}")]
    Stride {
        /// Stride given, bytes.
        stride: usize,
        /// Smallest stride accepted, bytes.
        min: usize,
    },
    /// The pixel buffer is shorter than stride × (height − 1) + width × 3.
    #[error("frame pixels length = {len} bytes: must be >= {required}")]
    Truncated {
        /// Length given, bytes.
        len: usize,
        /// Length needed, bytes.
        required: usize,
    },
}

#[derive(Debug, Clone, Copy, Default)]
struct Acc {
    n: f64,
    sx: f64,
    sy: f64,
    sxx: f64,
    syy: f64,
    sxy: f64,
    x0: u32,
    y0: u32,
    x1: u32,
    y1: u32,
}

/// Colour segmenter with preallocated storage.
pub struct Segmenter {
    classes: Vec<ColourClass>,
    lut: Box<[u8]>,
    max_w: usize,
    max_h: usize,
    connectivity8: bool,
    runs: Vec<Run>,
    parent: Vec<u32>,
    run_blob: Vec<u32>,
    row_start: Vec<u32>,
    accs: Vec<Acc>,
    blobs: Vec<Blob>,
    max_runs: usize,
    max_blobs: usize,
    overflow: bool,
    width: usize,
    height: usize,
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let p = parent[i as usize];
        parent[i as usize] = parent[p as usize];
        i = p;
    }
    i
}

fn sum_sq(n: f64) -> f64 {
    // Σ_{k=0}^{n} k² for n ≥ −1.
    n * (n + 1.0) * (2.0 * n + 1.0) / 6.0
}

impl Segmenter {
    /// Builds the lookup table and allocates storage for images up to
    /// `max_width` × `max_height`. At most [`MAX_CLASSES`] classes (validated
    /// by the config; extra classes are ignored).
    pub fn new(classes: &[ColourClass], cfg: &SegmenterConfig, max_width: usize, max_height: usize) -> Segmenter {
        let classes: Vec<ColourClass> = classes.iter().take(MAX_CLASSES).cloned().collect();
        let mut lut = vec![0u8; LUT_SIZE].into_boxed_slice();
        let q = (1u32 << (8 - LUT_BITS)) as f64;
        for (idx, e) in lut.iter_mut().enumerate() {
            let r = (idx >> (2 * LUT_BITS)) & 0x3F;
            let g = (idx >> LUT_BITS) & 0x3F;
            let b = idx & 0x3F;
            let c = |k: usize| k as f64 * q + (q - 1.0) / 2.0;
            for (k, class) in classes.iter().enumerate() {
                if class.contains(c(r), c(g), c(b)) {
                    *e = (k + 1) as u8;
                    break;
                }
            }
        }
        let max_runs = cfg.max_runs;
        let max_blobs = cfg.max_blobs;
        Segmenter {
            classes,
            lut,
            max_w: max_width,
            max_h: max_height,
            connectivity8: cfg.connectivity == 8,
            runs: Vec::with_capacity(max_runs),
            parent: vec![0; max_runs],
            run_blob: vec![0; max_runs],
            row_start: vec![0; max_height + 1],
            accs: Vec::with_capacity(max_blobs),
            blobs: Vec::with_capacity(max_blobs),
            max_runs,
            max_blobs,
            overflow: false,
            width: 0,
            height: 0,
        }
    }

    /// The label (class index + 1) of a class name, or `None`.
    pub fn label_of(&self, name: &str) -> Option<u8> {
        self.classes.iter().position(|c| c.name == name).map(|i| (i + 1) as u8)
    }

    /// The label (0 = none) the lookup table gives an RGB colour.
    pub fn classify(&self, rgb: [u8; 3]) -> u8 {
        self.lut[Self::lut_index(rgb[0], rgb[1], rgb[2])]
    }

    #[inline(always)]
    fn lut_index(r: u8, g: u8, b: u8) -> usize {
        (((r >> 2) as usize) << 12) | (((g >> 2) as usize) << 6) | ((b >> 2) as usize)
    }

    /// Segments one RGB8 frame. Afterwards [`Segmenter::blobs`] holds its
    /// components. Does not allocate.
    pub fn segment(&mut self, width: usize, height: usize, stride: usize, pixels: &[u8]) -> Result<(), SegmentError> {
        if width == 0 || height == 0 || width > self.max_w || height > self.max_h {
            return Err(SegmentError::Size { width, height, max_width: self.max_w, max_height: self.max_h });
        }
        if stride < width * 3 {
            return Err(SegmentError::Stride { stride, min: width * 3 });
        }
        let required = stride * (height - 1) + width * 3;
        if pixels.len() < required {
            return Err(SegmentError::Truncated { len: pixels.len(), required });
        }
        self.width = width;
        self.height = height;
        self.overflow = false;
        self.runs.clear();
        self.accs.clear();
        self.blobs.clear();
        let lut: &[u8; LUT_SIZE] = (&*self.lut).try_into().expect("LUT has LUT_SIZE entries");
        // 1. Runs.
        'rows: for y in 0..height {
            self.row_start[y] = self.runs.len() as u32;
            let row = &pixels[y * stride..y * stride + width * 3];
            let mut cur: u8 = 0;
            let mut start = 0u32;
            for (x, px) in row.chunks_exact(3).enumerate() {
                let l = lut[Self::lut_index(px[0], px[1], px[2])];
                if l != cur {
                    if cur != 0 {
                        if self.runs.len() == self.max_runs {
                            self.overflow = true;
                            for yy in y + 1..=height {
                                self.row_start[yy] = self.runs.len() as u32;
                            }
                            break 'rows;
                        }
                        self.runs.push(Run { y: y as u32, x0: start, x1: x as u32, label: cur });
                    }
                    cur = l;
                    start = x as u32;
                }
            }
            if cur != 0 {
                if self.runs.len() == self.max_runs {
                    self.overflow = true;
                    for yy in y + 1..=height {
                        self.row_start[yy] = self.runs.len() as u32;
                    }
                    break 'rows;
                }
                self.runs.push(Run { y: y as u32, x0: start, x1: width as u32, label: cur });
            }
        }
        if !self.overflow {
            self.row_start[height] = self.runs.len() as u32;
        }
        // 2. Union-find over runs of adjacent rows.
        let n = self.runs.len();
        for i in 0..n {
            self.parent[i] = i as u32;
        }
        let slack = if self.connectivity8 { 1 } else { 0 };
        for y in 1..height {
            let (a0, a1) = (self.row_start[y - 1] as usize, self.row_start[y] as usize);
            let (b0, b1) = (self.row_start[y] as usize, self.row_start[y + 1] as usize);
            let mut i = a0;
            for j in b0..b1 {
                let q = self.runs[j];
                // Runs of the row above that end before q (with slack) can
                // touch neither q nor any later run of this row.
                while i < a1 && self.runs[i].x1 + slack <= q.x0 {
                    i += 1;
                }
                let mut k = i;
                while k < a1 && self.runs[k].x0 < q.x1 + slack {
                    if self.runs[k].label == q.label {
                        let (ri, rj) = (find(&mut self.parent, k as u32), find(&mut self.parent, j as u32));
                        if ri != rj {
                            let (lo, hi) = if ri < rj { (ri, rj) } else { (rj, ri) };
                            self.parent[hi as usize] = lo;
                        }
                    }
                    k += 1;
                }
            }
        }
        // 3. Accumulate per root.
        for i in 0..n {
            let r = find(&mut self.parent, i as u32) as usize;
            let run = self.runs[i];
            let b = if r == i {
                if self.accs.len() == self.max_blobs {
                    self.overflow = true;
                    self.run_blob[i] = u32::MAX;
                    continue;
                }
                self.accs.push(Acc { x0: run.x0, y0: run.y, x1: run.x1 - 1, y1: run.y, ..Acc::default() });
                self.blobs.push(Blob { label: run.label, ..Blob::default() });
                (self.accs.len() - 1) as u32
            } else {
                self.run_blob[r]
            };
            self.run_blob[i] = b;
            if b == u32::MAX {
                continue;
            }
            let a = &mut self.accs[b as usize];
            let (x0, x1, y) = (run.x0 as f64, run.x1 as f64, run.y as f64);
            let cnt = x1 - x0;
            let sx = cnt * (x0 + x1 - 1.0) / 2.0;
            let sxx = sum_sq(x1 - 1.0) - sum_sq(x0 - 1.0);
            a.n += cnt;
            a.sx += sx;
            a.sy += cnt * y;
            a.sxx += sxx;
            a.syy += cnt * y * y;
            a.sxy += y * sx;
            a.x0 = a.x0.min(run.x0);
            a.x1 = a.x1.max(run.x1 - 1);
            a.y1 = a.y1.max(run.y);
        }
        // 4. Blob statistics.
        for (blob, a) in self.blobs.iter_mut().zip(self.accs.iter()) {
            let cu = a.sx / a.n;
            let cv = a.sy / a.n;
            let suu = (a.sxx / a.n - cu * cu).max(0.0) + 1.0 / 12.0;
            let svv = (a.syy / a.n - cv * cv).max(0.0) + 1.0 / 12.0;
            let suv = a.sxy / a.n - cu * cv;
            let det = (suu * svv - suv * suv).max(1e-12);
            blob.area = a.n as u32;
            blob.centroid = [cu, cv];
            blob.cov = [suu, svv, suv];
            blob.bbox = [a.x0, a.y0, a.x1, a.y1];
            blob.fill = a.n / (4.0 * core::f64::consts::PI * det.sqrt());
            blob.touches_border =
                a.x0 == 0 || a.y0 == 0 || a.x1 as usize == width - 1 || a.y1 as usize == height - 1;
        }
        Ok(())
    }

    /// The components of the last segmented frame (in raster order of their
    /// first run).
    pub fn blobs(&self) -> &[Blob] {
        &self.blobs
    }

    /// The runs of the last segmented frame (row-major).
    pub fn runs(&self) -> &[Run] {
        &self.runs
    }

    /// True if the last frame had more runs or components than the capacity
    /// (some pixels were then not segmented).
    pub fn overflowed(&self) -> bool {
        self.overflow
    }

    /// True if a pixel of a blob of class `label` with at least `min_area`
    /// pixels lies within `margin` pixels (Chebyshev distance) of blob `blob`
    /// in the last frame. (Small blobs of the class are ignored: e.g. the thin
    /// greyish fringe where a blue marker blends into a yellow surface.)
    pub fn blob_near_label(&self, blob: usize, label: u8, min_area: u32, margin: u32) -> bool {
        let m = margin as i64;
        for (i, run) in self.runs.iter().enumerate() {
            if self.run_blob[i] != blob as u32 {
                continue;
            }
            let y0 = (run.y as i64 - m).max(0) as usize;
            let y1 = ((run.y as i64 + m) as usize).min(self.height - 1);
            for y in y0..=y1 {
                let (s, e) = (self.row_start[y] as usize, self.row_start[y + 1] as usize);
                for (k, o) in self.runs[s..e].iter().enumerate() {
                    if o.label == label
                        && (o.x0 as i64) < run.x1 as i64 + m
                        && (run.x0 as i64) < o.x1 as i64 + m
                        && self.blobs.get(self.run_blob[s + k] as usize).is_some_and(|b| b.area >= min_area)
                    {
                        return true;
                    }
                }
            }
        }
        false
    }
}
