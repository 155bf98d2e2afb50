//! Wavefront OBJ meshes through `tobj` (materials are ignored).

use std::io::BufReader;
use std::path::Path;

use super::{Mesh, MeshFormat};
use crate::error::{Error, Result};
use crate::math::{Point3, Vector3};

/// The OBJ format.
pub struct ObjFormat;

impl MeshFormat for ObjFormat {
    fn extensions(&self) -> &'static [&'static str] {
        &["obj"]
    }

    fn read(&self, path: &Path) -> Result<Mesh> {
        let file = std::fs::File::open(path).map_err(|e| Error::read(path, e))?;
        let options = tobj::LoadOptions {
            triangulate: true,
            single_index: true,
            ..Default::default()
        };
        let (models, _) = tobj::load_obj_buf(&mut BufReader::new(file), &options, |_| {
            Err(tobj::LoadError::OpenFileFailed)
        })
        .map_err(|e| Error::data(path, format!("malformed OBJ: {e}")))?;
        let mut mesh = Mesh::default();
        let mut normals = Vec::new();
        let mut colors = Vec::new();
        let all_normals = models.iter().all(|m| !m.mesh.normals.is_empty());
        let all_colors = models.iter().all(|m| !m.mesh.vertex_color.is_empty());
        for model in &models {
            let m = &model.mesh;
            let base = mesh.vertices.len() as u32;
            mesh.vertices.extend(
                m.positions
                    .chunks_exact(3)
                    .map(|p| Point3::new(p[0], p[1], p[2])),
            );
            if all_normals {
                normals.extend(
                    m.normals
                        .chunks_exact(3)
                        .map(|n| Vector3::new(n[0], n[1], n[2])),
                );
            }
            if all_colors {
                colors.extend(
                    m.vertex_color
                        .chunks_exact(3)
                        .map(|c| [0, 1, 2].map(|k| (c[k] * 255.0).round().clamp(0.0, 255.0) as u8)),
                );
            }
            mesh.faces.extend(
                m.indices
                    .chunks_exact(3)
                    .map(|f| [base + f[0], base + f[1], base + f[2]]),
            );
        }
        mesh.normals = (all_normals && !models.is_empty()).then_some(normals);
        mesh.colors = (all_colors && !models.is_empty()).then_some(colors);
        Ok(mesh)
    }
}
