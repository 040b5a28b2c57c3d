//! The solids a replay shows, as faceted meshes in their own frame (z along capsules and cylinders).

/// A body's shape, in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Solid {
    /// Half extents along x, y, z.
    Cuboid([f64; 3]),
    Ball(f64),
    /// A cylinder of `half_length` along z with hemispherical ends.
    Capsule {
        radius: f64,
        half_length: f64,
    },
    Cylinder {
        radius: f64,
        half_length: f64,
    },
}

/// A flat face: its corners (counter-clockwise seen from outside) and outward normal.
#[derive(Debug, Clone, PartialEq)]
pub struct Face {
    pub corners: Vec<[f64; 3]>,
    pub normal: [f64; 3],
}

/// Facets around a round solid.
const AROUND: usize = 16;
/// Bands from a sphere's pole to its equator.
const BANDS: usize = 4;

impl Solid {
    /// The solid's faces in its own frame.
    pub fn faces(&self) -> Vec<Face> {
        match *self {
            Solid::Cuboid(h) => cuboid(h),
            Solid::Ball(r) => round(r, 0.0, true),
            Solid::Capsule {
                radius,
                half_length,
            } => round(radius, half_length, true),
            Solid::Cylinder {
                radius,
                half_length,
            } => round(radius, half_length, false),
        }
    }

    /// The radius of a sphere around the solid's centre that holds it.
    pub fn reach(&self) -> f64 {
        match *self {
            Solid::Cuboid([a, b, c]) => (a * a + b * b + c * c).sqrt(),
            Solid::Ball(r) => r,
            Solid::Capsule {
                radius,
                half_length,
            } => radius + half_length,
            Solid::Cylinder {
                radius,
                half_length,
            } => (radius * radius + half_length * half_length).sqrt(),
        }
    }
}

fn cuboid([a, b, c]: [f64; 3]) -> Vec<Face> {
    let corner = |i: usize, j: usize, k: usize| {
        [
            if i == 1 { a } else { -a },
            if j == 1 { b } else { -b },
            if k == 1 { c } else { -c },
        ]
    };
    // Per axis and side: the four corners in counter-clockwise order seen from outside.
    let quads: [([usize; 3], [[usize; 3]; 4]); 6] = [
        ([1, 0, 0], [[1, 0, 0], [1, 1, 0], [1, 1, 1], [1, 0, 1]]),
        ([0, 1, 0], [[0, 1, 0], [0, 1, 1], [1, 1, 1], [1, 1, 0]]),
        ([0, 0, 1], [[0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]]),
        ([2, 0, 0], [[0, 0, 0], [0, 0, 1], [0, 1, 1], [0, 1, 0]]),
        ([0, 2, 0], [[0, 0, 0], [1, 0, 0], [1, 0, 1], [0, 0, 1]]),
        ([0, 0, 2], [[0, 0, 0], [0, 1, 0], [1, 1, 0], [1, 0, 0]]),
    ];
    quads
        .iter()
        .map(|(n, cs)| Face {
            corners: cs.iter().map(|c| corner(c[0], c[1], c[2])).collect(),
            normal: n.map(|v| match v {
                1 => 1.0,
                2 => -1.0,
                _ => 0.0,
            }),
        })
        .collect()
}

/// A sphere (`half_length` 0), a capsule (`domed`) or a cylinder of radius `r` along z.
fn round(r: f64, half_length: f64, domed: bool) -> Vec<Face> {
    use std::f64::consts::{FRAC_PI_2, TAU};
    let ring = |k: usize| TAU * k as f64 / AROUND as f64;
    // Latitudes from the top pole down, with the z offset of the hemisphere they belong to.
    let mut rings: Vec<(f64, f64, f64)> = Vec::new(); // (radius, z, normal's z-angle)
    if domed {
        for b in 0..=BANDS {
            let lat = FRAC_PI_2 * (1.0 - b as f64 / BANDS as f64);
            rings.push((r * lat.cos(), half_length + r * lat.sin(), lat));
        }
        for b in 0..=BANDS {
            let lat = -FRAC_PI_2 * b as f64 / BANDS as f64;
            rings.push((r * lat.cos(), -half_length + r * lat.sin(), lat));
        }
    } else {
        rings.push((r, half_length, 0.0));
        rings.push((r, -half_length, 0.0));
    }
    let point = |(rr, z, _): (f64, f64, f64), k: usize| [rr * ring(k).cos(), rr * ring(k).sin(), z];
    let mut faces = Vec::new();
    for w in rings.windows(2) {
        let (top, bottom) = (w[0], w[1]);
        if top == bottom {
            continue;
        }
        let lat = (top.2 + bottom.2) / 2.0;
        for k in 0..AROUND {
            let mid = ring(k) + TAU / AROUND as f64 / 2.0;
            let mut corners = vec![point(bottom, k), point(bottom, k + 1)];
            corners.extend([point(top, k + 1), point(top, k)]);
            corners.dedup();
            faces.push(Face {
                corners,
                normal: [lat.cos() * mid.cos(), lat.cos() * mid.sin(), lat.sin()],
            });
        }
    }
    if !domed {
        for (z, s) in [(half_length, 1.0), (-half_length, -1.0)] {
            let mut corners: Vec<[f64; 3]> = (0..AROUND)
                .map(|k| [r * ring(k).cos(), r * ring(k).sin(), z])
                .collect();
            if s < 0.0 {
                corners.reverse();
            }
            faces.push(Face {
                corners,
                normal: [0.0, 0.0, s],
            });
        }
    }
    faces
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every face's normal points away from the centre.
    #[test]
    fn normals_point_outwards() {
        for solid in [
            Solid::Cuboid([0.1, 0.2, 0.3]),
            Solid::Ball(0.2),
            Solid::Capsule {
                radius: 0.1,
                half_length: 0.3,
            },
            Solid::Cylinder {
                radius: 0.1,
                half_length: 0.3,
            },
        ] {
            let faces = solid.faces();
            assert!(faces.len() >= 6, "{solid:?}");
            for f in faces {
                let n = f.corners.len() as f64;
                let c = [0, 1, 2].map(|i| f.corners.iter().map(|p| p[i]).sum::<f64>() / n);
                let dot: f64 = (0..3).map(|i| c[i] * f.normal[i]).sum();
                assert!(dot > 0.0, "{solid:?}: {f:?}");
                assert!(f
                    .corners
                    .iter()
                    .all(|p| p.iter().map(|v| v * v).sum::<f64>().sqrt() <= solid.reach() + 1e-9));
            }
        }
    }
}
