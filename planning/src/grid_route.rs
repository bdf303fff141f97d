//! [`grid_route`]: a shortest planar path through a box between obstacles
//! given as predicates (the configuration space of a tool set: the active
//! tip's position is free if no tip of the hand touches the object there).
//!
//! Dijkstra on an 8-connected grid of the box, then shortened by string
//! pulling (from each kept point, as far along the path as a straight,
//! checked segment reaches). Pure and allocation-bounded by the grid size.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Most grid points along one axis.
const MAX_CELLS: usize = 200;

#[derive(PartialEq)]
struct Open(f64, usize);

impl Eq for Open {}

impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        other.0.total_cmp(&self.0).then(self.1.cmp(&other.1))
    }
}

impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// Points from `from` to `to` (both included) inside the box `min`..`max`:
/// the search runs on grid points `cell` apart that are `free`, then the
/// path is shortened with segments that pass `segment_ok`. The first and
/// last legs and every shortcut pass `segment_ok`; a grid leg no shortcut
/// replaces (between neighbouring free points) is kept unchecked, so make
/// `free` keep a margin of about half a cell. `None` if
/// there is no such path (or `from`/`to` are outside the box, or the last
/// leg from the grid to `to` or the first from `from` fails).
///
/// Several searches among the same obstacles: build a [`FreeGrid`] once.
pub fn grid_route(
    min: [f64; 2],
    max: [f64; 2],
    cell: f64,
    from: [f64; 2],
    to: [f64; 2],
    free: impl Fn([f64; 2]) -> bool,
    segment_ok: impl Fn([f64; 2], [f64; 2]) -> bool,
) -> Option<Vec<[f64; 2]>> {
    let grid = FreeGrid::empty(min, max, cell)?;
    if !grid.inside(from) || !grid.inside(to) {
        return None;
    }
    if segment_ok(from, to) {
        return Some(vec![from, to]);
    }
    FreeGrid::new(min, max, cell, free)?.route(from, to, segment_ok)
}

/// The free points of a grid over a box: the obstacles of [`grid_route`],
/// evaluated once (the expensive part) for any number of searches.
#[derive(Debug, Clone, PartialEq)]
pub struct FreeGrid {
    min: [f64; 2],
    max: [f64; 2],
    n: [usize; 2],
    open: Vec<bool>,
}

impl FreeGrid {
    /// The grid points `cell` apart over `min`..`max` (at most 200 per
    /// axis), each asked whether it is `free`. `None` for an empty box or a
    /// cell that is not > 0.
    pub fn new(min: [f64; 2], max: [f64; 2], cell: f64, free: impl Fn([f64; 2]) -> bool) -> Option<Self> {
        let mut g = Self::empty(min, max, cell)?;
        g.open = (0..g.n[0] * g.n[1]).map(|i| free(g.at(i))).collect();
        Some(g)
    }

    /// The grid's shape without its points (`None` for a box that is empty
    /// or not finite, or a cell that is not finite and > 0).
    fn empty(min: [f64; 2], max: [f64; 2], cell: f64) -> Option<Self> {
        let finite = min.iter().chain(&max).all(|v| v.is_finite());
        if !(cell > 0.0 && cell.is_finite() && finite) || (0..2).any(|k| !(min[k] < max[k])) {
            return None;
        }
        let n = [0, 1].map(|k| ((max[k] - min[k]) / cell).ceil().min((MAX_CELLS - 1) as f64) as usize + 1);
        Some(FreeGrid { min, max, n, open: Vec::new() })
    }

    fn at(&self, i: usize) -> [f64; 2] {
        let (n, min, max) = (self.n, self.min, self.max);
        let (ix, iy) = (i % n[0], i / n[0]);
        [
            min[0] + (max[0] - min[0]) * ix as f64 / (n[0] - 1).max(1) as f64,
            min[1] + (max[1] - min[1]) * iy as f64 / (n[1] - 1).max(1) as f64,
        ]
    }

    /// [`grid_route`] from `from` to `to` on this grid.
    pub fn route(&self, from: [f64; 2], to: [f64; 2], segment_ok: impl Fn([f64; 2], [f64; 2]) -> bool) -> Option<Vec<[f64; 2]>> {
        if !self.inside(from) || !self.inside(to) {
            return None;
        }
        if segment_ok(from, to) {
            return Some(vec![from, to]);
        }
        // One route: the search stops at the first exit point it reaches.
        let goals: Vec<usize> = self.nearest(to).into_iter().filter(|&i| segment_ok(self.at(i), to)).collect();
        if goals.is_empty() {
            return None;
        }
        let d = self.search(from, &segment_ok, Some(&goals))?;
        let goal = goals.into_iter().filter(|&i| d.cost[i].is_finite()).min_by(|&a, &b| d.cost[a].total_cmp(&d.cost[b]))?;
        Some(Distances::finish(&d.prefix(self, goal, &segment_ok), to, &segment_ok))
    }

    fn inside(&self, p: [f64; 2]) -> bool {
        (0..2).all(|k| p[k] >= self.min[k] - 1e-9 && p[k] <= self.max[k] + 1e-9)
    }

    /// The free grid points nearest `p` (at most 8, nearest first; ties by
    /// index).
    ///
    /// Searched in square rings of cells around `p`'s nearest grid point,
    /// until no point outside the rings can be nearer than the 8th found:
    /// the same points as a scan of the whole grid ([`Self::nearest_by_scan`]),
    /// for a few dozen distances instead of thousands (on the Hoap-3 the
    /// scan was a sixth of the planning time where routes were searched).
    fn nearest(&self, p: [f64; 2]) -> Vec<usize> {
        const K: usize = 8;
        let n = self.n;
        let step = [0, 1].map(|k| (self.max[k] - self.min[k]) / (n[k] - 1).max(1) as f64);
        // p in grid units, and the grid point nearest it.
        let f = [0, 1].map(|k| if step[k] > 0.0 { (p[k] - self.min[k]) / step[k] } else { 0.0 });
        let c = [0, 1].map(|k| f[k].round().clamp(0.0, (n[k] - 1) as f64) as i64);
        let d2 = |i: usize| {
            let q = self.at(i);
            (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)
        };
        let mut best: Vec<(f64, usize)> = Vec::with_capacity(4 * K);
        let take = |ix: i64, iy: i64, best: &mut Vec<(f64, usize)>| {
            if ix >= 0 && iy >= 0 && (ix as usize) < n[0] && (iy as usize) < n[1] {
                let i = iy as usize * n[0] + ix as usize;
                if self.open[i] {
                    best.push((d2(i), i));
                }
            }
        };
        let reach = (n[0].max(n[1])) as i64;
        for r in 0..=reach {
            if r == 0 {
                take(c[0], c[1], &mut best);
            } else {
                for d in -r..=r {
                    take(c[0] + d, c[1] - r, &mut best);
                    take(c[0] + d, c[1] + r, &mut best);
                }
                for d in (-r + 1)..r {
                    take(c[0] - r, c[1] + d, &mut best);
                    take(c[0] + r, c[1] + d, &mut best);
                }
            }
            let by = |a: &(f64, usize), b: &(f64, usize)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
            best.sort_by(by);
            best.truncate(K);
            if best.len() == K {
                // Every point outside ring r lies at least this far from p.
                let outside = [0, 1].map(|k| (r as f64 + 1.0 - (f[k] - c[k] as f64).abs()) * step[k]);
                let bound = outside[0].min(outside[1]);
                if best[K - 1].0.sqrt() < bound {
                    break;
                }
            }
        }
        best.into_iter().map(|(_, i)| i).collect()
    }

    /// [`Self::nearest`] by a scan of every grid point (for the tests).
    #[cfg(test)]
    fn nearest_by_scan(&self, p: [f64; 2]) -> Vec<usize> {
        let d2 = |i: usize| {
            let q = self.at(i);
            (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)
        };
        let mut v: Vec<usize> = (0..self.open.len()).filter(|&i| self.open[i]).collect();
        let by = |a: &usize, b: &usize| d2(*a).total_cmp(&d2(*b)).then(a.cmp(b));
        if v.len() > 8 {
            v.select_nth_unstable_by(7, by);
            v.truncate(8);
        }
        v.sort_by(by);
        v
    }

    /// The shortest distances over the free grid points from `from`
    /// (entering at its nearest free points joined by a checked leg), for
    /// any number of routes from there. `None` if no entry leg passes.
    pub fn distances(&self, from: [f64; 2], segment_ok: impl Fn([f64; 2], [f64; 2]) -> bool) -> Option<Distances> {
        self.search(from, &segment_ok, None)
    }

    /// Dijkstra from `from` over the free points; with `goals`, it stops at
    /// the first goal it reaches (the others may be left unreached).
    fn search(&self, from: [f64; 2], segment_ok: impl Fn([f64; 2], [f64; 2]) -> bool, goals: Option<&[usize]>) -> Option<Distances> {
        if !self.inside(from) {
            return None;
        }
        let n = self.n;
        let total = n[0] * n[1];
        let d = |a: [f64; 2], b: [f64; 2]| ((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1])).sqrt();
        let starts: Vec<usize> = self.nearest(from).into_iter().filter(|&i| segment_ok(from, self.at(i))).collect();
        if starts.is_empty() {
            return None;
        }
        let mut cost = vec![f64::INFINITY; total];
        let mut parent = vec![usize::MAX; total];
        let mut heap = BinaryHeap::new();
        for &s in &starts {
            cost[s] = d(from, self.at(s));
            heap.push(Open(cost[s], s));
        }
        while let Some(Open(c, i)) = heap.pop() {
            if c > cost[i] {
                continue;
            }
            if goals.is_some_and(|g| g.contains(&i)) {
                break;
            }
            let (ix, iy) = ((i % n[0]) as i64, (i / n[0]) as i64);
            for (dx, dy) in [(-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)] {
                let (jx, jy) = (ix + dx, iy + dy);
                if jx < 0 || jy < 0 || jx >= n[0] as i64 || jy >= n[1] as i64 {
                    continue;
                }
                let j = jy as usize * n[0] + jx as usize;
                if !self.open[j] {
                    continue;
                }
                let nc = c + d(self.at(i), self.at(j));
                if nc < cost[j] {
                    cost[j] = nc;
                    parent[j] = i;
                    heap.push(Open(nc, j));
                }
            }
        }
        Some(Distances { from, cost, parent })
    }
}

/// Shortest distances over a [`FreeGrid`] from one point
/// ([`FreeGrid::distances`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Distances {
    from: [f64; 2],
    cost: Vec<f64>,
    parent: Vec<usize>,
}

impl Distances {
    /// The point the distances are from.
    pub fn from(&self) -> [f64; 2] {
        self.from
    }

    /// [`grid_route`] from [`Distances::from`] to `to` on `grid` (the grid
    /// these distances were computed on): the path leaves the grid at the
    /// nearest free point to `to` with a checked leg that is closest to the start.
    pub fn route(&self, grid: &FreeGrid, to: [f64; 2], segment_ok: impl Fn([f64; 2], [f64; 2]) -> bool) -> Option<Vec<[f64; 2]>> {
        match self.exit(grid, to, &segment_ok)? {
            Exit::Direct => Some(vec![self.from, to]),
            Exit::Grid(goal) => Some(Self::finish(&self.prefix(grid, goal, &segment_ok), to, &segment_ok)),
        }
    }

    /// How a route to `to` leaves: straight from [`Distances::from`], or
    /// through the grid point returned (reached, with a checked leg to `to`,
    /// the closest such to the start among the nearest free points).
    /// `None` if neither.
    pub fn exit(&self, grid: &FreeGrid, to: [f64; 2], segment_ok: &impl Fn([f64; 2], [f64; 2]) -> bool) -> Option<Exit> {
        if !grid.inside(to) || self.cost.len() != grid.open.len() {
            return None;
        }
        if segment_ok(self.from, to) {
            return Some(Exit::Direct);
        }
        grid.nearest(to)
            .into_iter()
            .filter(|&i| self.cost[i].is_finite() && segment_ok(grid.at(i), to))
            .min_by(|&a, &b| self.cost[a].total_cmp(&self.cost[b]))
            .map(Exit::Grid)
    }

    /// The shortened path from [`Distances::from`] to the grid point `goal`
    /// (reached): what every route that leaves the grid at `goal` shares
    /// ([`Distances::finish`] adds the last leg). Keep it for such routes.
    pub fn prefix(&self, grid: &FreeGrid, goal: usize, segment_ok: &impl Fn([f64; 2], [f64; 2]) -> bool) -> Vec<[f64; 2]> {
        shorten(&self.grid_path(grid, goal), segment_ok)
    }

    /// [`Distances::from`], then the grid points of the shortest path to `goal`.
    fn grid_path(&self, grid: &FreeGrid, goal: usize) -> Vec<[f64; 2]> {
        let mut i = goal;
        let mut cells = vec![grid.at(i)];
        while self.parent[i] != usize::MAX {
            i = self.parent[i];
            cells.push(grid.at(i));
        }
        cells.push(self.from);
        cells.reverse();
        cells
    }

    /// The route through `prefix` (from [`Distances::prefix`]) on to `to`:
    /// the same points as string pulling the whole grid path to `to`, with
    /// one more checked segment. The pulling is greedy from the start, so
    /// only the prefix's last kept point can reach past its end: straight to
    /// `to` if that segment passes, else through the exit point.
    pub fn finish(prefix: &[[f64; 2]], to: [f64; 2], segment_ok: &impl Fn([f64; 2], [f64; 2]) -> bool) -> Vec<[f64; 2]> {
        let mut out = prefix.to_vec();
        if out.len() >= 2 && segment_ok(out[out.len() - 2], to) {
            out.pop();
        }
        out.push(to);
        out
    }
}

/// Where a route from [`Distances::from`] leaves for its end point ([`Distances::exit`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// A straight, checked segment from the start.
    Direct,
    /// Through this grid point.
    Grid(usize),
}

/// String pulling: from each kept point, the path is followed as long as a
/// checked straight segment from that point reaches the next one; the last
/// point so reached is kept. Linear in the path's length (a grid leg that
/// fails the check is kept as it is).
fn shorten(path: &[[f64; 2]], segment_ok: &impl Fn([f64; 2], [f64; 2]) -> bool) -> Vec<[f64; 2]> {
    let mut out = vec![path[0]];
    let mut i = 0;
    while i + 1 < path.len() {
        let mut next = i + 1;
        while next + 1 < path.len() && segment_ok(path[i], path[next + 1]) {
            next += 1;
        }
        out.push(path[next]);
        i = next;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seg_clear_of_disc(c: [f64; 2], r: f64) -> impl Fn([f64; 2], [f64; 2]) -> bool {
        move |a, b| {
            let e = [b[0] - a[0], b[1] - a[1]];
            let l2 = e[0] * e[0] + e[1] * e[1];
            let t = if l2 > 0.0 { (((c[0] - a[0]) * e[0] + (c[1] - a[1]) * e[1]) / l2).clamp(0.0, 1.0) } else { 0.0 };
            let p = [a[0] + e[0] * t, a[1] + e[1] * t];
            (p[0] - c[0]).hypot(p[1] - c[1]) >= r
        }
    }

    #[test]
    fn the_ring_search_finds_the_same_nearest_free_points_as_a_scan_of_the_grid() {
        // Discs of obstacles, points inside, on the edge and outside the
        // box, coarse and fine grids, and a grid with fewer than 8 free points.
        let mut rng = poke_numeric::SplitMix64::new(7);
        let mut uniform = |lo: f64, hi: f64| rng.uniform(lo, hi);
        let mut compared = 0;
        for (cell, r) in [(0.004, 0.03), (0.01, 0.05), (0.02, 0.12), (0.05, 0.135)] {
            let c = [uniform(-0.05, 0.05), uniform(-0.05, 0.05)];
            let grid = FreeGrid::new([-0.1, -0.1], [0.1, 0.1], cell, |p| (p[0] - c[0]).hypot(p[1] - c[1]) >= r).unwrap();
            for _ in 0..200 {
                let p = [uniform(-0.13, 0.13), uniform(-0.13, 0.13)];
                assert_eq!(grid.nearest(p), grid.nearest_by_scan(p), "cell {cell}, disc {c:?} r {r}, point {p:?}");
                compared += 1;
            }
        }
        let sparse = FreeGrid::new([0.0; 2], [1.0; 2], 0.25, |p| p[0] > 0.9 && p[1] > 0.4).unwrap();
        assert_eq!(sparse.nearest([0.1, 0.1]), sparse.nearest_by_scan([0.1, 0.1]));
        assert_eq!(sparse.nearest([0.1, 0.1]).len(), 3);
        assert_eq!(compared, 800);
    }

    #[test]
    fn goes_around_a_disc_in_few_points_and_every_leg_clears() {
        let (c, r) = ([0.0, 0.0], 0.03);
        let ok = seg_clear_of_disc(c, r);
        let free = |p: [f64; 2]| (p[0] - c[0]).hypot(p[1] - c[1]) >= r + 0.002;
        let path = grid_route([-0.1, -0.1], [0.1, 0.1], 0.005, [-0.08, 0.0], [0.08, 0.01], free, &ok).unwrap();
        assert_eq!(path.first(), Some(&[-0.08, 0.0]));
        assert_eq!(path.last(), Some(&[0.08, 0.01]));
        assert!(path.len() <= 5, "{path:?}");
        for w in path.windows(2) {
            assert!(ok(w[0], w[1]), "leg {w:?} crosses the disc");
        }
        // Near the shortest way around: 2 tangents + an arc, ~0.2 m.
        let len: f64 = path.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum();
        assert!(len < 0.2, "path length {len}");
    }

    #[test]
    fn straight_when_clear_and_none_when_walled_off() {
        let ok = |_: [f64; 2], _: [f64; 2]| true;
        assert_eq!(grid_route([0.0; 2], [1.0; 2], 0.1, [0.1, 0.1], [0.9, 0.9], |_| true, ok).unwrap().len(), 2);
        // A wall at x = 0.5 over the whole box.
        let wall_ok = |a: [f64; 2], b: [f64; 2]| (a[0] < 0.45) == (b[0] < 0.45) && a[0].max(b[0]) < 0.45 || a[0].min(b[0]) > 0.55;
        let free = |p: [f64; 2]| !(0.45..=0.55).contains(&p[0]);
        assert!(grid_route([0.0; 2], [1.0; 2], 0.02, [0.1, 0.1], [0.9, 0.9], free, wall_ok).is_none());
        // Outside the box.
        assert!(grid_route([0.0; 2], [1.0; 2], 0.1, [-0.1, 0.1], [0.9, 0.9], |_| true, ok).is_none());
    }

    #[test]
    fn a_kept_prefix_and_its_last_leg_pull_the_same_string_as_the_whole_path() {
        // Two discs: routes bend around one or both. Reference: string
        // pulling over the whole grid path, to `to` included.
        let (c1, c2, r) = ([0.0, 0.0], [0.06, 0.05], 0.025);
        let (ok1, ok2) = (seg_clear_of_disc(c1, r), seg_clear_of_disc(c2, r));
        let ok = |a: [f64; 2], b: [f64; 2]| ok1(a, b) && ok2(a, b);
        let free = |p: [f64; 2]| (p[0] - c1[0]).hypot(p[1] - c1[1]) >= r + 0.003 && (p[0] - c2[0]).hypot(p[1] - c2[1]) >= r + 0.003;
        let grid = FreeGrid::new([-0.1, -0.1], [0.12, 0.12], 0.005, free).unwrap();
        let from = [-0.08, -0.01];
        let d = grid.distances(from, ok).unwrap();
        let (mut bent, mut compared) = (0, 0);
        for k in 0..120 {
            let (t, rad) = (k as f64 * 0.1047, if k % 2 == 0 { 0.08 } else { 0.09 });
            let to = [0.03 + rad * t.cos(), 0.025 + rad * t.sin()];
            let Some(Exit::Grid(goal)) = d.exit(&grid, to, &ok) else { continue };
            let mut whole = d.grid_path(&grid, goal);
            whole.push(to);
            let reference = shorten(&whole, &ok);
            assert_eq!(d.route(&grid, to, ok).unwrap(), reference, "to {to:?}");
            compared += 1;
            bent += (reference.len() > 3) as usize;
        }
        assert!(compared >= 30 && bent >= 8, "{compared} routes compared, {bent} with more than one bend");
    }
}
