//! The procedural object models of the synthetic dataset: six shapes with
//! vertex colours, made from boxes, swept surfaces and caps (millimetres,
//! model frame, bounding box roughly centred on the origin).

use std::f64::consts::{PI, TAU};

use crate::math::{Matrix3, Point3, Vector3};
use crate::mesh::Mesh;

/// One synthetic object: its BOP id, a name, its mesh and its symmetries.
pub struct SynthObject {
    /// BOP object id (LM-O ids, so that LINEMOD and Occlusion tables both
    /// apply; 10 and 11 are the symmetric ones, as eggbox and glue).
    pub id: u32,
    /// A short name.
    pub name: &'static str,
    /// The mesh (vertex coordinates already rounded to f32, as written).
    pub mesh: Mesh,
    /// Discrete symmetries (without the identity) as row-major 4x4 matrices.
    pub symmetries_discrete: Vec<[f64; 16]>,
    /// Continuous symmetries as (axis, offset).
    pub symmetries_continuous: Vec<([f64; 3], [f64; 3])>,
}

/// Appends surfaces to a mesh.
#[derive(Default)]
struct MeshBuilder {
    mesh: Mesh,
}

type Colour = [u8; 3];

impl MeshBuilder {
    fn vertex(&mut self, p: Point3, c: Colour) -> u32 {
        self.mesh.vertices.push(p);
        self.mesh.colors.get_or_insert_with(Vec::new).push(c);
        (self.mesh.vertices.len() - 1) as u32
    }

    /// A parametric patch over `[0,1]²` sampled at `(nu+1) x (nv+1)` points
    /// (or `nu x (nv+1)` when it wraps around in `u`).
    fn patch(
        &mut self,
        nu: usize,
        nv: usize,
        wrap_u: bool,
        f: impl Fn(f64, f64) -> (Point3, Colour),
    ) {
        let columns = if wrap_u { nu } else { nu + 1 };
        let start = self.mesh.vertices.len() as u32;
        for j in 0..=nv {
            for i in 0..columns {
                let (p, c) = f(i as f64 / nu as f64, j as f64 / nv as f64);
                self.vertex(p, c);
            }
        }
        let at = |i: usize, j: usize| start + (j * columns + i % columns) as u32;
        for j in 0..nv {
            for i in 0..nu {
                let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
                self.mesh.faces.push([a, b, c]);
                self.mesh.faces.push([a, c, d]);
            }
        }
    }

    /// A disc of radius `r` at height `z` (normal along z), `n` segments.
    fn disc(&mut self, r: f64, z: f64, n: usize, colour: impl Fn(f64) -> Colour) {
        let centre = self.vertex(Point3::new(0.0, 0.0, z), colour(0.0));
        let ring: Vec<u32> = (0..n)
            .map(|i| {
                let a = TAU * i as f64 / n as f64;
                self.vertex(Point3::new(r * a.cos(), r * a.sin(), z), colour(1.0))
            })
            .collect();
        for i in 0..n {
            self.mesh.faces.push([centre, ring[i], ring[(i + 1) % n]]);
        }
    }

    /// An axis-aligned box from `lo` to `hi`, each side a grid of `n x n`
    /// cells, coloured by `colour(side, point)` (sides: 0..6 = -x, +x, -y,
    /// +y, -z, +z).
    fn cuboid(
        &mut self,
        lo: Point3,
        hi: Point3,
        n: usize,
        colour: impl Fn(usize, &Point3) -> Colour,
    ) {
        for axis in 0..3 {
            let (a1, a2) = ((axis + 1) % 3, (axis + 2) % 3);
            for (s, value) in [(0, lo[axis]), (1, hi[axis])] {
                self.patch(n, n, false, |u, v| {
                    let mut p = Point3::origin();
                    p[axis] = value;
                    p[a1] = lo[a1] + u * (hi[a1] - lo[a1]);
                    p[a2] = lo[a2] + v * (hi[a2] - lo[a2]);
                    let c = colour(2 * axis + s, &p);
                    (p, c)
                });
            }
        }
    }

    /// A cylinder of radius `r` around z from `z0` to `z1`, with caps.
    fn cylinder(
        &mut self,
        r: f64,
        z0: f64,
        z1: f64,
        colour: impl Fn(f64, f64) -> Colour,
        cap: Colour,
    ) {
        self.patch(72, 30, true, |u, v| {
            let a = TAU * u;
            let z = z0 + v * (z1 - z0);
            (Point3::new(r * a.cos(), r * a.sin(), z), colour(a, z))
        });
        self.disc(r, z0, 72, |_| cap);
        self.disc(r, z1, 72, |_| cap);
    }

    /// An ellipsoid with radii `radii` centred at `centre`.
    fn ellipsoid(&mut self, centre: Point3, radii: Vector3, colour: impl Fn(&Point3) -> Colour) {
        self.patch(48, 24, true, |u, v| {
            let (a, b) = (TAU * u, PI * (v - 0.5));
            let p = centre
                + Vector3::new(
                    radii.x * b.cos() * a.cos(),
                    radii.y * b.cos() * a.sin(),
                    radii.z * b.sin(),
                );
            (p, colour(&p))
        });
    }

    /// The finished mesh, with coordinates rounded to f32 (as PLY stores them).
    fn finish(mut self) -> Mesh {
        for v in &mut self.mesh.vertices {
            *v = v.map(|c| f64::from(c as f32));
        }
        self.mesh
    }
}

/// Blends two colours: `t = 0` gives `a`, `t = 1` gives `b`.
fn blend(a: Colour, b: Colour, t: f64) -> Colour {
    let t = t.clamp(0.0, 1.0);
    [0, 1, 2].map(|i| (f64::from(a[i]) * (1.0 - t) + f64::from(b[i]) * t).round() as u8)
}

/// A rotation by 180 degrees about a coordinate axis, as a row-major 4x4.
fn half_turn(axis: usize) -> [f64; 16] {
    let mut r = Matrix3::from_diagonal_element(-1.0);
    r[(axis, axis)] = 1.0;
    [
        r[(0, 0)],
        r[(0, 1)],
        r[(0, 2)],
        0.0,
        r[(1, 0)],
        r[(1, 1)],
        r[(1, 2)],
        0.0,
        r[(2, 0)],
        r[(2, 1)],
        r[(2, 2)],
        0.0,
        0.0,
        0.0,
        0.0,
        1.0,
    ]
}

fn lblock() -> Mesh {
    let mut b = MeshBuilder::default();
    let shade = |side: usize, p: &Point3| {
        let base = [
            [200, 60, 40],
            [230, 120, 40],
            [90, 160, 60],
            [60, 110, 200],
            [170, 80, 170],
            [220, 200, 60],
        ][side];
        blend(base, [250, 250, 240], (p.x + 50.0) / 300.0)
    };
    b.cuboid(
        Point3::new(-50.0, -35.0, -20.0),
        Point3::new(50.0, -5.0, 20.0),
        14,
        shade,
    );
    b.cuboid(
        Point3::new(20.0, -5.0, -20.0),
        Point3::new(50.0, 45.0, 20.0),
        10,
        shade,
    );
    b.finish()
}

fn mug() -> Mesh {
    let mut b = MeshBuilder::default();
    b.cylinder(
        36.0,
        -45.0,
        45.0,
        |a, z| {
            let stripe = (a - PI).abs() < 0.6;
            let base = if stripe {
                [210, 40, 50]
            } else {
                [40, 150, 160]
            };
            blend(base, [240, 240, 230], (z + 45.0) / 240.0)
        },
        [220, 220, 210],
    );
    // The handle: half a torus on the +x side, in the xz plane.
    b.patch(36, 12, true, |u, v| {
        let (a, b2) = (PI * (v - 0.5), TAU * u);
        let (major, minor) = (24.0, 7.0);
        let ring = major + minor * b2.cos();
        let p = Point3::new(
            36.0 + ring * a.cos() - 6.0,
            minor * b2.sin(),
            ring * a.sin(),
        );
        (p, [230, 180, 40])
    });
    b.finish()
}

fn wedge() -> Mesh {
    let mut b = MeshBuilder::default();
    let corners = [(-50.0, -35.0), (55.0, -25.0), (-20.0, 45.0)];
    let colours: [Colour; 3] = [[120, 200, 80], [200, 120, 200], [80, 120, 220]];
    for k in 0..3 {
        let (p, q) = (corners[k], corners[(k + 1) % 3]);
        b.patch(24, 16, false, |u, v| {
            let point = Point3::new(
                p.0 + u * (q.0 - p.0),
                p.1 + u * (q.1 - p.1),
                -30.0 + 60.0 * v,
            );
            (point, blend(colours[k], [250, 240, 200], v * 0.6))
        });
    }
    for (z, colour) in [(-30.0, [90u8, 70, 50]), (30.0, [240, 210, 120])] {
        let ids: Vec<u32> = corners
            .iter()
            .map(|&(x, y)| b.vertex(Point3::new(x, y, z), colour))
            .collect();
        b.mesh.faces.push([ids[0], ids[1], ids[2]]);
    }
    b.finish()
}

fn duck() -> Mesh {
    let mut b = MeshBuilder::default();
    b.ellipsoid(
        Point3::new(-8.0, 0.0, -8.0),
        Vector3::new(55.0, 36.0, 30.0),
        |p| blend([230, 200, 40], [160, 110, 20], (p.z + 38.0) / 60.0),
    );
    b.ellipsoid(
        Point3::new(35.0, 0.0, 28.0),
        Vector3::new(22.0, 20.0, 22.0),
        |p| {
            if p.x > 50.0 {
                [240, 120, 20]
            } else {
                [240, 220, 80]
            }
        },
    );
    b.finish()
}

fn symmetric_box() -> Mesh {
    let mut b = MeshBuilder::default();
    let (h, w, d) = (45.0, 35.0, 25.0);
    b.cuboid(
        Point3::new(-h, -w, -d),
        Point3::new(h, w, d),
        12,
        |side, p| {
            // Opposite sides share a colour, and the shading depends only on the
            // distance from the side's centre: every half turn maps the box,
            // colours included, onto itself.
            let base = [[200, 70, 60], [70, 170, 90], [70, 100, 200]][side / 2];
            let axis = side / 2;
            let (a1, a2) = ((axis + 1) % 3, (axis + 2) % 3);
            let extent = [h, w, d];
            let r =
                ((p[a1] / extent[a1]).powi(2) + (p[a2] / extent[a2]).powi(2)).sqrt() / 2f64.sqrt();
            blend(base, [245, 245, 235], 0.5 * r)
        },
    );
    b.finish()
}

fn can() -> Mesh {
    let mut b = MeshBuilder::default();
    b.cylinder(
        32.0,
        -58.0,
        58.0,
        |_, z| {
            // Bands along the axis only: the colours keep the symmetry.
            let band = ((z + 58.0) / 116.0 * 5.0).floor() as usize % 2;
            blend([200, 60, 160], [60, 60, 200], band as f64)
        },
        [200, 200, 200],
    );
    b.finish()
}

/// The six objects of the synthetic dataset, by increasing id.
pub fn synthetic_objects() -> Vec<SynthObject> {
    let plain = |id, name, mesh| SynthObject {
        id,
        name,
        mesh,
        symmetries_discrete: Vec::new(),
        symmetries_continuous: Vec::new(),
    };
    vec![
        plain(1, "lblock", lblock()),
        plain(5, "mug", mug()),
        plain(6, "wedge", wedge()),
        plain(8, "duck", duck()),
        SynthObject {
            id: 10,
            name: "box",
            mesh: symmetric_box(),
            symmetries_discrete: (0..3).map(half_turn).collect(),
            symmetries_continuous: Vec::new(),
        },
        SynthObject {
            id: 11,
            name: "can",
            mesh: can(),
            // Turned upside down it looks the same (the bands are symmetric in z).
            symmetries_discrete: vec![half_turn(0)],
            symmetries_continuous: vec![([0.0, 0.0, 1.0], [0.0, 0.0, 0.0])],
        },
    ]
}

/// A flat table-top of `size` mm with a soft two-colour pattern, in the
/// plane z = 0 of its frame.
pub fn table(size: f64) -> Mesh {
    let mut b = MeshBuilder::default();
    b.patch(48, 48, false, |u, v| {
        let (x, y) = (size * (u - 0.5), size * (v - 0.5));
        let pattern = ((x / 120.0).sin() * (y / 120.0).cos() + 1.0) / 2.0;
        (
            Point3::new(x, y, 0.0),
            blend([150, 120, 90], [205, 190, 160], pattern),
        )
    });
    b.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn objects_are_valid_meshes_with_colours() {
        for o in synthetic_objects() {
            o.mesh.validate(std::path::Path::new(o.name)).unwrap();
            assert!(o.mesh.vertices.len() > 500, "{} is too coarse", o.name);
            assert!(!o.mesh.faces.is_empty());
            assert_eq!(
                o.mesh.colors.as_ref().map(Vec::len),
                Some(o.mesh.vertices.len())
            );
        }
    }

    #[test]
    fn the_box_is_mapped_onto_itself_by_its_half_turns() {
        let objects = synthetic_objects();
        let b = objects.iter().find(|o| o.id == 10).unwrap();
        let key = |p: &Point3, c: &Colour| (p.map(|v| (v * 1000.0).round() as i64), *c);
        let colours = b.mesh.colors.as_ref().unwrap();
        let set: std::collections::BTreeSet<_> = b
            .mesh
            .vertices
            .iter()
            .zip(colours)
            .map(|(p, c)| {
                let k = key(p, c);
                (k.0.x, k.0.y, k.0.z, k.1)
            })
            .collect();
        for m in &b.symmetries_discrete {
            let r = Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
            for (p, c) in b.mesh.vertices.iter().zip(colours) {
                let (q, _) = key(&Point3::from(r * p.coords), c);
                assert!(set.contains(&(q.x, q.y, q.z, *c)));
            }
        }
    }
}
