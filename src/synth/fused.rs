//! The fused training images of the synthetic dataset, in the paper's "cut
//! and paste" manner (after DenseFusion and PVN3D): the objects rendered
//! over a random background instead of the table, under random light, and
//! partly hidden by pasted occluders. Everything is procedural (no
//! downloaded images): each background is one of smooth value noise,
//! stripes or a checkerboard in random colours, with a clutter of random
//! ellipses and triangles and pixel noise on top; its depth is a tilted
//! plane behind the objects. Occluders are ellipses and triangles pasted
//! over target instances, in front of them in depth, so the visible masks
//! lose what they cover.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::render::Light;

/// How one fused image is lit: the renderer's light, then a colour tint and
/// a linear brightness gradient across the image.
pub(super) struct Lighting {
    /// The renderer's light.
    pub(super) light: Light,
    tint: [f32; 3],
    /// Brightness `1 + g[0] (x / w - 0.5) + g[1] (y / h - 0.5)`.
    gradient: [f32; 2],
}

impl Lighting {
    /// A random lighting.
    pub(super) fn random(rng: &mut ChaCha8Rng) -> Self {
        let angle = rng.random_range(0.0..std::f32::consts::TAU);
        let strength = rng.random_range(0.0..0.5f32);
        Lighting {
            light: Light {
                ambient: rng.random_range(0.1..0.5),
                diffuse: rng.random_range(0.3..0.9),
            },
            tint: [0; 3].map(|_| rng.random_range(0.8..1.2f32)),
            gradient: [strength * angle.cos(), strength * angle.sin()],
        }
    }

    /// The tint and gradient applied to a rendered pixel at `(x, y)` of a
    /// `w x h` image.
    pub(super) fn apply(&self, rgb: [u8; 3], x: usize, y: usize, w: usize, h: usize) -> [u8; 3] {
        let gain = 1.0
            + self.gradient[0] * (x as f32 / w as f32 - 0.5)
            + self.gradient[1] * (y as f32 / h as f32 - 0.5);
        [0, 1, 2].map(|c| to_byte(f32::from(rgb[c]) * self.tint[c] * gain))
    }
}

fn to_byte(v: f32) -> u8 {
    v.round().clamp(0.0, 255.0) as u8
}

fn random_colour(rng: &mut ChaCha8Rng) -> [f32; 3] {
    [0; 3].map(|_| rng.random_range(0.0..255.0f32))
}

/// A filled 2D shape: an ellipse or a triangle, in pixels.
enum Shape {
    Ellipse {
        centre: [f32; 2],
        axes: [f32; 2],
        angle: f32,
    },
    Triangle([[f32; 2]; 3]),
}

impl Shape {
    /// A random shape of about `size` px around `centre`.
    fn random(rng: &mut ChaCha8Rng, centre: [f32; 2], size: f32) -> Self {
        if rng.random::<bool>() {
            Shape::Ellipse {
                centre,
                axes: [
                    size * rng.random_range(0.3..1.0f32),
                    size * rng.random_range(0.3..1.0f32),
                ],
                angle: rng.random_range(0.0..std::f32::consts::PI),
            }
        } else {
            Shape::Triangle([0; 3].map(|_| {
                [
                    centre[0] + size * rng.random_range(-1.0..1.0f32),
                    centre[1] + size * rng.random_range(-1.0..1.0f32),
                ]
            }))
        }
    }

    /// Its pixel bounding box `(x0, y0, x1, y1)`, inclusive, clipped to the image.
    fn pixel_box(&self, w: usize, h: usize) -> (usize, usize, usize, usize) {
        let (lo, hi) = match self {
            Shape::Ellipse { centre, axes, .. } => {
                let r = axes[0].max(axes[1]);
                (
                    [centre[0] - r, centre[1] - r],
                    [centre[0] + r, centre[1] + r],
                )
            }
            Shape::Triangle(v) => (
                [
                    v[0][0].min(v[1][0]).min(v[2][0]),
                    v[0][1].min(v[1][1]).min(v[2][1]),
                ],
                [
                    v[0][0].max(v[1][0]).max(v[2][0]),
                    v[0][1].max(v[1][1]).max(v[2][1]),
                ],
            ),
        };
        let clamp = |v: f32, n: usize| (v.max(0.0) as usize).min(n - 1);
        (
            clamp(lo[0], w),
            clamp(lo[1], h),
            clamp(hi[0], w),
            clamp(hi[1], h),
        )
    }

    /// Whether the pixel centre `(x + 0.5, y + 0.5)` is inside.
    fn contains(&self, x: usize, y: usize) -> bool {
        let p = [x as f32 + 0.5, y as f32 + 0.5];
        match self {
            Shape::Ellipse {
                centre,
                axes,
                angle,
            } => {
                let (s, c) = angle.sin_cos();
                let (dx, dy) = (p[0] - centre[0], p[1] - centre[1]);
                let (u, v) = (c * dx + s * dy, -s * dx + c * dy);
                (u / axes[0]).powi(2) + (v / axes[1]).powi(2) <= 1.0
            }
            Shape::Triangle(v) => {
                let edge = |a: [f32; 2], b: [f32; 2]| {
                    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
                };
                let e = [edge(v[0], v[1]), edge(v[1], v[2]), edge(v[2], v[0])];
                e.iter().all(|&d| d >= 0.0) || e.iter().all(|&d| d <= 0.0)
            }
        }
    }

    /// Calls `paint(x, y)` for each pixel inside.
    fn fill(&self, w: usize, h: usize, mut paint: impl FnMut(usize, usize)) {
        let (x0, y0, x1, y1) = self.pixel_box(w, h);
        for y in y0..=y1 {
            for x in x0..=x1 {
                if self.contains(x, y) {
                    paint(x, y);
                }
            }
        }
    }
}

/// A random procedural background of `w x h` pixels (RGB, 0-255).
pub(super) fn background(rng: &mut ChaCha8Rng, w: usize, h: usize) -> Vec<[f32; 3]> {
    let (a, b) = (random_colour(rng), random_colour(rng));
    let mix = |t: f32| [0, 1, 2].map(|c| a[c] + t * (b[c] - a[c]));
    let mut pixels: Vec<[f32; 3]> = match rng.random_range(0..3) {
        0 => {
            // Two octaves of value noise: random values on a coarse grid,
            // bilinearly interpolated.
            let cell = rng.random_range(16.0..80.0f32);
            let octave = |rng: &mut ChaCha8Rng, cell: f32| {
                let (gw, gh) = (
                    (w as f32 / cell) as usize + 2,
                    (h as f32 / cell) as usize + 2,
                );
                let grid: Vec<f32> = (0..gw * gh).map(|_| rng.random::<f32>()).collect();
                move |x: usize, y: usize| {
                    let (fx, fy) = (x as f32 / cell, y as f32 / cell);
                    let (ix, iy) = (fx as usize, fy as usize);
                    let (tx, ty) = (fx - ix as f32, fy - iy as f32);
                    let g = |i: usize, j: usize| grid[j * gw + i];
                    let top = g(ix, iy) + tx * (g(ix + 1, iy) - g(ix, iy));
                    let bottom = g(ix, iy + 1) + tx * (g(ix + 1, iy + 1) - g(ix, iy + 1));
                    top + ty * (bottom - top)
                }
            };
            let coarse = octave(rng, cell);
            let fine = octave(rng, cell / 4.0);
            (0..w * h)
                .map(|i| {
                    mix((0.75 * coarse(i % w, i / w) + 0.25 * fine(i % w, i / w)).clamp(0.0, 1.0))
                })
                .collect()
        }
        1 => {
            let angle = rng.random_range(0.0..std::f32::consts::PI);
            let period = rng.random_range(6.0..60.0f32);
            let (s, c) = angle.sin_cos();
            (0..w * h)
                .map(|i| {
                    let along = (i % w) as f32 * c + (i / w) as f32 * s;
                    mix(0.5 + 0.5 * (std::f32::consts::TAU * along / period).sin())
                })
                .collect()
        }
        _ => {
            let angle = rng.random_range(0.0..std::f32::consts::PI);
            let size = rng.random_range(8.0..48.0f32);
            let (s, c) = angle.sin_cos();
            (0..w * h)
                .map(|i| {
                    let (x, y) = ((i % w) as f32, (i / w) as f32);
                    let (u, v) = (x * c + y * s, -x * s + y * c);
                    let parity = ((u / size).floor() + (v / size).floor()) as i64 & 1;
                    mix(parity as f32)
                })
                .collect()
        }
    };
    // Clutter.
    for _ in 0..rng.random_range(15..40) {
        let centre = [
            rng.random_range(0.0..w as f32),
            rng.random_range(0.0..h as f32),
        ];
        let size = rng.random_range(8.0..70.0);
        let shape = Shape::random(rng, centre, size);
        let colour = random_colour(rng);
        shape.fill(w, h, |x, y| pixels[y * w + x] = colour);
    }
    // Pixel noise.
    let sigma = rng.random_range(2.0..8.0f32);
    for p in &mut pixels {
        for c in p.iter_mut() {
            *c += sigma
                * (rng.random::<f32>() + rng.random::<f32>() + rng.random::<f32>() - 1.5)
                * 2.0;
        }
    }
    pixels
}

/// The depth of a background plane (mm) at each pixel: `z0` at the image
/// centre, tilted by up to 0.5 mm per pixel.
pub(super) fn background_depth(rng: &mut ChaCha8Rng, w: usize, h: usize, z0: f32) -> Vec<f32> {
    let (gx, gy) = (
        rng.random_range(-0.5..0.5f32),
        rng.random_range(-0.5..0.5f32),
    );
    (0..w * h)
        .map(|i| {
            z0 + gx * ((i % w) as f32 - w as f32 / 2.0) + gy * ((i / w) as f32 - h as f32 / 2.0)
        })
        .collect()
}

/// A rendered fused frame being composed: colour, depth, the surface's
/// incidence (for the sensor model), and which pixels an occluder covers.
pub(super) struct Composite {
    pub(super) rgb: Vec<[u8; 3]>,
    pub(super) depth: Vec<f32>,
    pub(super) incidence: Vec<f32>,
    pub(super) occluded: Vec<bool>,
}

/// Pastes occluders over the instances whose visible pixels are
/// `instance_pixels` (indices into the image): each instance, with
/// probability `chance`, gets one shape that reaches up to 25-60 % of its
/// box's size from a centre in the middle 80 % of the box, at 20-80 mm in
/// front of the instance's nearest visible depth, in a random flat colour
/// with noise.
pub(super) fn paste_occluders(
    rng: &mut ChaCha8Rng,
    frame: &mut Composite,
    w: usize,
    h: usize,
    instance_pixels: &[Vec<usize>],
    chance: f64,
) {
    for pixels in instance_pixels {
        if pixels.is_empty() || rng.random::<f64>() >= chance {
            continue;
        }
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        let mut nearest = f32::INFINITY;
        for &i in pixels {
            let (x, y) = (i % w, i / w);
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
            nearest = nearest.min(frame.depth[i]);
        }
        let (bw, bh) = ((x1 - x0 + 1) as f32, (y1 - y0 + 1) as f32);
        let centre = [
            x0 as f32 + bw * rng.random_range(0.1..0.9f32),
            y0 as f32 + bh * rng.random_range(0.1..0.9f32),
        ];
        let size = bw.max(bh) * rng.random_range(0.25..0.6f32);
        let shape = Shape::random(rng, centre, size);
        let colour = random_colour(rng);
        let z = nearest - rng.random_range(20.0..80.0f32);
        let noise = rng.random_range(2.0..10.0f32);
        let mut jitter = child_rng(rng);
        shape.fill(w, h, |x, y| {
            let i = y * w + x;
            if frame.depth[i] > 0.0 && frame.depth[i] <= z {
                return; // something nearer is already there
            }
            frame.rgb[i] =
                colour.map(|c| to_byte(c + noise * (jitter.random::<f32>() - 0.5) * 2.0));
            frame.depth[i] = z;
            frame.incidence[i] = 1.0;
            frame.occluded[i] = true;
        });
    }
}

/// A generator seeded from the next draw of `rng`, so that the draws made
/// with it do not shift the stream of `rng`.
fn child_rng(rng: &mut ChaCha8Rng) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(rng.random())
}
