//! A CPU z-buffer renderer for depth, instance masks and vertex-coloured RGB.
//!
//! Conventions (those of BOP data):
//! - depth is the z coordinate of the surface in the camera frame (mm), not
//!   the length of the ray; 0 where no surface is seen;
//! - pixel `(u, v)` samples the ray through the point `(u, v)` of the image
//!   plane, so pixel centres are at integer coordinates as in OpenCV (the
//!   BOP toolkit's OpenGL renderer samples half a pixel further, at
//!   `u + 0.5`);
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
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            near: 10.0,
            far: 10_000.0,
            shade: false,
        }
    }
}

/// Colour of meshes that have no vertex colours.
pub const DEFAULT_COLOUR: [u8; 3] = [180, 180, 180];

/// A rendered image: per pixel, row-major, `width * height` values.
#[derive(Clone, Debug, PartialEq)]
pub struct Render {
    /// Image width.
    pub width: u32,
    /// Image height.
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

/// Renders `objects` seen by `camera`. At most 65,535 objects.
pub fn render(camera: &Camera, objects: &[RenderObject<'_>], options: &RenderOptions) -> Render {
    raster::rasterize(camera, objects, options)
}

/// Renders one model alone, depth only (what VSD and full masks need).
pub fn render_depth(camera: &Camera, mesh: &Mesh, pose: &Pose) -> Render {
    render(
        camera,
        &[RenderObject { mesh, pose: *pose }],
        &RenderOptions::default(),
    )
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
