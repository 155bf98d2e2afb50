//! Pictures of poses, like the figures of pose-estimation papers: the model
//! rendered at the estimated pose and blended over the RGB image, its
//! contour, the ground truth's contour in a second colour, and a caption
//! strip (object, image, ADD(-S) / diameter, pass or fail) in an embedded
//! bitmap font.
//!
//! The contours are those of the rendered silhouettes (the whole model,
//! occluded parts included, as the ground-truth masks `mask/` of BOP
//! datasets): the two-pixel band where the silhouette meets its outside.
//! The colours are Okabe and Ito's sky blue (estimate) and vermillion
//! (ground truth), which colour-blind readers tell apart, and which differ
//! in grey too.
//!
//! `select` picks the targets to draw (worst, best, median, all) and
//! finds the estimate a run scored for each.

mod font;
pub mod gallery;
pub(crate) mod select;

pub use font::{draw_text, fill_rect, text_width};
pub use select::{EstimateFinder, Selection, ShownTarget};

use image::imageops::FilterType;

use crate::image_io::RgbImage;
use crate::math::{Camera, Pose};
use crate::mesh::Mesh;
use crate::render::{Render, render_depth_window};

/// Colour of the estimate: its shaded fill and its contour (sky blue).
pub const ESTIMATE_COLOUR: [u8; 3] = [86, 180, 233];
/// Colour of the ground truth's contour (vermillion).
pub const TRUTH_COLOUR: [u8; 3] = [213, 94, 0];
/// Colour of "pass" in the caption (bluish green).
pub const PASS_COLOUR: [u8; 3] = [0, 158, 115];
/// Colour of "fail" in the caption (reddish purple).
pub const FAIL_COLOUR: [u8; 3] = [204, 121, 167];
/// Weight of the estimate's fill over the image.
const FILL_ALPHA: f32 = 0.5;
/// Scale of the caption's 8 x 8 font (16 px letters).
const CAPTION_SCALE: u32 = 2;
/// Height of a caption line (px).
const CAPTION_LINE: u32 = 22;
/// Height of the caption strip under the image (px): three lines.
pub const CAPTION_HEIGHT: u32 = 3 * CAPTION_LINE + 8;
/// Background of the caption strip.
const CAPTION_BACKGROUND: [u8; 3] = [30, 30, 30];

/// What an overlay shows: an image, its camera, a model and its poses.
#[derive(Clone, Copy, Debug)]
pub struct OverlayScene<'a> {
    /// The RGB image, of the camera's size.
    pub rgb: &'a RgbImage,
    /// The camera.
    pub camera: &'a Camera,
    /// The object's model (mm).
    pub mesh: &'a Mesh,
    /// The ground-truth pose.
    pub truth: Pose,
    /// The estimated pose; `None` draws the ground truth's contour alone
    /// (a target without an estimate).
    pub estimate: Option<Pose>,
}

/// The caption strip's text.
#[derive(Clone, Debug, PartialEq)]
pub struct Caption {
    /// First line: the object and the image.
    pub title: String,
    /// Second line: the error.
    pub detail: String,
    /// Pass (`true`) or fail, drawn after the detail in its colour.
    pub passed: bool,
}

/// A drawn overlay.
#[derive(Clone, Debug, PartialEq)]
pub struct Overlay {
    /// The picture: the image with the overlay, and the caption strip under it.
    pub image: RgbImage,
    /// Pixels of the ground truth's contour (the image's size, without the strip).
    pub truth_contour: Vec<bool>,
    /// Pixels of the estimate's contour, when there is an estimate.
    pub estimate_contour: Option<Vec<bool>>,
    /// The box `[x0, y0, x1, y1)` of the image around both silhouettes (the
    /// ground truth's alone when the estimate is not seen): what a
    /// thumbnail shows.
    pub focus: [u32; 4],
}

/// A rendered silhouette in image coordinates.
struct Silhouette {
    mask: Vec<bool>,
    render: Render,
}

fn silhouette(camera: &Camera, mesh: &Mesh, pose: &Pose) -> Silhouette {
    let render = render_depth_window(camera, mesh, pose);
    let width = camera.width as usize;
    let mut mask = vec![false; width * camera.height as usize];
    for y in 0..render.height as usize {
        let row = (render.y0 as usize + y) * width + render.x0 as usize;
        for x in 0..render.width as usize {
            mask[row + x] = render.object[y * render.width as usize + x] != 0;
        }
    }
    Silhouette { mask, render }
}

/// The contour of a mask of `width` x `height` pixels: every pixel that
/// differs from one of its four neighbours in the image, that is the band
/// of two pixels where the mask meets its outside (the image's border is
/// not an edge). Every contour pixel is within 1 px of the mask's edge,
/// and every edge pixel is on the contour.
pub fn contour(mask: &[bool], width: u32, height: u32) -> Vec<bool> {
    let (w, h) = (width as usize, height as usize);
    let mut out = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let m = mask[i];
            out[i] = (x > 0 && mask[i - 1] != m)
                || (x + 1 < w && mask[i + 1] != m)
                || (y > 0 && mask[i - w] != m)
                || (y + 1 < h && mask[i + w] != m);
        }
    }
    out
}

/// The box `[x0, y0, x1, y1)` of a mask's pixels, `None` when it is empty.
fn mask_box(mask: &[bool], width: u32) -> Option<[u32; 4]> {
    let w = width as usize;
    let mut b: Option<[u32; 4]> = None;
    for (i, _) in mask.iter().enumerate().filter(|(_, m)| **m) {
        let (x, y) = ((i % w) as u32, (i / w) as u32);
        b = Some(match b {
            None => [x, y, x + 1, y + 1],
            Some([x0, y0, x1, y1]) => [x0.min(x), y0.min(y), x1.max(x + 1), y1.max(y + 1)],
        });
    }
    b
}

fn blend(under: [u8; 3], over: [f32; 3], alpha: f32) -> [u8; 3] {
    let mix = |a: u8, b: f32| {
        (f32::from(a) * (1.0 - alpha) + b * alpha)
            .round()
            .clamp(0.0, 255.0) as u8
    };
    [
        mix(under[0], over[0]),
        mix(under[1], over[1]),
        mix(under[2], over[2]),
    ]
}

/// Draws the overlay of `scene` with `caption` under it.
pub fn draw_overlay(scene: &OverlayScene<'_>, caption: &Caption) -> Overlay {
    let (width, height) = (scene.camera.width, scene.camera.height);
    let truth = silhouette(scene.camera, scene.mesh, &scene.truth);
    let estimate = scene
        .estimate
        .map(|pose| silhouette(scene.camera, scene.mesh, &pose));
    let mut image = RgbImage {
        width,
        height: height + CAPTION_HEIGHT,
        pixels: Vec::with_capacity((width * (height + CAPTION_HEIGHT)) as usize),
    };
    image.pixels.extend_from_slice(&scene.rgb.pixels);
    image.pixels.resize(
        (width * (height + CAPTION_HEIGHT)) as usize,
        CAPTION_BACKGROUND,
    );
    let truth_contour = contour(&truth.mask, width, height);
    let estimate_contour = estimate.as_ref().map(|e| {
        // The fill: the estimate's colour shaded by the surface's angle to
        // the viewing ray, half over the image.
        let r = &e.render;
        for y in 0..r.height {
            for x in 0..r.width {
                let k = (y * r.width + x) as usize;
                if r.object[k] == 0 {
                    continue;
                }
                let shade = 0.35 + 0.65 * r.incidence[k];
                let tint = ESTIMATE_COLOUR.map(|c| f32::from(c) * shade);
                let i = ((r.y0 + y) * width + r.x0 + x) as usize;
                image.pixels[i] = blend(image.pixels[i], tint, FILL_ALPHA);
            }
        }
        contour(&e.mask, width, height)
    });
    for (contour, colour) in estimate_contour
        .iter()
        .map(|c| (c, ESTIMATE_COLOUR))
        .chain(std::iter::once((&truth_contour, TRUTH_COLOUR)))
    {
        for (pixel, _) in image.pixels.iter_mut().zip(contour).filter(|(_, c)| **c) {
            *pixel = colour;
        }
    }
    draw_caption(&mut image, height, caption);
    let boxes = [
        mask_box(&truth.mask, width),
        estimate.as_ref().and_then(|e| mask_box(&e.mask, width)),
    ];
    let focus = boxes
        .into_iter()
        .flatten()
        .reduce(|a, b| {
            [
                a[0].min(b[0]),
                a[1].min(b[1]),
                a[2].max(b[2]),
                a[3].max(b[3]),
            ]
        })
        .unwrap_or([0, 0, width, height]);
    Overlay {
        image,
        truth_contour,
        estimate_contour,
        focus,
    }
}

/// Draws the caption strip below row `top`: the title; the detail and the
/// verdict in its colour; the legend of the two colours.
fn draw_caption(image: &mut RgbImage, top: u32, caption: &Caption) {
    let white = [240, 240, 240];
    let pad = 6;
    let line1 = top + 5;
    let line2 = line1 + CAPTION_LINE;
    draw_text(image, pad, line1, &caption.title, CAPTION_SCALE, white);
    draw_text(image, pad, line2, &caption.detail, CAPTION_SCALE, white);
    let (word, colour) = if caption.passed {
        ("pass", PASS_COLOUR)
    } else {
        ("fail", FAIL_COLOUR)
    };
    let x = pad + text_width(&caption.detail, CAPTION_SCALE) + text_width(" ", CAPTION_SCALE);
    let letter = font::GLYPH * CAPTION_SCALE;
    fill_rect(
        image,
        x - 2,
        line2 - 2,
        text_width(word, CAPTION_SCALE) + 4,
        letter + 4,
        colour,
    );
    draw_text(image, x, line2, word, CAPTION_SCALE, CAPTION_BACKGROUND);
    let line3 = line2 + CAPTION_LINE;
    let mut x = pad;
    for (text, colour) in [
        ("estimate", ESTIMATE_COLOUR),
        ("ground truth", TRUTH_COLOUR),
    ] {
        fill_rect(image, x, line3, letter, letter, colour);
        x += letter + 6;
        draw_text(image, x, line3, text, CAPTION_SCALE, white);
        x += text_width(text, CAPTION_SCALE) + letter;
    }
}

impl Overlay {
    /// A `side` x `side` thumbnail of the picture around its [`Overlay::focus`]:
    /// the box made square with a margin, clipped to the image (the caption
    /// strip left out), scaled to fit.
    pub fn thumbnail(&self, side: u32) -> RgbImage {
        let width = self.image.width;
        let height = self.image.height - CAPTION_HEIGHT;
        let [x0, y0, x1, y1] = self.focus;
        let size = ((x1 - x0).max(y1 - y0) + 24).max(48).min(width.min(height));
        let centre = [(x0 + x1) / 2, (y0 + y1) / 2];
        let left = centre[0].saturating_sub(size / 2).min(width - size);
        let top = centre[1].saturating_sub(size / 2).min(height - size);
        let mut crop = image::RgbImage::new(size, size);
        for y in 0..size {
            for x in 0..size {
                let p = self.image.pixels[((top + y) * width + left + x) as usize];
                crop.put_pixel(x, y, image::Rgb(p));
            }
        }
        let scaled = image::imageops::resize(&crop, side, side, FilterType::Triangle);
        RgbImage {
            width: side,
            height: side,
            pixels: scaled
                .into_raw()
                .chunks_exact(3)
                .map(|c| [c[0], c[1], c[2]])
                .collect(),
        }
    }
}
