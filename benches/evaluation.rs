//! Benchmarks: ADD-S through the Delaunay walk (the product's search) and
//! through the Voronoi grid of an index kept in a cache
//! against parry3d's hierarchy alone, a purpose-built kd-tree and brute
//! force at 5,000 model points; the Delaunay graph's build on the LM-O
//! driller against the hierarchy's; and the whole MegaPose LM-O
//! evaluation as `run-eval` makes it (ad, add, adi, mssd, mspd, proj, rete
//! and every score), reading and writing the run directory included; and
//! BOP'24 detection on MegaPose's file and on 20,000 estimates.

use std::path::Path;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Rotation3, Vector3};
use posebench::cache::Cache;
use posebench::math::{Point3, Pose};
use posebench::metrics::nearest::NearestVertexIndex;
use posebench::metrics::pose_error::adds_gt_to_est;
use posebench::progress::Silent;
use posebench::run::{Backend, RunConfig, execute, execute_detection};
use rand::{RngExt, SeedableRng};

/// 5,000 points on an ellipsoid surface (a model-like distribution).
fn model_points() -> Vec<Point3> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    (0..5000)
        .map(|_| {
            let v = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
            .normalize();
            Point3::new(50.0 * v.x, 35.0 * v.y, 25.0 * v.z)
        })
        .collect()
}

fn brute_force_adds(points: &[Point3], est: &Pose, gt: &Pose) -> f64 {
    let posed: Vec<Point3> = points.iter().map(|x| est.transform_point(x)).collect();
    let sum: f64 = points
        .iter()
        .map(|x| {
            let y = gt.transform_point(x);
            posed
                .iter()
                .map(|p| (p - y).norm_squared())
                .fold(f64::INFINITY, f64::min)
                .sqrt()
        })
        .sum();
    sum / points.len() as f64
}

/// The ceiling of parry3d's hierarchy measured against a purpose-built
/// index (issue 17 asks for this before any switch): a static kd-tree over
/// the same vertices, median splits on the widest axis, leaves of
/// [`kdtree::LEAF`] contiguous vertices, depth-first nearer child first
/// with an explicit stack, started from the same hints as the product's
/// ADD-S (the query's own vertex and the previous answer, in Z-order).
mod kdtree {
    use posebench::math::{Point3, Pose};

    /// Vertices per leaf.
    pub const LEAF: usize = 8;

    enum Node {
        Split {
            axis: usize,
            value: f64,
            left: u32,
            right: u32,
        },
        Leaf {
            start: u32,
            end: u32,
        },
    }

    pub struct KdTree {
        nodes: Vec<Node>,
        /// Vertices in leaf order.
        sorted: Vec<[f64; 3]>,
        /// Slot of each vertex in `sorted`, and the vertex of each slot.
        slot_of: Vec<usize>,
        vertex_of: Vec<usize>,
    }

    impl KdTree {
        pub fn new(points: &[Point3]) -> Self {
            let mut order: Vec<usize> = (0..points.len()).collect();
            let mut nodes = Vec::new();
            build(points, &mut order, 0, &mut nodes);
            let sorted = order
                .iter()
                .map(|&i| [points[i].x, points[i].y, points[i].z])
                .collect();
            let mut slot_of = vec![0; points.len()];
            for (slot, &v) in order.iter().enumerate() {
                slot_of[v] = slot;
            }
            KdTree {
                nodes,
                sorted,
                slot_of,
                vertex_of: order,
            }
        }

        /// The nearest vertex to `q`: squared distance and vertex index.
        pub fn nearest(&self, q: [f64; 3], hints: &[usize]) -> (f64, usize) {
            let mut best = (f64::INFINITY, usize::MAX);
            for &h in hints {
                let slot = self.slot_of[h];
                let d = dist_sq(&self.sorted[slot], &q);
                if d < best.0 {
                    best = (d, slot);
                }
            }
            let mut stack: [(u32, f64); 64] = [(0, 0.0); 64];
            let mut top = 1;
            while top > 0 {
                top -= 1;
                let (node, bound) = stack[top];
                if bound >= best.0 {
                    continue;
                }
                match self.nodes[node as usize] {
                    Node::Leaf { start, end } => {
                        for slot in start as usize..end as usize {
                            let d = dist_sq(&self.sorted[slot], &q);
                            if d < best.0 {
                                best = (d, slot);
                            }
                        }
                    }
                    Node::Split {
                        axis,
                        value,
                        left,
                        right,
                    } => {
                        let delta = q[axis] - value;
                        let (near, far) = if delta < 0.0 {
                            (left, right)
                        } else {
                            (right, left)
                        };
                        // The far side is at least |delta| away along the axis.
                        stack[top] = (far, delta * delta);
                        stack[top + 1] = (near, bound);
                        top += 2;
                    }
                }
            }
            (best.0, self.vertex_of[best.1])
        }
    }

    fn dist_sq(p: &[f64; 3], q: &[f64; 3]) -> f64 {
        let (dx, dy, dz) = (p[0] - q[0], p[1] - q[1], p[2] - q[2]);
        dx * dx + dy * dy + dz * dz
    }

    /// Builds the subtree over `order[..]` (indices offset by `start` in the
    /// final order) and returns its node index.
    fn build(points: &[Point3], order: &mut [usize], start: usize, nodes: &mut Vec<Node>) -> u32 {
        let id = nodes.len() as u32;
        if order.len() <= LEAF {
            nodes.push(Node::Leaf {
                start: start as u32,
                end: (start + order.len()) as u32,
            });
            return id;
        }
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for &i in order.iter() {
            for k in 0..3 {
                lo[k] = lo[k].min(points[i][k]);
                hi[k] = hi[k].max(points[i][k]);
            }
        }
        let axis = (0..3)
            .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
            .unwrap();
        let mid = order.len() / 2;
        order.select_nth_unstable_by(mid, |&a, &b| points[a][axis].total_cmp(&points[b][axis]));
        let value = points[order[mid]][axis];
        nodes.push(Node::Leaf { start: 0, end: 0 });
        let (left_part, right_part) = order.split_at_mut(mid);
        let left = build(points, left_part, start, nodes);
        let right = build(points, right_part, start + mid, nodes);
        nodes[id as usize] = Node::Split {
            axis,
            value,
            left,
            right,
        };
        id
    }

    /// ADD-S from the ground truth to the estimate, as the product computes
    /// it, with this tree for the search.
    pub fn adds_gt_to_est(
        points: &[Point3],
        order: &[usize],
        tree: &KdTree,
        est: &Pose,
        gt: &Pose,
    ) -> f64 {
        let to_model = est.inverse();
        let mut d = vec![0.0; points.len()];
        let mut previous = 0;
        for &i in order {
            let y = gt.transform_point(&points[i]);
            let q = to_model.transform_point(&y);
            let (_, nearest) = tree.nearest([q.x, q.y, q.z], &[i, previous]);
            d[i] = (y - est.transform_point(&points[nearest])).norm();
            previous = nearest;
        }
        d.iter().sum::<f64>() / d.len() as f64
    }
}

fn adds(c: &mut Criterion) {
    let points = model_points();
    let index = NearestVertexIndex::new(&points);
    let tree = kdtree::KdTree::new(&points);
    let gt = Pose {
        rotation: Rotation3::from_euler_angles(0.2, 0.4, 0.1).into_inner(),
        translation: Vector3::new(10.0, 0.0, 800.0),
    };
    let est = Pose {
        rotation: Rotation3::from_euler_angles(0.23, 0.38, 0.12).into_inner(),
        translation: Vector3::new(13.0, -2.0, 806.0),
    };
    // The index as a run keeps it in a cache: with its Voronoi grid.
    let folder = tempfile::tempdir().unwrap();
    let kept =
        NearestVertexIndex::for_queries_cached(&points, usize::MAX, &Cache::at(folder.path()));
    let mut group = c.benchmark_group("adds_5000_points");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(3));
    group.bench_function("delaunay_walk", |b| {
        b.iter(|| adds_gt_to_est(&points, &index, &est, &gt))
    });
    group.bench_function("voronoi_grid", |b| {
        b.iter(|| adds_gt_to_est(&points, &kept, &est, &gt))
    });
    group.bench_function("parry3d_bvh", |b| {
        b.iter(|| adds_by_bvh(&points, &index, &est, &gt))
    });
    group.bench_function("purpose_built_kdtree", |b| {
        b.iter(|| kdtree::adds_gt_to_est(&points, index.coherent_order(), &tree, &est, &gt))
    });
    group.bench_function("brute_force", |b| {
        b.iter(|| brute_force_adds(&points, &est, &gt))
    });
    group.finish();
    // The five agree (up to the order of the sum; the grid and the walk
    // exactly).
    let walk = adds_gt_to_est(&points, &index, &est, &gt);
    assert_eq!(adds_gt_to_est(&points, &kept, &est, &gt), walk);
    let parry = adds_by_bvh(&points, &index, &est, &gt);
    let kd = kdtree::adds_gt_to_est(&points, index.coherent_order(), &tree, &est, &gt);
    let brute = brute_force_adds(&points, &est, &gt);
    assert!(
        walk == parry && (parry - kd).abs() < 1e-9 && (parry - brute).abs() < 1e-9,
        "{walk} {parry} {kd} {brute}"
    );
}

/// ADD-S as the product computes it, with parry3d's hierarchy alone for
/// the search (what the Delaunay walk replaced).
fn adds_by_bvh(points: &[Point3], index: &NearestVertexIndex, est: &Pose, gt: &Pose) -> f64 {
    let to_model = est.inverse();
    let mut d = vec![0.0; points.len()];
    let mut previous = 0;
    for &i in index.coherent_order() {
        let y = gt.transform_point(&points[i]);
        let (_, nearest) = index.nearest_by_bvh(&to_model.transform_point(&y), &[i, previous]);
        d[i] = (y - est.transform_point(&points[nearest])).norm();
        previous = nearest;
    }
    posebench::metrics::numpy_mean(&d)
}

/// The per-model cost of each search: the Delaunay graph over the 10,215
/// vertices of the LM-O driller's evaluation model, and the hierarchy alone.
fn delaunay_graph(c: &mut Criterion) {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/lmo/models_eval/obj_000008.ply");
    if !path.is_file() {
        eprintln!("skipping the Delaunay graph benchmark: ../shared not found");
        return;
    }
    let vertices = posebench::mesh::load_mesh(&path).unwrap().vertices;
    let mut group = c.benchmark_group("delaunay_graph");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(5));
    group.bench_function("build_driller_graph", |b| {
        b.iter(|| NearestVertexIndex::new(&vertices))
    });
    group.bench_function("build_driller_bvh", |b| {
        b.iter(|| {
            let index = NearestVertexIndex::for_queries(&vertices, 1);
            index.nearest(&vertices[0], &[1]).1
        })
    });
    group.finish();
}

fn megapose_lmo(c: &mut Criterion) {
    let shared = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared");
    let csv = shared.join("peer/bop_toolkit_lmo/cnos-fastsammegapose_lmo-test_16ab01bd-f020-4194-9750-d42fc7f875d2.csv");
    if !csv.is_file() {
        eprintln!("skipping the MegaPose benchmark: ../shared not found");
        return;
    }
    let mut group = c.benchmark_group("megapose_lmo");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(20));
    // What `run-eval --backend poses:FILE` does, less argument parsing and
    // the journal: read the dataset, models and estimates, compute every
    // error and score, write the run directory.
    let out = std::env::temp_dir().join(format!("posebench-bench-megapose-{}", std::process::id()));
    let config = RunConfig::new(shared.join("lmo"), Backend::Poses { file: csv.clone() });
    group.bench_function("run_eval_whole_run", |b| {
        b.iter(|| {
            let results = execute(&config, &Silent).unwrap();
            results.write(&out, false).unwrap().len()
        })
    });
    let _ = std::fs::remove_dir_all(&out);
    group.finish();
}

/// BOP'24 detection as `run-eval --task detection` makes it (the check,
/// every error of every estimate against every ground truth of its object,
/// the mAPs, the run directory): MegaPose's LM-O file, and the 20,000
/// estimates of `scripts/detection_files.py scale` (MegaPose's plus seeded
/// detections, 100 per image) that the README times beside the toolkit.
fn detection_lmo(c: &mut Criterion) {
    let shared = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared");
    let megapose = shared.join("peer/bop_toolkit_lmo/cnos-fastsammegapose_lmo-test_16ab01bd-f020-4194-9750-d42fc7f875d2.csv");
    if !megapose.is_file() {
        eprintln!("skipping the detection benchmarks: ../shared not found");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let scale = dir.path().join("scale_lmo-test.csv");
    let made = std::process::Command::new("python3")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/detection_files.py"))
        .arg("scale")
        .arg(shared.join("lmo"))
        .arg(&scale)
        .arg("--base")
        .arg(&megapose)
        .output()
        .is_ok_and(|o| o.status.success());
    let mut group = c.benchmark_group("detection_lmo");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(20));
    let mut files = vec![("megapose_1645", megapose)];
    if made {
        files.push(("scale_20000", scale));
    } else {
        eprintln!("skipping the 20,000-estimate benchmark: python3 could not make the file");
    }
    for (name, file) in files {
        let config = RunConfig::new(shared.join("lmo"), Backend::Poses { file });
        let out = dir.path().join(name);
        group.bench_function(format!("run_eval_detection_{name}"), |b| {
            b.iter(|| {
                let results = execute_detection(&config, &Silent).unwrap();
                results.write(&out, false).unwrap().len()
            })
        });
    }
    group.finish();
}

criterion_group!(benches, adds, delaunay_graph, megapose_lmo, detection_lmo);
criterion_main!(benches);
