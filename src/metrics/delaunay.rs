//! The Delaunay graph of a point set: for each point, its neighbours in the
//! Delaunay tetrahedralisation, which are the points whose Voronoi cells
//! touch its own.
//!
//! The graph answers nearest-point queries exactly by walking: a point `v` is
//! the nearest to a query `q` exactly when no Delaunay neighbour of `v` is
//! nearer to `q` than `v` (the Voronoi cell of `v` is the intersection of the
//! half-spaces bounded by the bisectors with its neighbours). See
//! [`super::nearest`].
//!
//! The tetrahedralisation is built by Bowyer–Watson insertion (in the order
//! the caller gives),
//! with Shewchuk's exact adaptive predicates (the `robust` crate), so it is
//! a true Delaunay tetrahedralisation for any input, degenerate ones (grids,
//! cospherical points) included. The points are inserted inside four far
//! vertices, a tetrahedron a thousand times the extent of the set; the graph
//! is that of the set with the far vertices, which they join only on its
//! hull. A query far enough away to be nearer to a far vertex than to every
//! point of the set is told so (see [`DelaunayGraph::walk`]).

use robust::{Coord3D, insphere, orient3d};

use crate::math::Point3;

/// No tetrahedron (outside the far tetrahedron, or a freed slot).
const NONE: u32 = u32::MAX;

/// The Delaunay neighbours of every point of a set.
///
/// Points are numbered internally by their rank in the insertion order (a
/// spatially coherent one), so that the points and neighbour lists that a
/// run of coherent queries reads lie near each other in memory; the
/// coordinates (24 bytes a point) are kept apart from the lists, small
/// enough to stay in cache.
#[derive(Clone)]
pub struct DelaunayGraph {
    /// `offsets[k]..offsets[k + 1]` are the neighbours of internal point
    /// `k` in `neighbours`.
    offsets: Vec<u32>,
    /// Neighbours' internal ids; ids from the number of points up are far
    /// vertices.
    neighbours: Vec<u32>,
    /// The coordinates of each internal id, far vertices last.
    coordinates: Vec<[f64; 3]>,
    /// The internal id of each point (a duplicate has that of the first
    /// point with its coordinates: it is no vertex of its own).
    internal: Vec<u32>,
    /// The point of each internal id.
    original: Vec<u32>,
}

/// Where a walk ended.
pub enum WalkEnd {
    /// The vertex of the nearest point of the set and its squared distance.
    Nearest(u32, f64),
    /// A far vertex is nearer than the point reached: the query lies beyond
    /// the range the graph certifies.
    OutOfRange,
}

impl DelaunayGraph {
    /// The Delaunay graph of `points`, numbered internally in `layout` (a
    /// spatially coherent permutation of the indices) and inserted in
    /// `insertion` (a permutation too; see
    /// [`super::nearest::NearestVertexIndex::new`] for the one it takes).
    pub fn new(points: &[Point3], layout: &[usize], insertion: &[usize]) -> Self {
        let n = points.len();
        let laid_out: Vec<Point3> = layout.iter().map(|&i| points[i]).collect();
        let mut rank = vec![0u32; n];
        for (k, &i) in layout.iter().enumerate() {
            rank[i] = k as u32;
        }
        let mut triangulation = Triangulation::around(&laid_out);
        let mut internal = rank.clone();
        for &i in insertion {
            if let Some(same) = triangulation.insert(rank[i]) {
                internal[i] = same;
            }
        }
        // Each tetrahedron's six edges, both ways, bucketed by their first
        // point (a counting sort), then each bucket sorted and deduplicated.
        let live = || triangulation.tets.iter().filter(|tet| tet[0] != NONE);
        let mut counts = vec![0u32; n + 1];
        for tet in live() {
            for &v in tet {
                if (v as usize) < n {
                    counts[v as usize + 1] += 3;
                }
            }
        }
        for k in 0..n {
            counts[k + 1] += counts[k];
        }
        let mut fill = counts.clone();
        let mut buckets = vec![0u32; counts[n] as usize];
        for tet in live() {
            for a in 0..4 {
                let u = tet[a] as usize;
                if u >= n {
                    continue;
                }
                for (b, &v) in tet.iter().enumerate() {
                    if b != a {
                        buckets[fill[u] as usize] = v;
                        fill[u] += 1;
                    }
                }
            }
        }
        let mut offsets = Vec::with_capacity(n + 1);
        let mut neighbours = Vec::with_capacity(buckets.len() / 3);
        offsets.push(0u32);
        // Each point's neighbours once (`seen[v] == k` once taken), in
        // increasing order.
        let mut seen = vec![NONE; n + 4];
        for k in 0..n {
            let first = neighbours.len();
            for &v in &buckets[counts[k] as usize..counts[k + 1] as usize] {
                if seen[v as usize] != k as u32 {
                    seen[v as usize] = k as u32;
                    neighbours.push(v);
                }
            }
            neighbours[first..].sort_unstable();
            offsets.push(neighbours.len() as u32);
        }
        let coords = &triangulation.coords;
        DelaunayGraph {
            coordinates: coords.iter().map(|c| [c.x, c.y, c.z]).collect(),
            offsets,
            neighbours,
            internal,
            original: layout.iter().map(|&i| i as u32).collect(),
        }
    }

    /// The neighbours of point `i`, as point indices; `None` stands for a
    /// far vertex.
    #[cfg(test)]
    fn neighbours(&self, i: usize) -> impl Iterator<Item = Option<usize>> + '_ {
        let k = self.internal[i] as usize;
        self.neighbours[self.offsets[k] as usize..self.offsets[k + 1] as usize]
            .iter()
            .map(|&v| self.original.get(v as usize).map(|&i| i as usize))
    }

    /// The graph's vertex of point `point` (that of the first point with its
    /// coordinates, for a duplicate).
    #[inline]
    pub fn vertex_of(&self, point: usize) -> u32 {
        self.internal[point]
    }

    /// The point of vertex `vertex` (the first, where points coincide).
    #[inline]
    pub fn point_of(&self, vertex: u32) -> usize {
        self.original[vertex as usize] as usize
    }

    /// The squared distance from vertex `vertex` to `q`.
    #[inline]
    pub fn distance_sq(&self, vertex: u32, q: &Point3) -> f64 {
        squared_distance(&self.coordinates[vertex as usize], q)
    }

    /// Walks from vertex `start` (squared distance `start_sq` from `q`) to
    /// ever nearer neighbours until none is nearer: the vertex reached is
    /// the nearest to `q`.
    pub fn walk(&self, q: &Point3, start: u32, start_sq: f64) -> WalkEnd {
        let n = self.internal.len();
        let (mut at, mut at_sq) = (start as usize, start_sq);
        let distance_sq = |v: u32| {
            // SAFETY: every neighbour id is a vertex of the graph, below
            // `coordinates.len()` (`new` builds the lists from the
            // tetrahedra, whose corners are the points and the far vertices,
            // all in `coordinates`).
            squared_distance(unsafe { self.coordinates.get_unchecked(v as usize) }, q)
        };
        loop {
            let ids = &self.neighbours[self.offsets[at] as usize..self.offsets[at + 1] as usize];
            // The nearest neighbour's distance, with four independent
            // minima (no chain of dependent comparisons); then, only when
            // it is nearer, which neighbour that is.
            // (`lesser` rather than `f64::min`: the same answer, a NaN
            // distance never taken, without `min`'s NaN handling in the
            // hottest loop.)
            let lesser = |a: f64, b: f64| if a < b { a } else { b };
            let mut minima = [f64::INFINITY; 4];
            let chunks = ids.chunks_exact(4);
            let rest = chunks.remainder();
            for chunk in chunks {
                for lane in 0..4 {
                    minima[lane] = lesser(distance_sq(chunk[lane]), minima[lane]);
                }
            }
            for (lane, &v) in rest.iter().enumerate() {
                minima[lane] = lesser(distance_sq(v), minima[lane]);
            }
            let nearest_sq = lesser(lesser(minima[0], minima[1]), lesser(minima[2], minima[3]));
            // (A NaN query ends here too.)
            if nearest_sq >= at_sq || at_sq.is_nan() {
                return WalkEnd::Nearest(at as u32, at_sq);
            }
            let next = *ids
                .iter()
                .find(|&&v| distance_sq(v) == nearest_sq)
                .expect("the minimum is one of the distances");
            if next as usize >= n {
                return WalkEnd::OutOfRange;
            }
            (at, at_sq) = (next as usize, nearest_sq);
        }
    }
}

/// `|c - q|²`, summed x, y, z (the walk and the hints compare these).
#[inline]
fn squared_distance(c: &[f64; 3], q: &Point3) -> f64 {
    let (dx, dy, dz) = (c[0] - q.x, c[1] - q.y, c[2] - q.z);
    dx * dx + dy * dy + dz * dz
}

/// A Delaunay tetrahedralisation under construction. Every tetrahedron is
/// positively oriented (`orient3d(a, b, c, d) > 0`); `adjacent[t][i]` is the
/// tetrahedron across the face opposite vertex `i`.
struct Triangulation {
    /// The points, then the four far vertices.
    coords: Vec<Coord3D<f64>>,
    tets: Vec<[u32; 4]>,
    adjacent: Vec<[u32; 4]>,
    /// Freed tetrahedron slots.
    free: Vec<u32>,
    /// `in_cavity[t] == insertion` marks the current cavity; `outside[t]`
    /// marks the tetrahedra found outside it.
    in_cavity: Vec<u32>,
    outside: Vec<u32>,
    insertion: u32,
    /// The last tetrahedron made: where the next point's search starts.
    last: u32,
    /// Scratch buffers of one insertion.
    cavity: Vec<u32>,
    boundary: Vec<Boundary>,
    links: EdgeTable,
}

/// A face of the cavity's boundary: the new tetrahedron it makes with the
/// inserted point, and the tetrahedron across it.
struct Boundary {
    tet: [u32; 4],
    /// Which corner of `tet` is the new point.
    apex: usize,
    across: u32,
}

impl Triangulation {
    /// One far tetrahedron around `points`.
    fn around(points: &[Point3]) -> Self {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in points {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        if points.is_empty() {
            (lo, hi) = ([0.0; 3], [0.0; 3]);
        }
        let extent = (0..3).map(|k| hi[k] - lo[k]).fold(1.0, f64::max);
        let c: Vec<f64> = (0..3).map(|k| 0.5 * (lo[k] + hi[k])).collect();
        let r = 1000.0 * extent;
        let mut coords: Vec<Coord3D<f64>> = points
            .iter()
            .map(|p| Coord3D {
                x: p.x,
                y: p.y,
                z: p.z,
            })
            .collect();
        let n = coords.len() as u32;
        for s in [
            [1.0, 1.0, 1.0],
            [1.0, -1.0, -1.0],
            [-1.0, 1.0, -1.0],
            [-1.0, -1.0, 1.0],
        ] {
            coords.push(Coord3D {
                x: c[0] + r * s[0],
                y: c[1] + r * s[1],
                z: c[2] + r * s[2],
            });
        }
        let mut far = [n, n + 1, n + 2, n + 3];
        let at = |i: u32| coords[i as usize];
        if orient3d(at(far[0]), at(far[1]), at(far[2]), at(far[3])) < 0.0 {
            far.swap(0, 1);
        }
        Triangulation {
            coords,
            tets: vec![far],
            adjacent: vec![[NONE; 4]],
            free: Vec::new(),
            in_cavity: vec![0],
            outside: vec![0],
            insertion: 0,
            last: 0,
            cavity: Vec::new(),
            boundary: Vec::new(),
            links: EdgeTable::default(),
        }
    }

    fn at(&self, i: u32) -> Coord3D<f64> {
        self.coords[i as usize]
    }

    /// The tetrahedron whose closed volume holds point `p`: a visibility
    /// walk from the last one made, which ends in a Delaunay
    /// tetrahedralisation.
    fn locate(&self, p: u32) -> u32 {
        let q = self.at(p);
        let mut t = self.last;
        let mut turn = 0usize;
        'walk: loop {
            let tet = self.tets[t as usize];
            turn = turn.wrapping_add(1);
            for k in 0..4 {
                let i = (k + turn) & 3;
                let mut corners = tet.map(|v| self.at(v));
                corners[i] = q;
                if orient3d(corners[0], corners[1], corners[2], corners[3]) < 0.0 {
                    t = self.adjacent[t as usize][i];
                    debug_assert_ne!(t, NONE, "points lie inside the far tetrahedron");
                    continue 'walk;
                }
            }
            return t;
        }
    }

    /// Whether tetrahedron `t` belongs to the cavity of point `q`, whose
    /// circumsphere holds `q` strictly inside; a tetrahedron newly found in
    /// it joins the queue.
    fn joins_cavity(&mut self, t: u32, q: Coord3D<f64>, mark: u32) -> bool {
        let slot = t as usize;
        if self.in_cavity[slot] == mark {
            return true;
        }
        if self.outside[slot] == mark {
            return false;
        }
        let [a, b, c, d] = self.tets[slot].map(|v| self.at(v));
        if insphere(a, b, c, d, q) > 0.0 {
            self.in_cavity[slot] = mark;
            self.cavity.push(t);
            true
        } else {
            self.outside[slot] = mark;
            false
        }
    }

    /// Inserts point `p`; returns the point it coincides with, if any (then
    /// nothing is inserted).
    fn insert(&mut self, p: u32) -> Option<u32> {
        let start = self.locate(p);
        let q = self.at(p);
        if let Some(&same) = self.tets[start as usize].iter().find(|&&v| {
            let c = self.at(v);
            (c.x, c.y, c.z) == (q.x, q.y, q.z)
        }) {
            return Some(same);
        }
        self.insertion += 1;
        let mark = self.insertion;
        // The cavity: the connected tetrahedra whose circumsphere holds p
        // strictly inside; the one holding p always does.
        self.cavity.clear();
        self.boundary.clear();
        self.cavity.push(start);
        self.in_cavity[start as usize] = mark;
        let mut next = 0;
        while next < self.cavity.len() {
            let t = self.cavity[next];
            next += 1;
            for i in 0..4 {
                let across = self.adjacent[t as usize][i];
                let inside = across != NONE && self.joins_cavity(across, q, mark);
                if !inside {
                    let mut tet = self.tets[t as usize];
                    tet[i] = p;
                    self.boundary.push(Boundary {
                        tet,
                        apex: i,
                        across,
                    });
                }
            }
        }
        self.free.extend_from_slice(&self.cavity);
        for slot in &self.cavity {
            self.tets[*slot as usize][0] = NONE;
        }
        // One new tetrahedron per boundary face, linked to the tetrahedron
        // across the face and, across its faces through p, to each other.
        self.links.reset(3 * self.boundary.len());
        let boundary = std::mem::take(&mut self.boundary);
        for face in &boundary {
            let t = match self.free.pop() {
                Some(t) => t,
                None => {
                    self.tets.push([NONE; 4]);
                    self.adjacent.push([NONE; 4]);
                    self.in_cavity.push(0);
                    self.outside.push(0);
                    (self.tets.len() - 1) as u32
                }
            };
            self.tets[t as usize] = face.tet;
            self.adjacent[t as usize] = [NONE; 4];
            self.adjacent[t as usize][face.apex] = face.across;
            if face.across != NONE {
                // The corner of the tetrahedron across that is not on the face.
                let other = &self.tets[face.across as usize];
                let j = (0..4)
                    .find(|&j| !face.tet.contains(&other[j]))
                    .expect("the tetrahedron across a face has one corner off it");
                self.adjacent[face.across as usize][j] = t;
            }
            for j in 0..4 {
                if j == face.apex {
                    continue;
                }
                // The face opposite corner j holds p and an edge of the
                // boundary face, which one other boundary face shares.
                let mut edge = [NONE; 2];
                let mut k = 0;
                for (m, &v) in face.tet.iter().enumerate() {
                    if m != j && m != face.apex {
                        edge[k] = v;
                        k += 1;
                    }
                }
                let key = (u64::from(edge[0].min(edge[1])) << 32) | u64::from(edge[0].max(edge[1]));
                if let Some((other, jo)) = self.links.pair(key, t, j as u8) {
                    self.adjacent[t as usize][j] = other;
                    self.adjacent[other as usize][jo as usize] = t;
                }
            }
            self.last = t;
        }
        self.boundary = boundary;
        None
    }
}

/// The faces through the new point met so far in one insertion, keyed by
/// the boundary edge they hold: open addressing over a power-of-two table,
/// reused from one insertion to the next.
#[derive(Default)]
struct EdgeTable {
    /// `(key, tetrahedron, corner)`; `key == u64::MAX` for an empty slot.
    slots: Vec<(u64, u32, u8)>,
}

impl EdgeTable {
    /// Empties the table, sized for `entries` faces.
    fn reset(&mut self, entries: usize) {
        let size = (2 * entries).next_power_of_two().max(16);
        self.slots.clear();
        self.slots.resize(size, (u64::MAX, NONE, 0));
    }

    /// Meets face `(tet, corner)` holding edge `key`: the face met before
    /// with the same edge, which it leaves the table, or `None` (then this
    /// face waits in the table for its partner).
    fn pair(&mut self, key: u64, tet: u32, corner: u8) -> Option<(u32, u8)> {
        let mask = self.slots.len() - 1;
        let mut slot = (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40) as usize & mask;
        loop {
            let (k, t, c) = self.slots[slot];
            if k == key {
                // Each edge joins exactly two faces, so the key never comes
                // again in this insertion; the slot keeps a tombstone that
                // later probes pass over.
                self.slots[slot].0 = u64::MAX - 1;
                return Some((t, c));
            }
            if k == u64::MAX {
                self.slots[slot] = (key, tet, corner);
                return None;
            }
            slot = (slot + 1) & mask;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// Every point's neighbours, and the brute-force test of the Delaunay
    /// property: no point lies strictly inside a tetrahedron's circumsphere.
    fn check_delaunay(points: &[Point3]) {
        let order: Vec<usize> = (0..points.len()).collect();
        let graph = DelaunayGraph::new(points, &order, &order);
        let mut triangulation = Triangulation::around(points);
        for &i in &order {
            triangulation.insert(i as u32);
        }
        let coord = |p: &Point3| Coord3D {
            x: p.x,
            y: p.y,
            z: p.z,
        };
        for tet in triangulation.tets.iter().filter(|t| t[0] != NONE) {
            let [a, b, c, d] = tet.map(|v| triangulation.at(v));
            assert!(orient3d(a, b, c, d) > 0.0);
            for p in points {
                assert!(insphere(a, b, c, d, coord(p)) <= 0.0);
            }
        }
        for i in 0..points.len() {
            assert!(graph.neighbours(i).count() > 0);
        }
    }

    #[test]
    fn random_points_are_triangulated_delaunay() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let points: Vec<Point3> = (0..300)
            .map(|_| {
                Point3::new(
                    rng.random_range(-10.0..10.0),
                    rng.random_range(-10.0..10.0),
                    rng.random_range(-3.0..3.0),
                )
            })
            .collect();
        check_delaunay(&points);
    }

    #[test]
    fn a_grid_with_duplicates_is_triangulated_delaunay() {
        // Cospherical and coplanar points everywhere, and repeated points.
        let mut points = Vec::new();
        for x in 0..5 {
            for y in 0..5 {
                for z in 0..3 {
                    points.push(Point3::new(x as f64, y as f64, z as f64));
                }
            }
        }
        points.extend_from_slice(&points.clone()[..10]);
        check_delaunay(&points);
        let order: Vec<usize> = (0..points.len()).collect();
        let reversed: Vec<usize> = order.iter().rev().copied().collect();
        let graph = DelaunayGraph::new(&points, &order, &reversed);
        assert!(graph.neighbours(75 + 3).eq(graph.neighbours(3)));
    }
}
