//! A grid over the space around a model whose cells each list the vertices
//! that may be nearest to a point inside them: every vertex whose Voronoi
//! cell meets the grid cell, and a few more.
//!
//! A query in a listed cell is answered by measuring its list alone. A
//! Delaunay walk must read every neighbour of the vertex it ends at to know
//! that it is the nearest, and most walks take two steps; the grid has done
//! that proof once per cell, so a query measures about 14 vertices (on
//! LM-O's models, whose cells are about 5 mm) instead of about 25, with no
//! step to decide.
//! Building the lists costs about 13 us a vertex, more than a run of LM-O
//! saves, so the grid is made only where the cache keeps it for the next
//! runs (see [`super::nearest::NearestVertexIndex::for_queries_cached`]).
//!
//! A list is found by a search over the Delaunay graph from the vertex
//! nearest to the cell's centre. The Voronoi cells that meet a box are
//! connected through the faces they share inside it, and two Voronoi cells
//! share a face exactly when their vertices are Delaunay neighbours, so the
//! search, which moves only to neighbours that may meet the box, reaches
//! every one. (The graph's four far vertices, a thousand extents away,
//! change no Voronoi cell near the listed cells, which lie within 30
//! extents of the set; they rule nothing out.) A vertex `w` is ruled out
//! where another vertex `u` is nearer than `w` to every point of the box
//! (the difference of their squared distances is affine, least at a
//! corner) by a margin far above rounding, so that every vertex left out is
//! farther in floating point too: the nearest of a list, measured as the
//! walk measures, is the nearest of all.
//!
//! Cells are stored in bricks of 4 x 4 x 4, the bricks in Z-order like the
//! graph's vertices, so that a stream of coherent queries reads nearby
//! memory. Cells whose centre is farther than the reach from every vertex
//! (ten cells, 52 mm on LM-O's models) hold no list: their queries walk.

use rayon::prelude::*;

use super::delaunay::{DelaunayGraph, WalkEnd};
use crate::cache::{Cache, Key, Kind, decode_words, encode_words};
use crate::math::Point3;

/// The grids kept in the cache: bump the version when the build or
/// [`VoronoiGrid::encode`] changes.
const CACHED_GRID: Kind = Kind {
    folder: "voronoi-grid",
    version: 2,
};

/// A cell's edge, in nearest-neighbour distances: the 90th percentile of
/// the distances from the vertices to their nearest neighbours, a quantile
/// that follows the spacing of evenly and unevenly sampled models alike
/// (the median does not: it is 2.0 mm on LM-O's evenly resampled eval
/// models, 90th percentile 2.6 mm, but half the spacing of points drawn at
/// random, 0.8 mm against 1.6 mm on the 5,000 of the `adds_5000_points`
/// benchmark). On LM-O's models (the search of MegaPose's estimates alone,
/// one thread), cells of 3 mm list 6.7 vertices a query but spread the
/// lists over more memory than the caches hold (92 ns a query), 4 mm list
/// 9.8 (78 ns), 5 mm 13.7 (59 ns); the walk takes 87 ns. On the random
/// points, cells of 2 mm take 348 us an ADD-S against the walk's 270 us,
/// cells of 3.2 mm as long as the walk.
const CELL_EDGES: f64 = 2.0;

/// The quantile of the nearest-neighbour distances that [`CELL_EDGES`]
/// multiplies.
const EDGE_QUANTILE: f64 = 0.9;

/// The reach, in cells.
const REACH_CELLS: f64 = 10.0;

/// Cells a side of a brick.
const BRICK: usize = 4;

/// Cells in a brick.
const BRICK_CELLS: usize = BRICK * BRICK * BRICK;

/// The most cells a grid spans, bricks without a list included (their
/// ranks take 4 bytes a brick): a point set far longer than its spacing
/// (a few points strung out over metres) gets no grid.
const MAX_CELLS: usize = 1 << 24;

/// No brick: none of its cells is within reach.
const NO_BRICK: u32 = u32::MAX;

/// Where the grid lies: what the graph's vertices decide, computed again
/// when a grid is read back.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Geometry {
    /// The corner of cell `(0, 0, 0)`.
    origin: [f64; 3],
    /// A cell's edge.
    cell: f64,
    /// Its inverse, and the cells along x, y and z (every brick's
    /// counted): kept so that finding a query's cell takes neither a
    /// division nor a conversion.
    inverse: f64,
    cells: [f64; 3],
    /// How far from the nearest vertex a listed cell's centre may be.
    reach: f64,
    /// Bricks along x, y and z.
    bricks: [usize; 3],
}

impl Geometry {
    /// The geometry of `graph`'s grid; `None` for a graph with no vertex
    /// pair, or one spanning more than [`MAX_CELLS`].
    fn of(graph: &DelaunayGraph) -> Option<Self> {
        let mut nearest_edges: Vec<f32> = graph.nearest_edges_sq().collect();
        if nearest_edges.is_empty() {
            return None;
        }
        let rank = (EDGE_QUANTILE * (nearest_edges.len() - 1) as f64) as usize;
        let (_, &mut edge_sq, _) = nearest_edges.select_nth_unstable_by(rank, f32::total_cmp);
        let cell = CELL_EDGES * f64::from(edge_sq).sqrt();
        let reach = REACH_CELLS * cell;
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for k in 0..graph.point_count() as u32 {
            let c = graph.coordinates_of(k);
            for a in 0..3 {
                lo[a] = lo[a].min(c[a]);
                hi[a] = hi[a].max(c[a]);
            }
        }
        let margin = reach + cell;
        let spans: [f64; 3] = std::array::from_fn(|a| (hi[a] - lo[a] + 2.0 * margin) / cell);
        let cells: f64 = spans.iter().map(|s| s + 1.0 + BRICK as f64).product();
        if !(cell > 0.0 && cells <= MAX_CELLS as f64) {
            return None;
        }
        let bricks = spans.map(|s| (s.ceil() as usize + 1).div_ceil(BRICK));
        Some(Geometry {
            origin: lo.map(|l| l - margin),
            cell,
            inverse: 1.0 / cell,
            cells: bricks.map(|b| (b * BRICK) as f64),
            reach,
            bricks,
        })
    }

    /// The index of brick `b` (x fastest).
    fn brick_index(&self, b: [usize; 3]) -> usize {
        b[0] + self.bricks[0] * (b[1] + self.bricks[1] * b[2])
    }

    /// The centre of cell `local` (`x + 4 (y + 4 z)`) of brick `b`.
    fn centre(&self, b: [usize; 3], local: usize) -> Point3 {
        let within = [
            local % BRICK,
            (local / BRICK) % BRICK,
            local / (BRICK * BRICK),
        ];
        let c: [f64; 3] = std::array::from_fn(|a| {
            self.origin[a] + ((b[a] * BRICK + within[a]) as f64 + 0.5) * self.cell
        });
        Point3::new(c[0], c[1], c[2])
    }
}

/// The grid of one graph and its lists.
#[derive(Clone, Debug, PartialEq)]
pub struct VoronoiGrid {
    geometry: Geometry,
    /// For each brick, its rank among the bricks stored (in Z-order), or
    /// [`NO_BRICK`].
    brick_rank: Vec<u32>,
    /// `starts[c]..starts[c + 1]` in `vertices` is the list of cell
    /// `c = 64 rank + local` (`local = x + 4 (y + 4 z)` within the brick);
    /// an empty list is a cell beyond the reach.
    starts: Vec<u32>,
    /// Internal ids of the graph's vertices.
    vertices: Vec<u32>,
}

impl VoronoiGrid {
    /// The grid of `graph`; `None` where it has none (see `Geometry::of`).
    pub fn new(graph: &DelaunayGraph) -> Option<Self> {
        let geometry = Geometry::of(graph)?;
        let n = graph.point_count();
        let [bx, by, bz] = geometry.bricks;
        let mut order: Vec<[usize; 3]> = (0..bz)
            .flat_map(|z| (0..by).flat_map(move |y| (0..bx).map(move |x| [x, y, z])))
            .collect();
        order.sort_by_cached_key(morton);
        // Bricks in fixed chunks (the lists do not depend on the threads),
        // each chunk's walks started afresh.
        let built: Vec<([usize; 3], Vec<u32>, Vec<u32>)> = order
            .par_chunks(64)
            .map_init(
                || vec![u32::MAX; n],
                |seen, chunk| {
                    let mut previous = graph.vertex_of(graph.point_of(0));
                    let mut bricks = Vec::new();
                    for &b in chunk {
                        let mut lengths = Vec::with_capacity(BRICK_CELLS);
                        let mut lists = Vec::new();
                        for local in 0..BRICK_CELLS {
                            let centre = geometry.centre(b, local);
                            let stamp = (geometry.brick_index(b) * BRICK_CELLS + local) as u32;
                            let before = lists.len();
                            if let Some(nearest) =
                                nearest_within(graph, &centre, previous, geometry.reach)
                            {
                                previous = nearest;
                                let half = 0.5 * geometry.cell;
                                let cell = GridCell {
                                    centre,
                                    half,
                                    nearest,
                                    stamp,
                                };
                                cell.list(graph, seen, &mut lists);
                            }
                            lengths.push((lists.len() - before) as u32);
                        }
                        if !lists.is_empty() {
                            bricks.push((b, lengths, lists));
                        }
                    }
                    bricks
                },
            )
            .flatten()
            .collect();
        let mut brick_rank = vec![NO_BRICK; bx * by * bz];
        let mut starts = Vec::with_capacity(built.len() * BRICK_CELLS + 1);
        let mut vertices = Vec::new();
        starts.push(0);
        for (rank, (b, lengths, lists)) in built.into_iter().enumerate() {
            brick_rank[geometry.brick_index(b)] = rank as u32;
            for length in lengths {
                starts.push(starts.last().unwrap() + length);
            }
            vertices.extend(lists);
        }
        Some(VoronoiGrid {
            geometry,
            brick_rank,
            starts,
            vertices,
        })
    }

    /// [`Self::new`], read from `cache` where it holds the grid of the
    /// graph whose cache key is `graph_key`, and written to it where it
    /// does not.
    pub fn cached(graph: &DelaunayGraph, graph_key: &Key, cache: &Cache) -> Option<Self> {
        let key = Key::builder(&CACHED_GRID).key(graph_key).finish();
        cache.get_or_make(
            &CACHED_GRID,
            &key,
            |bytes| Self::decode(bytes, graph),
            || Self::new(graph),
            |grid| grid.as_ref().map_or_else(Vec::new, Self::encode),
        )
    }

    /// The grid as bytes, little-endian: the number of bricks stored and of
    /// vertices listed (`u64` each), then the bricks' ranks, the starts and
    /// the lists (`u32` each). The geometry is not written: the graph gives
    /// it.
    pub fn encode(&self) -> Vec<u8> {
        let stored = (self.starts.len() - 1) / BRICK_CELLS;
        encode_words(
            &[stored as u64, self.vertices.len() as u64],
            &[&self.brick_rank, &self.starts, &self.vertices],
        )
    }

    /// The grid of `graph` that [`Self::encode`] wrote (`Some(None)` for a
    /// graph that has none, written as no bytes); `None` where `bytes` are
    /// not such a grid: lengths that do not fit, ranks or vertices out of
    /// range, starts out of order. A grid that passes answers every query
    /// without going out of bounds; whether its lists are right is for the
    /// caller to vouch for ([`Self::cached`] keys and checksums them).
    pub fn decode(bytes: &[u8], graph: &DelaunayGraph) -> Option<Option<Self>> {
        let Some(geometry) = Geometry::of(graph) else {
            return bytes.is_empty().then_some(None);
        };
        let bricks: usize = geometry.bricks.iter().product();
        let ([stored, listed], [brick_rank, starts, vertices]) =
            decode_words(bytes, |&[stored, listed]| {
                let stored = usize::try_from(stored).ok().filter(|&s| s <= bricks)?;
                let listed = usize::try_from(listed)
                    .ok()
                    .filter(|&l| l <= u32::MAX as usize)?;
                Some([bricks, stored * BRICK_CELLS + 1, listed])
            })?;
        let n = graph.point_count();
        let sound = brick_rank
            .iter()
            .all(|&r| r == NO_BRICK || u64::from(r) < stored)
            && starts[0] == 0
            && starts.windows(2).all(|w| w[0] <= w[1])
            && starts.last().is_some_and(|&end| u64::from(end) == listed)
            && vertices.iter().all(|&v| (v as usize) < n);
        sound.then_some(Some(VoronoiGrid {
            geometry,
            brick_rank,
            starts,
            vertices,
        }))
    }

    /// The vertices that may be nearest to `q`: its cell's list (never
    /// empty), `None` beyond the reach or for a query that is not finite.
    #[inline(always)]
    pub fn candidates(&self, q: &Point3) -> Option<&[u32]> {
        self.list(self.cell(q)?)
    }

    /// The listed cell holding `q`.
    #[inline(always)]
    pub fn cell(&self, q: &Point3) -> Option<usize> {
        let g = &self.geometry;
        let f = [
            (q.x - g.origin[0]) * g.inverse,
            (q.y - g.origin[1]) * g.inverse,
            (q.z - g.origin[2]) * g.inverse,
        ];
        // (A NaN compares false: it is outside.)
        if !(0..3).all(|a| f[a] >= 0.0 && f[a] < g.cells[a]) {
            return None;
        }
        // SAFETY: each coordinate is in `0..cells`, checked just above, and
        // `cells` is below `MAX_CELLS`: it fits a `u32`.
        let [x, y, z] = f.map(|c| unsafe { c.to_int_unchecked::<u32>() } as usize);
        let rank = self.brick_rank[g.brick_index([x / BRICK, y / BRICK, z / BRICK])];
        if rank == NO_BRICK {
            return None;
        }
        Some(rank as usize * BRICK_CELLS + x % BRICK + BRICK * (y % BRICK + BRICK * (z % BRICK)))
    }

    /// Asks the processor for the bounds of cell `c`'s list, ahead of
    /// [`Self::list`].
    #[inline(always)]
    pub fn prefetch_list_bounds(&self, c: usize) {
        prefetch(self.starts.as_ptr().wrapping_add(c));
    }

    /// Asks the processor for the start of `list`, ahead of reading it.
    #[inline(always)]
    pub fn prefetch_list(list: &[u32]) {
        prefetch(list.as_ptr());
    }

    /// Cell `c`'s list.
    #[inline(always)]
    pub fn list(&self, c: usize) -> Option<&[u32]> {
        let (start, end) = (self.starts[c] as usize, self.starts[c + 1] as usize);
        (end > start).then(|| &self.vertices[start..end])
    }

    /// The vertex of `graph` nearest to `q` (internal id), where `q` lies
    /// in a listed cell: the first of the nearest of its list.
    #[inline]
    pub fn nearest(&self, graph: &DelaunayGraph, q: &Point3) -> Option<u32> {
        Some(Self::nearest_of(graph, self.candidates(q)?, q))
    }

    /// The first of the vertices of `list` (not empty) nearest to `q`.
    #[inline]
    pub fn nearest_of(graph: &DelaunayGraph, list: &[u32], q: &Point3) -> u32 {
        let (mut best, mut best_sq) = (list[0], graph.distance_sq(list[0], q));
        for &v in &list[1..] {
            let d = graph.distance_sq(v, q);
            if d < best_sq {
                (best, best_sq) = (v, d);
            }
        }
        best
    }

    /// [`Self::nearest_of`] four vertices at a time, in AVX2 lanes: the same
    /// vertex, each distance rounded as there (no FMA), the first of the
    /// nearest chosen by position. The scalar loop takes a branch a vertex,
    /// and lists are short and of every length, so its exit was often
    /// mispredicted; here a query takes one each four vertices, the last
    /// four read again where the list ends inside them, and no other
    /// (LM-O's five errors: 7 % less CPU).
    ///
    /// # Panics
    /// On an empty list.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    pub fn nearest_of_avx2(graph: &DelaunayGraph, list: &[u32], q: &Point3) -> u32 {
        use std::arch::x86_64::*;
        let n = list.len();
        let last = n.checked_sub(1).expect("a cell's list is never empty");
        let coordinates = graph.coordinates();
        let (qx, qy, qz) = (
            _mm256_set1_pd(q.x),
            _mm256_set1_pd(q.y),
            _mm256_set1_pd(q.z),
        );
        let mut best = _mm256_set1_pd(f64::INFINITY);
        let mut best_at = _mm256_setzero_pd();
        let mut at_lanes = _mm256_setr_pd(0.0, 1.0, 2.0, 3.0);
        let four = _mm256_set1_pd(4.0);
        let mut at = 0;
        while at < n {
            // SAFETY: `(at + j).min(last)` is below the list's length, and
            // every listed id is a vertex of the graph, whose coordinates
            // hold every vertex (`new` lists the graph's vertices, `decode`
            // refuses ids beyond its points).
            let c: [&[f64; 3]; 4] = std::array::from_fn(|j| unsafe {
                coordinates.get_unchecked(*list.get_unchecked((at + j).min(last)) as usize)
            });
            // SAFETY: each pointer is to a `[f64; 3]`: two values from its
            // start and one at its third are within it.
            let (x, y, z) = unsafe {
                let xy02 = _mm256_insertf128_pd::<1>(
                    _mm256_castpd128_pd256(_mm_loadu_pd(c[0].as_ptr())),
                    _mm_loadu_pd(c[2].as_ptr()),
                );
                let xy13 = _mm256_insertf128_pd::<1>(
                    _mm256_castpd128_pd256(_mm_loadu_pd(c[1].as_ptr())),
                    _mm_loadu_pd(c[3].as_ptr()),
                );
                let z01 = _mm_loadh_pd(_mm_load_sd(&c[0][2]), &c[1][2]);
                let z23 = _mm_loadh_pd(_mm_load_sd(&c[2][2]), &c[3][2]);
                (
                    _mm256_unpacklo_pd(xy02, xy13),
                    _mm256_unpackhi_pd(xy02, xy13),
                    _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(z01), z23),
                )
            };
            let (dx, dy, dz) = (
                _mm256_sub_pd(x, qx),
                _mm256_sub_pd(y, qy),
                _mm256_sub_pd(z, qz),
            );
            let d = _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
                _mm256_mul_pd(dz, dz),
            );
            let better = _mm256_cmp_pd::<_CMP_LT_OQ>(d, best);
            best = _mm256_blendv_pd(best, d, better);
            best_at = _mm256_blendv_pd(best_at, at_lanes, better);
            at_lanes = _mm256_add_pd(at_lanes, four);
            at += 4;
        }
        // The least distance in every lane, then the first position at it.
        let swapped = _mm256_permute_pd::<0b0101>(best);
        let least = _mm256_min_pd(best, swapped);
        let least = _mm256_min_pd(least, _mm256_permute2f128_pd::<1>(least, least));
        let at_least = _mm256_cmp_pd::<_CMP_EQ_OQ>(best, least);
        let positions = _mm256_blendv_pd(_mm256_set1_pd(f64::INFINITY), best_at, at_least);
        let first = _mm256_min_pd(positions, _mm256_permute_pd::<0b0101>(positions));
        let first = _mm256_min_pd(first, _mm256_permute2f128_pd::<1>(first, first));
        // (A whole number below the list's length plus four: the truncation
        // is exact, and no saturation is needed.)
        let position = _mm_cvttsd_si64(_mm256_castpd256_pd128(first)) as usize;
        list[position.min(last)]
    }
}

/// Asks the processor to bring the cache line at `p` in ahead of its use
/// (nothing on targets other than x86-64).
#[inline(always)]
fn prefetch<T>(p: *const T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE is part of every x86-64 target, and a prefetch reads
    // nothing the program sees: any address is allowed.
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(p.cast());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

/// The Morton code of brick `b`.
fn morton(b: &[usize; 3]) -> u64 {
    let mut code = 0u64;
    for bit in 0..21 {
        for (a, &c) in b.iter().enumerate() {
            code |= (((c >> bit) & 1) as u64) << (3 * bit + a);
        }
    }
    code
}

/// The vertex nearest to `q`, walked from `start`, where it lies within
/// `reach`.
fn nearest_within(graph: &DelaunayGraph, q: &Point3, start: u32, reach: f64) -> Option<u32> {
    match graph.walk(q, start, graph.distance_sq(start, q)) {
        WalkEnd::Nearest(v) if graph.distance_sq(v, q) <= reach * reach => Some(v),
        _ => None,
    }
}

/// One cell whose list is being found.
struct GridCell {
    centre: Point3,
    /// Half the edge.
    half: f64,
    /// The vertex nearest to the centre.
    nearest: u32,
    /// The mark of the vertices this cell's search has looked at.
    stamp: u32,
}

impl GridCell {
    /// Appends the vertices that may be nearest to a point of the cell to
    /// `list`, `nearest` first; `seen[v] == stamp` marks those looked at.
    fn list(&self, graph: &DelaunayGraph, seen: &mut [u32], list: &mut Vec<u32>) {
        let n = graph.point_count() as u32;
        // A query's cell is found by rounding: the box is taken wider.
        let half = self.half * (1.0 + 1e-6);
        let relative = |v: u32| {
            let c = graph.coordinates_of(v);
            [
                c[0] - self.centre.x,
                c[1] - self.centre.y,
                c[2] - self.centre.z,
            ]
        };
        let first = list.len();
        seen[self.nearest as usize] = self.stamp;
        list.push(self.nearest);
        let mut next = first;
        while next < list.len() {
            let v = list[next];
            next += 1;
            for &w in graph.neighbour_ids(v) {
                if w >= n || seen[w as usize] == self.stamp {
                    continue;
                }
                seen[w as usize] = self.stamp;
                let w_at = relative(w);
                // Far vertices are no vertex of the set: they rule out
                // nothing.
                let ruled_out = std::iter::once(&self.nearest)
                    .chain(graph.neighbour_ids(w))
                    .filter(|&&u| u < n)
                    .any(|&u| nearer_everywhere(&relative(u), &w_at, half));
                if !ruled_out {
                    list.push(w);
                }
            }
        }
    }
}

/// Whether `u` is nearer than `w` to every point of the cube of half-edge
/// `half` about the origin (both relative to its centre), by a margin far
/// above the rounding of a query's squared distances.
#[inline]
fn nearer_everywhere(u: &[f64; 3], w: &[f64; 3], half: f64) -> bool {
    let norm = |a: &[f64; 3]| a[0] * a[0] + a[1] * a[1] + a[2] * a[2];
    let (nu, nw) = (norm(u), norm(w));
    let spread = (u[0] - w[0]).abs() + (u[1] - w[1]).abs() + (u[2] - w[2]).abs();
    // |y - w|² - |y - u|² = 2 y·(u - w) + |w|² - |u|², least at a corner.
    let least = nw - nu - 2.0 * half * spread;
    least > 1e-9 * (nu + nw + 3.0 * half * half)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// The index of the nearest of `points` to `q` by brute force, and its
    /// squared distance.
    fn brute_force(points: &[Point3], q: &Point3) -> f64 {
        points
            .iter()
            .map(|p| (p - q).norm_squared())
            .fold(f64::INFINITY, f64::min)
    }

    /// The graph of `points` in their own order.
    fn graph_of(points: &[Point3]) -> DelaunayGraph {
        let order: Vec<usize> = (0..points.len()).collect();
        DelaunayGraph::new(points, &order, &order)
    }

    /// Points on a wavy sheet with holes, 2 apart, as an eval model samples
    /// a surface, and a few stray ones.
    fn sheet(rng: &mut impl RngExt) -> Vec<Point3> {
        let mut points = Vec::new();
        for i in 0..30 {
            for j in 0..30 {
                if (i / 6 + j / 6) % 4 == 3 {
                    continue;
                }
                let (x, y) = (2.0 * i as f64, 2.0 * j as f64);
                let z = 5.0 * (0.1 * x).sin() * (0.13 * y).cos();
                points.push(Point3::new(
                    x + rng.random_range(-0.3..0.3),
                    y + rng.random_range(-0.3..0.3),
                    z,
                ));
            }
        }
        for _ in 0..20 {
            points.push(Point3::new(
                rng.random_range(0.0..60.0),
                rng.random_range(0.0..60.0),
                rng.random_range(-20.0..20.0),
            ));
        }
        points
    }

    /// A [`sheet`] drawn from `seed`, its graph and grid, and the generator
    /// after the draw.
    fn sheet_grid(
        seed: u64,
    ) -> (
        rand_chacha::ChaCha8Rng,
        Vec<Point3>,
        DelaunayGraph,
        VoronoiGrid,
    ) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let points = sheet(&mut rng);
        let graph = graph_of(&points);
        let grid = VoronoiGrid::new(&graph).expect("a grid");
        (rng, points, graph, grid)
    }

    #[test]
    fn the_nearest_of_a_cell_list_is_the_nearest_of_all() {
        let (mut rng, points, graph, grid) = sheet_grid(3);
        let (mut listed, mut beyond) = (0, 0);
        for _ in 0..20_000 {
            let q = Point3::new(
                rng.random_range(-60.0..120.0),
                rng.random_range(-60.0..120.0),
                rng.random_range(-70.0..70.0),
            );
            match grid.nearest(&graph, &q) {
                Some(v) => {
                    listed += 1;
                    assert_eq!(graph.distance_sq(v, &q), brute_force(&points, &q), "{q}");
                }
                None => beyond += 1,
            }
        }
        assert!(
            listed > 5_000 && beyond > 1_000,
            "{listed} listed, {beyond} beyond"
        );
        // On cell borders, corners and at the vertices themselves.
        let g = &grid.geometry;
        for p in points.iter().take(200) {
            let corner =
                (0..3).map(|a| ((p[a] - g.origin[a]) / g.cell).round() * g.cell + g.origin[a]);
            let corner: Vec<f64> = corner.collect();
            for q in [
                *p,
                Point3::new(corner[0], corner[1], corner[2]),
                Point3::new(corner[0], p.y, p.z),
            ] {
                let v = grid.nearest(&graph, &q).expect("near the points");
                assert_eq!(graph.distance_sq(v, &q), brute_force(&points, &q), "{q}");
            }
        }
    }

    #[test]
    fn lists_are_short_and_do_not_depend_on_the_threads() {
        let (_, _, graph, grid) = sheet_grid(4);
        let cells = grid.starts.windows(2).filter(|w| w[1] > w[0]).count();
        let mean = grid.vertices.len() as f64 / cells as f64;
        assert!(mean < 20.0, "{mean} vertices a cell");
        let one_thread = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        assert_eq!(one_thread.install(|| VoronoiGrid::new(&graph)), Some(grid));
    }

    #[test]
    fn a_point_set_without_pairs_or_far_too_long_has_no_grid() {
        assert_eq!(VoronoiGrid::new(&graph_of(&[Point3::origin()])), None);
        let strung: Vec<Point3> = (0..4)
            .map(|i| Point3::new(1e6 * (i / 2) as f64, 0.0, 1e-2 * (i % 2) as f64))
            .collect();
        assert_eq!(VoronoiGrid::new(&graph_of(&strung)), None);
    }

    #[test]
    fn a_decoded_grid_is_the_grid_and_bad_bytes_are_refused() {
        let (_, points, graph, grid) = sheet_grid(5);
        let bytes = grid.encode();
        assert_eq!(
            VoronoiGrid::decode(&bytes, &graph),
            Some(Some(grid.clone()))
        );
        let single = graph_of(&[Point3::origin()]);
        assert_eq!(VoronoiGrid::decode(&[], &single), Some(None));
        assert_eq!(VoronoiGrid::decode(&bytes, &single), None);
        let word = |bytes: &mut Vec<u8>, at: usize, value: u32| {
            bytes[16 + 4 * at..20 + 4 * at].copy_from_slice(&value.to_le_bytes());
        };
        let ranks = grid.brick_rank.len();
        let starts = grid.starts.len();
        let mut out_of_range = bytes.clone();
        word(&mut out_of_range, ranks + starts, points.len() as u32);
        let mut bad_rank = bytes.clone();
        word(&mut bad_rank, 0, (starts / BRICK_CELLS) as u32);
        let mut disordered = bytes.clone();
        word(&mut disordered, ranks + 1, u32::MAX - 1);
        for bad in [
            out_of_range,
            bad_rank,
            disordered,
            bytes[..bytes.len() - 4].to_vec(),
            Vec::new(),
        ] {
            assert_eq!(VoronoiGrid::decode(&bad, &graph), None);
        }
    }

    #[test]
    #[cfg(target_arch = "x86_64")]
    fn the_avx2_scan_of_a_list_names_the_scalar_scans_vertex() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        // Points on a lattice of unit spacing, so that many are exactly as
        // far from a lattice query as each other: the first of them in the
        // list's order must be named, as the scalar scan names it.
        let lattice: Vec<Point3> = (0..64)
            .map(|k| Point3::new((k % 4) as f64, ((k / 4) % 4) as f64, (k / 16) as f64))
            .collect();
        let graph = graph_of(&lattice);
        let ids: Vec<u32> = (0..lattice.len()).map(|i| graph.vertex_of(i)).collect();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let (mut scans, mut ties) = (0, 0);
        for _ in 0..2_000 {
            let length = rng.random_range(1..=19);
            let list: Vec<u32> = (0..length)
                .map(|_| ids[rng.random_range(0..ids.len())])
                .collect();
            let q = if rng.random_bool(0.5) {
                Point3::new(
                    rng.random_range(0..4) as f64 + 0.5 * rng.random_range(0..2) as f64,
                    rng.random_range(0..4) as f64,
                    rng.random_range(0..4) as f64 + 0.5,
                )
            } else {
                Point3::new(
                    rng.random_range(-1.0..4.0),
                    rng.random_range(-1.0..4.0),
                    rng.random_range(-1.0..4.0),
                )
            };
            let scalar = VoronoiGrid::nearest_of(&graph, &list, &q);
            // SAFETY: the CPU has AVX2, checked above.
            let lanes = unsafe { VoronoiGrid::nearest_of_avx2(&graph, &list, &q) };
            assert_eq!(lanes, scalar, "{list:?} {q}");
            let best = graph.distance_sq(scalar, &q);
            let tied = list.iter().filter(|&&v| graph.distance_sq(v, &q) == best);
            ties += usize::from(tied.collect::<std::collections::BTreeSet<_>>().len() > 1);
            scans += 1;
        }
        assert!(ties > 200, "{ties} of {scans} scans with a tie");
    }
}
