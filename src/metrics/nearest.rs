//! Nearest-vertex queries: a walk on the Delaunay graph of the vertices,
//! with a `parry3d` bounding-volume hierarchy for queries beyond the graph's
//! range.
//!
//! A walk moves from a hinted vertex to ever nearer Delaunay neighbours and
//! stops where none is nearer; that vertex is the nearest, exactly (see
//! `super::delaunay`). Its cost does not grow with the query's distance
//! from the surface, where the hierarchy's does: a query far from the model
//! must rule out every box that reaches nearer than its answer, and the
//! queries of ADD-S on a bad estimate are mostly far.
//!
//! Where the index is kept in a cache, a Voronoi grid answers most
//! queries before any walk: the queries within its reach of the model
//! measure only their cell's list (see `super::voronoi_grid`).
//!
//! One [`NearestVertexIndex`] is built per model, once, in the model frame.
//! Distances are invariant under rigid motions, so a query point given in the
//! camera frame is first mapped into the model frame of the pose whose
//! vertices are searched (`Rᵀ (y - t)`); the same index then serves every
//! estimate of that object.

use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::math::Vector as PVec;
use parry3d_f64::partitioning::{Bvh, BvhBuildStrategy, BvhNode};

use std::sync::OnceLock;

use super::delaunay::{DelaunayGraph, WalkEnd};
use super::voronoi_grid::VoronoiGrid;
use crate::cache::Cache;
use crate::math::Point3;

/// Below this many queries per vertex, the hierarchy alone answers: the
/// Delaunay graph's build takes about 5 us a vertex (LM-O driller), a walk
/// saves about 0.4 us a query (ADD-S at 5,000 points), so the graph pays
/// from about 12 queries a vertex (the `delaunay_graph` and
/// `adds_5000_points` benchmarks); this keeps a margin for models whose
/// walks save less.
const GRAPH_MIN_QUERIES_PER_VERTEX: usize = 25;

/// Queries that [`NearestVertexIndex::nearest_each`] takes through each
/// step together (16 to 256 run alike on LM-O).
const QUERY_BATCH: usize = 64;

/// A search structure over the vertices of one model.
#[derive(Clone)]
pub struct NearestVertexIndex {
    points: Vec<PVec>,
    /// The Delaunay graph; `None` for an index built for few queries, which
    /// the hierarchy answers.
    graph: Option<DelaunayGraph>,
    /// Built at the first query the graph does not answer (all of them
    /// without a graph; beyond a thousand model extents with one).
    bvh: OnceLock<Bvh>,
    coherent_order: Vec<usize>,
    /// The cells' lists, for an index kept in a cache (with the graph).
    grid: Option<VoronoiGrid>,
}

impl NearestVertexIndex {
    /// Builds the index over `vertices` (model frame) for many queries (a
    /// model's, over every estimate of a run): their Delaunay graph, laid
    /// out in Z-order.
    pub fn new(vertices: &[Point3]) -> Self {
        Self::for_queries(vertices, usize::MAX)
    }

    /// Builds the index over `vertices` for about `queries` queries: the
    /// Delaunay graph where they pay for it, the hierarchy alone otherwise
    /// (one frame's drawn points, one pose's ADD-S) and beyond
    /// `DelaunayGraph::MAX_POINTS` vertices. The answers are the same
    /// either way.
    pub fn for_queries(vertices: &[Point3], queries: usize) -> Self {
        Self::for_queries_cached(vertices, queries, &Cache::disabled())
    }

    /// [`Self::for_queries`], the Delaunay graph read from `cache` where it
    /// holds the graph of these vertices, and written to it where it does
    /// not; with a cache folder, the grid of the graph's Voronoi cells too,
    /// which costs more to build than one run of a dataset saves (about 13
    /// us a vertex against 30 ns a query) and so is made only to be kept.
    /// Every answer is the same as that of an index built without a cache.
    pub fn for_queries_cached(vertices: &[Point3], queries: usize, cache: &Cache) -> Self {
        let points: Vec<PVec> = vertices.iter().map(|v| PVec::new(v.x, v.y, v.z)).collect();
        let coherent_order = morton_order(vertices);
        let pays = queries / GRAPH_MIN_QUERIES_PER_VERTEX >= vertices.len();
        let keyed_graph = (pays && vertices.len() <= DelaunayGraph::MAX_POINTS).then(|| {
            let key = DelaunayGraph::cache_key(vertices, &coherent_order);
            let graph =
                DelaunayGraph::cached(vertices, &coherent_order, &key, insertion_order, cache);
            (graph, key)
        });
        let grid = keyed_graph
            .as_ref()
            .filter(|_| cache.dir().is_some())
            .and_then(|(graph, key)| VoronoiGrid::cached(graph, key, cache));
        let graph = keyed_graph.map(|(graph, _)| graph);
        NearestVertexIndex {
            grid,
            graph,
            points,
            bvh: OnceLock::new(),
            coherent_order,
        }
    }

    /// The bounding-volume hierarchy: one zero-size box per vertex, the leaf
    /// index the vertex index.
    fn bvh(&self) -> &Bvh {
        self.bvh.get_or_init(|| {
            let leaves: Vec<Aabb> = self.points.iter().map(|&p| Aabb::new(p, p)).collect();
            Bvh::from_leaves(BvhBuildStrategy::Binned, &leaves)
        })
    }

    /// The vertex indices in Z-order (Morton order of a 2^16 grid over the
    /// bounding box): consecutive vertices are close, so querying the posed
    /// vertices in this order keeps the previous answer a tight hint.
    pub fn coherent_order(&self) -> &[usize] {
        &self.coherent_order
    }

    /// The nearest vertex to `query` (model frame): its distance and index.
    ///
    /// `hints` are vertex indices (at least one); the walk starts from the
    /// nearest of them, so a near hint makes a short walk. For ADD-S the
    /// hints are the query's own vertex, whose distance is the ADD residual,
    /// and the previous query's answer, which is close when consecutive
    /// queries are close. The answer does not depend on the hints, except
    /// which of several equidistant vertices is named (distances are
    /// compared in float64: of two whose squared distances differ only by
    /// rounding, either may be).
    pub fn nearest(&self, query: &Point3, hints: &[usize]) -> (f64, usize) {
        let Some(graph) = &self.graph else {
            let (best_sq, best_index) = self.nearest_hint(query, hints);
            if best_sq == 0.0 {
                return (0.0, best_index);
            }
            return self.search_bvh(query, best_sq, best_index);
        };
        let Some((&first, others)) = hints.split_first() else {
            return self.search_bvh(query, f64::INFINITY, usize::MAX);
        };
        let listed = self.grid.as_ref().and_then(|g| g.nearest(graph, query));
        let nearest = listed.unwrap_or_else(|| {
            let mut start = graph.vertex_of(first);
            let mut start_sq = graph.distance_sq(start, query);
            for &h in others {
                let vertex = graph.vertex_of(h);
                let d = graph.distance_sq(vertex, query);
                if d < start_sq {
                    (start, start_sq) = (vertex, d);
                }
            }
            self.nearest_from(graph, query, start, start_sq)
        });
        let member = graph.nearest_member(nearest, query);
        (
            graph.distance_sq(member, query).sqrt(),
            graph.point_of(member),
        )
    }

    /// The nearest vertex to each query of a stream whose `k`-th query
    /// belongs to the `k`-th vertex of [`Self::coherent_order`]: `found(i,
    /// nearest)` for each vertex `i` and the index of the vertex nearest to
    /// `query(i)`. A query in a listed cell of the grid is answered by
    /// `scan` of its list: [`VoronoiGrid::nearest_of`], or its copy for the
    /// CPU the caller is compiled for ([`VoronoiGrid::nearest_of_avx2`]),
    /// which answers the same. The others walk from the nearer of the
    /// query's own vertex and the previous answer, as [`Self::nearest`]
    /// with those two hints.
    ///
    /// The stream goes in batches of `QUERY_BATCH` queries, each step
    /// over the whole batch before the next: the queries, their cells, their
    /// lists, the nearest of each, then `found`. A query's own steps depend
    /// on each other (a load that gives the next load's address, a chain of
    /// comparisons), but the steps of different queries do not, so the
    /// processor overlaps them; taken one query at a time the search ran
    /// about 1.5 times as long (MegaPose on LM-O, 47 against 31 ns a
    /// query). The steps that find the cells and the lists ask for the
    /// memory the next step reads (a list's bounds, then the list: the grid
    /// is a run's largest structure, mostly outside the core's cache) as
    /// they go, so it arrives while the rest of the batch is worked on:
    /// about 7 % less CPU for a whole run. Always inlined, so that a caller
    /// compiled for more of the CPU (AVX2: `pose_error`'s ADD-S) compiles
    /// the search so too.
    #[inline(always)]
    pub(crate) fn nearest_each(
        &self,
        mut query: impl FnMut(usize) -> Point3,
        mut found: impl FnMut(usize, usize),
        scan: impl Fn(&DelaunayGraph, &[u32], &Point3) -> u32,
    ) {
        let Some(graph) = &self.graph else {
            let mut previous = 0;
            for &i in &self.coherent_order {
                previous = self.nearest(&query(i), &[i, previous]).1;
                found(i, previous);
            }
            return;
        };
        if self.points.is_empty() {
            return;
        }
        let mut previous = graph.vertex_of(0);
        let mut queries = [Point3::origin(); QUERY_BATCH];
        let mut lists: [Option<&[u32]>; QUERY_BATCH] = [None; QUERY_BATCH];
        let mut answers = [0u32; QUERY_BATCH];
        let mut cells = [None; QUERY_BATCH];
        for batch in self.coherent_order.chunks(QUERY_BATCH) {
            for (q, &i) in queries.iter_mut().zip(batch) {
                *q = query(i);
            }
            if let Some(grid) = &self.grid {
                for (cell, q) in cells.iter_mut().zip(&queries[..batch.len()]) {
                    *cell = grid.cell(q);
                    if let Some(c) = *cell {
                        grid.prefetch_list_bounds(c);
                    }
                }
                for (list, cell) in lists.iter_mut().zip(&cells[..batch.len()]) {
                    *list = cell.and_then(|c| grid.list(c));
                    if let Some(list) = list {
                        VoronoiGrid::prefetch_list(list);
                    }
                }
            }
            for (k, &i) in batch.iter().enumerate() {
                let q = &queries[k];
                let nearest = match lists[k] {
                    Some(list) => scan(graph, list, q),
                    None => {
                        let own = graph.vertex_of(i);
                        let (own_sq, previous_sq) =
                            (graph.distance_sq(own, q), graph.distance_sq(previous, q));
                        let (start, start_sq) = if previous_sq < own_sq {
                            (previous, previous_sq)
                        } else {
                            (own, own_sq)
                        };
                        self.nearest_from(graph, q, start, start_sq)
                    }
                };
                answers[k] = nearest;
                previous = nearest;
            }
            for (k, &i) in batch.iter().enumerate() {
                found(
                    i,
                    graph.point_of(graph.nearest_member(answers[k], &queries[k])),
                );
            }
        }
    }

    /// The vertex nearest to `query` by a walk from vertex `start`, at
    /// squared distance `start_sq`; beyond the graph's range, or when
    /// `start_sq` is not finite, the hierarchy decides (keeping `start` when
    /// nothing is nearer).
    fn nearest_from(
        &self,
        graph: &DelaunayGraph,
        query: &Point3,
        start: u32,
        start_sq: f64,
    ) -> u32 {
        let walked = match start_sq {
            0.0 => Some(start),
            d if d.is_finite() => match graph.walk(query, start, start_sq) {
                WalkEnd::Nearest(vertex) => Some(vertex),
                WalkEnd::OutOfRange => None,
            },
            _ => None,
        };
        walked.unwrap_or_else(|| {
            graph.vertex_of(self.search_bvh(query, start_sq, graph.point_of(start)).1)
        })
    }

    /// The nearest vertex to `query` found by the bounding-volume hierarchy
    /// alone, the search the walk replaced (for the benchmark that compares
    /// them).
    pub fn nearest_by_bvh(&self, query: &Point3, hints: &[usize]) -> (f64, usize) {
        let (best_sq, best_index) = self.nearest_hint(query, hints);
        if best_sq == 0.0 {
            return (0.0, best_index);
        }
        self.search_bvh(query, best_sq, best_index)
    }

    /// The nearest of the hinted vertices: its squared distance and index.
    fn nearest_hint(&self, query: &Point3, hints: &[usize]) -> (f64, usize) {
        let q = PVec::new(query.x, query.y, query.z);
        let (mut best_sq, mut best_index) = (f64::INFINITY, usize::MAX);
        for &h in hints {
            let d = self.points[h].distance_squared(q);
            if d < best_sq {
                (best_sq, best_index) = (d, h);
            }
        }
        (best_sq, best_index)
    }

    /// Best-first search of the hierarchy, bounded by the vertex found so
    /// far (every box farther is pruned): the nearest vertex's distance and
    /// index.
    fn search_bvh(&self, query: &Point3, best_sq: f64, best_index: usize) -> (f64, usize) {
        let q = PVec::new(query.x, query.y, query.z);
        let found = self.bvh().find_best(
            best_sq,
            |node: &BvhNode, _| {
                let d = (node.mins() - q).max(q - node.maxs()).max(PVec::ZERO);
                d.length_squared()
            },
            |leaf, _| Some(self.points[leaf as usize].distance_squared(q)),
        );
        match found {
            Some((leaf, d_sq)) => (d_sq.sqrt(), leaf as usize),
            None => (best_sq.sqrt(), best_index),
        }
    }
}

/// A biased randomised insertion order: rounds of doubling size, each in
/// Z-order, so that the points inserted early spread over the whole model
/// (the triangulation stays well shaped, the cavities small) and each round
/// is spatially coherent (point location stays short). Each vertex's round
/// comes from a hash of its index: the order is the same on every run.
fn insertion_order(coherent_order: &[usize]) -> Vec<usize> {
    let round = |i: usize| {
        let mut h = (i as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
        h = (h ^ (h >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        h = (h ^ (h >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        (h ^ (h >> 31)).leading_zeros()
    };
    let mut order = coherent_order.to_vec();
    order.sort_by_key(|&i| std::cmp::Reverse(round(i)));
    order
}

/// Vertex indices sorted by the Morton code of their cell in a 2^16 grid
/// over the bounding box (ties by index).
fn morton_order(vertices: &[Point3]) -> Vec<usize> {
    let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
    let mut hi = Point3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
    for v in vertices {
        lo = lo.inf(v);
        hi = hi.sup(v);
    }
    let extent = (hi - lo).max().max(f64::MIN_POSITIVE);
    let cell = |c: f64, l: f64| (((c - l) / extent * 65535.0) as u64).min(65535);
    let code = |v: &Point3| {
        let (x, y, z) = (cell(v.x, lo.x), cell(v.y, lo.y), cell(v.z, lo.z));
        let mut m = 0u64;
        for bit in 0..16 {
            m |= ((x >> bit) & 1) << (3 * bit)
                | ((y >> bit) & 1) << (3 * bit + 1)
                | ((z >> bit) & 1) << (3 * bit + 2);
        }
        m
    };
    let mut order: Vec<usize> = (0..vertices.len()).collect();
    order.sort_by_cached_key(|&i| (code(&vertices[i]), i));
    order
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// `n` vertices drawn uniformly in a 100 x 100 x 40 box.
    fn random_vertices(rng: &mut impl RngExt, n: usize) -> Vec<Point3> {
        (0..n)
            .map(|_| {
                Point3::new(
                    rng.random_range(-50.0..50.0),
                    rng.random_range(-50.0..50.0),
                    rng.random_range(-20.0..20.0),
                )
            })
            .collect()
    }

    /// The distance from `q` to the nearest of `vertices`, by brute force.
    fn brute_force_distance(vertices: &[Point3], q: &Point3) -> f64 {
        vertices
            .iter()
            .map(|v| (v - q).norm_squared())
            .fold(f64::INFINITY, f64::min)
            .sqrt()
    }

    #[test]
    fn a_stream_over_no_vertices_finds_nothing() {
        let index = NearestVertexIndex::new(&[]);
        let mut found = 0;
        index.nearest_each(
            |_| Point3::origin(),
            |_, _| found += 1,
            VoronoiGrid::nearest_of,
        );
        assert_eq!(found, 0);
    }

    #[test]
    fn a_stream_finds_each_vertex_query_once_and_exactly() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for n in [1, 2, 3, 101] {
            let vertices = random_vertices(&mut rng, n);
            // Each vertex moved, as an estimate moves them.
            let shift = Point3::new(3.0, -2.0, 1.5).coords;
            let query = |i: usize| vertices[i] + shift;
            for index in [
                NearestVertexIndex::new(&vertices),
                NearestVertexIndex::for_queries(&vertices, 1),
            ] {
                let mut answers = vec![Vec::new(); n];
                index.nearest_each(
                    query,
                    |i, nearest| answers[i].push(nearest),
                    VoronoiGrid::nearest_of,
                );
                for (i, answer) in answers.iter().enumerate() {
                    assert_eq!(answer.len(), 1, "vertex {i} of {n}");
                    let found = (vertices[answer[0]] - query(i)).norm();
                    assert_eq!(found, brute_force_distance(&vertices, &query(i)));
                }
            }
        }
    }

    #[test]
    fn an_index_kept_in_a_cache_answers_as_one_built_without() {
        let folder = tempfile::tempdir().unwrap();
        let cache = Cache::at(folder.path());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        // A sampled surface (a sphere of radius 40, about 2 apart) and a
        // few vertices inside, as an eval model.
        let mut vertices: Vec<Point3> = (0..1500)
            .map(|k| {
                let z = 1.0 - 2.0 * (k as f64 + 0.5) / 1500.0;
                let phi = k as f64 * 2.399_963_229_728_653;
                let r = (1.0 - z * z).sqrt();
                40.0 * Point3::new(r * phi.cos(), r * phi.sin(), z)
            })
            .collect();
        vertices.extend(random_vertices(&mut rng, 30).iter().map(|v| v * 0.3));
        let built = NearestVertexIndex::new(&vertices);
        // The first index fills the cache, the second reads it.
        for kept in
            [0, 1].map(|_| NearestVertexIndex::for_queries_cached(&vertices, usize::MAX, &cache))
        {
            assert!(kept.grid.is_some() && built.grid.is_none());
            // Posed as estimates pose them, near and far off.
            for (angle, shift) in [(0.02, 1.0), (0.3, 8.0), (2.0, 60.0), (0.0, 900.0)] {
                let rotation = nalgebra::Rotation3::from_euler_angles(angle, -0.5 * angle, 0.2);
                let query =
                    |i: usize| rotation * vertices[i] + nalgebra::Vector3::new(shift, 0.3, -shift);
                let (mut by_kept, mut by_built) =
                    (vec![0; vertices.len()], vec![0; vertices.len()]);
                let scan = VoronoiGrid::nearest_of;
                kept.nearest_each(query, |i, nearest| by_kept[i] = nearest, scan);
                built.nearest_each(query, |i, nearest| by_built[i] = nearest, scan);
                for i in 0..vertices.len() {
                    let q = query(i);
                    let brute = brute_force_distance(&vertices, &q);
                    assert_eq!((vertices[by_kept[i]] - q).norm(), brute, "query {q}");
                    assert_eq!(kept.nearest(&q, &[i]).0, brute, "query {q}");
                    assert_eq!(by_kept[i], by_built[i], "query {q}");
                }
            }
        }
        let kinds: Vec<_> = std::fs::read_dir(folder.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        assert_eq!(kinds.len(), 2, "{kinds:?}");
    }

    #[test]
    fn nearest_on_a_grid_equals_brute_force() {
        // Degenerate: cospherical vertices everywhere, and equidistant ones.
        let mut vertices = Vec::new();
        for x in 0..12 {
            for y in 0..12 {
                vertices.push(Point3::new(x as f64, y as f64, 0.25 * ((x + y) % 2) as f64));
            }
        }
        let index = NearestVertexIndex::new(&vertices);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for _ in 0..2000 {
            let q = Point3::new(
                rng.random_range(-30.0..40.0),
                rng.random_range(-30.0..40.0),
                rng.random_range(-30.0..30.0),
            );
            let brute = brute_force_distance(&vertices, &q);
            let hint = rng.random_range(0..vertices.len());
            assert_eq!(index.nearest(&q, &[hint]).0, brute);
        }
        // Between a vertex and each near vertex: midway, where the edge is
        // exactly twice the distance (the bound below which a walk reads a
        // neighbour); just past midway, where the other is nearer and its
        // edge just under twice the distance; and at the vertex itself,
        // where the walk reads no neighbour.
        for (i, v) in vertices.iter().enumerate() {
            for u in vertices.iter().filter(|u| (*u - v).norm() < 1.5) {
                for t in [0.5, 0.501, 1e-9] {
                    let q = v + t * (u - v);
                    let brute = brute_force_distance(&vertices, &q);
                    assert_eq!(index.nearest(&q, &[i]).0, brute, "vertex {i}, query {q}");
                }
            }
        }
    }

    #[test]
    fn nearest_distance_equals_brute_force_for_any_hint() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let vertices = random_vertices(&mut rng, 2000);
        let index = NearestVertexIndex::new(&vertices);
        let hierarchy = NearestVertexIndex::for_queries(&vertices, 1);
        assert!(index.graph.is_some() && hierarchy.graph.is_none());
        for _ in 0..500 {
            let q = Point3::new(
                rng.random_range(-80.0..80.0),
                rng.random_range(-80.0..80.0),
                rng.random_range(-80.0..80.0),
            );
            let brute = brute_force_distance(&vertices, &q);
            let hints = [
                rng.random_range(0..vertices.len()),
                rng.random_range(0..vertices.len()),
            ];
            let (d, i) = index.nearest(&q, &hints);
            assert_eq!(d, brute);
            assert_eq!(hierarchy.nearest(&q, &hints).0, brute);
            assert_eq!((vertices[i] - q).norm(), brute);
        }
        assert_eq!(index.nearest(&vertices[3], &[3]), (0.0, 3));
        // Far beyond the graph's range, the hierarchy answers.
        let far = Point3::new(3.0e6, -2.0e6, 1.0e6);
        let brute = brute_force_distance(&vertices, &far);
        assert_eq!(index.nearest(&far, &[0]).0, brute);
        assert_eq!(index.nearest_by_bvh(&far, &[0]).0, brute);
    }
}
