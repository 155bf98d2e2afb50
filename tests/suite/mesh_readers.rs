//! PLY (ASCII and binary little-endian) and OBJ readers, and their errors.

use posebench::mesh::{load_mesh, load_mesh_vertices};

const ASCII: &str = "ply\nformat ascii 1.0\ncomment test\nelement vertex 4\n\
property float x\nproperty float y\nproperty float z\n\
property float nx\nproperty float ny\nproperty float nz\n\
property uchar red\nproperty uchar green\nproperty uchar blue\n\
element face 1\nproperty list uchar int vertex_indices\nend_header\n\
0 0 0 0 0 1 255 0 0\n1 0 0 0 0 1 0 255 0\n1 1 0 0 0 1 0 0 255\n0 1 0 0 0 1 9 9 9\n4 0 1 2 3\n";

fn binary(vertices: &[[f32; 3]], faces: &[[i32; 3]], cut: usize) -> Vec<u8> {
    let mut b = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        vertices.len(),
        faces.len()
    )
    .into_bytes();
    for v in vertices {
        for c in v {
            b.extend(c.to_le_bytes());
        }
    }
    for f in faces {
        b.push(3);
        for i in f {
            b.extend(i.to_le_bytes());
        }
    }
    b.truncate(b.len() - cut);
    b
}

#[test]
fn ascii_ply_reads_positions_normals_colours_and_splits_polygons() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.ply");
    std::fs::write(&path, ASCII).unwrap();
    let mesh = load_mesh(&path).unwrap();
    assert_eq!(mesh.vertices.len(), 4);
    assert_eq!(
        mesh.vertices[2].coords,
        nalgebra::Vector3::new(1.0, 1.0, 0.0)
    );
    assert_eq!(mesh.normals.as_ref().unwrap()[0].z, 1.0);
    assert_eq!(mesh.colors.as_ref().unwrap()[1], [0, 255, 0]);
    assert_eq!(mesh.faces, vec![[0, 1, 2], [0, 2, 3]]);
}

#[test]
fn binary_little_endian_ply_reads_exact_float32_values() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.ply");
    std::fs::write(
        &path,
        binary(
            &[[0.1, -2.5, 3.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            &[[0, 1, 2]],
            0,
        ),
    )
    .unwrap();
    let mesh = load_mesh(&path).unwrap();
    assert_eq!(mesh.vertices[0].x, 0.1f32 as f64);
    assert_eq!(mesh.faces, vec![[0, 1, 2]]);
    assert!(mesh.normals.is_none() && mesh.colors.is_none());
}

#[test]
fn vertices_read_alone_are_the_whole_reads_vertices_without_faces() {
    let dir = tempfile::tempdir().unwrap();
    let tri = [[0.1f32, -2.5, 3.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    // A face index out of range: the whole read refuses it, the vertices
    // alone never read it; a truncated face element likewise.
    let files = [
        ("ascii.ply", ASCII.as_bytes().to_vec(), true),
        ("binary.ply", binary(&tri, &[[0, 1, 2]], 0), true),
        ("range.ply", binary(&tri, &[[0, 1, 7]], 0), false),
        ("cut.ply", binary(&tri, &[[0, 1, 2]], 7), false),
    ];
    for (name, bytes, whole_reads) in files {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        let alone = load_mesh_vertices(&path).unwrap();
        assert!(alone.faces.is_empty(), "{name}");
        match load_mesh(&path) {
            Ok(whole) => {
                assert!(whole_reads && !whole.faces.is_empty(), "{name}");
                assert_eq!(alone.vertices, whole.vertices, "{name}");
                assert_eq!(alone.normals, whole.normals, "{name}");
                assert_eq!(alone.colors, whole.colors, "{name}");
            }
            Err(_) => assert!(!whole_reads, "{name}"),
        }
    }
    // Vertices after the faces: the faces are read past.
    let late = "ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int vertex_indices\n\
                element vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
                end_header\n3 0 1 2\n0 0 0\n1 0 0\n0 1 0\n";
    let path = dir.path().join("late.ply");
    std::fs::write(&path, late).unwrap();
    let alone = load_mesh_vertices(&path).unwrap();
    assert_eq!(alone.vertices, load_mesh(&path).unwrap().vertices);
    assert!(alone.faces.is_empty());
    // An OBJ is read whole, its faces dropped.
    let path = dir.path().join("m.obj");
    std::fs::write(&path, "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n").unwrap();
    let alone = load_mesh_vertices(&path).unwrap();
    assert_eq!((alone.vertices.len(), alone.faces.len()), (3, 0));
}

#[test]
fn obj_reads_positions_and_faces() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.obj");
    std::fs::write(
        &path,
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1 4//1\n",
    )
    .unwrap();
    let mesh = load_mesh(&path).unwrap();
    assert_eq!(mesh.faces.len(), 2);
    assert!(mesh.vertices.iter().any(|v| v.x == 1.0 && v.y == 1.0));
}

fn error_of(name: &str, bytes: &[u8]) -> String {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    std::fs::write(&path, bytes).unwrap();
    let e = load_mesh(&path).unwrap_err().to_string();
    assert!(e.contains(name), "the error names the file: {e}");
    e
}

#[test]
fn broken_meshes_are_errors_that_name_the_file_and_fault() {
    let tri = [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let e = error_of("truncated.ply", &binary(&tri, &[[0, 1, 2]], 7));
    assert!(
        e.contains("malformed PLY") || e.contains("truncated"),
        "{e}"
    );
    let e = error_of("range.ply", &binary(&tri, &[[0, 1, 7]], 0));
    assert!(
        e.contains("face 0 has vertex index 7 but the mesh has 3 vertices"),
        "{e}"
    );
    let e = error_of(
        "nan.ply",
        &binary(
            &[[f32::NAN, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            &[],
            0,
        ),
    );
    assert!(e.contains("vertex 0 has a NaN"), "{e}");
    let e = error_of("garbage.ply", b"not a ply file\n");
    assert!(e.contains("malformed PLY"), "{e}");
    let e = error_of("m.stl", b"solid x\n");
    assert!(e.contains("unknown mesh format"), "{e}");
    let e = error_of("bad.obj", b"v 0 0 0\nf 1 2 3\n");
    assert!(e.contains("bad.obj"), "{e}");
}
