//! What the routes of many pokes on one object pose share ([`RouteCache`]).

use crate::grid_route::{Distances, Exit, FreeGrid};
use std::cell::{OnceCell, RefCell};

/// What [`PokeGeometry::plan_cached`] keeps between pokes planned for one
/// tool and one object pose: the grid of free tip positions of a routing
/// search, the distances over it from where the tool starts and the
/// shortened paths to the grid points routes leave it at: the expensive
/// parts of a route when another tip sweeps the object. A cache asked about
/// another pose is not used.
#[derive(Debug, Default)]
pub struct RouteCache {
    key: Option<[f64; 3]>,
    pub(crate) grid: OnceCell<Option<FreeGrid>>,
    distances: RefCell<Option<([f64; 2], Option<Distances>)>>,
    /// The shortened paths to the grid's exit points, of these distances.
    prefixes: RefCell<Vec<(usize, Vec<[f64; 2]>)>>,
}

impl RouteCache {
    /// An empty cache for the object at `pose`.
    pub fn new(pose: [f64; 3]) -> Self {
        RouteCache { key: Some(pose), ..RouteCache::default() }
    }

    /// The grid route from `from` to `to` around the object at `pose`, on
    /// the grid `build` makes (kept, with the distances from `from`).
    pub(crate) fn route(
        &self,
        pose: [f64; 3],
        from: [f64; 2],
        to: [f64; 2],
        build: impl FnOnce() -> Option<FreeGrid>,
        ok: impl Fn([f64; 2], [f64; 2]) -> bool,
    ) -> Option<Vec<[f64; 2]>> {
        if self.key != Some(pose) {
            return build()?.route(from, to, ok);
        }
        let grid = self.grid.get_or_init(build).as_ref()?;
        let mut kept = self.distances.borrow_mut();
        let mut prefixes = self.prefixes.borrow_mut();
        if kept.as_ref().is_none_or(|(f, _)| *f != from) {
            *kept = Some((from, grid.distances(from, &ok)));
            prefixes.clear();
        }
        let d = kept.as_ref()?.1.as_ref()?;
        let goal = match d.exit(grid, to, &ok)? {
            Exit::Direct => return Some(vec![from, to]),
            Exit::Grid(goal) => goal,
        };
        // Routes that leave the grid at one point share their string pulling
        // up to it (Distances::finish gives the same points as pulling the
        // whole path).
        let k = match prefixes.iter().position(|(g, _)| *g == goal) {
            Some(k) => k,
            None => {
                prefixes.push((goal, d.prefix(grid, goal, &ok)));
                prefixes.len() - 1
            }
        };
        Some(Distances::finish(&prefixes[k].1, to, &ok))
    }
}
