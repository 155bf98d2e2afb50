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
pub struct NearestVertexIndex {
    points: Vec<PVec>,
    bvh: Bvh,
}

impl NearestVertexIndex {
    /// Builds the index over `vertices` (model frame). One zero-size box per
    /// vertex; the leaf index is the vertex index.
    pub fn new(vertices: &[Point3]) -> Self {
        let points: Vec<PVec> = vertices.iter().map(|v| PVec::new(v.x, v.y, v.z)).collect();
        let leaves: Vec<Aabb> = points.iter().map(|&p| Aabb::new(p, p)).collect();
        let bvh = Bvh::from_leaves(BvhBuildStrategy::Binned, &leaves);
        NearestVertexIndex { points, bvh }
    }

    /// Number of indexed vertices.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when no vertex is indexed.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Distance from `query` (model frame) to the nearest vertex.
    ///
    /// `hint` is any vertex index; its distance bounds the search from above
    /// (best-first search prunes every box farther than the best so far). For
    /// ADD-S the hint is the query's own vertex, whose distance is the ADD
    /// residual, so good poses are searched in a few steps. The answer does
    /// not depend on the hint.
    pub fn nearest_distance(&self, query: &Point3, hint: usize) -> f64 {
        let q = PVec::new(query.x, query.y, query.z);
        let hint_sq = self.points[hint].distance_squared(q);
        if hint_sq == 0.0 {
            return 0.0;
        }
        let best = self.bvh.find_best(
            hint_sq.next_up(),
            |node: &BvhNode, _| {
                let d = (node.mins() - q).max(q - node.maxs()).max(PVec::ZERO);
                d.length_squared()
            },
            |leaf, _| Some(self.points[leaf as usize].distance_squared(q)),
        );
        best.map_or(hint_sq, |(_, d_sq)| d_sq).sqrt()
    }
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
            let hint = rng.random_range(0..vertices.len());
            assert_eq!(index.nearest_distance(&q, hint), brute);
        }
        assert_eq!(index.nearest_distance(&vertices[3], 3), 0.0);
    }
}
