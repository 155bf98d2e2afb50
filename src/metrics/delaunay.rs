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

use crate::cache::{Cache, Key, Kind, decode_words, encode_words};
use crate::math::Point3;

/// The graphs kept in the cache: bump the version when the build or
/// [`DelaunayGraph::encode`] changes.
const CACHED_GRAPH: Kind = Kind {
    folder: "delaunay",
    version: 1,
};

/// No tetrahedron (outside the far tetrahedron, or a freed slot).
const NONE: u32 = u32::MAX;

/// The Delaunay neighbours of every point of a set.
///
/// Points are numbered internally by their rank in a spatially coherent
/// order (the layout), so that the points and neighbour lists that a run of
/// coherent queries reads lie near each other in memory; the coordinates
/// (24 bytes a point) are kept apart from the lists, small enough to stay
/// in cache. Each point's neighbours are listed nearest first, in blocks of
/// four, so that a walk stops reading a list where its neighbours are too
/// far to be nearer to the query than the point itself.
#[derive(Clone, Debug, PartialEq)]
pub struct DelaunayGraph {
    /// `offsets[k]..offsets[k + 1]` are the blocks of internal point `k`:
    /// block `b` is `neighbours[4 b..4 b + 4]`.
    offsets: Vec<u32>,
    /// Neighbours' internal ids, each point's sorted by edge length (ties
    /// by id) and padded to whole blocks with its last again; ids from the
    /// number of points up are far vertices.
    neighbours: Vec<u32>,
    /// Each block's shortest squared edge length (its first), rounded down.
    reach_sq: Vec<f32>,
    /// The coordinates of each internal id, far vertices last.
    coordinates: Vec<[f64; 3]>,
    /// The internal id of each point's vertex: a point within
    /// [`COINCIDENT`] of one inserted before it has that point's vertex and
    /// is no vertex of its own.
    internal: Vec<u32>,
    /// For each internal id, the next point (internal id) of the same
    /// vertex, `NONE` after the last: the vertex's group of near-coincident
    /// points.
    group_next: Vec<u32>,
    /// The point of each internal id.
    original: Vec<u32>,
    /// Whether any vertex has a group of more than one point.
    grouped: bool,
}

/// A neighbour whose edge is longer than twice the distance from a point to
/// a query is farther from the query than the point (triangle inequality).
/// The walk skips the blocks whose shortest edge is longer than that by
/// this factor on the squared lengths, a margin far above rounding, so that
/// every neighbour skipped is farther in floating point too: the walk ends
/// where a scan of every neighbour ends.
const REACH_MARGIN: f64 = 1.0 + 1e-9;

/// Points nearer than this share one vertex of the graph, as a fraction of
/// the set's extent. Near-coincident points (the seam and pole vertices of
/// a revolved surface, 1e-15 mm apart where sin(pi) is not 0) have Voronoi
/// cells too thin for rounded distances: a walk would stop at one of them,
/// millimetres from the nearest point. Between vertices this far apart,
/// rounding decides only between points equally near to within 1e-15 of
/// the distance; within a vertex's group, [`DelaunayGraph::nearest_member`]
/// measures each point.
const COINCIDENT: f64 = 1e-9;

/// Where a walk ended.
pub enum WalkEnd {
    /// The vertex of the nearest point of the set.
    Nearest(u32),
    /// A far vertex is nearer than the point reached: the query lies beyond
    /// the range the graph certifies.
    OutOfRange,
}

impl DelaunayGraph {
    /// The most points a graph is built over: the build numbers its
    /// tetrahedra (about 6.5 a point) below 2^29.
    pub const MAX_POINTS: usize = 1 << 25;

    /// The Delaunay graph of `points`, numbered internally in `layout` (a
    /// spatially coherent permutation of the indices) and inserted in
    /// `insertion` (a permutation too; see
    /// [`super::nearest::NearestVertexIndex::new`] for the one it takes).
    ///
    /// # Panics
    /// Beyond [`Self::MAX_POINTS`] points.
    pub fn new(points: &[Point3], layout: &[usize], insertion: &[usize]) -> Self {
        let n = points.len();
        assert!(
            n <= Self::MAX_POINTS,
            "{n} points: a graph holds at most 2^25"
        );
        let laid_out: Vec<Point3> = layout.iter().map(|&i| points[i]).collect();
        let mut rank = vec![0u32; n];
        for (k, &i) in layout.iter().enumerate() {
            rank[i] = k as u32;
        }
        let mut triangulation = Triangulation::around(&laid_out);
        let mut internal = rank.clone();
        let mut group_next = vec![NONE; n];
        let mut coincident = CoincidenceGrid::new(&laid_out);
        for &i in insertion {
            let k = rank[i];
            match coincident.vertex_near(&laid_out, k) {
                Some(vertex) => {
                    internal[i] = vertex;
                    group_next[k as usize] = group_next[vertex as usize];
                    group_next[vertex as usize] = k;
                }
                None => triangulation.insert(k),
            }
        }
        // Each tetrahedron's six edges, both ways, bucketed by their first
        // point (a counting sort), then each bucket sorted and deduplicated.
        let live = || {
            triangulation
                .tets
                .iter()
                .filter(|tet| tet.corners[0] != NONE)
                .map(|tet| &tet.corners)
        };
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
        let coordinates: Vec<[f64; 3]> = triangulation
            .coords
            .iter()
            .map(|c| [c.x, c.y, c.z])
            .collect();
        let mut offsets = Vec::with_capacity(n + 1);
        let mut neighbours = Vec::with_capacity(buckets.len() / 2);
        offsets.push(0u32);
        // Each point's neighbours once (`seen[v] == k` once taken), nearest
        // first.
        let mut seen = vec![NONE; n + 4];
        let mut list: Vec<(f64, u32)> = Vec::new();
        for k in 0..n {
            let point = &coordinates[k];
            list.clear();
            for &v in &buckets[counts[k] as usize..counts[k + 1] as usize] {
                if seen[v as usize] != k as u32 {
                    seen[v as usize] = k as u32;
                    list.push((squared_edge(&coordinates[v as usize], point), v));
                }
            }
            list.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            for four in list.chunks(4) {
                for m in 0..4 {
                    neighbours.push(four[m.min(four.len() - 1)].1);
                }
            }
            offsets.push((neighbours.len() / 4) as u32);
        }
        let original = layout.iter().map(|&i| i as u32).collect();
        Self::from_lists(
            coordinates,
            offsets,
            neighbours,
            internal,
            group_next,
            original,
        )
    }

    /// The graph of these lists over `coordinates` (internal ids, far
    /// vertices last), with each block's reach computed from them: what
    /// [`Self::new`] builds and [`Self::decode`] reads.
    fn from_lists(
        coordinates: Vec<[f64; 3]>,
        offsets: Vec<u32>,
        neighbours: Vec<u32>,
        internal: Vec<u32>,
        group_next: Vec<u32>,
        original: Vec<u32>,
    ) -> Self {
        let reach_sq = block_reach(&offsets, &neighbours, &coordinates);
        let grouped = group_next.iter().any(|&next| next != NONE);
        DelaunayGraph {
            grouped,
            coordinates,
            offsets,
            neighbours,
            reach_sq,
            internal,
            group_next,
            original,
        }
    }

    /// [`Self::new`] with the insertion order `insertion(layout)`, read
    /// from `cache` where it holds the graph of these points in this
    /// layout, and written to it where it does not: the same graph either
    /// way. `key` is [`Self::cache_key`] of `points` and `layout` (the
    /// caller keeps it: the graph's grid is keyed by it too).
    pub fn cached(
        points: &[Point3],
        layout: &[usize],
        key: &Key,
        insertion: impl FnOnce(&[usize]) -> Vec<usize>,
        cache: &Cache,
    ) -> Self {
        cache.get_or_make(
            &CACHED_GRAPH,
            key,
            |bytes| Self::decode(bytes, points, layout),
            || Self::new(points, layout, &insertion(layout)),
            Self::encode,
        )
    }

    /// The name of the cache entry of the graph of `points` in `layout`.
    pub fn cache_key(points: &[Point3], layout: &[usize]) -> Key {
        let coordinates: Vec<f64> = points.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
        let layout_ids: Vec<u32> = layout.iter().map(|&i| i as u32).collect();
        Key::builder(&CACHED_GRAPH)
            .f64s(&coordinates)
            .u32s(&layout_ids)
            .finish()
    }

    /// The graph as bytes, little-endian: the number of points and of
    /// blocks (`u64` each), then the offsets, the neighbour lists, each
    /// point's vertex and the groups' links (`u32` each). What the points
    /// and the layout give (coordinates, far vertices, reach) is not
    /// written; [`Self::decode`] takes it from them.
    pub fn encode(&self) -> Vec<u8> {
        encode_words(
            &[self.internal.len() as u64, self.reach_sq.len() as u64],
            &[
                &self.offsets,
                &self.neighbours,
                &self.internal,
                &self.group_next,
            ],
        )
    }

    /// The graph of `points`, laid out in `layout`, that [`Self::encode`]
    /// wrote; `None` where `bytes` are not such a graph: lengths that do
    /// not fit, offsets out of order, neighbours or vertices out of range,
    /// a group that loops, or a list not sorted nearest first. A graph that
    /// passes is one every query can walk without going out of bounds or
    /// round in circles, and whose blocks the walk may skip as it does on a
    /// graph just built; whether its lists are the Delaunay neighbours is
    /// for the caller to vouch for ([`Self::cached`] keys and checksums
    /// them).
    pub fn decode(bytes: &[u8], points: &[Point3], layout: &[usize]) -> Option<Self> {
        let n = points.len();
        if layout.len() != n || n > Self::MAX_POINTS {
            return None;
        }
        let ([_, blocks], [offsets, neighbours, internal, group_next]) =
            decode_words(bytes, |&[points, blocks]| {
                let blocks = usize::try_from(blocks).ok().filter(|&b| b <= 1 << 32)?;
                (points == n as u64).then_some([n + 1, 4 * blocks, n, n])
            })?;
        let ordered = offsets[0] == 0
            && offsets.windows(2).all(|w| w[0] <= w[1])
            && u64::from(offsets[n]) == blocks;
        let in_range = neighbours.iter().all(|&v| (v as usize) < n + 4)
            && internal.iter().all(|&v| (v as usize) < n)
            && group_next.iter().all(|&v| v == NONE || (v as usize) < n);
        if !(ordered && in_range && groups_end(&group_next)) {
            return None;
        }
        let mut original = Vec::with_capacity(n);
        let mut coordinates = Vec::with_capacity(n + 4);
        for &i in layout {
            let p = points.get(i)?;
            original.push(i as u32);
            coordinates.push([p.x, p.y, p.z]);
        }
        coordinates.extend(far_vertices(points));
        let sorted = (0..n).all(|k| {
            let list = &neighbours[4 * offsets[k] as usize..4 * offsets[k + 1] as usize];
            let key = |&v: &u32| (squared_edge(&coordinates[v as usize], &coordinates[k]), v);
            list.windows(2).all(|w| {
                let ((a, u), (b, v)) = (key(&w[0]), key(&w[1]));
                a.total_cmp(&b).then(u.cmp(&v)).is_le()
            })
        });
        if !sorted {
            return None;
        }
        Some(Self::from_lists(
            coordinates,
            offsets,
            neighbours,
            internal,
            group_next,
            original,
        ))
    }

    /// The neighbours of point `i`, as point indices; `None` stands for a
    /// far vertex.
    #[cfg(test)]
    fn neighbours(&self, i: usize) -> impl Iterator<Item = Option<usize>> + '_ {
        let k = self.internal[i] as usize;
        let mut ids = self.neighbours
            [4 * self.offsets[k] as usize..4 * self.offsets[k + 1] as usize]
            .to_vec();
        ids.sort_unstable();
        ids.dedup();
        ids.into_iter()
            .map(|v| self.original.get(v as usize).map(|&i| i as usize))
    }

    /// The point of `vertex`'s group nearest to `q` (internal id; the vertex
    /// itself where it stands alone, or where its points coincide exactly).
    pub fn nearest_member(&self, vertex: u32, q: &Point3) -> u32 {
        if !self.grouped {
            return vertex;
        }
        let (mut best, mut best_sq) = (vertex, self.distance_sq(vertex, q));
        let mut next = self.group_next[vertex as usize];
        while next != NONE {
            let d = self.distance_sq(next, q);
            if d < best_sq {
                (best, best_sq) = (next, d);
            }
            next = self.group_next[next as usize];
        }
        best
    }

    /// The graph's vertex of point `point` (that of the first point
    /// inserted near it, for a near-coincident point).
    #[inline]
    pub fn vertex_of(&self, point: usize) -> u32 {
        self.internal[point]
    }

    /// The point of internal id `vertex`.
    #[inline]
    pub fn point_of(&self, vertex: u32) -> usize {
        self.original[vertex as usize] as usize
    }

    /// The number of points (internal ids `0..count`; far vertices follow).
    #[inline]
    pub fn point_count(&self) -> usize {
        self.internal.len()
    }

    /// The Delaunay neighbours of vertex `vertex` (internal ids, nearest
    /// first, some twice; ids from [`Self::point_count`] up are far
    /// vertices). A point that shares another's vertex has none.
    #[inline]
    pub fn neighbour_ids(&self, vertex: u32) -> &[u32] {
        let k = vertex as usize;
        &self.neighbours[4 * self.offsets[k] as usize..4 * self.offsets[k + 1] as usize]
    }

    /// The coordinates of every internal id.
    #[inline]
    pub fn coordinates(&self) -> &[[f64; 3]] {
        &self.coordinates
    }

    /// The coordinates of internal id `vertex`.
    #[inline]
    pub fn coordinates_of(&self, vertex: u32) -> &[f64; 3] {
        &self.coordinates[vertex as usize]
    }

    /// The squared distance from each vertex to its nearest neighbour,
    /// rounded down to `f32`, for the vertices that have a neighbour in the
    /// set (all, where it has two vertices or more).
    pub fn nearest_edges_sq(&self) -> impl Iterator<Item = f32> + '_ {
        let n = self.internal.len() as u32;
        self.offsets
            .windows(2)
            .filter(move |w| w[1] > w[0] && self.neighbours[4 * w[0] as usize] < n)
            .map(|w| self.reach_sq[w[0] as usize])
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
            let blocks = self.offsets[at] as usize..self.offsets[at + 1] as usize;
            // The nearest neighbour's distance, with four independent
            // minima (no chain of dependent comparisons), over the blocks
            // near enough; then, only when it is nearer, which neighbour
            // that is.
            // (`lesser` rather than `f64::min`: the same answer, a NaN
            // distance never taken, without `min`'s NaN handling in the
            // hottest loop.)
            let lesser = |a: f64, b: f64| if a < b { a } else { b };
            let reach_sq = 4.0 * at_sq * REACH_MARGIN;
            let mut minima = [f64::INFINITY; 4];
            let mut end = blocks.end;
            for b in blocks.clone() {
                // (A NaN distance compares false: every block is read.)
                if f64::from(self.reach_sq[b]) > reach_sq {
                    end = b;
                    break;
                }
                let four = &self.neighbours[4 * b..4 * b + 4];
                for lane in 0..4 {
                    minima[lane] = lesser(distance_sq(four[lane]), minima[lane]);
                }
            }
            let ids = &self.neighbours[4 * blocks.start..4 * end];
            let nearest_sq = lesser(lesser(minima[0], minima[1]), lesser(minima[2], minima[3]));
            // (A NaN query ends here too.)
            if nearest_sq >= at_sq || at_sq.is_nan() {
                return WalkEnd::Nearest(at as u32);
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

/// The largest `f32` not above `x` (a non-negative finite `f64`).
fn rounded_down(x: f64) -> f32 {
    let r = x as f32;
    if f64::from(r) > x { r.next_down() } else { r }
}

/// Each block's shortest squared edge length (its first neighbour's),
/// rounded down, for the lists `offsets` and `neighbours` over
/// `coordinates`.
fn block_reach(offsets: &[u32], neighbours: &[u32], coordinates: &[[f64; 3]]) -> Vec<f32> {
    let mut reach = Vec::with_capacity(neighbours.len() / 4);
    for (k, blocks) in offsets.windows(2).enumerate() {
        for b in blocks[0] as usize..blocks[1] as usize {
            let first = neighbours[4 * b] as usize;
            reach.push(rounded_down(squared_edge(
                &coordinates[first],
                &coordinates[k],
            )));
        }
    }
    reach
}

/// Whether every chain of `group_next` (`NONE` ends one) ends: no point is
/// the next of two, and walking from the points that are no one's next
/// reaches every point (a loop would be out of reach).
fn groups_end(group_next: &[u32]) -> bool {
    let mut is_next = vec![false; group_next.len()];
    for &v in group_next.iter().filter(|&&v| v != NONE) {
        if std::mem::replace(&mut is_next[v as usize], true) {
            return false;
        }
    }
    let mut reached = 0;
    for start in (0..group_next.len()).filter(|&k| !is_next[k]) {
        let mut k = start as u32;
        while k != NONE {
            reached += 1;
            k = group_next[k as usize];
        }
    }
    reached == group_next.len()
}

/// The squared length of the edge from `a` to `b`, as a walk measures it
/// from a query at `b`.
#[inline]
fn squared_edge(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    squared_distance(a, &Point3::new(b[0], b[1], b[2]))
}

/// `|c - q|²`, summed x, y, z (the walk and the hints compare these).
#[inline]
fn squared_distance(c: &[f64; 3], q: &Point3) -> f64 {
    let (dx, dy, dz) = (c[0] - q.x, c[1] - q.y, c[2] - q.z);
    dx * dx + dy * dy + dz * dz
}

/// The four far vertices around `points`: a tetrahedron a thousand times
/// their extent about the centre of their bounding box.
fn far_vertices(points: &[Point3]) -> [[f64; 3]; 4] {
    let (lo, hi) = bounds(points);
    let extent = (0..3).map(|k| hi[k] - lo[k]).fold(1.0, f64::max);
    let c: Vec<f64> = (0..3).map(|k| 0.5 * (lo[k] + hi[k])).collect();
    let r = 1000.0 * extent;
    [
        [1.0, 1.0, 1.0],
        [1.0, -1.0, -1.0],
        [-1.0, 1.0, -1.0],
        [-1.0, -1.0, 1.0],
    ]
    .map(|s| [c[0] + r * s[0], c[1] + r * s[1], c[2] + r * s[2]])
}

/// The corners of the bounding box of `points` (the origin for none).
fn bounds(points: &[Point3]) -> ([f64; 3], [f64; 3]) {
    if points.is_empty() {
        return ([0.0; 3], [0.0; 3]);
    }
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// The points inserted so far, hashed by cells of 64 times the
/// [`COINCIDENT`] radius, to find a near-coincident one (a query reads the
/// neighbouring cells only within the radius of its own cell's border).
struct CoincidenceGrid {
    cell: f64,
    radius: f64,
    /// The last vertex inserted in each cell; `previous` chains the others.
    last: std::collections::HashMap<[i64; 3], u32>,
    previous: Vec<u32>,
}

impl CoincidenceGrid {
    fn new(points: &[Point3]) -> Self {
        let (lo, hi) = bounds(points);
        let extent = (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max);
        let radius = (COINCIDENT * extent).max(f64::MIN_POSITIVE);
        CoincidenceGrid {
            cell: 64.0 * radius,
            radius,
            last: std::collections::HashMap::with_capacity(points.len()),
            previous: vec![NONE; points.len()],
        }
    }

    /// The vertex within the radius of point `k`, if one was inserted;
    /// otherwise `k` becomes a vertex.
    fn vertex_near(&mut self, points: &[Point3], k: u32) -> Option<u32> {
        let p = &points[k as usize];
        let scaled = [p.x, p.y, p.z].map(|c| c / self.cell);
        let key = scaled.map(|c| c.floor() as i64);
        // Per axis, the cells the radius reaches: its own, and the one
        // beyond a border nearer than the radius.
        let reach = self.radius / self.cell;
        let sides = |a: usize| {
            let f = scaled[a] - scaled[a].floor();
            [
                0,
                if f < reach { -1 } else { 0 },
                if f > 1.0 - reach { 1 } else { 0 },
            ]
        };
        let (sx, sy, sz) = (sides(0), sides(1), sides(2));
        let radius_sq = self.radius * self.radius;
        for (ix, &dx) in sx.iter().enumerate() {
            for (iy, &dy) in sy.iter().enumerate() {
                for (iz, &dz) in sz.iter().enumerate() {
                    // (Each cell once: an axis's offset 0 is read at index 0 only.)
                    if (ix > 0 && dx == 0) || (iy > 0 && dy == 0) || (iz > 0 && dz == 0) {
                        continue;
                    }
                    // (Saturating: a key saturates where the cell is tiny
                    // beside the coordinates, a lone point's.)
                    let cell = [
                        key[0].saturating_add(dx),
                        key[1].saturating_add(dy),
                        key[2].saturating_add(dz),
                    ];
                    let mut v = self.last.get(&cell).copied().unwrap_or(NONE);
                    while v != NONE {
                        if (points[v as usize] - p).norm_squared() <= radius_sq {
                            return Some(v);
                        }
                        v = self.previous[v as usize];
                    }
                }
            }
        }
        if let Some(before) = self.last.insert(key, k) {
            self.previous[k as usize] = before;
        }
        None
    }
}

/// A Delaunay tetrahedralisation under construction. Every tetrahedron is
/// positively oriented (`orient3d(a, b, c, d) > 0`).
struct Triangulation {
    /// The points, then the four far vertices.
    coords: Vec<Coord3D<f64>>,
    tets: Vec<Tet>,
    /// Freed tetrahedron slots.
    free: Vec<u32>,
    /// `visited[t] == 2 * insertion` marks the current cavity,
    /// `2 * insertion + 1` the tetrahedra found outside it.
    visited: Vec<u32>,
    insertion: u32,
    /// The last tetrahedron made: where the next point's search starts.
    last: u32,
    /// Scratch buffers of one insertion: the cavity's tetrahedra, and its
    /// boundary faces as (cavity tetrahedron, the corner opposite the face).
    cavity: Vec<u32>,
    boundary: Vec<(u32, usize)>,
}

/// One tetrahedron: its corners and its neighbours.
#[derive(Clone, Copy)]
struct Tet {
    corners: [u32; 4],
    /// Across the face opposite corner `i`: `4 * t + j` for the neighbour
    /// `t`, whose corner `j` is the one off the shared face; `NONE` outside
    /// the far tetrahedron. While a point is inserted, a cavity
    /// tetrahedron's boundary face holds `MADE | t` instead, `t` the new
    /// tetrahedron on it.
    adjacent: [u32; 4],
}

/// Marks a cavity face's new tetrahedron in [`Tet::adjacent`] (links
/// `4 * t + j` stay below it: fewer than 2^29 tetrahedra, which
/// [`DelaunayGraph::MAX_POINTS`] keeps to).
const MADE: u32 = 1 << 31;

/// The link to tetrahedron `t` whose corner `j` is off the shared face.
fn link_to(t: usize, j: usize) -> u32 {
    (4 * t + j) as u32
}

/// A link's tetrahedron and corner (the inverse of [`link_to`]).
fn split(link: u32) -> (usize, usize) {
    ((link >> 2) as usize, (link & 3) as usize)
}

impl Triangulation {
    /// One far tetrahedron around `points`.
    fn around(points: &[Point3]) -> Self {
        let mut coords: Vec<Coord3D<f64>> = points
            .iter()
            .map(|p| Coord3D {
                x: p.x,
                y: p.y,
                z: p.z,
            })
            .collect();
        let n = coords.len() as u32;
        coords.extend(far_vertices(points).map(|[x, y, z]| Coord3D { x, y, z }));
        let mut far = [n, n + 1, n + 2, n + 3];
        let at = |i: u32| coords[i as usize];
        if orient3d(at(far[0]), at(far[1]), at(far[2]), at(far[3])) < 0.0 {
            far.swap(0, 1);
        }
        Triangulation {
            coords,
            tets: vec![Tet {
                corners: far,
                adjacent: [NONE; 4],
            }],
            free: Vec::new(),
            visited: vec![0],
            insertion: 0,
            last: 0,
            cavity: Vec::new(),
            boundary: Vec::new(),
        }
    }

    fn at(&self, i: u32) -> Coord3D<f64> {
        self.coords[i as usize]
    }

    /// The tetrahedron whose closed volume holds point `p`: a visibility
    /// walk from the last one made, which ends in a Delaunay
    /// tetrahedralisation. The face just crossed is not tested again (the
    /// point lies on its inner side).
    fn locate(&self, p: u32) -> usize {
        let q = self.at(p);
        let mut t = self.last as usize;
        let mut entered = 4;
        let mut turn = 0usize;
        'walk: loop {
            let tet = &self.tets[t];
            turn = turn.wrapping_add(1);
            for k in 0..4 {
                let i = (k + turn) & 3;
                if i == entered {
                    continue;
                }
                // The tetrahedron with q for corner i. (Each corner read
                // straight from the coordinates, not through a copy: a
                // copied corner passed on costs a store-forwarding stall.)
                let corner = |m: usize| if m == i { q } else { self.at(tet.corners[m]) };
                if orient3d(corner(0), corner(1), corner(2), corner(3)) < 0.0 {
                    debug_assert_ne!(
                        tet.adjacent[i], NONE,
                        "points lie inside the far tetrahedron"
                    );
                    (t, entered) = split(tet.adjacent[i]);
                    continue 'walk;
                }
            }
            return t;
        }
    }

    /// Whether tetrahedron `t` belongs to the cavity of point `q`, whose
    /// circumsphere holds `q` strictly inside; a tetrahedron newly found in
    /// it joins the queue.
    fn joins_cavity(&mut self, t: usize, q: Coord3D<f64>, inside: u32) -> bool {
        let seen = self.visited[t];
        if seen == inside {
            return true;
        }
        if seen == inside + 1 {
            return false;
        }
        // (The corners read straight from the coordinates: see `locate`.)
        let [a, b, c, d] = self.tets[t].corners;
        if insphere(self.at(a), self.at(b), self.at(c), self.at(d), q) > 0.0 {
            self.visited[t] = inside;
            self.cavity.push(t as u32);
            true
        } else {
            self.visited[t] = inside + 1;
            false
        }
    }

    /// A tetrahedron slot: a freed one, or a new one.
    fn allocate(&mut self) -> u32 {
        self.free.pop().unwrap_or_else(|| {
            self.tets.push(Tet {
                corners: [NONE; 4],
                adjacent: [NONE; 4],
            });
            self.visited.push(0);
            (self.tets.len() - 1) as u32
        })
    }

    /// Inserts point `p`, which coincides with no point inserted before it
    /// (the graph's builder keeps such points out: see [`COINCIDENT`]).
    fn insert(&mut self, p: u32) {
        let start = self.locate(p);
        let q = self.at(p);
        self.insertion += 1;
        let inside = 2 * self.insertion;
        // The cavity: the connected tetrahedra whose circumsphere holds p
        // strictly inside; the one holding p always does.
        self.cavity.clear();
        self.boundary.clear();
        self.cavity.push(start as u32);
        self.visited[start] = inside;
        let mut next = 0;
        while next < self.cavity.len() {
            let t = self.cavity[next] as usize;
            next += 1;
            for i in 0..4 {
                let across = self.tets[t].adjacent[i];
                if across == NONE || !self.joins_cavity(split(across).0, q, inside) {
                    self.boundary.push((t as u32, i));
                }
            }
        }
        // One new tetrahedron per boundary face (the face's tetrahedron with
        // p for the corner off the face), linked to the tetrahedron across;
        // the cavity tetrahedron keeps it in place of that link.
        for face in 0..self.boundary.len() {
            let (old, i) = self.boundary[face];
            let made = self.allocate();
            let old = old as usize;
            // (Only the link needed read, and the new tetrahedron written in
            // place: a load that spans a recent smaller store, as the whole
            // links of `old` after its `MADE` mark, or a local copy after a
            // corner changed in it, waits for the store: a store-forwarding
            // stall.)
            let corners = self.tets[old].corners;
            let across = self.tets[old].adjacent[i];
            let new = &mut self.tets[made as usize];
            new.corners = corners;
            new.corners[i] = p;
            new.adjacent = [NONE; 4];
            new.adjacent[i] = across;
            if across != NONE {
                let (t, j) = split(across);
                self.tets[t].adjacent[j] = link_to(made as usize, i);
            }
            self.tets[old].adjacent[i] = MADE | made;
            self.last = made;
        }
        // The new tetrahedra's faces through p, linked in pairs. The face of
        // the one made on boundary face `i` of `old` that is opposite corner
        // `j` holds p and the edge `e` of the boundary face without corner
        // `j`; its partner is the one made on the next boundary face round
        // `e`, found by turning round `e` through the cavity.
        for &(old, i) in &self.boundary {
            let made = (self.tets[old as usize].adjacent[i] & !MADE) as usize;
            for j in 0..4 {
                if j == i || self.tets[made].adjacent[j] != NONE {
                    continue;
                }
                // In `at`, the face opposite corner `out` is the next round
                // `e`; `keep` is the other corner off `e`.
                let (mut at, mut out, mut keep) = (old as usize, j, i);
                loop {
                    let link = self.tets[at].adjacent[out];
                    if link & MADE != 0 {
                        let partner = (link & !MADE) as usize;
                        self.tets[made].adjacent[j] = link_to(partner, keep);
                        self.tets[partner].adjacent[keep] = link_to(made, j);
                        break;
                    }
                    let held = self.tets[at].corners[keep];
                    let (t, off) = split(link);
                    out = self.tets[t]
                        .corners
                        .iter()
                        .position(|&v| v == held)
                        .expect("neighbours share a face");
                    (at, keep) = (t, off);
                }
            }
        }
        for &old in &self.cavity {
            self.tets[old as usize].corners[0] = NONE;
        }
        self.free.extend_from_slice(&self.cavity);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// Every point's neighbours, and the brute-force test of the Delaunay
    /// property: no inserted point (near-coincident ones share a vertex)
    /// lies strictly inside a tetrahedron's circumsphere.
    fn check_delaunay(points: &[Point3]) {
        let order: Vec<usize> = (0..points.len()).collect();
        let graph = DelaunayGraph::new(points, &order, &order);
        let mut triangulation = Triangulation::around(points);
        let mut grid = CoincidenceGrid::new(points);
        let mut inserted = Vec::new();
        for &i in &order {
            if grid.vertex_near(points, i as u32).is_none() {
                triangulation.insert(i as u32);
                inserted.push(points[i]);
            }
        }
        let coord = |p: &Point3| Coord3D {
            x: p.x,
            y: p.y,
            z: p.z,
        };
        let tets = &triangulation.tets;
        for (t, tet) in tets
            .iter()
            .enumerate()
            .filter(|(_, t)| t.corners[0] != NONE)
        {
            let [a, b, c, d] = tet.corners.map(|v| triangulation.at(v));
            assert!(orient3d(a, b, c, d) > 0.0);
            for p in &inserted {
                assert!(insphere(a, b, c, d, coord(p)) <= 0.0);
            }
            // Each neighbour is live, links back through the same face, and
            // shares exactly that face's three corners.
            for i in 0..4 {
                let link = tet.adjacent[i];
                if link == NONE {
                    continue;
                }
                let (u, j) = split(link);
                let other = &tets[u];
                assert_ne!(other.corners[0], NONE);
                assert_eq!(other.adjacent[j], link_to(t, i));
                assert!(!tet.corners.contains(&other.corners[j]));
                let shared = (0..4).filter(|&m| m != i).map(|m| tet.corners[m]);
                assert!(shared.clone().all(|v| other.corners.contains(&v)));
            }
        }
        for i in 0..points.len() {
            assert!(graph.neighbours(i).count() > 0);
        }
    }

    #[test]
    fn random_points_are_triangulated_delaunay() {
        check_delaunay(&drawn_points(3, 300).0);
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

    #[test]
    fn near_coincident_points_share_a_vertex_and_the_nearest_is_measured() {
        let mut points = Vec::new();
        for x in 0..4 {
            for y in 0..4 {
                points.push(Point3::new(x as f64, y as f64, (x * y) as f64 * 0.1));
            }
        }
        // A seam point 2e-15 from point 5, and one a hair nearer the query.
        points.push(Point3::new(1.0, 1.0 + 2e-15, 0.1));
        points.push(Point3::new(1.0 - 1e-15, 1.0, 0.1));
        let order: Vec<usize> = (0..points.len()).collect();
        let graph = DelaunayGraph::new(&points, &order, &order);
        assert_eq!(graph.vertex_of(16), graph.vertex_of(5));
        assert_eq!(graph.vertex_of(17), graph.vertex_of(5));
        let q = Point3::new(0.5, 1.0, 0.1);
        let member = graph.nearest_member(graph.vertex_of(5), &q);
        assert_eq!(graph.point_of(member), 17);
        check_delaunay(&points);
    }

    /// `n` points drawn in a box, and a coherent layout of them (any
    /// permutation serves).
    fn drawn_points(seed: u64, n: usize) -> (Vec<Point3>, Vec<usize>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let points: Vec<Point3> = (0..n)
            .map(|_| {
                Point3::new(
                    rng.random_range(-40.0..40.0),
                    rng.random_range(-40.0..40.0),
                    rng.random_range(-10.0..10.0),
                )
            })
            .collect();
        let mut layout: Vec<usize> = (0..n).collect();
        layout.sort_by(|&a, &b| points[a].x.total_cmp(&points[b].x));
        (points, layout)
    }

    #[test]
    fn a_cached_graph_is_the_graph_built() {
        let dir = tempfile::tempdir().unwrap();
        let cache = Cache::at(dir.path());
        // With near-coincident points, whose vertices form groups.
        let (mut points, _) = drawn_points(1, 400);
        points.push(points[7] + nalgebra::Vector3::new(1e-13, 0.0, 0.0));
        points.push(points[7]);
        let layout: Vec<usize> = (0..points.len()).rev().collect();
        let built = DelaunayGraph::new(&points, &layout, &layout);
        let same = |l: &[usize]| l.to_vec();
        let key = DelaunayGraph::cache_key(&points, &layout);
        assert_eq!(
            DelaunayGraph::cached(&points, &layout, &key, same, &cache),
            built
        );
        assert_eq!(
            std::fs::read_dir(dir.path().join("delaunay"))
                .unwrap()
                .count(),
            1
        );
        let read = DelaunayGraph::cached(
            &points,
            &layout,
            &key,
            |_| panic!("read, not built"),
            &cache,
        );
        assert_eq!(read, built);
        // Another layout of the same points is another entry.
        let forward: Vec<usize> = (0..points.len()).collect();
        let forward_key = DelaunayGraph::cache_key(&points, &forward);
        assert_ne!(forward_key, key);
        let other = DelaunayGraph::cached(&points, &forward, &forward_key, same, &cache);
        assert_eq!(other, DelaunayGraph::new(&points, &forward, &forward));
        assert_eq!(
            std::fs::read_dir(dir.path().join("delaunay"))
                .unwrap()
                .count(),
            2
        );
    }

    #[test]
    fn decoding_refuses_lists_a_walk_cannot_trust() {
        let (points, layout) = drawn_points(5, 100);
        let graph = DelaunayGraph::new(&points, &layout, &layout);
        let encoded = graph.encode();
        assert_eq!(
            DelaunayGraph::decode(&encoded, &points, &layout).as_ref(),
            Some(&graph)
        );
        let n = points.len();
        let word = |i: usize| 16 + 4 * i;
        let set = |bytes: &mut Vec<u8>, i: usize, v: u32| {
            bytes[word(i)..word(i) + 4].copy_from_slice(&v.to_le_bytes())
        };
        let blocks = ((encoded.len() - 16) / 4 - (n + 1) - 2 * n) / 4;
        let neighbours = n + 1;
        let group_next = neighbours + 4 * blocks + n;
        // A neighbour beyond the far vertices; an offset past the lists; a
        // group that loops; two neighbours out of order; a vertex out of
        // range.
        let mut beyond = encoded.clone();
        set(&mut beyond, neighbours, (n + 4) as u32);
        let mut past = encoded.clone();
        set(&mut past, 1, u32::MAX);
        let mut looped = encoded.clone();
        set(&mut looped, group_next, 0);
        let mut swapped = encoded.clone();
        swapped[word(neighbours)..word(neighbours + 2)].rotate_left(4);
        let mut vertex = encoded.clone();
        set(&mut vertex, neighbours + 4 * blocks, n as u32);
        for bad in [beyond, past, looped, swapped, vertex] {
            assert!(DelaunayGraph::decode(&bad, &points, &layout).is_none());
        }
        // Bytes cut short or too long; another number of points.
        assert!(DelaunayGraph::decode(&encoded[..20], &points, &layout).is_none());
        let mut longer = encoded.clone();
        longer.extend_from_slice(&[0; 4]);
        assert!(DelaunayGraph::decode(&longer, &points, &layout).is_none());
        assert!(DelaunayGraph::decode(&encoded, &points[..99], &layout[..99]).is_none());
    }
}
