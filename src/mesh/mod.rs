//! Triangle meshes of object models, read from PLY or OBJ files.
//!
//! Each file format is one [`MeshFormat`]; [`load_mesh`] picks the format by
//! the file extension, and [`load_mesh_vertices`] reads the vertices alone
//! for uses without a surface.

mod obj;
mod ply;

pub use obj::ObjFormat;
pub use ply::{PlyFormat, encode_ply};

use std::path::Path;

use crate::error::{Error, Result};
use crate::math::{Point3, Vector3};

/// A triangle mesh in the model frame (millimetres).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions.
    pub vertices: Vec<Point3>,
    /// Per-vertex normals, when the file has them.
    pub normals: Option<Vec<Vector3>>,
    /// Per-vertex RGB colours, when the file has them.
    pub colors: Option<Vec<[u8; 3]>>,
    /// Triangles as vertex indices (polygons are split into fans).
    pub faces: Vec<[u32; 3]>,
}

impl Mesh {
    /// Checks what every reader guarantees: finite coordinates, face indices
    /// in range, and per-vertex attributes of the right length.
    pub fn validate(&self, path: &Path) -> Result<()> {
        if self.vertices.is_empty() {
            return Err(Error::data(path, "mesh has no vertices"));
        }
        if let Some(i) = self
            .vertices
            .iter()
            .position(|v| !v.coords.iter().all(|c| c.is_finite()))
        {
            return Err(Error::data(
                path,
                format!("vertex {i} has a NaN or infinite coordinate"),
            ));
        }
        let n = self.vertices.len();
        if let Some((f, face)) = self
            .faces
            .iter()
            .enumerate()
            .find(|(_, f)| f.iter().any(|&i| i as usize >= n))
        {
            return Err(Error::data(
                path,
                format!(
                    "face {f} has vertex index {} but the mesh has {n} vertices",
                    face.iter().max().unwrap_or(&0)
                ),
            ));
        }
        if self.normals.as_ref().is_some_and(|v| v.len() != n)
            || self.colors.as_ref().is_some_and(|v| v.len() != n)
        {
            return Err(Error::data(
                path,
                "per-vertex normals or colours do not match the vertex count",
            ));
        }
        Ok(())
    }
}

/// A mesh file format.
pub trait MeshFormat: Sync {
    /// File extensions (lower case, no dot) of this format.
    fn extensions(&self) -> &'static [&'static str];
    /// Reads and validates a mesh file.
    fn read(&self, path: &Path) -> Result<Mesh>;
    /// Reads a mesh file's vertices and their attributes, without faces.
    /// By default the whole file is read and its faces dropped; a format
    /// that can stop before its faces does.
    fn read_vertices(&self, path: &Path) -> Result<Mesh> {
        let mut mesh = self.read(path)?;
        mesh.faces.clear();
        Ok(mesh)
    }
}

/// The mesh formats the project reads.
pub const MESH_FORMATS: &[&dyn MeshFormat] = &[&PlyFormat, &ObjFormat];

/// Reads a mesh, choosing the format by the file extension.
pub fn load_mesh(path: &Path) -> Result<Mesh> {
    let mesh = format_of(path)?.read(path)?;
    mesh.validate(path)?;
    Ok(mesh)
}

/// Reads a mesh's vertices (with their normals and colours) and no faces,
/// choosing the format by the file extension: for uses that need the points
/// alone (pose errors), which a PLY gives without parsing its faces.
pub fn load_mesh_vertices(path: &Path) -> Result<Mesh> {
    let mesh = format_of(path)?.read_vertices(path)?;
    mesh.validate(path)?;
    Ok(mesh)
}

/// The format of a mesh file, by its extension.
fn format_of(path: &Path) -> Result<&'static dyn MeshFormat> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    MESH_FORMATS
        .iter()
        .copied()
        .find(|f| f.extensions().contains(&ext.as_str()))
        .ok_or_else(|| Error::data(path, "unknown mesh format (expected .ply or .obj)"))
}

/// Splits a polygon into a triangle fan.
fn push_fan(faces: &mut Vec<[u32; 3]>, polygon: &[u32]) {
    for k in 1..polygon.len().saturating_sub(1) {
        faces.push([polygon[0], polygon[k], polygon[k + 1]]);
    }
}
