//! The CPU renderer against ray casting (parry3d) and the properties a
//! z-buffer must have: depth is z, masks partition under occlusion, no
//! cracks, near and far clipping.

use crate::common;

use std::collections::BTreeMap;

use parry3d_f64::math::Vector as PVec;
use parry3d_f64::query::{PointQuery, Ray, RayCast};
use parry3d_f64::shape::TriMesh;
use posebench::dataset::{ModelSet, open_dataset};
use posebench::math::{Camera, Point3, Pose, Vector3};
use posebench::mesh::{Mesh, load_mesh};
use posebench::render::{RenderObject, RenderOptions, render, render_depth, render_depth_window};

fn trimesh(mesh: &Mesh, pose: &Pose) -> TriMesh {
    let vertices = mesh
        .vertices
        .iter()
        .map(|v| {
            let p = pose.transform_point(v);
            PVec::new(p.x, p.y, p.z)
        })
        .collect();
    TriMesh::new(vertices, mesh.faces.clone()).unwrap()
}

fn pixel_ray(camera: &Camera, u: f64, v: f64) -> Vector3 {
    camera.k.try_inverse().unwrap() * Vector3::new(u, v, 1.0)
}

/// The first ground-truth instance of every LM-O object, with its image's camera.
fn lmo_instances() -> Option<Vec<(u32, Mesh, Pose, Camera)>> {
    let shared = common::shared_dir()?;
    let dataset = open_dataset(&shared.join("lmo"), None).unwrap();
    let mut first = BTreeMap::new();
    for image in dataset.images.values() {
        for gt in &image.instances {
            first.entry(gt.obj_id).or_insert((gt.pose, image.camera));
        }
    }
    Some(
        first
            .into_iter()
            .map(|(obj_id, (pose, camera))| {
                let (model, _) = dataset.objects[&obj_id].model(ModelSet::Full);
                (obj_id, load_mesh(&model.path).unwrap(), pose, camera)
            })
            .collect(),
    )
}

#[test]
fn rendered_depth_equals_ray_casting_and_back_projects_onto_the_model() {
    let Some(instances) = lmo_instances() else {
        return;
    };
    for (obj_id, mesh, pose, camera) in instances {
        let render = render_depth(&camera, &mesh, &pose);
        let shape = trimesh(&mesh, &pose);
        let (mut agree, mut compared, mut surface_distances) = (0usize, 0usize, Vec::new());
        for (i, &z) in render.depth.iter().enumerate() {
            // Pixel (x, y) samples the image point (x + 0.5, y + 0.5), as OpenGL does.
            let (u, v) = ((i % 640) as f64 + 0.5, (i / 640) as f64 + 0.5);
            let dir = pixel_ray(&camera, u, v);
            let hit = shape.cast_local_ray(
                &Ray::new(PVec::ZERO, PVec::new(dir.x, dir.y, dir.z)),
                1e5,
                false,
            );
            if hit.is_none() && z == 0.0 {
                continue;
            }
            compared += 1;
            // With a direction of z = 1, the time of impact is the depth z.
            if let Some(toi) = hit
                && z > 0.0
                && (toi - f64::from(z)).abs() < 1e-2
            {
                agree += 1;
            }
            if z > 0.0 {
                let p = dir * f64::from(z);
                surface_distances
                    .push(shape.distance_to_local_point(PVec::new(p.x, p.y, p.z), false));
            }
        }
        let agreement = agree as f64 / compared as f64;
        assert!(
            agreement > 0.995,
            "object {obj_id}: only {agreement:.4} of {compared} pixels agree with ray casting"
        );
        surface_distances.sort_by(f64::total_cmp);
        let median = surface_distances[surface_distances.len() / 2];
        assert!(
            median < 0.5,
            "object {obj_id}: median distance to the surface {median} mm"
        );
        assert!(
            surface_distances.len() > 500,
            "object {obj_id} covers too few pixels"
        );
    }
}

#[test]
fn visible_masks_partition_the_coverage_under_occlusion() {
    let Some(instances) = lmo_instances() else {
        return;
    };
    let camera = instances[0].3;
    // Three objects on one line of sight, at increasing depth, shifted a little.
    let objects: Vec<RenderObject> = instances
        .iter()
        .take(3)
        .enumerate()
        .map(|(i, (_, mesh, pose, _))| RenderObject {
            mesh,
            pose: Pose {
                rotation: pose.rotation,
                translation: Vector3::new(-20.0 + 25.0 * i as f64, 10.0, 700.0 + 60.0 * i as f64),
            },
        })
        .collect();
    let scene = render(&camera, &objects, &RenderOptions::default());
    let mut visible_total = 0;
    for (i, object) in objects.iter().enumerate() {
        let alone = render_depth(&camera, object.mesh, &object.pose);
        let visible = scene.visible_mask(i);
        visible_total += visible.iter().filter(|&&m| m).count();
        let mut occluded = 0;
        for (p, &seen) in visible.iter().enumerate() {
            let full = alone.depth[p] > 0.0;
            if seen {
                assert!(
                    full,
                    "object {i}: visible outside its full mask at pixel {p}"
                );
                assert_eq!(scene.depth[p], alone.depth[p]);
            } else if full {
                // Hidden: something nearer is drawn there.
                assert!(scene.depth[p] > 0.0 && scene.depth[p] <= alone.depth[p]);
                occluded += 1;
            }
        }
        if i > 0 {
            assert!(occluded > 100, "object {i} should be partly occluded");
        }
    }
    let coverage = scene.coverage_mask().iter().filter(|&&m| m).count();
    assert_eq!(
        visible_total, coverage,
        "visible masks must partition the coverage"
    );
}

/// A square of `n x n` cells (two triangles each) in the plane z = 0.
fn grid(n: usize, size: f64) -> Mesh {
    let mut mesh = Mesh::default();
    for j in 0..=n {
        for i in 0..=n {
            let (x, y) = (
                size * (i as f64 / n as f64 - 0.5),
                size * (j as f64 / n as f64 - 0.5),
            );
            mesh.vertices.push(Point3::new(x, y, 0.0));
        }
    }
    let at = |i: usize, j: usize| (j * (n + 1) + i) as u32;
    for j in 0..n {
        for i in 0..n {
            mesh.faces.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
            mesh.faces.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
        }
    }
    mesh
}

#[test]
fn a_tessellated_plane_has_no_cracks_and_its_depth_is_z_not_ray_length() {
    let camera = Camera::linemod();
    let plane = grid(97, 4000.0);
    let pose = Pose {
        rotation: Pose::identity().rotation,
        translation: Vector3::new(0.0, 0.0, 1000.0),
    };
    let r = render_depth(&camera, &plane, &pose);
    assert!(
        r.depth.iter().all(|&z| (z - 1000.0).abs() < 1e-3),
        "every pixel sees the plane at z = 1000"
    );
    assert!(r.incidence.iter().all(|&c| c > 0.0 && c <= 1.0));
}

#[test]
fn near_and_far_planes_clip() {
    let camera = Camera::linemod();
    // A plane tilted about the x axis: z runs from about 530 to 1470 mm
    // down the image (all of it in front of the camera).
    let plane = grid(40, 1000.0);
    let tilt = nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), -1.2).into_inner();
    let pose = Pose {
        rotation: tilt,
        translation: Vector3::new(0.0, 0.0, 1000.0),
    };
    let open = render(
        &camera,
        &[RenderObject { mesh: &plane, pose }],
        &RenderOptions::default(),
    );
    let (lo, hi) = open
        .depth
        .iter()
        .filter(|&&z| z > 0.0)
        .fold((f32::MAX, 0f32), |(lo, hi), &z| (lo.min(z), hi.max(z)));
    assert!(lo < 800.0 && hi > 1200.0, "depth range {lo}..{hi}");
    let options = RenderOptions {
        near: 800.0,
        far: 1200.0,
        ..RenderOptions::default()
    };
    let clipped = render(&camera, &[RenderObject { mesh: &plane, pose }], &options);
    for (a, b) in open.depth.iter().zip(&clipped.depth) {
        if (800.0..=1200.0).contains(a) && (*a - 800.0).abs() > 0.01 && (*a - 1200.0).abs() > 0.01 {
            // Unchanged but for the 16-bit depth buffer's resolution, whose
            // near plane is now the clip plane (0.02 mm steps here).
            assert!(
                (a - b).abs() < 0.05,
                "inside the clip range the depth is unchanged: {a} and {b}"
            );
        } else if *a < 799.99 || *a > 1200.01 {
            assert_eq!(*b, 0.0, "outside the clip range nothing is drawn");
        }
    }
}

#[test]
fn shading_uses_vertex_colours() {
    let camera = Camera::linemod();
    let mut plane = grid(60, 3000.0);
    plane.colors = Some(vec![[200, 40, 10]; plane.vertices.len()]);
    let pose = Pose {
        rotation: Pose::identity().rotation,
        translation: Vector3::new(0.0, 0.0, 900.0),
    };
    let options = RenderOptions {
        shade: true,
        ..RenderOptions::default()
    };
    let r = render(&camera, &[RenderObject { mesh: &plane, pose }], &options);
    let rgb = r.rgb.unwrap();
    // Facing the camera at the principal point: full colour.
    let centre = rgb[242 * 640 + 325];
    assert!(
        centre[0] >= 198 && centre[1] >= 38 && centre[2] >= 9,
        "{centre:?}"
    );
    assert!(rgb.iter().all(|c| c[0] > c[1] && c[1] > c[2]));
}

#[test]
fn output_does_not_depend_on_the_thread_count() {
    let Some(instances) = lmo_instances() else {
        return;
    };
    let (_, mesh, pose, camera) = &instances[0];
    let options = RenderOptions {
        shade: true,
        ..RenderOptions::default()
    };
    let object = [RenderObject { mesh, pose: *pose }];
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| render(camera, &object, &options));
    let many = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap()
        .install(|| render(camera, &object, &options));
    assert_eq!(one, many);
}

#[test]
fn a_window_render_has_the_whole_images_values() {
    let Some(instances) = lmo_instances() else {
        return;
    };
    for (obj_id, mesh, pose, camera) in instances {
        // At its pose, and moved about 340 px left, across the image edge for most.
        let shifted = Pose {
            rotation: pose.rotation,
            translation: pose.translation + Vector3::new(-0.6 * pose.translation.z, 0.0, 0.0),
        };
        for (pose, at_gt) in [(pose, true), (shifted, false)] {
            let whole = render_depth(&camera, &mesh, &pose);
            let window = render_depth_window(&camera, &mesh, &pose);
            assert!(window.width < camera.width || window.height < camera.height);
            let mut seen = 0;
            for (i, &z) in whole.depth.iter().enumerate() {
                let (x, y) = ((i % 640) as u32, (i / 640) as u32);
                let inside = x >= window.x0
                    && y >= window.y0
                    && x < window.x0 + window.width
                    && y < window.y0 + window.height;
                if inside {
                    let j = ((y - window.y0) * window.width + x - window.x0) as usize;
                    assert_eq!(
                        z.to_bits(),
                        window.depth[j].to_bits(),
                        "object {obj_id} ({x}, {y})"
                    );
                    seen += usize::from(z > 0.0);
                } else {
                    assert_eq!(
                        z, 0.0,
                        "object {obj_id}: ({x}, {y}) drawn outside its window"
                    );
                }
            }
            assert!(!at_gt || seen > 100, "object {obj_id}: {seen} pixels");
        }
    }
}
