//! A CPU z-buffer renderer for depth, instance masks and vertex-coloured RGB.
//!
//! Conventions (those of BOP data):
//! - depth is the z coordinate of the surface in the camera frame (mm), not
//!   the length of the ray; 0 where no surface is seen. It is z as the BOP
//!   toolkit's OpenGL renderer reads it back: through a 16-bit depth buffer
//!   whose clip planes are the nearest and farthest z of the object's
//!   bounding box at its pose (each object its own planes), converted back
//!   to z in float32; a surface at the far plane is not drawn (the buffer's
//!   clear value). On LM-O this reproduces the toolkit's per-pair VSD
//!   errors exactly for 99 % of them;
//! - pixel `(u, v)` samples the ray through the point `(u + 0.5, v + 0.5)`
//!   of the image plane in the coordinates of the camera matrix `K`, as the
//!   BOP toolkit's OpenGL renderer does (its projection maps `K`'s image
//!   coordinates onto window coordinates, and OpenGL samples each pixel at
//!   its centre, half a pixel in); its depth images, its masks and its VSD
//!   follow this rule, so posebench's do too. (Back-projection, as in VSD's
//!   distance images, uses the integer pixel coordinates, as the toolkit's
//!   `depth_im_to_dist_im_fast` does.)
//! - geometry in front of the near plane is clipped away (polygons are cut
//!   at the plane, so an object the near plane slices shows its cut, not a
//!   hole or a wrap-around), and surfaces beyond the far plane are not drawn.
//!
//! Triangles are clipped in the camera frame, projected to fixed-point
//! screen coordinates (1/256 px) and filled with exact integer edge
//! functions and the top-left rule: two triangles that share an edge cover
//! every pixel along it exactly once, so there are no cracks and no double
//! hits. Depth is the exact intersection of each pixel's ray with the
//! triangle's plane. Rows are rendered in parallel bands; the result does not
//! depend on the thread count (within a band, triangles are drawn in object
//! and face order, and the nearer fragment wins, the earlier one on ties).

mod raster;

use crate::cache::{Cache, Key, Kind};
use crate::math::{Camera, Pose};
use crate::mesh::Mesh;

/// One model in a scene to render.
#[derive(Clone, Copy, Debug)]
pub struct RenderObject<'a> {
    /// The mesh (model frame, mm).
    pub mesh: &'a Mesh,
    /// Model-to-camera pose.
    pub pose: Pose,
}

/// Settings of a render.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderOptions {
    /// Near clipping distance along z (mm).
    pub near: f64,
    /// Far clipping distance along z (mm).
    pub far: f64,
    /// Whether to shade an RGB image from the vertex colours.
    pub shade: bool,
    /// The light of the shading.
    pub light: Light,
}

/// Lambertian shading with the light at the camera: a pixel's colour is
/// its vertex colour times `ambient + diffuse * |cos|`, the cosine between
/// the surface normal and the viewing ray ([`Render::incidence`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    /// Light reaching every surface.
    pub ambient: f32,
    /// Light reaching a surface that faces the camera, on top.
    pub diffuse: f32,
}

impl Default for Light {
    fn default() -> Self {
        Light {
            ambient: 0.35,
            diffuse: 0.65,
        }
    }
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            near: 10.0,
            far: 10_000.0,
            shade: false,
            light: Light::default(),
        }
    }
}

/// Colour of meshes that have no vertex colours.
pub const DEFAULT_COLOUR: [u8; 3] = [180, 180, 180];

/// A rendered image, or a window of one: per pixel, row-major, `width *
/// height` values; the window's pixel `(x, y)` is the image's `(x0 + x, y0 + y)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Render {
    /// Image column of the window's first column (0 for a whole image).
    pub x0: u32,
    /// Image row of the window's first row (0 for a whole image).
    pub y0: u32,
    /// Window width (the image's for a whole image).
    pub width: u32,
    /// Window height (the image's for a whole image).
    pub height: u32,
    /// Depth (z, mm); 0 where nothing was drawn.
    pub depth: Vec<f32>,
    /// 1 + the index of the object seen at the pixel; 0 for none.
    pub object: Vec<u16>,
    /// `|cos|` of the angle between the surface normal and the viewing ray
    /// (to the triangle's centroid): 1 facing the camera, 0 at grazing
    /// angles; 0 where nothing was drawn.
    pub incidence: Vec<f32>,
    /// The shaded RGB image, when asked for.
    pub rgb: Option<Vec<[u8; 3]>>,
}

impl Render {
    /// The mask of pixels where object `index` (0-based) is seen.
    pub fn visible_mask(&self, index: usize) -> Vec<bool> {
        let id = index as u16 + 1;
        self.object.iter().map(|&o| o == id).collect()
    }

    /// The mask of pixels where anything was drawn.
    pub fn coverage_mask(&self) -> Vec<bool> {
        self.object.iter().map(|&o| o != 0).collect()
    }
}

/// Renders `objects` seen by `camera`, the whole image. At most 65,535 objects.
pub fn render(camera: &Camera, objects: &[RenderObject<'_>], options: &RenderOptions) -> Render {
    let window = raster::Window {
        x0: 0,
        y0: 0,
        width: i64::from(camera.width),
        height: i64::from(camera.height),
    };
    raster::rasterize(camera, objects, None, options, window)
}

/// Renders one model alone, depth only (what VSD and full masks need), the
/// whole image.
pub fn render_depth(camera: &Camera, mesh: &Mesh, pose: &Pose) -> Render {
    render(
        camera,
        &[RenderObject { mesh, pose: *pose }],
        &RenderOptions::default(),
    )
}

/// [`render_depth`] inside the box of the image that the model's projection
/// can cover (its vertices' projections, a pixel of margin, clipped to the
/// image): the same values there, nothing computed or stored outside. The
/// whole image when a vertex is not in front of the near plane.
pub fn render_depth_window(camera: &Camera, mesh: &Mesh, pose: &Pose) -> Render {
    let options = RenderOptions::default();
    let (w, h) = (i64::from(camera.width), i64::from(camera.height));
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    let mut in_front = true;
    // The vertices posed and projected here serve the set-up too.
    let mut posed = raster::PosedVertices {
        positions: Vec::with_capacity(mesh.vertices.len()),
        image_points: Vec::with_capacity(mesh.vertices.len()),
    };
    for v in &mesh.vertices {
        let p = pose.transform_point(v);
        if p.z.is_nan() || p.z < options.near {
            in_front = false;
            break;
        }
        let [u, v] = camera.project(&p);
        lo = [lo[0].min(u), lo[1].min(v)];
        hi = [hi[0].max(u), hi[1].max(v)];
        posed.positions.push(p);
        posed.image_points.push([u, v]);
    }
    let window = if in_front && lo[0].is_finite() && hi[0].is_finite() {
        // Pixel x samples x + 0.5: the covered columns lie in
        // [lo - 0.5, hi - 0.5]; one pixel of margin absorbs the snapping.
        let x0 = ((lo[0] - 1.5).floor() as i64).clamp(0, w);
        let y0 = ((lo[1] - 1.5).floor() as i64).clamp(0, h);
        let x1 = ((hi[0] + 0.5).ceil() as i64).clamp(0, w);
        let y1 = ((hi[1] + 0.5).ceil() as i64).clamp(0, h);
        raster::Window {
            x0,
            y0,
            width: x1 - x0,
            height: y1 - y0,
        }
    } else {
        raster::Window {
            x0: 0,
            y0: 0,
            width: w,
            height: h,
        }
    };
    raster::rasterize(
        camera,
        &[RenderObject { mesh, pose: *pose }],
        in_front.then_some(&posed),
        &options,
        window,
    )
}

/// The depth of a render in its window, what VSD reads of one: row-major,
/// `width * height` values, the window's pixel `(x, y)` the image's
/// `(x0 + x, y0 + y)`; 0 where nothing was drawn.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthWindow {
    /// Image column of the window's first column.
    pub x0: u32,
    /// Image row of the window's first row.
    pub y0: u32,
    /// Window width.
    pub width: u32,
    /// Window height.
    pub height: u32,
    /// Depth (z, mm).
    pub depth: Vec<f32>,
}

impl From<Render> for DepthWindow {
    fn from(render: Render) -> Self {
        DepthWindow {
            x0: render.x0,
            y0: render.y0,
            width: render.width,
            height: render.height,
            depth: render.depth,
        }
    }
}

/// The depth windows kept in the cache: bump the version when the
/// renderer's depth or [`DepthWindow::encode`] changes.
const CACHED_DEPTH_WINDOW: Kind = Kind {
    folder: "depth-windows",
    version: 1,
};

/// What a mesh gives its cached depth windows' keys: its vertices' and
/// faces' exact values (computed once per mesh, for
/// [`depth_window_cached`]).
pub fn mesh_key(mesh: &Mesh) -> Key {
    let vertices: Vec<f64> = mesh.vertices.iter().flat_map(|v| [v.x, v.y, v.z]).collect();
    let faces: Vec<u32> = mesh.faces.iter().flatten().copied().collect();
    Key::builder(&CACHED_DEPTH_WINDOW)
        .f64s(&vertices)
        .u32s(&faces)
        .finish()
}

/// [`render_depth_window`]'s depth of `mesh` (whose [`mesh_key`] is
/// `mesh_key`) at `pose`, read from `cache` where it holds it for this
/// camera, and written to it where it does not: the same values either
/// way. For renders that runs repeat: ground truths.
pub fn depth_window_cached(
    camera: &Camera,
    mesh: &Mesh,
    mesh_key: &Key,
    pose: &Pose,
    cache: &Cache,
) -> DepthWindow {
    let seen: Vec<f64> = camera
        .k
        .iter()
        .chain(pose.rotation.iter())
        .chain(pose.translation.iter())
        .copied()
        .collect();
    let key = Key::builder(&CACHED_DEPTH_WINDOW)
        .key(mesh_key)
        .f64s(&seen)
        .u64(u64::from(camera.width))
        .u64(u64::from(camera.height))
        .finish();
    cache.get_or_make(
        &CACHED_DEPTH_WINDOW,
        &key,
        |bytes| DepthWindow::decode(bytes, camera),
        || render_depth_window(camera, mesh, pose).into(),
        DepthWindow::encode,
    )
}

impl DepthWindow {
    /// The window as bytes, little-endian: `x0, y0, width, height` (`u32`),
    /// then runs over the pixels in order, each a count of pixels of depth 0
    /// and a count of others (`u32`) followed by those others' bits.
    pub fn encode(&self) -> Vec<u8> {
        let mut bytes = Vec::with_capacity(16 + 2 * self.depth.len());
        for v in [self.x0, self.y0, self.width, self.height] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        let mut rest = &self.depth[..];
        while !rest.is_empty() {
            let zeros = rest.iter().take_while(|d| d.to_bits() == 0).count();
            let drawn = rest[zeros..]
                .iter()
                .take_while(|d| d.to_bits() != 0)
                .count();
            bytes.extend_from_slice(&(zeros as u32).to_le_bytes());
            bytes.extend_from_slice(&(drawn as u32).to_le_bytes());
            for d in &rest[zeros..zeros + drawn] {
                bytes.extend_from_slice(&d.to_bits().to_le_bytes());
            }
            rest = &rest[zeros + drawn..];
        }
        bytes
    }

    /// The window [`Self::encode`] wrote, if `bytes` are one that lies in
    /// `camera`'s image with runs that add up to its pixels.
    pub fn decode(bytes: &[u8], camera: &Camera) -> Option<Self> {
        if !bytes.len().is_multiple_of(4) {
            return None;
        }
        let mut words = bytes
            .chunks_exact(4)
            .map(|w| u32::from_le_bytes(w.try_into().unwrap()));
        let [x0, y0, width, height] = [(); 4].map(|()| words.next());
        let (x0, y0, width, height) = (x0?, y0?, width?, height?);
        let fits = |start: u32, size: u32, image: u32| {
            start.checked_add(size).is_some_and(|end| end <= image)
        };
        if !fits(x0, width, camera.width) || !fits(y0, height, camera.height) {
            return None;
        }
        let pixels = width as usize * height as usize;
        let mut depth = Vec::with_capacity(pixels);
        while depth.len() < pixels {
            let (zeros, drawn) = (words.next()? as usize, words.next()? as usize);
            if zeros + drawn > pixels - depth.len() {
                return None;
            }
            depth.resize(depth.len() + zeros, 0.0);
            for _ in 0..drawn {
                depth.push(f32::from_bits(words.next()?));
            }
        }
        words.next().is_none().then_some(DepthWindow {
            x0,
            y0,
            width,
            height,
            depth,
        })
    }
}

/// A depth image in the 16-bit PNG convention: `round(z / depth_scale)`,
/// saturated at 65,535, 0 where there is no depth.
pub fn depth_to_u16(depth: &[f32], depth_scale: f64) -> Vec<u16> {
    depth
        .iter()
        .map(|&z| {
            if z > 0.0 {
                (f64::from(z) / depth_scale).round().clamp(0.0, 65_535.0) as u16
            } else {
                0
            }
        })
        .collect()
}

/// The bounding box `[x, y, width, height]` of a mask (BOP's `bbox_obj`
/// convention), `[-1, -1, -1, -1]` when the mask is empty.
pub fn mask_bbox(mask: &[bool], width: u32) -> [i64; 4] {
    let w = width as usize;
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for (i, _) in mask.iter().enumerate().filter(|(_, m)| **m) {
        let (x, y) = (i % w, i / w);
        x0 = x0.min(x);
        y0 = y0.min(y);
        x1 = x1.max(x);
        y1 = y1.max(y);
    }
    if x0 == usize::MAX {
        return [-1, -1, -1, -1];
    }
    [
        x0 as i64,
        y0 as i64,
        (x1 - x0 + 1) as i64,
        (y1 - y0 + 1) as i64,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Matrix3, Point3, Vector3};

    /// A 40 mm cube about the origin.
    fn cube() -> Mesh {
        let vertices = (0..8)
            .map(|c| {
                let s = |bit: u32| if c >> bit & 1 == 0 { -20.0 } else { 20.0 };
                Point3::new(s(0), s(1), s(2))
            })
            .collect();
        let faces = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        Mesh {
            vertices,
            normals: None,
            colors: None,
            faces,
        }
    }

    fn pose(x: f64) -> Pose {
        let rotation = nalgebra::Rotation3::from_euler_angles(0.3, -0.2, 0.5);
        Pose {
            rotation: Matrix3::from(rotation),
            translation: Vector3::new(x, 10.0, 400.0),
        }
    }

    #[test]
    fn a_cached_depth_window_is_the_depth_rendered() {
        let dir = tempfile::tempdir().unwrap();
        let cache = Cache::at(dir.path());
        let (camera, mesh) = (Camera::linemod(), cube());
        let key = mesh_key(&mesh);
        for x in [0.0, 30.0] {
            let rendered: DepthWindow = render_depth_window(&camera, &mesh, &pose(x)).into();
            assert!(rendered.depth.iter().any(|&d| d > 0.0) && rendered.depth.contains(&0.0));
            assert_eq!(
                depth_window_cached(&camera, &mesh, &key, &pose(x), &cache),
                rendered
            );
            assert_eq!(
                depth_window_cached(&camera, &mesh, &key, &pose(x), &cache),
                rendered
            );
        }
        // One entry per pose; another camera or mesh is another entry.
        let entries = || {
            std::fs::read_dir(dir.path().join("depth-windows"))
                .unwrap()
                .count()
        };
        assert_eq!(entries(), 2);
        let mut wider = camera;
        wider.k[(0, 0)] *= 1.5;
        depth_window_cached(&wider, &mesh, &key, &pose(0.0), &cache);
        assert_eq!(entries(), 3);
        let mut bigger = mesh.clone();
        bigger.vertices[0].x -= 1.0;
        depth_window_cached(&camera, &bigger, &mesh_key(&bigger), &pose(0.0), &cache);
        assert_eq!(entries(), 4);
    }

    #[test]
    fn depth_window_decoding_refuses_what_encoding_cannot_write() {
        let camera = Camera::linemod();
        let window: DepthWindow = render_depth_window(&camera, &cube(), &pose(0.0)).into();
        let encoded = window.encode();
        assert_eq!(DepthWindow::decode(&encoded, &camera), Some(window.clone()));
        // Cut short, one word too many, a window past the image's edge, and
        // runs that add up to more pixels than the window's.
        let mut longer = encoded.clone();
        longer.extend_from_slice(&[0; 4]);
        let mut past_edge = encoded.clone();
        past_edge[..4].copy_from_slice(&(camera.width - window.width + 1).to_le_bytes());
        let mut too_many = encoded.clone();
        too_many[16..20].copy_from_slice(&(window.width * window.height + 1).to_le_bytes());
        for bad in [
            &encoded[..encoded.len() - 4],
            &longer,
            &past_edge,
            &too_many,
            &[],
        ] {
            assert_eq!(DepthWindow::decode(bad, &camera), None);
        }
    }
}
