//! Object descriptions: the planar polygonal objects the robot pokes
//! (`objects/*.toml`).
//!
//! # File format
//!
//! ```toml
//! name = "square"
//! # Convex polygon of the footprint, metres, in the file's own frame.
//! # Counter-clockwise or clockwise (clockwise is reordered).
//! vertices = [[-0.045, -0.045], [0.045, -0.045], [0.045, 0.045], [-0.045, 0.045]]
//! height = 0.04        # m
//! mass = 0.08          # kg
//! mu_support = 0.4     # object-table friction coefficient
//! mu_pusher = 0.3      # pusher-object friction coefficient
//! support = "uniform"  # "uniform" | "rim" | "corners"
//!
//! [[marker]]           # exactly two markers, on the top face
//! name = "front"
//! position = [0.02, 0.0]   # m, same frame as `vertices`
//! radius = 0.008           # m
//! colour = [220, 40, 40]   # r, g, b
//! ```
//!
//! # The object frame
//!
//! The file's frame is only an authoring convenience: the origin is *not*
//! assumed to be the centroid. On load the area centroid of the polygon is
//! computed ([`ObjectDescription::file_centroid`]) and every position the
//! description exposes (vertices, markers, support points, boundary points)
//! is in the **object frame**: origin at the centroid, axes parallel to the
//! file's axes, z up from the underside. The object's pose `(x, y, heading)`
//! in the world is the pose of this frame; its x axis is the reference of the
//! paper's "point of contact" angle ([`ObjectDescription::boundary_point`]).

use crate::config_error::{parse_toml, read_toml_text, ConfigError};
use core::fmt;
use poke_numeric::vec2::{cross, norm, sub};
use serde::Deserialize;
use std::path::Path;

/// Shortest allowed polygon edge, m: shorter edges are duplicate vertices.
pub const MIN_EDGE_LENGTH: f64 = 1e-4;

/// How the underside of an object touches the table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SupportKind {
    /// Pressure spread evenly over the whole footprint (a flat, rigid
    /// underside on a flat table). Simulated as a grid of support points.
    Uniform,
    /// The underside touches along its boundary only (a hollow or slightly
    /// concave underside). Simulated as points spread along the perimeter.
    Rim,
    /// The underside touches at its corners only (feet, or a warped base).
    /// Simulated as one point per vertex.
    Corners,
}

impl SupportKind {
    /// The name used in object files.
    pub fn name(self) -> &'static str {
        match self {
            SupportKind::Uniform => "uniform",
            SupportKind::Rim => "rim",
            SupportKind::Corners => "corners",
        }
    }
}

/// A colour marker on the top face of an object.
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    /// Marker name (free text, for messages).
    pub name: String,
    /// Centre of the marker disc in the object frame (origin = centroid), m.
    pub position: [f64; 2],
    /// Radius of the marker disc, m.
    pub radius: f64,
    /// Colour, `[r, g, b]`.
    pub colour: [u8; 3],
}

/// Where the ray from the object centre meets the boundary
/// ([`ObjectDescription::boundary_point`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundaryPoint {
    /// The boundary point in the object frame, m.
    pub point: [f64; 2],
    /// Outward unit normal of the edge the point lies on.
    pub normal: [f64; 2],
    /// Unit tangent of that edge, in the counter-clockwise direction
    /// (the outward normal rotated by +90°).
    pub tangent: [f64; 2],
    /// Index `i` of the edge, from vertex `i` to vertex `i + 1` (mod n).
    pub edge: usize,
}

/// A validated object description. All positions are in the object frame
/// (origin at the area centroid, see the module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectDescription {
    name: String,
    origin: String,
    vertices: Vec<[f64; 2]>,
    file_centroid: [f64; 2],
    area: f64,
    height: f64,
    mass: f64,
    mu_support: f64,
    mu_pusher: f64,
    support: SupportKind,
    markers: [Marker; 2],
}

/// Why an object description was refused. `origin` is the file path (or the
/// origin text given to [`ObjectDescription::from_toml_str`]).
#[derive(Debug, Clone, PartialEq)]
pub enum ObjectError {
    /// The file could not be read, or its text is not valid TOML for this
    /// format (syntax, a missing or unknown field, a wrong type, an unknown
    /// `support` name, a colour component outside 0..=255).
    File(ConfigError),
    /// `name` is empty.
    EmptyName {
        /// File path or origin text.
        origin: String,
    },
    /// Fewer than 3 vertices.
    TooFewVertices {
        /// File path or origin text.
        origin: String,
        /// Number of vertices given.
        count: usize,
    },
    /// A number is NaN or infinite.
    NotFinite {
        /// File path or origin text.
        origin: String,
        /// Field, e.g. `vertices[2]` or `marker[0].position`.
        field: String,
        /// The offending value.
        value: f64,
    },
    /// A size, mass, friction or radius is not > 0.
    NotPositive {
        /// File path or origin text.
        origin: String,
        /// Field, e.g. `mass` or `marker[1].radius`.
        field: String,
        /// The offending value.
        value: f64,
        /// Unit of the value (`m`, `kg`, `""`).
        unit: &'static str,
    },
    /// Two consecutive vertices are closer than [`MIN_EDGE_LENGTH`].
    ShortEdge {
        /// File path or origin text.
        origin: String,
        /// Index of the edge's first vertex (in the file's order).
        index: usize,
        /// Edge length, m.
        length: f64,
    },
    /// The polygon turns the wrong way at a vertex (not convex), or is a
    /// straight angle (collinear vertices).
    NotConvex {
        /// File path or origin text.
        origin: String,
        /// Index of the vertex (in the file's order).
        index: usize,
        /// The vertex.
        vertex: [f64; 2],
    },
    /// The vertices wind around more than once (a star polygon).
    SelfIntersecting {
        /// File path or origin text.
        origin: String,
        /// Number of turns the boundary makes.
        turns: f64,
    },
    /// Not exactly two `[[marker]]` entries.
    MarkerCount {
        /// File path or origin text.
        origin: String,
        /// Number of markers given.
        count: usize,
    },
    /// A marker disc is not entirely inside the polygon.
    MarkerOutside {
        /// File path or origin text.
        origin: String,
        /// Marker index.
        index: usize,
        /// Marker position in the file's frame, m.
        position: [f64; 2],
        /// Marker radius, m.
        radius: f64,
        /// Distance from the marker centre to the nearest edge, m
        /// (negative outside).
        clearance: f64,
    },
    /// The two marker discs overlap.
    MarkersOverlap {
        /// File path or origin text.
        origin: String,
        /// Distance between the marker centres, m.
        distance: f64,
        /// Sum of the radii, m (the least allowed distance).
        min_distance: f64,
    },
    /// The two markers have the same colour, so the heading is ambiguous.
    SameMarkerColour {
        /// File path or origin text.
        origin: String,
        /// The shared colour.
        colour: [u8; 3],
    },
}

impl fmt::Display for ObjectError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ObjectError::File(e) => write!(f, "{e}"),
            ObjectError::EmptyName { origin } => write!(f, "{origin}: name = \"\": must not be empty"),
            ObjectError::TooFewVertices { origin, count } => {
                write!(f, "{origin}: vertices: {count} given: a polygon needs >= 3")
            }
            ObjectError::NotFinite { origin, field, value } => {
                write!(f, "{origin}: {field} = {value}: must be finite")
            }
            ObjectError::NotPositive { origin, field, value, unit } => {
                let sp = if unit.is_empty() { "" } else { " " };
                write!(f, "{origin}: {field} = {value}{sp}{unit}: must be > 0")
            }
            ObjectError::ShortEdge { origin, index, length } => write!(
                f,
                "{origin}: vertices[{index}]..vertices[{}]: edge length {length} m: must be >= {MIN_EDGE_LENGTH} m (duplicate vertex?)",
                index + 1
            ),
            ObjectError::NotConvex { origin, index, vertex } => write!(
                f,
                "{origin}: vertices[{index}] = [{}, {}]: the polygon turns the wrong way (or goes straight) here: must be strictly convex",
                vertex[0], vertex[1]
            ),
            ObjectError::SelfIntersecting { origin, turns } => write!(
                f,
                "{origin}: vertices: the boundary winds {turns:.2} times around: must wind exactly once (a simple convex polygon)"
            ),
            ObjectError::MarkerCount { origin, count } => {
                write!(f, "{origin}: marker: {count} entries: must be exactly 2")
            }
            ObjectError::MarkerOutside { origin, index, position, radius, clearance } => write!(
                f,
                "{origin}: marker[{index}].position = [{}, {}] (radius {radius} m): edge clearance {clearance:.4} m: the marker disc must lie inside the polygon (clearance >= radius)",
                position[0], position[1]
            ),
            ObjectError::MarkersOverlap { origin, distance, min_distance } => write!(
                f,
                "{origin}: marker distance = {distance:.4} m: must be >= {min_distance:.4} m (sum of the radii)"
            ),
            ObjectError::SameMarkerColour { origin, colour } => write!(
                f,
                "{origin}: marker[1].colour = {colour:?}: must differ from marker[0].colour"
            ),
        }
    }
}

impl std::error::Error for ObjectError {}

impl From<ConfigError> for ObjectError {
    fn from(e: ConfigError) -> Self {
        ObjectError::File(e)
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectFile {
    name: String,
    vertices: Vec<[f64; 2]>,
    height: f64,
    mass: f64,
    mu_support: f64,
    mu_pusher: f64,
    support: SupportKind,
    #[serde(default, rename = "marker")]
    markers: Vec<MarkerFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MarkerFile {
    name: String,
    position: [f64; 2],
    radius: f64,
    colour: [u8; 3],
}

/// Signed area (positive for counter-clockwise) and area centroid.
fn area_centroid(v: &[[f64; 2]]) -> (f64, [f64; 2]) {
    // Relative to the first vertex for numerical robustness.
    let o = v[0];
    let mut a2 = 0.0;
    let mut cx = 0.0;
    let mut cy = 0.0;
    for i in 1..v.len() - 1 {
        let p = sub(v[i], o);
        let q = sub(v[i + 1], o);
        let c = cross(p, q);
        a2 += c;
        cx += c * (p[0] + q[0]);
        cy += c * (p[1] + q[1]);
    }
    let area = 0.5 * a2;
    if a2 == 0.0 {
        return (0.0, o);
    }
    (area, [o[0] + cx / (3.0 * a2), o[1] + cy / (3.0 * a2)])
}

impl ObjectDescription {
    /// Reads and validates an object file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ObjectError> {
        let (text, origin) = read_toml_text(path.as_ref())?;
        Self::from_toml_str(&text, &origin)
    }

    /// Parses and validates an object description from TOML text; `origin`
    /// names the source in error messages.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ObjectError> {
        let file: ObjectFile = parse_toml(text, origin)?;
        Self::validate(file, origin)
    }

    fn validate(file: ObjectFile, origin: &str) -> Result<Self, ObjectError> {
        let o = || origin.to_string();
        if file.name.trim().is_empty() {
            return Err(ObjectError::EmptyName { origin: o() });
        }
        let n = file.vertices.len();
        if n < 3 {
            return Err(ObjectError::TooFewVertices { origin: o(), count: n });
        }
        for (i, v) in file.vertices.iter().enumerate() {
            for &c in v {
                if !c.is_finite() {
                    return Err(ObjectError::NotFinite { origin: o(), field: format!("vertices[{i}]"), value: c });
                }
            }
        }
        let scalars: [(&str, f64, &'static str); 4] = [
            ("height", file.height, "m"),
            ("mass", file.mass, "kg"),
            ("mu_support", file.mu_support, ""),
            ("mu_pusher", file.mu_pusher, ""),
        ];
        for (field, value, unit) in scalars.iter() {
            if !value.is_finite() {
                return Err(ObjectError::NotFinite { origin: o(), field: field.to_string(), value: *value });
            }
            if *value <= 0.0 {
                return Err(ObjectError::NotPositive { origin: o(), field: field.to_string(), value: *value, unit });
            }
        }
        let mut v = file.vertices.clone();
        for i in 0..n {
            let len = norm(sub(v[(i + 1) % n], v[i]));
            if len < MIN_EDGE_LENGTH {
                return Err(ObjectError::ShortEdge { origin: o(), index: i, length: len });
            }
        }
        // Orientation: reorder clockwise input to counter-clockwise. Indices
        // in errors refer to the file's order.
        let (signed_area, _) = area_centroid(&v);
        let reversed = signed_area < 0.0;
        if reversed {
            v.reverse();
        }
        let file_index = |k: usize| if reversed { n - 1 - k } else { k };
        // Strict convexity: every turn is to the left. The edge-length check
        // above makes the scale of the cross product meaningful.
        let mut turning = 0.0;
        for k in 0..n {
            let a = v[(k + n - 1) % n];
            let b = v[k];
            let c = v[(k + 1) % n];
            let e1 = sub(b, a);
            let e2 = sub(c, b);
            let cr = cross(e1, e2);
            // Straight or reflex angle: sine of the turn below 1e-9.
            if cr <= 1e-9 * norm(e1) * norm(e2) {
                return Err(ObjectError::NotConvex { origin: o(), index: file_index(k), vertex: file.vertices[file_index(k)] });
            }
            turning += cr.atan2(e1[0] * e2[0] + e1[1] * e2[1]);
        }
        let turns = turning / core::f64::consts::TAU;
        if (turns - 1.0).abs() > 1e-6 {
            return Err(ObjectError::SelfIntersecting { origin: o(), turns });
        }
        let (area, centroid) = area_centroid(&v);
        let vertices: Vec<[f64; 2]> = v.iter().map(|p| sub(*p, centroid)).collect();

        if file.markers.len() != 2 {
            return Err(ObjectError::MarkerCount { origin: o(), count: file.markers.len() });
        }
        let mut markers: Vec<Marker> = Vec::with_capacity(2);
        for (i, m) in file.markers.iter().enumerate() {
            for &c in &m.position {
                if !c.is_finite() {
                    return Err(ObjectError::NotFinite { origin: o(), field: format!("marker[{i}].position"), value: c });
                }
            }
            if !m.radius.is_finite() {
                return Err(ObjectError::NotFinite { origin: o(), field: format!("marker[{i}].radius"), value: m.radius });
            }
            if m.radius <= 0.0 {
                return Err(ObjectError::NotPositive { origin: o(), field: format!("marker[{i}].radius"), value: m.radius, unit: "m" });
            }
            let p = sub(m.position, centroid);
            let clearance = distance_inside(&vertices, p);
            if clearance < m.radius {
                return Err(ObjectError::MarkerOutside { origin: o(), index: i, position: m.position, radius: m.radius, clearance });
            }
            markers.push(Marker { name: m.name.clone(), position: p, radius: m.radius, colour: m.colour });
        }
        let d = norm(sub(markers[0].position, markers[1].position));
        let min_d = markers[0].radius + markers[1].radius;
        if d < min_d {
            return Err(ObjectError::MarkersOverlap { origin: o(), distance: d, min_distance: min_d });
        }
        if markers[0].colour == markers[1].colour {
            return Err(ObjectError::SameMarkerColour { origin: o(), colour: markers[0].colour });
        }
        let m1 = markers.pop().unwrap_or_else(unreachable_marker);
        let m0 = markers.pop().unwrap_or_else(unreachable_marker);
        Ok(ObjectDescription {
            name: file.name,
            origin: origin.into(),
            vertices,
            file_centroid: centroid,
            area,
            height: file.height,
            mass: file.mass,
            mu_support: file.mu_support,
            mu_pusher: file.mu_pusher,
            support: file.support,
            markers: [m0, m1],
        })
    }

    /// Object name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Where the description came from (file path or origin text).
    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// Polygon vertices in the object frame (origin = centroid), counter-clockwise, m.
    pub fn vertices(&self) -> &[[f64; 2]] {
        &self.vertices
    }

    /// Number of vertices (= number of edges).
    pub fn n_vertices(&self) -> usize {
        self.vertices.len()
    }

    /// Edge `i` (from vertex `i` to vertex `i + 1`, mod n), object frame.
    /// `i` is taken modulo the vertex count.
    pub fn edge(&self, i: usize) -> ([f64; 2], [f64; 2]) {
        let n = self.vertices.len();
        (self.vertices[i % n], self.vertices[(i + 1) % n])
    }

    /// The area centroid in the file's frame, m: where the object frame's
    /// origin lies in the file's coordinates (file point = object point + this).
    pub fn file_centroid(&self) -> [f64; 2] {
        self.file_centroid
    }

    /// Footprint area, m².
    pub fn area(&self) -> f64 {
        self.area
    }

    /// Perimeter, m.
    pub fn perimeter(&self) -> f64 {
        (0..self.n_vertices()).map(|i| {
            let (a, b) = self.edge(i);
            norm(sub(b, a))
        }).sum()
    }

    /// Polar second moment of area about the centroid, ∫(x² + y²) dA, m⁴.
    /// The yaw inertia of the (uniform) object is `mass · polar_moment / area`.
    pub fn polar_moment(&self) -> f64 {
        let n = self.vertices.len();
        let mut j = 0.0;
        for i in 0..n {
            let [x0, y0] = self.vertices[i];
            let [x1, y1] = self.vertices[(i + 1) % n];
            let c = x0 * y1 - x1 * y0;
            j += c * (x0 * x0 + x0 * x1 + x1 * x1 + y0 * y0 + y0 * y1 + y1 * y1);
        }
        j / 12.0
    }

    /// Largest distance from the centroid to a vertex, m.
    pub fn circumradius(&self) -> f64 {
        self.vertices.iter().map(|p| norm(*p)).fold(0.0, f64::max)
    }

    /// Prism height, m.
    pub fn height(&self) -> f64 {
        self.height
    }

    /// Mass, kg (centre of mass at the centroid, mid-height).
    pub fn mass(&self) -> f64 {
        self.mass
    }

    /// Object-table (support) friction coefficient.
    pub fn mu_support(&self) -> f64 {
        self.mu_support
    }

    /// Pusher-object friction coefficient.
    pub fn mu_pusher(&self) -> f64 {
        self.mu_pusher
    }

    /// How the underside touches the table.
    pub fn support(&self) -> SupportKind {
        self.support
    }

    /// The two markers, in file order; positions in the object frame.
    pub fn markers(&self) -> &[Marker; 2] {
        &self.markers
    }

    /// True if `p` (object frame) is inside the polygon or on its boundary.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        distance_inside(&self.vertices, p) >= 0.0
    }

    /// Distance from `p` (object frame) to the nearest edge line, m:
    /// positive inside, negative outside (for a convex polygon, the minimum
    /// over edges of the signed distance to the edge's line).
    pub fn distance_inside(&self, p: [f64; 2]) -> f64 {
        distance_inside(&self.vertices, p)
    }

    /// The point where the ray from the centroid at angle `phi` (rad, from
    /// the object x axis, counter-clockwise) meets the boundary: the paper's
    /// "point of contact" parameter. Any finite `phi` is accepted (taken mod
    /// 2π); a non-finite `phi` gives the point at angle 0. At a vertex the
    /// edge starting at that vertex is reported.
    pub fn boundary_point(&self, phi: f64) -> BoundaryPoint {
        let phi = if phi.is_finite() { phi } else { 0.0 };
        let d = [phi.cos(), phi.sin()];
        let n = self.vertices.len();
        let mut best: Option<(usize, f64, f64)> = None; // (edge, t, |s outside|)
        for i in 0..n {
            let (a, b) = self.edge(i);
            let e = sub(b, a);
            let den = cross(d, e);
            if den <= 0.0 {
                continue; // edge faces away from the ray (or is parallel)
            }
            let t = cross(a, e) / den;
            let s = cross(a, d) / den;
            let miss = if s < 0.0 { -s } else if s >= 1.0 { s - 1.0 } else { 0.0 };
            if best.is_none_or(|(_, _, m)| miss < m) {
                best = Some((i, t, miss));
            }
        }
        let (edge, t) = match best {
            Some((i, t, _)) => (i, t),
            None => (0, 0.0), // unreachable for a validated polygon
        };
        let (a, b) = self.edge(edge);
        let e = sub(b, a);
        let len = norm(e);
        let tangent = [e[0] / len, e[1] / len];
        BoundaryPoint { point: [t * d[0], t * d[1]], normal: [tangent[1], -tangent[0]], tangent, edge }
    }

    /// Transforms a point of the object frame to the world for an object at
    /// `pose = [x, y, heading]`.
    pub fn to_world(pose: [f64; 3], p: [f64; 2]) -> [f64; 2] {
        let (s, c) = pose[2].sin_cos();
        [pose[0] + c * p[0] - s * p[1], pose[1] + s * p[0] + c * p[1]]
    }

    /// The polygon in the world for an object at `pose = [x, y, heading]`.
    pub fn polygon_world(&self, pose: [f64; 3]) -> Vec<[f64; 2]> {
        self.vertices.iter().map(|p| Self::to_world(pose, *p)).collect()
    }

    /// Support points of the underside (object frame, m), laid out per
    /// [`support`](Self::support), each at least `margin` (m) inside the
    /// boundary:
    /// - `Uniform`: the centres of a square grid of about `target_count`
    ///   cells of equal area covering the footprint (each point stands for
    ///   the same area, so equal loads mean uniform pressure);
    /// - `Rim`: `max(target_count, n_vertices)` points evenly spaced along
    ///   the boundary, every vertex included, pulled `margin` towards the
    ///   centroid;
    /// - `Corners`: one point per vertex, pulled `margin` towards the centroid.
    ///
    /// Always returns at least 3 points.
    pub fn support_points(&self, target_count: usize, margin: f64) -> Vec<[f64; 2]> {
        let margin = if margin.is_finite() && margin > 0.0 { margin } else { 0.0 };
        match self.support {
            SupportKind::Corners => self.vertices.iter().map(|p| self.pull_in(*p, margin)).collect(),
            SupportKind::Rim => {
                let n = self.n_vertices();
                let count = target_count.max(n);
                let per = self.perimeter();
                let mut pts = Vec::with_capacity(count + n);
                // Distribute points per edge in proportion to its length, at
                // least the starting vertex of each edge.
                for i in 0..n {
                    let (a, b) = self.edge(i);
                    let len = norm(sub(b, a));
                    let k = ((count as f64 * len / per).round() as usize).max(1);
                    for j in 0..k {
                        let s = j as f64 / k as f64;
                        let p = [a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])];
                        pts.push(self.pull_in(p, margin));
                    }
                }
                pts
            }
            SupportKind::Uniform => {
                let target = target_count.max(3);
                let mut spacing = (self.area / target as f64).sqrt();
                for _ in 0..40 {
                    let pts = self.grid(spacing, margin);
                    if pts.len() >= target.min(3) && pts.len() * 10 >= target * 9 {
                        return pts;
                    }
                    spacing *= 0.97;
                }
                let pts = self.grid(spacing, margin);
                if pts.len() >= 3 {
                    pts
                } else {
                    self.vertices.iter().map(|p| self.pull_in(*p, margin)).collect()
                }
            }
        }
    }

    fn grid(&self, spacing: f64, margin: f64) -> Vec<[f64; 2]> {
        let (mut xmin, mut xmax, mut ymin, mut ymax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in &self.vertices {
            xmin = xmin.min(p[0]);
            xmax = xmax.max(p[0]);
            ymin = ymin.min(p[1]);
            ymax = ymax.max(p[1]);
        }
        let nx = ((xmax - xmin) / spacing).ceil().max(1.0) as usize;
        let ny = ((ymax - ymin) / spacing).ceil().max(1.0) as usize;
        // Centre the grid on the bounding box so symmetric shapes get
        // symmetric grids.
        let x0 = 0.5 * (xmin + xmax) - 0.5 * (nx as f64 - 1.0) * spacing;
        let y0 = 0.5 * (ymin + ymax) - 0.5 * (ny as f64 - 1.0) * spacing;
        let mut pts = Vec::new();
        for i in 0..nx {
            for j in 0..ny {
                let p = [x0 + i as f64 * spacing, y0 + j as f64 * spacing];
                if distance_inside(&self.vertices, p) >= margin.min(0.25 * spacing) {
                    pts.push(p);
                }
            }
        }
        pts
    }

    fn pull_in(&self, p: [f64; 2], margin: f64) -> [f64; 2] {
        // Move towards the centroid until the point is `margin` inside.
        let r = norm(p);
        if r == 0.0 || margin == 0.0 {
            return p;
        }
        let mut lo = 0.0;
        let mut hi = 1.0;
        for _ in 0..50 {
            let mid = 0.5 * (lo + hi);
            let q = [p[0] * (1.0 - mid), p[1] * (1.0 - mid)];
            if distance_inside(&self.vertices, q) >= margin {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        [p[0] * (1.0 - hi), p[1] * (1.0 - hi)]
    }
}

fn unreachable_marker() -> Marker {
    Marker { name: String::new(), position: [0.0; 2], radius: 0.0, colour: [0; 3] }
}

fn distance_inside(vertices: &[[f64; 2]], p: [f64; 2]) -> f64 {
    let n = vertices.len();
    let mut d = f64::MAX;
    for i in 0..n {
        let a = vertices[i];
        let b = vertices[(i + 1) % n];
        let e = sub(b, a);
        let len = norm(e);
        if len == 0.0 {
            continue;
        }
        // Inside of a CCW edge is to the left: cross(e, p - a) > 0.
        d = d.min(cross(e, sub(p, a)) / len);
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    const SQUARE: &str = r#"
name = "square"
vertices = [[0.0, 0.0], [0.09, 0.0], [0.09, 0.09], [0.0, 0.09]]
height = 0.04
mass = 0.08
mu_support = 0.4
mu_pusher = 0.3
support = "uniform"

[[marker]]
name = "red"
position = [0.065, 0.045]
radius = 0.008
colour = [220, 40, 40]

[[marker]]
name = "blue"
position = [0.025, 0.045]
radius = 0.008
colour = [40, 70, 220]
"#;

    fn with(text: &str, from: &str, to: &str) -> String {
        assert!(text.contains(from), "test bug: {from:?} not in text");
        text.replacen(from, to, 1)
    }

    #[test]
    fn square_centroid_area_and_relative_vertices() {
        let d = ObjectDescription::from_toml_str(SQUARE, "sq").unwrap();
        assert!((d.area() - 0.0081).abs() < 1e-12);
        assert!((d.file_centroid()[0] - 0.045).abs() < 1e-12);
        assert!((d.file_centroid()[1] - 0.045).abs() < 1e-12);
        assert_eq!(d.vertices()[0], [-0.045, -0.045]);
        assert!((d.markers()[0].position[0] - 0.02).abs() < 1e-12);
        assert!((d.markers()[0].position[1]).abs() < 1e-12);
        assert!((d.perimeter() - 0.36).abs() < 1e-12);
        // Square of side a: J = a^4 / 6.
        assert!((d.polar_moment() - 0.09f64.powi(4) / 6.0).abs() < 1e-15);
    }

    #[test]
    fn triangle_centroid_is_vertex_mean() {
        let t = with(SQUARE, "[[0.0, 0.0], [0.09, 0.0], [0.09, 0.09], [0.0, 0.09]]", "[[0.0, 0.0], [0.12, 0.0], [0.0, 0.09]]");
        let t = with(&t, "position = [0.065, 0.045]", "position = [0.04, 0.012]");
        let t = with(&t, "position = [0.025, 0.045]", "position = [0.012, 0.04]");
        let t = t.replace("radius = 0.008", "radius = 0.004");
        let d = ObjectDescription::from_toml_str(&t, "tri").unwrap();
        assert!((d.file_centroid()[0] - 0.04).abs() < 1e-12);
        assert!((d.file_centroid()[1] - 0.03).abs() < 1e-12);
        assert!((d.area() - 0.5 * 0.12 * 0.09).abs() < 1e-12);
        // Right triangle with legs b, h about its centroid: J = b h (b² + h²) / 36.
        let (b, h) = (0.12f64, 0.09f64);
        assert!((d.polar_moment() - b * h * (b * b + h * h) / 36.0).abs() < 1e-15);
    }

    #[test]
    fn clockwise_input_is_reordered_ccw() {
        let t = with(SQUARE, "[[0.0, 0.0], [0.09, 0.0], [0.09, 0.09], [0.0, 0.09]]", "[[0.0, 0.0], [0.0, 0.09], [0.09, 0.09], [0.09, 0.0]]");
        let d = ObjectDescription::from_toml_str(&t, "cw").unwrap();
        assert!(d.area() > 0.0);
        let v = d.vertices();
        assert!(cross(sub(v[1], v[0]), sub(v[2], v[1])) > 0.0);
    }

    #[test]
    fn rejects_non_convex_with_vertex_index() {
        let t = with(SQUARE, "[[0.0, 0.0], [0.09, 0.0], [0.09, 0.09], [0.0, 0.09]]", "[[0.0, 0.0], [0.09, 0.0], [0.03, 0.03], [0.09, 0.09], [0.0, 0.09]]");
        let e = ObjectDescription::from_toml_str(&t, "nc").unwrap_err();
        assert!(matches!(e, ObjectError::NotConvex { index: 2, .. }), "{e}");
        assert!(e.to_string().contains("vertices[2] = [0.03, 0.03]"), "{e}");
    }

    #[test]
    fn rejects_pentagram_as_self_intersecting() {
        let mut pts = Vec::new();
        for k in 0..5 {
            let a = (k as f64) * 2.0 * core::f64::consts::TAU / 5.0;
            pts.push(format!("[{:.6}, {:.6}]", 0.045 + 0.045 * a.cos(), 0.045 + 0.045 * a.sin()));
        }
        let t = with(SQUARE, "[[0.0, 0.0], [0.09, 0.0], [0.09, 0.09], [0.0, 0.09]]", &format!("[{}]", pts.join(", ")));
        let e = ObjectDescription::from_toml_str(&t, "star").unwrap_err();
        assert!(matches!(e, ObjectError::SelfIntersecting { .. }), "{e}");
    }

    #[test]
    fn rejects_bad_scalars_naming_field_value_and_rule() {
        let e = ObjectDescription::from_toml_str(&with(SQUARE, "mass = 0.08", "mass = -1.0"), "f").unwrap_err();
        assert_eq!(e.to_string(), "f: mass = -1 kg: must be > 0");
        let e = ObjectDescription::from_toml_str(&with(SQUARE, "mu_pusher = 0.3", "mu_pusher = nan"), "f").unwrap_err();
        assert_eq!(e.to_string(), "f: mu_pusher = NaN: must be finite");
        let e = ObjectDescription::from_toml_str(&with(SQUARE, "[0.09, 0.0]", "[inf, 0.0]"), "f").unwrap_err();
        assert!(matches!(e, ObjectError::NotFinite { .. }), "{e}");
        let e = ObjectDescription::from_toml_str(&with(SQUARE, "height = 0.04", "height = 0.0"), "f").unwrap_err();
        assert!(e.to_string().contains("height = 0 m: must be > 0"), "{e}");
    }

    #[test]
    fn rejects_few_vertices_duplicates_and_unknown_support() {
        let e = ObjectDescription::from_toml_str(&with(SQUARE, "[[0.0, 0.0], [0.09, 0.0], [0.09, 0.09], [0.0, 0.09]]", "[[0.0, 0.0], [0.09, 0.0]]"), "f").unwrap_err();
        assert!(matches!(e, ObjectError::TooFewVertices { count: 2, .. }));
        let e = ObjectDescription::from_toml_str(&with(SQUARE, "[[0.0, 0.0], [0.09, 0.0],", "[[0.0, 0.0], [0.0, 0.0], [0.09, 0.0],"), "f").unwrap_err();
        assert!(matches!(e, ObjectError::ShortEdge { index: 0, .. }), "{e}");
        let e = ObjectDescription::from_toml_str(&with(SQUARE, "support = \"uniform\"", "support = \"legs\""), "f").unwrap_err();
        assert!(matches!(e, ObjectError::File(ConfigError::Parse { .. })));
        assert!(e.to_string().contains("legs") && e.to_string().contains("corners"), "{e}");
        let e = ObjectDescription::from_toml_str(&with(SQUARE, "mass = 0.08", "mass = 0.08\nmasss = 1.0"), "f").unwrap_err();
        assert!(e.to_string().contains("masss"), "{e}");
    }

    #[test]
    fn rejects_bad_markers() {
        let one = SQUARE.split("[[marker]]").take(2).collect::<Vec<_>>().join("[[marker]]");
        let e = ObjectDescription::from_toml_str(&one, "f").unwrap_err();
        assert!(matches!(e, ObjectError::MarkerCount { count: 1, .. }), "{e}");
        let e = ObjectDescription::from_toml_str(&with(SQUARE, "position = [0.065, 0.045]", "position = [0.086, 0.045]"), "f").unwrap_err();
        assert!(matches!(e, ObjectError::MarkerOutside { index: 0, .. }), "{e}");
        let e = ObjectDescription::from_toml_str(&with(SQUARE, "position = [0.065, 0.045]", "position = [0.03, 0.045]"), "f").unwrap_err();
        assert!(matches!(e, ObjectError::MarkersOverlap { .. }), "{e}");
        let e = ObjectDescription::from_toml_str(&with(SQUARE, "colour = [40, 70, 220]", "colour = [220, 40, 40]"), "f").unwrap_err();
        assert!(matches!(e, ObjectError::SameMarkerColour { .. }), "{e}");
        let e = ObjectDescription::from_toml_str(&with(SQUARE, "colour = [40, 70, 220]", "colour = [40, 300, 220]"), "f").unwrap_err();
        assert!(matches!(e, ObjectError::File(ConfigError::Parse { .. })), "{e}");
    }

    #[test]
    fn boundary_point_on_square() {
        let d = ObjectDescription::from_toml_str(SQUARE, "sq").unwrap();
        // phi = 0: middle of the right edge, normal +x, tangent +y.
        let b = d.boundary_point(0.0);
        assert!((b.point[0] - 0.045).abs() < 1e-12 && b.point[1].abs() < 1e-12);
        assert!((b.normal[0] - 1.0).abs() < 1e-12 && (b.tangent[1] - 1.0).abs() < 1e-12);
        // phi = atan(0.5): y = 0.0225 on the right edge.
        let b = d.boundary_point(0.5f64.atan());
        assert!((b.point[0] - 0.045).abs() < 1e-12 && (b.point[1] - 0.0225).abs() < 1e-12);
        // phi = pi: left edge, normal -x, tangent -y.
        let b = d.boundary_point(core::f64::consts::PI);
        assert!((b.point[0] + 0.045).abs() < 1e-12 && b.point[1].abs() < 1e-9);
        assert!((b.normal[0] + 1.0).abs() < 1e-12 && (b.tangent[1] + 1.0).abs() < 1e-12);
        // phi = 100 deg: top edge.
        let phi = 100f64.to_radians();
        let b = d.boundary_point(phi);
        assert!((b.point[1] - 0.045).abs() < 1e-12);
        assert!((b.point[0] - 0.045 / phi.tan()).abs() < 1e-12);
        assert!((b.normal[1] - 1.0).abs() < 1e-12);
        // Corner: a point on the boundary, either adjacent edge.
        let b = d.boundary_point(core::f64::consts::FRAC_PI_4);
        assert!((b.point[0] - 0.045).abs() < 1e-9 && (b.point[1] - 0.045).abs() < 1e-9);
        // Non-finite phi does not panic.
        let _ = d.boundary_point(f64::NAN);
        for k in 0..360 {
            let b = d.boundary_point((k as f64).to_radians());
            assert!(d.distance_inside(b.point).abs() < 1e-12);
        }
    }

    #[test]
    fn contains_and_world_transform() {
        let d = ObjectDescription::from_toml_str(SQUARE, "sq").unwrap();
        assert!(d.contains([0.0, 0.0]) && d.contains([0.044, -0.044]) && !d.contains([0.046, 0.0]));
        assert!((d.distance_inside([0.0, 0.0]) - 0.045).abs() < 1e-12);
        let w = ObjectDescription::to_world([1.0, 2.0, core::f64::consts::FRAC_PI_2], [0.1, 0.0]);
        assert!((w[0] - 1.0).abs() < 1e-12 && (w[1] - 2.1).abs() < 1e-12);
        assert_eq!(d.polygon_world([0.0, 0.0, 0.0]), d.vertices().to_vec());
    }

    #[test]
    fn uniform_support_grid_is_symmetric_and_inside() {
        let d = ObjectDescription::from_toml_str(SQUARE, "sq").unwrap();
        let pts = d.support_points(25, 0.001);
        assert_eq!(pts.len(), 25);
        let (sx, sy): (f64, f64) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p[0], a.1 + p[1]));
        assert!(sx.abs() < 1e-12 && sy.abs() < 1e-12);
        assert!(pts.iter().all(|p| d.distance_inside(*p) >= 0.001 - 1e-12));
        // 0.018 m spacing: outermost points at +-0.036.
        let xmax = pts.iter().map(|p| p[0]).fold(f64::MIN, f64::max);
        assert!((xmax - 0.036).abs() < 1e-12);
    }

    #[test]
    fn rim_and_corner_support() {
        let t = with(SQUARE, "support = \"uniform\"", "support = \"rim\"");
        let d = ObjectDescription::from_toml_str(&t, "sq").unwrap();
        let pts = d.support_points(16, 0.001);
        assert_eq!(pts.len(), 16);
        assert!(pts.iter().all(|p| (d.distance_inside(*p) - 0.001).abs() < 1e-9 || d.distance_inside(*p) >= 0.001));
        assert!(pts.iter().all(|p| d.distance_inside(*p) < 0.0015));
        let t = with(SQUARE, "support = \"uniform\"", "support = \"corners\"");
        let d = ObjectDescription::from_toml_str(&t, "sq").unwrap();
        let pts = d.support_points(16, 0.001);
        assert_eq!(pts.len(), 4);
        assert!((pts[0][0] + 0.044).abs() < 1e-9 && (pts[0][1] + 0.044).abs() < 1e-9);
    }

    #[test]
    fn object_files_in_repo_load() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../objects");
        for name in ["square", "rectangle", "triangle", "small_square"] {
            let path = format!("{dir}/{name}.toml");
            let d = ObjectDescription::load(&path).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(d.name(), name);
            assert_eq!(d.markers()[0].colour, [220, 40, 40]);
            assert_eq!(d.markers()[1].colour, [40, 70, 220]);
        }
        let sq = ObjectDescription::load(format!("{dir}/square.toml")).unwrap();
        assert!((sq.area() - 0.0081).abs() < 1e-9);
        let ss = ObjectDescription::load(format!("{dir}/small_square.toml")).unwrap();
        assert!((ss.area() - 0.0036).abs() < 1e-9);
        let e = ObjectDescription::load(format!("{dir}/no_such.toml")).unwrap_err();
        assert!(matches!(e, ObjectError::File(ConfigError::Io { .. })));
    }
}
