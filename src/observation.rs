//! What the method sees of one object instance: the points of its segmented
//! depth, their colours and pixels, and (for networks that read colour) a
//! square RGB crop around the mask.
//!
//! The pixels of the mask that have depth are back-projected with the
//! intrinsics (`X = (u - cx) Z / fx`, `Y = (v - cy) Z / fy`, pixel centres at
//! integer coordinates as in DenseFusion), and N of them are drawn without
//! replacement, seeded per instance and kept in image order. When the mask
//! has fewer than N such pixels the list is repeated from its start, as
//! DenseFusion's `np.pad(..., 'wrap')` does. `prepare-data samples` and
//! `run-eval` share this code, so a network sees at evaluation exactly the
//! kind of input it was trained on.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::dataset::ImageId;
use crate::image_io::RgbImage;
use crate::math::{Camera, Point3};

/// The sampled points of one instance.
#[derive(Clone, Debug, PartialEq)]
pub struct SampledPoints {
    /// Points in the camera frame (mm).
    pub points: Vec<Point3>,
    /// Colours at the points (RGB / 255); empty when the RGB image was not read.
    pub colors: Vec<[f32; 3]>,
    /// Pixel index of each point in the full image (`row * width + column`).
    pub pixels: Vec<usize>,
    /// Bounding box of the mask, `[x, y, w, h]` (px).
    pub mask_box: [i64; 4],
}

/// One instance as the method sees it: what a [`crate::backend::DirectionModel`] reads.
#[derive(Clone, Debug, PartialEq)]
pub struct Observation {
    /// The image.
    pub image: ImageId,
    /// Object id.
    pub obj_id: u32,
    /// Row of the object in the keypoints (a network's `obj_index`).
    pub obj_index: usize,
    /// The ground-truth instance whose mask was used (with predicted
    /// masks: the most visible instance of the object; only the oracle
    /// reads it).
    pub gt_id: usize,
    /// The sampled points.
    pub sampled: SampledPoints,
    /// The RGB crop, when the model reads one.
    pub crop: Option<RgbCrop>,
}

/// The RGB crop of an instance and where each point falls in it.
#[derive(Clone, Debug, PartialEq)]
pub struct RgbCrop {
    /// Rows.
    pub height: usize,
    /// Columns.
    pub width: usize,
    /// Planar RGB / 255, `[3, height, width]`.
    pub planes: Vec<f32>,
    /// Cell of each point in the crop (`row * width + column`).
    pub choose: Vec<i64>,
}

impl RgbCrop {
    /// The square crop around the mask of `sampled`, resampled to
    /// `height x width`.
    pub fn of(rgb: &RgbImage, sampled: &SampledPoints, height: usize, width: usize) -> Self {
        let square = SquareCrop::around(sampled.mask_box);
        RgbCrop {
            height,
            width,
            planes: square.resample(rgb, height, width),
            choose: sampled
                .pixels
                .iter()
                .map(|&p| square.cell_of(p, rgb.width as usize, height, width))
                .collect(),
        }
    }
}

/// Why an instance has no points.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NoPoints {
    /// The mask has no pixel.
    EmptyMask,
    /// No pixel of the mask has depth.
    NoDepth,
}

impl NoPoints {
    /// The reason, in words.
    pub fn reason(self) -> &'static str {
        match self {
            NoPoints::EmptyMask => "empty visible mask",
            NoPoints::NoDepth => "no depth inside the visible mask",
        }
    }
}

/// The seed of one instance's draw, from the run's seed, the image and the
/// instance: independent of the order instances are processed in.
pub fn instance_seed(seed: u64, image: ImageId, instance: usize) -> u64 {
    let mut h = seed ^ 0x5851_F42D_4C95_7F2D;
    for v in [
        u64::from(image.scene_id),
        u64::from(image.im_id),
        instance as u64,
    ] {
        h = (h ^ v).wrapping_mul(0x9E37_79B9_7F4A_7C15).rotate_left(29);
    }
    h
}

/// Picks `n` of `valid` (sorted pixel indices): a seeded sample kept in
/// order, or the whole list repeated from its start when it is shorter.
pub fn choose_pixels(valid: &[usize], n: usize, seed: u64) -> Vec<usize> {
    if valid.len() >= n {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut picked = rand::seq::index::sample(&mut rng, valid.len(), n).into_vec();
        picked.sort_unstable();
        picked.into_iter().map(|i| valid[i]).collect()
    } else {
        valid.iter().copied().cycle().take(n).collect()
    }
}

/// Samples `n` points of the mask (seeded by `seed`) from `depth` (mm, 0 =
/// none), with their colours in `rgb` when given (else `colors` is empty),
/// all of the camera's size.
pub fn sample_points(
    camera: &Camera,
    depth: &[f32],
    rgb: Option<&RgbImage>,
    mask: &[bool],
    n: usize,
    seed: u64,
) -> Result<SampledPoints, NoPoints> {
    let w = camera.width as usize;
    let mask_box = crate::render::mask_bbox(mask, camera.width);
    let [x0, y0, bw, bh] = mask_box;
    if bw <= 0 {
        return Err(NoPoints::EmptyMask);
    }
    // Only the box can hold mask pixels; rows in order keep the image order.
    let (x0, y0, bw, bh) = (x0 as usize, y0 as usize, bw as usize, bh as usize);
    let valid: Vec<usize> = (y0..y0 + bh)
        .flat_map(|y| (y * w + x0)..(y * w + x0 + bw))
        .filter(|&i| mask[i] && depth[i] > 0.0)
        .collect();
    if valid.is_empty() {
        return Err(NoPoints::NoDepth);
    }
    let (fx, fy, cx, cy) = camera.intrinsics();
    let pixels = choose_pixels(&valid, n, seed);
    let points = pixels
        .iter()
        .map(|&pixel| {
            let z = f64::from(depth[pixel]);
            let (u, v) = ((pixel % w) as f64, (pixel / w) as f64);
            Point3::new((u - cx) * z / fx, (v - cy) * z / fy, z)
        })
        .collect();
    let colors = rgb.map_or_else(Vec::new, |rgb| {
        pixels
            .iter()
            .map(|&pixel| rgb.pixels[pixel].map(|c| f32::from(c) / 255.0))
            .collect()
    });
    Ok(SampledPoints {
        points,
        colors,
        pixels,
        mask_box,
    })
}

/// The square crop around a mask box that a network's RGB input shows: the
/// box's centre, side `max(w, h)` (px).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SquareCrop {
    /// Left edge (px, may be outside the image).
    pub x0: f64,
    /// Top edge (px, may be outside the image).
    pub y0: f64,
    /// Side (px).
    pub side: f64,
}

impl SquareCrop {
    /// The square around `mask_box` (`[x, y, w, h]`).
    pub fn around(mask_box: [i64; 4]) -> Self {
        let [x, y, w, h] = mask_box.map(|v| v as f64);
        let side = w.max(h).max(1.0);
        SquareCrop {
            x0: x + w / 2.0 - side / 2.0,
            y0: y + h / 2.0 - side / 2.0,
            side,
        }
    }

    /// The crop resampled to `height x width` by nearest neighbour (crop
    /// cell `(r, c)` shows the image pixel under its centre), as planar RGB
    /// / 255 (`[3, height, width]`); 0 outside the image.
    pub fn resample(&self, rgb: &RgbImage, height: usize, width: usize) -> Vec<f32> {
        self.resample_bytes(rgb, height, width)
            .into_iter()
            .map(|v| f32::from(v) / 255.0)
            .collect()
    }

    /// [`Self::resample`] as the image's bytes (`[3, height, width]`, 0
    /// outside the image): what `prepare-data samples` stores.
    pub fn resample_bytes(&self, rgb: &RgbImage, height: usize, width: usize) -> Vec<u8> {
        let mut out = vec![0u8; 3 * height * width];
        let (iw, ih) = (rgb.width as i64, rgb.height as i64);
        for r in 0..height {
            let v = (self.y0 + (r as f64 + 0.5) * self.side / height as f64).floor() as i64;
            if !(0..ih).contains(&v) {
                continue;
            }
            for c in 0..width {
                let u = (self.x0 + (c as f64 + 0.5) * self.side / width as f64).floor() as i64;
                if !(0..iw).contains(&u) {
                    continue;
                }
                let px = rgb.pixels[(v * iw + u) as usize];
                for (channel, &value) in px.iter().enumerate() {
                    out[(channel * height + r) * width + c] = value;
                }
            }
        }
        out
    }

    /// The crop cell (`row * width + column` of the `height x width` crop)
    /// that shows image pixel `pixel` of an image `image_width` wide.
    pub fn cell_of(&self, pixel: usize, image_width: usize, height: usize, width: usize) -> i64 {
        let (u, v) = ((pixel % image_width) as f64, (pixel / image_width) as f64);
        let cell = |coord: f64, origin: f64, cells: usize| {
            (((coord + 0.5 - origin) * cells as f64 / self.side).floor() as i64)
                .clamp(0, cells as i64 - 1)
        };
        cell(v, self.y0, height) * width as i64 + cell(u, self.x0, width)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_pixel_lists_wrap_and_long_ones_are_sampled_in_order() {
        assert_eq!(choose_pixels(&[3, 7, 9], 7, 1), vec![3, 7, 9, 3, 7, 9, 3]);
        let valid: Vec<usize> = (0..100).collect();
        let picked = choose_pixels(&valid, 10, 5);
        assert_eq!(picked.len(), 10);
        assert!(picked.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(picked, choose_pixels(&valid, 10, 5));
        assert_ne!(picked, choose_pixels(&valid, 10, 6));
    }

    #[test]
    fn a_crop_cell_shows_the_pixel_it_indexes() {
        let (w, h) = (40usize, 30usize);
        let rgb = RgbImage {
            width: w as u32,
            height: h as u32,
            pixels: (0..w * h)
                .map(|i| [(i % w) as u8, (i / w) as u8, 7])
                .collect(),
        };
        let crop = SquareCrop::around([10, 5, 8, 16]);
        assert_eq!(crop.side, 16.0);
        let (ch, cw) = (16, 16);
        let planes = crop.resample(&rgb, ch, cw);
        for pixel in [5 * w + 10, 20 * w + 17, 12 * w + 14] {
            let cell = crop.cell_of(pixel, w, ch, cw) as usize;
            let shown = [0, 1].map(|c| (planes[c * ch * cw + cell] * 255.0).round() as usize);
            assert_eq!(shown, [pixel % w, pixel / w]);
        }
        // Cells left of the image are black.
        let left = SquareCrop::around([0, 5, 4, 16]).resample(&rgb, ch, cw);
        assert_eq!(left[2 * ch * cw], 0.0);
        assert_eq!(left[2 * ch * cw + cw - 1], 7.0 / 255.0);
    }
}
