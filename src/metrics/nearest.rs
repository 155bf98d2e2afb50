//! Nearest-vertex queries with a `parry3d` bounding-volume hierarchy.
//!
//! One [`NearestVertexIndex`] is built per model, once, in the model frame.
//! Distances are invariant under rigid motions, so a query point given in the
//! camera frame is first mapped into the model frame of the pose whose
//! vertices are searched (`Rᵀ (y - t)`); the same index then serves every
//! estimate of that object.

use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::math::Vector as PVec;
use parry3d_f64::partitioning::{Bvh, BvhBuildStrategy, BvhNode};

use crate::math::Point3;

/// A search structure over the vertices of one model.
#[derive(Clone)]
pub struct NearestVertexIndex {
    points: Vec<PVec>,
    bvh: Bvh,
    coherent_order: Vec<usize>,
}

impl NearestVertexIndex {
    /// Builds the index over `vertices` (model frame). One zero-size box per
    /// vertex; the leaf index is the vertex index.
    pub fn new(vertices: &[Point3]) -> Self {
        let points: Vec<PVec> = vertices.iter().map(|v| PVec::new(v.x, v.y, v.z)).collect();
        let leaves: Vec<Aabb> = points.iter().map(|&p| Aabb::new(p, p)).collect();
        let bvh = Bvh::from_leaves(BvhBuildStrategy::Binned, &leaves);
        let coherent_order = morton_order(vertices);
        NearestVertexIndex {
            points,
            bvh,
            coherent_order,
        }
    }

    /// The vertex indices in Z-order (Morton order of a 2^16 grid over the
    /// bounding box): consecutive vertices are close, so querying the posed
    /// vertices in this order keeps the previous answer a tight hint.
    pub fn coherent_order(&self) -> &[usize] {
        &self.coherent_order
    }

    /// The nearest vertex to `query` (model frame): its distance and index.
    ///
    /// `hints` are vertex indices (at least one); the nearest of them bounds
    /// the search from above (best-first search prunes every box farther than
    /// the best so far). For ADD-S the hints are the query's own vertex, whose
    /// distance is the ADD residual, and the previous query's answer, which is
    /// close when consecutive queries are close. The answer does not depend
    /// on the hints, except which of several equidistant vertices is named.
    pub fn nearest(&self, query: &Point3, hints: &[usize]) -> (f64, usize) {
        let q = PVec::new(query.x, query.y, query.z);
        let (mut best_sq, mut best_index) = (f64::INFINITY, usize::MAX);
        for &h in hints {
            let d = self.points[h].distance_squared(q);
            if d < best_sq {
                (best_sq, best_index) = (d, h);
            }
        }
        if best_sq > 0.0 {
            let found = self.bvh.find_best(
                best_sq,
                |node: &BvhNode, _| {
                    let d = (node.mins() - q).max(q - node.maxs()).max(PVec::ZERO);
                    d.length_squared()
                },
                |leaf, _| Some(self.points[leaf as usize].distance_squared(q)),
            );
            if let Some((leaf, d_sq)) = found {
                (best_sq, best_index) = (d_sq, leaf as usize);
            }
        }
        (best_sq.sqrt(), best_index)
    }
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
    order.sort_by_key(|&i| (code(&vertices[i]), i));
    order
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    #[test]
    fn nearest_distance_equals_brute_force_for_any_hint() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let vertices: Vec<Point3> = (0..2000)
            .map(|_| {
                Point3::new(
                    rng.random_range(-50.0..50.0),
                    rng.random_range(-50.0..50.0),
                    rng.random_range(-20.0..20.0),
                )
            })
            .collect();
        let index = NearestVertexIndex::new(&vertices);
        for _ in 0..500 {
            let q = Point3::new(
                rng.random_range(-80.0..80.0),
                rng.random_range(-80.0..80.0),
                rng.random_range(-80.0..80.0),
            );
            let brute = vertices
                .iter()
                .map(|v| (v - q).norm_squared())
                .fold(f64::INFINITY, f64::min)
                .sqrt();
            let hints = [
                rng.random_range(0..vertices.len()),
                rng.random_range(0..vertices.len()),
            ];
            let (d, i) = index.nearest(&q, &hints);
            assert_eq!(d, brute);
            assert_eq!((vertices[i] - q).norm(), brute);
        }
        assert_eq!(index.nearest(&vertices[3], &[3]), (0.0, 3));
    }
}
