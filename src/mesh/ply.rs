//! PLY meshes (ASCII, binary little- and big-endian) through `ply-rs-bw`.

use std::io::BufReader;
use std::path::Path;

use ply_rs_bw::parser::{ParseError, Parser, Reader};
use ply_rs_bw::ply::{
    DefaultElement, ElementDef, Header, Property, PropertyAccess, PropertyAccessResult,
};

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
        read_ply(path, true)
    }

    fn read_vertices(&self, path: &Path) -> Result<Mesh> {
        read_ply(path, false)
    }
}

/// Reads the PLY file `path`, its faces only `with_faces`: without, the
/// reading stops at the face element once it has the vertices.
fn read_ply(path: &Path, with_faces: bool) -> Result<Mesh> {
    let file = std::fs::File::open(path).map_err(|e| Error::read(path, e))?;
    let malformed = |e: ParseError| Error::data(path, format!("malformed PLY: {e}"));
    let mut reader = Reader::new(BufReader::new(file));
    let header = Parser::<PlyVertex>::new()
        .read_header(&mut reader)
        .map_err(malformed)?;
    let mut vertices: Option<Vec<PlyVertex>> = None;
    let mut faces: Option<Vec<PlyFace>> = None;
    for element in header.elements.values() {
        match element.name.as_str() {
            "vertex" => vertices = Some(payload(&mut reader, element, &header).map_err(malformed)?),
            "face" if !with_faces && vertices.is_some() => break,
            "face" if with_faces => {
                faces = Some(payload(&mut reader, element, &header).map_err(malformed)?);
            }
            // Read past elements the mesh has no use for.
            _ => drop(payload::<DefaultElement>(&mut reader, element, &header).map_err(malformed)?),
        }
    }
    let vertices = vertices.ok_or_else(|| Error::data(path, "PLY has no 'vertex' element"))?;
    check_count(path, &header, "vertex", "vertices", vertices.len())?;
    let declares = |name: &str| header.elements["vertex"].properties.contains_key(name);
    let with_normals = declares("nx") && declares("ny") && declares("nz");
    let with_colors = declares("red") && declares("green") && declares("blue");
    let mut mesh = Mesh::default();
    mesh.vertices.reserve(vertices.len());
    let mut normals = Vec::new();
    let mut colors = Vec::new();
    for (i, v) in vertices.iter().enumerate() {
        let coord = |value: Option<f64>, name: &str| {
            value.ok_or_else(|| {
                Error::data(path, format!("vertex {i} has no numeric '{name}' property"))
            })
        };
        mesh.vertices.push(Point3::new(
            coord(v.x, "x")?,
            coord(v.y, "y")?,
            coord(v.z, "z")?,
        ));
        if with_normals {
            normals.push(Vector3::new(
                coord(v.nx, "nx")?,
                coord(v.ny, "ny")?,
                coord(v.nz, "nz")?,
            ));
        }
        if with_colors {
            colors.push([
                color(coord(v.red, "red")?),
                color(coord(v.green, "green")?),
                color(coord(v.blue, "blue")?),
            ]);
        }
    }
    mesh.normals = with_normals.then_some(normals);
    mesh.colors = with_colors.then_some(colors);
    if let Some(faces) = faces {
        check_count(path, &header, "face", "faces", faces.len())?;
        for (f, face) in faces.iter().enumerate() {
            let indices = face.indices.as_ref().ok_or_else(|| {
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
            push_fan(&mut mesh.faces, indices);
        }
    }
    Ok(mesh)
}

/// The records of `element`, parsed into `E`.
fn payload<E: PropertyAccess>(
    reader: &mut Reader<BufReader<std::fs::File>>,
    element: &ElementDef,
    header: &Header,
) -> std::result::Result<Vec<E>, ParseError> {
    Parser::<E>::new().read_payload_for_element(reader, element, header)
}

/// An error unless the file holds as many `element`s as its header declares.
fn check_count(
    path: &Path,
    header: &Header,
    element: &str,
    plural: &str,
    read: usize,
) -> Result<()> {
    let declared = header.elements.get(element).map_or(0, |e| e.count);
    if read == declared {
        return Ok(());
    }
    Err(Error::data(
        path,
        format!("PLY is truncated: header declares {declared} {plural}, file has {read}"),
    ))
}

/// The vertex properties a mesh reads, each as it was found: `None` where
/// the vertex has no such property or it is not a number. Parsed into
/// directly, so that a vertex costs no map of its properties.
#[derive(Default)]
struct PlyVertex {
    x: Option<f64>,
    y: Option<f64>,
    z: Option<f64>,
    nx: Option<f64>,
    ny: Option<f64>,
    nz: Option<f64>,
    red: Option<f64>,
    green: Option<f64>,
    blue: Option<f64>,
}

impl PropertyAccess for PlyVertex {
    fn new() -> Self {
        Self::default()
    }

    fn set_property(&mut self, name: &str, property: Property) -> PropertyAccessResult {
        let slot = match name {
            "x" => &mut self.x,
            "y" => &mut self.y,
            "z" => &mut self.z,
            "nx" => &mut self.nx,
            "ny" => &mut self.ny,
            "nz" => &mut self.nz,
            "red" => &mut self.red,
            "green" => &mut self.green,
            "blue" => &mut self.blue,
            _ => return PropertyAccessResult::Ignored,
        };
        *slot = scalar(&property);
        PropertyAccessResult::Set
    }
}

/// A face's vertex indices (`vertex_indices`, or `vertex_index` as some
/// writers name it); `None` where it has none, or they are not
/// non-negative integers.
#[derive(Default)]
struct PlyFace {
    indices: Option<Vec<u32>>,
}

impl PropertyAccess for PlyFace {
    fn new() -> Self {
        Self::default()
    }

    fn set_property(&mut self, name: &str, property: Property) -> PropertyAccessResult {
        if name != "vertex_indices" && name != "vertex_index" {
            return PropertyAccessResult::Ignored;
        }
        // `vertex_indices` wins where a face has both.
        if name == "vertex_indices" || self.indices.is_none() {
            self.indices = index_list(&property);
        }
        PropertyAccessResult::Set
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
