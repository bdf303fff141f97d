//! What the camera sees: a fixed-capacity description of the scene, rebuilt
//! by the simulator for every frame (no heap allocation).

use super::geometry::{point_in_polygon, CapsuleFrom, Ray};
use core::fmt;
use nalgebra::Vector3;

/// Largest number of vertices of the object polygon.
pub const MAX_POLYGON_VERTICES: usize = 16;
/// Largest number of disc markers on the object.
pub const MAX_DISCS: usize = 4;
/// Largest number of occluders (arm links, stick, pusher body, the
/// demonstrator's stick).
pub const MAX_OCCLUDERS: usize = 10;
/// Pusher markers one scene can hold (one per tool mounted on the hand).
pub const MAX_PUSHER_MARKERS: usize = 4;
/// The colour occluders are drawn with by convention (perception's
/// `occluder` colour class expects a neutral grey).
pub const OCCLUDER_GREY: [u8; 3] = [128, 128, 132];

/// The table top: a rectangle in the plane z = 0 with a uniform colour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableView {
    /// Table extent along x, `[min, max]`, m.
    pub x: [f64; 2],
    /// Table extent along y, `[min, max]`, m.
    pub y: [f64; 2],
    /// Table colour, RGB.
    pub rgb: [u8; 3],
    /// Reference marks on the table top (drawn with the table: static).
    pub marks: TableMarks,
}

/// Most reference marks on the table.
pub const MAX_TABLE_MARKS: usize = 8;

/// The table's reference marks: `n` discs of one radius and colour on the
/// table top (z = 0).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TableMarks {
    /// Marks in use (the first `n` of `xy`).
    pub n: usize,
    /// Disc centres, `world` x, y, m.
    pub xy: [[f64; 2]; MAX_TABLE_MARKS],
    /// Disc radius, m.
    pub radius: f64,
    /// Disc colour, RGB.
    pub rgb: [u8; 3],
}

impl TableMarks {
    /// True if the table-top point (x, y) lies on a mark.
    #[inline]
    pub fn contains(&self, x: f64, y: f64) -> bool {
        let r2 = self.radius * self.radius;
        self.xy[..self.n.min(MAX_TABLE_MARKS)].iter().any(|c| (x - c[0]) * (x - c[0]) + (y - c[1]) * (y - c[1]) <= r2)
    }
}

impl Default for TableView {
    fn default() -> Self {
        TableView { x: [-0.4, 0.5], y: [-0.5, 0.5], rgb: [150, 140, 120], marks: TableMarks::default() }
    }
}

/// The object: a vertical prism from the table (z = 0) up to `top_z`, with a
/// polygonal cross-section given by its top face's vertices in `world`.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectView {
    /// Top-face vertices (x, y) in `world`, m, in order (either orientation);
    /// a simple polygon, convex or not, 3..=[`MAX_POLYGON_VERTICES`] vertices.
    pub vertices: heapless::Vec<[f64; 2], MAX_POLYGON_VERTICES>,
    /// Height of the top face above the table, m (> 0).
    pub top_z: f64,
    /// Colour of the top face, RGB.
    pub top_rgb: [u8; 3],
    /// Colour of the side faces, RGB.
    pub side_rgb: [u8; 3],
}

/// A flat colour disc lying in a horizontal plane (a colour marker).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscMarker {
    /// Disc centre in `world`, m; the disc lies in the plane z = centre[2].
    pub centre: [f64; 3],
    /// Disc radius, m (> 0).
    pub radius: f64,
    /// Disc colour, RGB.
    pub rgb: [u8; 3],
}

/// A thick segment (capsule) that hides what lies behind it: an arm link, the
/// stick, the pusher body. Drawn with `rgb`, shaded by its surface normal.
///
/// A disc marker sitting on top of a capsule (the pusher marker on the pusher)
/// is drawn over it only if the capsule's surface does not rise above the
/// disc's plane: end the segment `radius` below the marker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    /// One end of the axis in `world`, m.
    pub a: [f64; 3],
    /// Other end of the axis in `world`, m.
    pub b: [f64; 3],
    /// Radius, m (> 0).
    pub radius: f64,
    /// Colour, RGB (by convention [`OCCLUDER_GREY`]).
    pub rgb: [u8; 3],
}

/// Everything the camera can see in one frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SceneView {
    /// The table.
    pub table: TableView,
    /// The object, if one is on the table.
    pub object: Option<ObjectView>,
    /// The object's colour markers (on its top face).
    pub object_markers: heapless::Vec<DiscMarker, MAX_DISCS>,
    /// The markers on top of the pushers, one per tool on the hand (each
    /// tool's colour from the robot description; green `[40, 200, 60]` by default).
    pub pusher_markers: heapless::Vec<DiscMarker, MAX_PUSHER_MARKERS>,
    /// The marker on top of the demonstrator's stick (someone else's pusher;
    /// in the simulator the scripted external pusher), if it is on the table.
    pub demonstrator_marker: Option<DiscMarker>,
    /// Occluders: arm links, the stick, the pusher body.
    pub occluders: heapless::Vec<Capsule, MAX_OCCLUDERS>,
}

/// A scene's elements as met by rays from one origin: the terms of the ray
/// tests that do not depend on a ray's direction, computed once for all the
/// rays from there (the renderer's all start at the camera centre). Built by
/// [`SceneView::seen_from`]; valid for that scene as it was then.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RayOrigin {
    /// The rays' origin, m.
    o: [f64; 3],
    /// The occluders, in the order of [`SceneView::occluders`].
    occluders: heapless::Vec<CapsuleFrom, MAX_OCCLUDERS>,
}

/// What a ray hit first.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Surface {
    /// Nothing of the scene: the floor / background.
    Background,
    /// The table top.
    Table,
    /// A reference mark on the table top.
    TableMark,
    /// The object's top face.
    ObjectTop,
    /// A side face of the object.
    ObjectSide,
    /// Object marker `i` of [`SceneView::object_markers`].
    ObjectMarker(u8),
    /// Pusher marker `i` of [`SceneView::pusher_markers`].
    PusherMarker(u8),
    /// The demonstrator's stick marker.
    DemonstratorMarker,
    /// Occluder `i` of [`SceneView::occluders`].
    Occluder(u8),
}

/// The first intersection of a ray with the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the (unit) ray, m; `f64::INFINITY` for the background.
    pub t: f64,
    /// The surface hit.
    pub surface: Surface,
    /// For occluders: the unit outward surface normal; else +z.
    pub normal: [f64; 3],
}

/// An invalid [`SceneView`].
#[derive(Debug, Clone, PartialEq)]
pub struct SceneError {
    /// Field path, e.g. `occluders[2].radius`.
    pub field: &'static str,
    /// Index of the element, where the field is in a list.
    pub index: usize,
    /// The offending value.
    pub value: f64,
    /// The allowed range in words.
    pub allowed: &'static str,
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "scene {}[{}] = {}: must be {}",
            self.field, self.index, self.value, self.allowed
        )
    }
}

impl std::error::Error for SceneError {}

fn finite3(field: &'static str, index: usize, p: &[f64; 3]) -> Result<(), SceneError> {
    for v in p {
        if !v.is_finite() || v.abs() > 100.0 {
            return Err(SceneError { field, index, value: *v, allowed: "finite, |v| <= 100 m" });
        }
    }
    Ok(())
}

fn radius(field: &'static str, index: usize, r: f64) -> Result<(), SceneError> {
    if r.is_finite() && r > 0.0 && r < 10.0 {
        Ok(())
    } else {
        Err(SceneError { field, index, value: r, allowed: "in (0, 10) m" })
    }
}

impl SceneView {
    /// Checks every value (finite, positive radii, 3+ polygon vertices).
    pub fn validate(&self) -> Result<(), SceneError> {
        let t = &self.table;
        for (field, r) in [("table.x", t.x), ("table.y", t.y)] {
            for v in r {
                if !v.is_finite() || v.abs() > 100.0 {
                    return Err(SceneError { field, index: 0, value: v, allowed: "finite, |v| <= 100 m" });
                }
            }
            if r[1] < r[0] {
                return Err(SceneError { field, index: 1, value: r[1], allowed: ">= the range's first value" });
            }
        }
        if let Some(o) = &self.object {
            if o.vertices.len() < 3 {
                return Err(SceneError {
                    field: "object.vertices.len",
                    index: 0,
                    value: o.vertices.len() as f64,
                    allowed: "at least 3",
                });
            }
            for (i, v) in o.vertices.iter().enumerate() {
                finite3("object.vertices", i, &[v[0], v[1], 0.0])?;
            }
            if !(o.top_z.is_finite() && o.top_z > 0.0 && o.top_z < 10.0) {
                return Err(SceneError { field: "object.top_z", index: 0, value: o.top_z, allowed: "in (0, 10) m" });
            }
        }
        for (i, d) in self.object_markers.iter().enumerate() {
            finite3("object_markers.centre", i, &d.centre)?;
            radius("object_markers.radius", i, d.radius)?;
        }
        for (i, d) in self.pusher_markers.iter().enumerate() {
            finite3("pusher_markers.centre", i, &d.centre)?;
            radius("pusher_markers.radius", i, d.radius)?;
        }
        if let Some(d) = &self.demonstrator_marker {
            finite3("demonstrator_marker.centre", 0, &d.centre)?;
            radius("demonstrator_marker.radius", 0, d.radius)?;
        }
        for (i, c) in self.occluders.iter().enumerate() {
            finite3("occluders.a", i, &c.a)?;
            finite3("occluders.b", i, &c.b)?;
            radius("occluders.radius", i, c.radius)?;
        }
        Ok(())
    }

    /// The terms of this scene's ray tests that depend only on the rays'
    /// origin `o`, for [`SceneView::first_hit_from`] and
    /// [`SceneView::first_solid_hit_from`].
    pub fn seen_from(&self, o: [f64; 3]) -> RayOrigin {
        let mut occluders = heapless::Vec::new();
        for c in &self.occluders {
            let _ = occluders.push(CapsuleFrom::new(o, &c.a, &c.b, c.radius));
        }
        RayOrigin { o, occluders }
    }

    /// The first solid surface (table, object, occluders; not the flat discs)
    /// along a ray with a unit direction.
    pub fn first_solid_hit(&self, ray: &Ray) -> Hit {
        self.first_solid_hit_raw([ray.origin.x, ray.origin.y, ray.origin.z], [ray.dir.x, ray.dir.y, ray.dir.z])
    }

    /// [`SceneView::first_solid_hit`] on plain arrays.
    pub fn first_solid_hit_raw(&self, o: [f64; 3], d: [f64; 3]) -> Hit {
        self.first_solid_hit_from(&self.seen_from(o), d)
    }

    /// [`SceneView::first_solid_hit_raw`] for a ray from the origin of
    /// `from` (this scene's [`SceneView::seen_from`]): the renderer's hot
    /// path, scalar code, fast even in unoptimized builds.
    #[inline]
    pub fn first_solid_hit_from(&self, from: &RayOrigin, d: [f64; 3]) -> Hit {
        let o = from.o;
        let mut best = Hit { t: f64::INFINITY, surface: Surface::Background, normal: [0.0, 0.0, 1.0] };
        let plane = |z: f64| -> Option<f64> {
            if d[2].abs() < 1e-12 {
                return None;
            }
            let t = (z - o[2]) / d[2];
            (t > 0.0).then_some(t)
        };
        // Table plane z = 0.
        let t_table = plane(0.0);
        if let Some(t) = t_table {
            let (x, y) = (o[0] + t * d[0], o[1] + t * d[1]);
            let tb = &self.table;
            if x >= tb.x[0] && x <= tb.x[1] && y >= tb.y[0] && y <= tb.y[1] {
                best.t = t;
                best.surface = if tb.marks.contains(x, y) { Surface::TableMark } else { Surface::Table };
            }
        }
        if let Some(ob) = &self.object {
            if let Some(t_top) = plane(ob.top_z) {
                let top = [o[0] + t_top * d[0], o[1] + t_top * d[1]];
                if point_in_polygon(&ob.vertices, top[0], top[1]) {
                    if t_top < best.t {
                        best.t = t_top;
                        best.surface = Surface::ObjectTop;
                    }
                } else if let Some(t0) = t_table {
                    // The ray passes the top plane outside the polygon; it hits
                    // a side face where its path down to z = 0 first crosses
                    // the polygon's boundary.
                    let bottom = [o[0] + t0 * d[0], o[1] + t0 * d[1]];
                    if let Some(s) = first_crossing(&ob.vertices, top, bottom) {
                        let t = t_top + s * (t0 - t_top);
                        if t < best.t {
                            best.t = t;
                            best.surface = Surface::ObjectSide;
                        }
                    }
                }
            }
        }
        for (i, c) in from.occluders.iter().enumerate() {
            if let Some((t, n)) = c.hit(d) {
                if t < best.t {
                    best = Hit { t, surface: Surface::Occluder(i as u8), normal: n };
                }
            }
        }
        best
    }

    /// The first surface along a ray, discs included: a disc is drawn where
    /// the ray reaches its plane inside its radius no farther than 0.1 mm
    /// behind the first solid surface (so markers lying on the object top show).
    pub fn first_hit(&self, ray: &Ray) -> Hit {
        self.first_hit_raw([ray.origin.x, ray.origin.y, ray.origin.z], [ray.dir.x, ray.dir.y, ray.dir.z])
    }

    /// [`SceneView::first_hit`] on plain arrays.
    pub fn first_hit_raw(&self, o: [f64; 3], d: [f64; 3]) -> Hit {
        self.first_hit_from(&self.seen_from(o), d)
    }

    /// [`SceneView::first_hit_raw`] for a ray from the origin of `from`
    /// (this scene's [`SceneView::seen_from`]).
    #[inline]
    pub fn first_hit_from(&self, from: &RayOrigin, d: [f64; 3]) -> Hit {
        let o = from.o;
        let mut hit = self.first_solid_hit_from(from, d);
        let disc = |m: &DiscMarker, s: Surface, hit: &mut Hit| {
            if d[2].abs() < 1e-12 {
                return;
            }
            let t = (m.centre[2] - o[2]) / d[2];
            if t > 0.0 && t <= hit.t + 1e-4 {
                let (dx, dy) = (o[0] + t * d[0] - m.centre[0], o[1] + t * d[1] - m.centre[1]);
                if dx * dx + dy * dy <= m.radius * m.radius {
                    *hit = Hit { t, surface: s, normal: [0.0, 0.0, 1.0] };
                }
            }
        };
        for (i, m) in self.object_markers.iter().enumerate() {
            disc(m, Surface::ObjectMarker(i as u8), &mut hit);
        }
        for (i, m) in self.pusher_markers.iter().enumerate() {
            disc(m, Surface::PusherMarker(i as u8), &mut hit);
        }
        if let Some(m) = &self.demonstrator_marker {
            disc(m, Surface::DemonstratorMarker, &mut hit);
        }
        hit
    }

    /// Axis-aligned world bounding boxes (min, max corners) of the dynamic
    /// elements: the object (with its markers), the pusher marker, the
    /// demonstrator's marker and each occluder. `f` is called once per element.
    pub fn for_each_dynamic_box(&self, mut f: impl FnMut(Vector3<f64>, Vector3<f64>, Element)) {
        if let Some(o) = &self.object {
            let mut lo = Vector3::new(f64::INFINITY, f64::INFINITY, 0.0);
            let mut hi = Vector3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, o.top_z);
            for v in &o.vertices {
                lo.x = lo.x.min(v[0]);
                lo.y = lo.y.min(v[1]);
                hi.x = hi.x.max(v[0]);
                hi.y = hi.y.max(v[1]);
            }
            for d in &self.object_markers {
                lo.x = lo.x.min(d.centre[0] - d.radius);
                lo.y = lo.y.min(d.centre[1] - d.radius);
                lo.z = lo.z.min(d.centre[2]);
                hi.x = hi.x.max(d.centre[0] + d.radius);
                hi.y = hi.y.max(d.centre[1] + d.radius);
                hi.z = hi.z.max(d.centre[2]);
            }
            f(lo, hi, Element::Object);
        } else if !self.object_markers.is_empty() {
            let mut lo = Vector3::repeat(f64::INFINITY);
            let mut hi = Vector3::repeat(f64::NEG_INFINITY);
            for d in &self.object_markers {
                let c = Vector3::from(d.centre);
                let r = Vector3::new(d.radius, d.radius, 0.0);
                lo = lo.inf(&(c - r));
                hi = hi.sup(&(c + r));
            }
            f(lo, hi, Element::ObjectMarkers);
        }
        for (i, d) in self.pusher_markers.iter().enumerate() {
            let c = Vector3::from(d.centre);
            let r = Vector3::new(d.radius, d.radius, 0.0);
            f(c - r, c + r, Element::PusherMarker(i as u8));
        }
        if let Some(d) = &self.demonstrator_marker {
            let c = Vector3::from(d.centre);
            let r = Vector3::new(d.radius, d.radius, 0.0);
            f(c - r, c + r, Element::DemonstratorMarker);
        }
        for (i, c) in self.occluders.iter().enumerate() {
            let (a, b) = (Vector3::from(c.a), Vector3::from(c.b));
            let r = Vector3::repeat(c.radius);
            f(a.inf(&b) - r, a.sup(&b) + r, Element::Occluder(i as u8));
        }
    }

    /// Adds one dynamic element of `from` to this scene (the renderer builds
    /// per-rectangle scenes holding only the elements that can appear there).
    pub fn add_element(&mut self, from: &SceneView, e: Element) {
        match e {
            Element::Object => {
                self.object = from.object.clone();
                self.object_markers = from.object_markers.clone();
            }
            Element::ObjectMarkers => self.object_markers = from.object_markers.clone(),
            Element::PusherMarker(i) => {
                if let Some(m) = from.pusher_markers.get(i as usize) {
                    let _ = self.pusher_markers.push(*m);
                }
            }
            Element::DemonstratorMarker => self.demonstrator_marker = from.demonstrator_marker,
            Element::Occluder(i) => {
                if let Some(c) = from.occluders.get(i as usize) {
                    let _ = self.occluders.push(*c);
                }
            }
        }
    }
}

/// A dynamic element of a [`SceneView`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Element {
    /// The object with its markers.
    Object,
    /// The object markers when there is no object polygon.
    ObjectMarkers,
    /// Pusher marker `i`.
    PusherMarker(u8),
    /// The demonstrator's stick marker.
    DemonstratorMarker,
    /// Occluder `i`.
    Occluder(u8),
}

/// Smallest parameter s in [0, 1] at which the segment p→q crosses an edge of
/// the polygon, or `None`.
fn first_crossing(poly: &[[f64; 2]], p: [f64; 2], q: [f64; 2]) -> Option<f64> {
    let d = [q[0] - p[0], q[1] - p[1]];
    let mut best: Option<f64> = None;
    let n = poly.len();
    for i in 0..n {
        let a = poly[i];
        let b = poly[(i + 1) % n];
        let e = [b[0] - a[0], b[1] - a[1]];
        let den = d[0] * e[1] - d[1] * e[0];
        if den.abs() < 1e-18 {
            continue;
        }
        let w = [a[0] - p[0], a[1] - p[1]];
        let s = (w[0] * e[1] - w[1] * e[0]) / den;
        let u = (w[0] * d[1] - w[1] * d[0]) / den;
        if (0.0..=1.0).contains(&s) && (0.0..=1.0).contains(&u) && best.is_none_or(|b| s < b) {
            best = Some(s);
        }
    }
    best
}
