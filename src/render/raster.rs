//! Triangle setup (clipping, projection to fixed point) and the banded
//! z-buffer fill behind [`super::render`].

use rayon::prelude::*;

use super::{DEFAULT_COLOUR, Render, RenderObject, RenderOptions};
use crate::math::{Camera, Matrix3, Point3, Vector3};

/// Sub-pixel resolution of screen coordinates (1/256 px).
const SUBPIXEL: i64 = 256;
/// Where pixel `(x, y)` samples the image plane: at `(x + 0.5, y + 0.5)` in
/// the coordinates of the camera matrix, as OpenGL samples pixel centres
/// and so the BOP toolkit's renderer does.
pub(super) const PIXEL_CENTRE: f64 = 0.5;
/// Guard band around the image (px): geometry is clipped this far outside
/// the image so that fixed-point coordinates stay far from overflow
/// (|coordinate| < 2^27, edge-function products < 2^56).
const GUARD_BAND: f64 = 262_144.0;
/// Image rows per parallel band.
const BAND_ROWS: usize = 16;
/// Largest value of the 16-bit depth buffer (the toolkit's renderer's).
const DEPTH_BUFFER_MAX: f64 = 65_535.0;

/// The depth buffer of one object as the BOP toolkit's OpenGL renderer has
/// it: the clip planes at the nearest and farthest z of the model's
/// bounding box at its pose, window depth `d = f (z - n) / ((f - n) z)`
/// stored in 16 bits, and read back as `z = n f / (n - f) / (d + f / (n - f))`
/// in float32.
#[derive(Clone, Copy)]
struct DepthBuffer {
    near: f64,
    far: f64,
    mult: f32,
    addi: f32,
}

impl DepthBuffer {
    /// The clip planes of `object`: the z range of its bounding box's
    /// corners, with the pose in float32 as the toolkit's view matrix has it.
    /// Where the box reaches in front of the renderer's near plane (or
    /// behind the camera, where the toolkit's projection degenerates), the
    /// near plane is the renderer's.
    fn of(object: &RenderObject<'_>, clip_near: f64) -> Self {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for v in &object.mesh.vertices {
            for k in 0..3 {
                lo[k] = lo[k].min(v[k]);
                hi[k] = hi[k].max(v[k]);
            }
        }
        let r = object.pose.rotation.row(2).map(|x| f64::from(x as f32));
        let tz = f64::from(object.pose.translation.z as f32);
        let (mut near, mut far) = (f64::INFINITY, f64::NEG_INFINITY);
        for corner in 0..8 {
            let c = [0, 1, 2].map(|k| if corner >> k & 1 == 0 { lo[k] } else { hi[k] });
            let z = r[0] * c[0] + r[1] * c[1] + r[2] * c[2] + tz;
            near = near.min(z);
            far = far.max(z);
        }
        let near = near.max(clip_near);
        DepthBuffer {
            near,
            far,
            mult: (near * far / (near - far)) as f32,
            addi: (far / (near - far)) as f32,
        }
    }

    /// The depth read back for a surface at `z`, or `None` where the
    /// fragment is not drawn: at the far plane (the buffer's clear value,
    /// which the depth test `less` rejects) or outside the clip range.
    #[inline]
    fn read_back(&self, z: f64) -> Option<f32> {
        let span = self.far - self.near;
        // A flat object facing the camera (or a degenerate box): no range
        // to store in, the exact depth.
        if span.is_nan() || span <= 0.0 {
            return Some(z as f32);
        }
        let d = self.far * (z - self.near) / (span * z);
        let stored = round_half_away(d * DEPTH_BUFFER_MAX);
        if !(0..DEPTH_BUFFER_MAX as i64).contains(&stored) {
            return None;
        }
        Some(self.mult / ((stored as f64 / DEPTH_BUFFER_MAX) as f32 + self.addi))
    }
}

/// The rectangle of image pixels a render fills: its origin and size.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Window {
    pub(super) x0: i64,
    pub(super) y0: i64,
    pub(super) width: i64,
    pub(super) height: i64,
}

/// A clipped polygon vertex: camera-frame position and colour.
#[derive(Clone, Copy)]
struct ClipVertex {
    position: Point3,
    colour: [f64; 3],
}

/// A plane `normal · p + offset >= 0` that bounds the visible volume.
#[derive(Clone, Copy)]
struct ClipPlane {
    normal: Vector3,
    offset: f64,
}

impl ClipPlane {
    fn distance(&self, p: &Point3) -> f64 {
        self.normal.dot(&p.coords) + self.offset
    }
}

/// A triangle ready to fill: fixed-point screen vertices (counter-clockwise
/// in the sense of a positive `edge(v0, v1, v2)`), its plane as `1/z` over
/// the image, and per-vertex attributes.
struct ScreenTriangle {
    /// `1/z = inv_z[0] u + inv_z[1] v + inv_z[2]` at pixel `(u, v)`.
    inv_z: [f64; 3],
    /// Fixed-point corners (within the guard band: |coordinate| < 2^27).
    v: [[i32; 2]; 3],
    /// Pixel bounding box, inclusive, clamped to the image.
    x_range: (i32, i32),
    y_range: (i32, i32),
    /// `|cos|` of the angle between the normal and the ray to the centroid.
    incidence: f32,
    /// 1 + object index.
    object: u16,
    /// Edge biases of the top-left rule (0 on top-left edges, 1 otherwise).
    bias: [u8; 3],
}

/// What a shaded render interpolates over a triangle, kept apart from
/// [`ScreenTriangle`] so that depth-only renders do not carry it: colour
/// over z and 1/z at each vertex (perspective-correct interpolation), and
/// the inverse of twice the triangle's area (for barycentric weights).
struct TriangleShading {
    colour_over_z: [[f64; 3]; 3],
    vertex_inv_z: [f64; 3],
    inv_area: f64,
}

/// How triangles are seen: the camera, the window filled, `K⁻ᵀ` (the
/// transpose of `K⁻¹`) and the clip planes.
#[derive(Clone, Copy)]
struct View<'a> {
    camera: &'a Camera,
    window: &'a Window,
    k_inverse_transpose: &'a Matrix3,
    planes: &'a [ClipPlane],
}

/// A vertex projected for filling: its fixed-point position in the window
/// and `1/z`.
#[derive(Clone, Copy, Default)]
struct Projected {
    fixed: [i64; 2],
    inv_z: f64,
}

impl Projected {
    fn of(position: &Point3, camera: &Camera, window: &Window) -> Self {
        Projected::at(position, camera.project(position), window)
    }

    /// The vertex at `position` whose image point is `[u, w]`
    /// (`camera.project(position)`).
    fn at(position: &Point3, [u, w]: [f64; 2], window: &Window) -> Self {
        // Pixel (x, y) samples the image point (x + 0.5, y + 0.5): in the
        // fixed-point frame, shifted by half a pixel and to the window's
        // origin (in whole pixels, so coverage is that of the whole image),
        // the sample of the window's pixel (x, y) is (x, y).
        Projected {
            fixed: [
                round_half_away(u * SUBPIXEL as f64) - SUBPIXEL / 2 - window.x0 * SUBPIXEL,
                round_half_away(w * SUBPIXEL as f64) - SUBPIXEL / 2 - window.y0 * SUBPIXEL,
            ],
            inv_z: 1.0 / position.z,
        }
    }
}

/// The vertices of one object in the camera frame: positions, colours
/// (empty unless shading) and, when no face needs clipping, each vertex
/// projected once (else empty).
struct Vertices<'a> {
    positions: &'a [Point3],
    colours: &'a [[f64; 3]],
    projected: &'a [Projected],
}

impl Vertices<'_> {
    fn clip_vertex(&self, i: u32) -> ClipVertex {
        ClipVertex {
            position: self.positions[i as usize],
            colour: self.colours.get(i as usize).copied().unwrap_or([0.0; 3]),
        }
    }
}

/// The set-up triangles of a render and what fills them: shading data (for
/// shaded renders) and each object's depth buffer.
struct Triangles<'a> {
    triangles: &'a [ScreenTriangle],
    shading: &'a [TriangleShading],
    buffers: &'a [DepthBuffer],
}

/// One band of the frame buffers while rendering.
struct Band<'a> {
    z: &'a mut [f32],
    object: &'a mut [u16],
    incidence: &'a mut [f32],
    /// Empty unless shading.
    colour: &'a mut [[f32; 3]],
}

/// `x.round() as i64` (half away from zero) without the library call that
/// `f64::round` is on baseline x86-64: the truncating conversion of
/// `x ± 0.5`, equal for every finite `x` in the range of `i64` but those
/// within one unit in the last place below a half (which `x ± 0.5` rounds
/// up). Out of range, it saturates as `as` does.
#[inline]
fn round_half_away(x: f64) -> i64 {
    (x + 0.5f64.copysign(x)) as i64
}

/// `edge(a, b, p)`: twice the signed area of `(a, b, p)`; positive when `p`
/// is on the inner side of the edge `a -> b` of a positive triangle.
#[inline]
fn edge(a: [i64; 2], b: [i64; 2], p: [i64; 2]) -> i64 {
    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
}

/// Top-left rule for an edge `a -> b` of a positive triangle in y-down
/// screen coordinates: a top edge is horizontal and goes right, a left edge
/// goes up.
fn is_top_left(a: [i64; 2], b: [i64; 2]) -> bool {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    (dy == 0 && dx > 0) || dy < 0
}

fn clip_planes(camera: &Camera, near: f64) -> [ClipPlane; 5] {
    let k = &camera.k;
    let (w, h) = (f64::from(camera.width), f64::from(camera.height));
    [
        ClipPlane {
            normal: Vector3::z(),
            offset: -near,
        },
        // u >= -G, u <= W + G, v >= -G, v <= H + G, multiplied by z > 0.
        ClipPlane {
            normal: Vector3::new(k[(0, 0)], k[(0, 1)], k[(0, 2)] + GUARD_BAND),
            offset: 0.0,
        },
        ClipPlane {
            normal: Vector3::new(-k[(0, 0)], -k[(0, 1)], w + GUARD_BAND - k[(0, 2)]),
            offset: 0.0,
        },
        ClipPlane {
            normal: Vector3::new(0.0, k[(1, 1)], k[(1, 2)] + GUARD_BAND),
            offset: 0.0,
        },
        ClipPlane {
            normal: Vector3::new(0.0, -k[(1, 1)], h + GUARD_BAND - k[(1, 2)]),
            offset: 0.0,
        },
    ]
}

/// Most vertices of a triangle clipped by the five planes.
const MAX_POLYGON: usize = 3 + 5;

/// A convex polygon of at most [`MAX_POLYGON`] vertices, without allocation.
#[derive(Clone, Copy)]
struct Polygon {
    vertices: [ClipVertex; MAX_POLYGON],
    len: usize,
}

impl Polygon {
    fn as_slice(&self) -> &[ClipVertex] {
        &self.vertices[..self.len]
    }

    fn push(&mut self, v: ClipVertex) {
        if self.len < MAX_POLYGON {
            self.vertices[self.len] = v;
            self.len += 1;
        }
    }
}

/// Sutherland-Hodgman clipping of a convex polygon against one plane. The
/// intersection of an edge is computed from its endpoints in a canonical
/// order, so two triangles that share the edge get the same new vertex.
fn clip_polygon(polygon: &[ClipVertex], plane: &ClipPlane, out: &mut Polygon) {
    out.len = 0;
    for (i, current) in polygon.iter().enumerate() {
        let next = &polygon[(i + 1) % polygon.len()];
        let dc = plane.distance(&current.position);
        let dn = plane.distance(&next.position);
        if dc >= 0.0 {
            out.push(*current);
        }
        if (dc >= 0.0) != (dn >= 0.0) {
            let (a, b, da, db) =
                if current.position.coords.as_slice() <= next.position.coords.as_slice() {
                    (current, next, dc, dn)
                } else {
                    (next, current, dn, dc)
                };
            let s = da / (da - db);
            let mix = |x: f64, y: f64| x + s * (y - x);
            out.push(ClipVertex {
                position: Point3::new(
                    mix(a.position.x, b.position.x),
                    mix(a.position.y, b.position.y),
                    mix(a.position.z, b.position.z),
                ),
                colour: [
                    mix(a.colour[0], b.colour[0]),
                    mix(a.colour[1], b.colour[1]),
                    mix(a.colour[2], b.colour[2]),
                ],
            });
        }
    }
}

/// Clips, projects and sets up the triangles of face `face` of `vertices`.
/// The triangles that cover no pixel are left out before the face's plane
/// is computed (most faces of a detailed model at a distance).
fn setup_face(
    view: &View<'_>,
    object: u16,
    face: [u32; 3],
    vertices: &Vertices<'_>,
    out: &mut Vec<ScreenTriangle>,
    mut shading: Option<&mut Vec<TriangleShading>>,
) {
    let View {
        camera,
        window,
        k_inverse_transpose,
        planes,
    } = *view;
    let [a, b, c] = face.map(|i| vertices.positions[i as usize]);
    // The polygon to fill, projected, and its colours over z (shading).
    let mut projected = [Projected::default(); MAX_POLYGON];
    let mut colour_over_z = [[0.0; 3]; MAX_POLYGON];
    let len = if vertices.projected.is_empty() {
        let mut polygon = Polygon {
            vertices: [vertices.clip_vertex(face[0]); MAX_POLYGON],
            len: 3,
        };
        polygon.vertices[1] = vertices.clip_vertex(face[1]);
        polygon.vertices[2] = vertices.clip_vertex(face[2]);
        let mut scratch = polygon;
        for plane in planes {
            if polygon
                .as_slice()
                .iter()
                .all(|v| plane.distance(&v.position) >= 0.0)
            {
                continue;
            }
            clip_polygon(polygon.as_slice(), plane, &mut scratch);
            std::mem::swap(&mut polygon, &mut scratch);
            if polygon.len < 3 {
                return;
            }
        }
        for (k, v) in polygon.as_slice().iter().enumerate() {
            projected[k] = Projected::of(&v.position, camera, window);
            colour_over_z[k] = v.colour.map(|c| c * projected[k].inv_z);
        }
        polygon.len
    } else {
        for (k, &i) in face.iter().enumerate() {
            projected[k] = vertices.projected[i as usize];
            if let Some(colour) = vertices.colours.get(i as usize) {
                colour_over_z[k] = colour.map(|c| c * projected[k].inv_z);
            }
        }
        3
    };
    // The fan's triangles that cover a pixel of the window: their corners
    // (positively oriented), twice their area and their pixel boxes.
    let (width, height) = (window.width, window.height);
    let mut covering = [([0; 3], 0, (0, 0), (0, 0)); MAX_POLYGON - 2];
    let mut count = 0;
    for i in 1..len - 1 {
        let mut tri = [0, i, i + 1];
        let mut area2 = edge(
            projected[0].fixed,
            projected[i].fixed,
            projected[i + 1].fixed,
        );
        if area2 == 0 {
            continue;
        }
        if area2 < 0 {
            tri.swap(1, 2);
            area2 = -area2;
        }
        let floor_px = |x: i64| x.div_euclid(SUBPIXEL);
        let ceil_px = |x: i64| -(-x).div_euclid(SUBPIXEL);
        let xs = tri.map(|k| projected[k].fixed[0]);
        let ys = tri.map(|k| projected[k].fixed[1]);
        let x_range = (
            ceil_px(*xs.iter().min().unwrap_or(&0)).max(0),
            floor_px(*xs.iter().max().unwrap_or(&0)).min(width - 1),
        );
        let y_range = (
            ceil_px(*ys.iter().min().unwrap_or(&0)).max(0),
            floor_px(*ys.iter().max().unwrap_or(&0)).min(height - 1),
        );
        if x_range.0 > x_range.1 || y_range.0 > y_range.1 {
            continue;
        }
        covering[count] = (tri, area2, x_range, y_range);
        count += 1;
    }
    if count == 0 {
        return;
    }
    let normal = (b - a).cross(&(c - a));
    let norm = normal.norm();
    if !(norm > 0.0 && norm.is_finite()) {
        return;
    }
    let normal = normal / norm;
    let plane_offset = normal.dot(&a.coords);
    if plane_offset.abs() < 1e-12 {
        return; // seen edge-on: covers no area
    }
    // 1/z along the ray K^-1 (u, v, 1) is (n · K^-1 (u, v, 1)) / (n · a).
    let m = k_inverse_transpose * normal / plane_offset;
    let centroid = (a.coords + b.coords + c.coords) / 3.0;
    let incidence = (normal.dot(&centroid) / centroid.norm()).abs() as f32;
    for &(tri, area2, x_range, y_range) in &covering[..count] {
        let v = tri.map(|k| projected[k].fixed);
        // Edge k is opposite vertex k.
        let bias = [(1, 2), (2, 0), (0, 1)].map(|(s, e)| u8::from(!is_top_left(v[s], v[e])));
        // (Corners within the guard band and boxes within the window fit
        // in 32 bits.)
        out.push(ScreenTriangle {
            inv_z: [m.x, m.y, m.z],
            v: v.map(|p| p.map(|c| c as i32)),
            x_range: (x_range.0 as i32, x_range.1 as i32),
            y_range: (y_range.0 as i32, y_range.1 as i32),
            incidence,
            object,
            bias,
        });
        if let Some(shading) = shading.as_deref_mut() {
            shading.push(TriangleShading {
                colour_over_z: tri.map(|k| colour_over_z[k]),
                vertex_inv_z: tri.map(|k| projected[k].inv_z),
                inv_area: 1.0 / area2 as f64,
            });
        }
    }
}

/// The vertices of an object at its pose, in the camera frame, and their
/// image points (`camera.project`), as a caller that chose the window from
/// them has them: the set-up does not compute them again.
pub(super) struct PosedVertices {
    pub(super) positions: Vec<Point3>,
    pub(super) image_points: Vec<[f64; 2]>,
}

/// Sets up every triangle of every object, in object and face order, and
/// (when `shade`) what shading interpolates over each; `posed`: the first
/// object's vertices posed and projected, when the caller has them.
fn setup(
    camera: &Camera,
    window: &Window,
    objects: &[RenderObject<'_>],
    posed: Option<&PosedVertices>,
    near: f64,
    shade: bool,
) -> (Vec<ScreenTriangle>, Vec<TriangleShading>) {
    let planes = clip_planes(camera, near);
    let k_inverse_transpose = camera
        .k
        .try_inverse()
        .unwrap_or_else(Matrix3::identity)
        .transpose();
    let view = View {
        camera,
        window,
        k_inverse_transpose: &k_inverse_transpose,
        planes: &planes,
    };
    let mut triangles = Vec::new();
    let mut shading = Vec::new();
    for (index, object) in objects.iter().enumerate() {
        let mesh = object.mesh;
        let given = posed.filter(|_| index == 0);
        let transformed: Vec<Point3>;
        let positions: &[Point3] = match given {
            Some(posed) => &posed.positions,
            None => {
                transformed = mesh
                    .vertices
                    .iter()
                    .map(|x| object.pose.transform_point(x))
                    .collect();
                &transformed
            }
        };
        let colours: Vec<[f64; 3]> = if shade {
            (0..positions.len())
                .map(|i| {
                    let c = mesh.colors.as_ref().map_or(DEFAULT_COLOUR, |c| c[i]);
                    c.map(f64::from)
                })
                .collect()
        } else {
            Vec::new()
        };
        // An object wholly inside the visible volume needs no clipping:
        // each vertex is projected once, not once per face.
        let inside = positions
            .iter()
            .all(|p| planes.iter().all(|plane| plane.distance(p) >= 0.0));
        let projected: Vec<Projected> = match (inside, given) {
            (false, _) => Vec::new(),
            (true, Some(posed)) => positions
                .iter()
                .zip(&posed.image_points)
                .map(|(p, &uv)| Projected::at(p, uv, window))
                .collect(),
            (true, None) => positions
                .iter()
                .map(|p| Projected::of(p, camera, window))
                .collect(),
        };
        let vertices = Vertices {
            positions,
            colours: &colours,
            projected: &projected,
        };
        let id = u16::try_from(index + 1).unwrap_or(u16::MAX);
        let per_face: Vec<(Vec<ScreenTriangle>, Vec<TriangleShading>)> = mesh
            .faces
            .par_chunks(1024)
            .map(|faces| {
                let mut out = Vec::with_capacity(faces.len());
                let mut out_shading = Vec::new();
                for &face in faces {
                    setup_face(
                        &view,
                        id,
                        face,
                        &vertices,
                        &mut out,
                        shade.then_some(&mut out_shading),
                    );
                }
                (out, out_shading)
            })
            .collect();
        triangles.reserve(per_face.iter().map(|(t, _)| t.len()).sum());
        for (chunk, chunk_shading) in per_face {
            triangles.extend(chunk);
            shading.extend(chunk_shading);
        }
    }
    (triangles, shading)
}

/// Fills one band of rows starting at `row0`; the pixels nothing covers
/// get depth 0.
fn fill_band(
    band: Band<'_>,
    row0: i64,
    window: &Window,
    scene: &Triangles<'_>,
    bin: &[u32],
    options: &RenderOptions,
) {
    let Triangles {
        triangles,
        shading,
        buffers,
    } = *scene;
    let width = window.width;
    let row1 = row0 + (band.z.len() as i64) / width - 1;
    for &index in bin {
        let t = &triangles[index as usize];
        let (y0, y1) = (
            i64::from(t.y_range.0).max(row0),
            i64::from(t.y_range.1).min(row1),
        );
        if y0 > y1 {
            continue;
        }
        let [v0, v1, v2] = t.v.map(|p| p.map(i64::from));
        let bias = t.bias.map(i64::from);
        let x_range = (i64::from(t.x_range.0), i64::from(t.x_range.1));
        let buffer = &buffers[usize::from(t.object) - 1];
        // Change of each edge function per pixel step in x.
        let step = [
            -(v2[1] - v1[1]) * SUBPIXEL,
            -(v0[1] - v2[1]) * SUBPIXEL,
            -(v1[1] - v0[1]) * SUBPIXEL,
        ];
        for y in y0..=y1 {
            let p = [x_range.0 * SUBPIXEL, y * SUBPIXEL];
            let mut e = [edge(v1, v2, p), edge(v2, v0, p), edge(v0, v1, p)];
            let row_start = ((y - row0) * width) as usize;
            let v = (y + window.y0) as f64 + PIXEL_CENTRE;
            for x in x_range.0..=x_range.1 {
                if e[0] >= bias[0] && e[1] >= bias[1] && e[2] >= bias[2] {
                    let u = (x + window.x0) as f64 + PIXEL_CENTRE;
                    let z = 1.0 / (t.inv_z[0] * u + t.inv_z[1] * v + t.inv_z[2]);
                    let i = row_start + x as usize;
                    if let Some(zf) =
                        (z.is_finite() && z >= options.near * (1.0 - 1e-9) && z <= options.far)
                            .then(|| buffer.read_back(z))
                            .flatten()
                        && zf < band.z[i]
                    {
                        band.z[i] = zf;
                        band.object[i] = t.object;
                        band.incidence[i] = t.incidence;
                        if let Some(s) = shading.get(index as usize) {
                            let w = [
                                e[0] as f64 * s.inv_area,
                                e[1] as f64 * s.inv_area,
                                e[2] as f64 * s.inv_area,
                            ];
                            let inv_z_vertices = w[0] * s.vertex_inv_z[0]
                                + w[1] * s.vertex_inv_z[1]
                                + w[2] * s.vertex_inv_z[2];
                            for (c, out) in band.colour[i].iter_mut().enumerate() {
                                let over_z = w[0] * s.colour_over_z[0][c]
                                    + w[1] * s.colour_over_z[1][c]
                                    + w[2] * s.colour_over_z[2][c];
                                *out = (over_z / inv_z_vertices) as f32;
                            }
                        }
                    }
                }
                e[0] += step[0];
                e[1] += step[1];
                e[2] += step[2];
            }
        }
    }
    for (d, &o) in band.z.iter_mut().zip(band.object.iter()) {
        if o == 0 {
            *d = 0.0;
        }
    }
}

/// Renders `objects` into the pixels of `window`; see [`super::render`].
pub(super) fn rasterize(
    camera: &Camera,
    objects: &[RenderObject<'_>],
    posed: Option<&PosedVertices>,
    options: &RenderOptions,
    window: Window,
) -> Render {
    let (width, height) = (window.width.max(0) as usize, window.height.max(0) as usize);
    let (triangles, shading) = setup(camera, &window, objects, posed, options.near, options.shade);
    let buffers: Vec<DepthBuffer> = objects
        .iter()
        .map(|object| DepthBuffer::of(object, options.near))
        .collect();
    let scene = Triangles {
        triangles: &triangles,
        shading: &shading,
        buffers: &buffers,
    };
    let pixels = width * height;
    let mut z = vec![f32::INFINITY; pixels];
    let mut object = vec![0u16; pixels];
    let mut incidence = vec![0f32; pixels];
    let mut colour = if options.shade {
        vec![[0f32; 3]; pixels]
    } else {
        Vec::new()
    };
    if width > 0 {
        let chunk = width * BAND_ROWS;
        // The triangles of each band, in drawing order.
        let mut bins: Vec<Vec<u32>> = vec![Vec::new(); pixels.div_ceil(chunk)];
        for (i, t) in triangles.iter().enumerate() {
            for bin in
                &mut bins[t.y_range.0 as usize / BAND_ROWS..=t.y_range.1 as usize / BAND_ROWS]
            {
                bin.push(i as u32);
            }
        }
        let colour_chunks: Vec<&mut [[f32; 3]]> = if options.shade {
            colour.chunks_mut(chunk).collect()
        } else {
            (0..pixels.div_ceil(chunk)).map(|_| &mut [][..]).collect()
        };
        z.par_chunks_mut(chunk)
            .zip(object.par_chunks_mut(chunk))
            .zip(incidence.par_chunks_mut(chunk))
            .zip(colour_chunks)
            .zip(&bins)
            .enumerate()
            .for_each(|(b, ((((z, object), incidence), colour), bin))| {
                let band = Band {
                    z,
                    object,
                    incidence,
                    colour,
                };
                fill_band(band, (b * BAND_ROWS) as i64, &window, &scene, bin, options);
            });
    }
    let rgb = options.shade.then(|| {
        colour
            .iter()
            .zip(&incidence)
            .map(|(c, &cos)| {
                let shade = options.light.ambient + options.light.diffuse * cos;
                c.map(|v| (v * shade).round().clamp(0.0, 255.0) as u8)
            })
            .collect()
    });
    Render {
        x0: window.x0 as u32,
        y0: window.y0 as u32,
        width: width as u32,
        height: height as u32,
        depth: z,
        object,
        incidence,
        rgb,
    }
}
