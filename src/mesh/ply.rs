//! PLY meshes (ASCII, binary little- and big-endian) through `ply-rs-bw`.

use std::io::BufReader;
use std::path::Path;

use ply_rs_bw::parser::Parser;
use ply_rs_bw::ply::{DefaultElement, Property};

use super::{Mesh, MeshFormat, push_fan};
use crate::error::{Error, Result};
use crate::math::{Point3, Vector3};

/// The PLY format.
pub struct PlyFormat;

impl MeshFormat for PlyFormat {
    fn extensions(&self) -> &'static [&'static str] {
        &["ply"]
    }

    fn read(&self, path: &Path) -> Result<Mesh> {
        let file = std::fs::File::open(path).map_err(|e| Error::read(path, e))?;
        let mut reader = BufReader::new(file);
        let ply = Parser::<DefaultElement>::new()
            .read_ply(&mut reader)
            .map_err(|e| Error::data(path, format!("malformed PLY: {e}")))?;
        let vertices = ply
            .payload
            .get("vertex")
            .ok_or_else(|| Error::data(path, "PLY has no 'vertex' element"))?;
        let declared = ply
            .header
            .elements
            .get("vertex")
            .map(|e| e.count)
            .unwrap_or(0);
        if vertices.len() != declared {
            return Err(Error::data(
                path,
                format!(
                    "PLY is truncated: header declares {declared} vertices, file has {}",
                    vertices.len()
                ),
            ));
        }
        let mut mesh = Mesh::default();
        let has = |name: &str| vertices.first().is_some_and(|v| v.contains_key(name));
        let with_normals = has("nx") && has("ny") && has("nz");
        let with_colors = has("red") && has("green") && has("blue");
        let mut normals = Vec::new();
        let mut colors = Vec::new();
        for (i, v) in vertices.iter().enumerate() {
            let coord = |name: &str| {
                v.get(name).and_then(scalar).ok_or_else(|| {
                    Error::data(path, format!("vertex {i} has no numeric '{name}' property"))
                })
            };
            mesh.vertices
                .push(Point3::new(coord("x")?, coord("y")?, coord("z")?));
            if with_normals {
                normals.push(Vector3::new(coord("nx")?, coord("ny")?, coord("nz")?));
            }
            if with_colors {
                colors.push([
                    color(coord("red")?),
                    color(coord("green")?),
                    color(coord("blue")?),
                ]);
            }
        }
        mesh.normals = with_normals.then_some(normals);
        mesh.colors = with_colors.then_some(colors);
        if let Some(faces) = ply.payload.get("face") {
            let declared = ply
                .header
                .elements
                .get("face")
                .map(|e| e.count)
                .unwrap_or(0);
            if faces.len() != declared {
                return Err(Error::data(
                    path,
                    format!(
                        "PLY is truncated: header declares {declared} faces, file has {}",
                        faces.len()
                    ),
                ));
            }
            for (f, face) in faces.iter().enumerate() {
                let indices = face
                    .get("vertex_indices")
                    .or_else(|| face.get("vertex_index"))
                    .and_then(index_list)
                    .ok_or_else(|| {
                        Error::data(
                            path,
                            format!("face {f} has no integer 'vertex_indices' list"),
                        )
                    })?;
                if indices.len() < 3 {
                    return Err(Error::data(
                        path,
                        format!(
                            "face {f} has {} vertices (at least 3 needed)",
                            indices.len()
                        ),
                    ));
                }
                push_fan(&mut mesh.faces, &indices);
            }
        }
        Ok(mesh)
    }
}

/// A scalar property as f64.
fn scalar(p: &Property) -> Option<f64> {
    Some(match *p {
        Property::Char(v) => v as f64,
        Property::UChar(v) => v as f64,
        Property::Short(v) => v as f64,
        Property::UShort(v) => v as f64,
        Property::Int(v) => v as f64,
        Property::UInt(v) => v as f64,
        Property::Float(v) => v as f64,
        Property::Double(v) => v,
        _ => return None,
    })
}

/// A colour channel: integers as 0-255, floats in [0, 1] scaled to 0-255.
fn color(v: f64) -> u8 {
    if v <= 1.0 && v.fract() != 0.0 {
        (v * 255.0).round().clamp(0.0, 255.0) as u8
    } else {
        v.round().clamp(0.0, 255.0) as u8
    }
}

/// An integer list property as vertex indices (negative indices are rejected).
fn index_list(p: &Property) -> Option<Vec<u32>> {
    fn conv<T: Copy + TryInto<u32>>(v: &[T]) -> Option<Vec<u32>> {
        v.iter().map(|&x| x.try_into().ok()).collect()
    }
    match p {
        Property::ListChar(v) => conv(v),
        Property::ListUChar(v) => conv(v),
        Property::ListShort(v) => conv(v),
        Property::ListUShort(v) => conv(v),
        Property::ListInt(v) => conv(v),
        Property::ListUInt(v) => conv(v),
        _ => None,
    }
}

/// Encodes a mesh as a binary little-endian PLY (float coordinates and
/// normals, uchar colours, int face indices), the layout of BOP models.
pub fn encode_ply(mesh: &Mesh) -> std::io::Result<Vec<u8>> {
    use ply_rs_bw::ply::{
        Addable, ElementDef, Encoding, Ply, PropertyDef, PropertyType, ScalarType,
    };

    let mut ply = Ply::<DefaultElement>::new();
    ply.header.encoding = Encoding::BinaryLittleEndian;
    ply.header.comments.push("written by posebench".to_string());
    let mut vertex = ElementDef::new("vertex".to_string());
    let scalar_property =
        |name: &str, t: ScalarType| PropertyDef::new(name.to_string(), PropertyType::Scalar(t));
    let mut names: Vec<(&str, ScalarType)> = vec![
        ("x", ScalarType::Float),
        ("y", ScalarType::Float),
        ("z", ScalarType::Float),
    ];
    if mesh.normals.is_some() {
        names.extend([
            ("nx", ScalarType::Float),
            ("ny", ScalarType::Float),
            ("nz", ScalarType::Float),
        ]);
    }
    if mesh.colors.is_some() {
        names.extend([
            ("red", ScalarType::UChar),
            ("green", ScalarType::UChar),
            ("blue", ScalarType::UChar),
        ]);
    }
    for (name, t) in names {
        vertex.properties.add(scalar_property(name, t));
    }
    ply.header.elements.add(vertex);
    let mut face = ElementDef::new("face".to_string());
    face.properties.add(PropertyDef::new(
        "vertex_indices".to_string(),
        PropertyType::List(ScalarType::UChar, ScalarType::Int),
    ));
    ply.header.elements.add(face);

    let vertices = mesh
        .vertices
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let mut e = DefaultElement::new();
            let mut put = |name: &str, p: Property| {
                e.insert(name.to_string(), p);
            };
            put("x", Property::Float(v.x as f32));
            put("y", Property::Float(v.y as f32));
            put("z", Property::Float(v.z as f32));
            if let Some(n) = &mesh.normals {
                put("nx", Property::Float(n[i].x as f32));
                put("ny", Property::Float(n[i].y as f32));
                put("nz", Property::Float(n[i].z as f32));
            }
            if let Some(c) = &mesh.colors {
                put("red", Property::UChar(c[i][0]));
                put("green", Property::UChar(c[i][1]));
                put("blue", Property::UChar(c[i][2]));
            }
            e
        })
        .collect();
    ply.payload.insert("vertex".to_string(), vertices);
    let faces = mesh
        .faces
        .iter()
        .map(|f| {
            let mut e = DefaultElement::new();
            e.insert(
                "vertex_indices".to_string(),
                Property::ListInt(f.iter().map(|&i| i as i32).collect()),
            );
            e
        })
        .collect();
    ply.payload.insert("face".to_string(), faces);
    let mut bytes = Vec::new();
    ply_rs_bw::writer::Writer::new().write_ply(&mut bytes, &mut ply)?;
    Ok(bytes)
}
