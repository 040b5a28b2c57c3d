//! Rigid poses of the robot descriptions (a rotation matrix and a translation), shared by the
//! URDF and MJCF readers and the MJCF writer; rotations convert to roll-pitch-yaw
//! ([`crate::robot::Body::rotation`]) and to quaternions (MJCF's `quat`).

pub type Mat = [[f64; 3]; 3];

/// A rigid transform: rotation, then translation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub r: Mat,
    pub t: [f64; 3],
}

pub const IDENTITY: Pose = Pose {
    r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    t: [0.0; 3],
};

/// `r` applied to `v`.
pub fn apply(r: &Mat, v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2])
}

/// `r`'s transpose (its inverse) applied to `v`.
pub fn apply_inverse(r: &Mat, v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| r[0][i] * v[0] + r[1][i] * v[1] + r[2][i] * v[2])
}

impl Pose {
    /// Roll, pitch, yaw about the fixed x, then y, then z axes (URDF's `rpy`, and
    /// `Body::rotation`), at `t`.
    pub fn of_rpy(rpy: [f64; 3], t: [f64; 3]) -> Pose {
        let [(sr, cr), (sp, cp), (sy, cy)] = rpy.map(f64::sin_cos);
        Pose {
            r: [
                [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                [-sp, cp * sr, cp * cr],
            ],
            t,
        }
    }

    /// The rotation of the unit quaternion `[w, x, y, z]` (normalised here), at `t`.
    pub fn of_quat(q: [f64; 4], t: [f64; 3]) -> Pose {
        let n = q.iter().map(|c| c * c).sum::<f64>().sqrt();
        let [w, x, y, z] = q.map(|c| c / n);
        Pose {
            r: [
                [
                    1.0 - 2.0 * (y * y + z * z),
                    2.0 * (x * y - w * z),
                    2.0 * (x * z + w * y),
                ],
                [
                    2.0 * (x * y + w * z),
                    1.0 - 2.0 * (x * x + z * z),
                    2.0 * (y * z - w * x),
                ],
                [
                    2.0 * (x * z - w * y),
                    2.0 * (y * z + w * x),
                    1.0 - 2.0 * (x * x + y * y),
                ],
            ],
            t,
        }
    }

    /// This pose followed by `o` expressed in this pose's frame.
    pub fn then(&self, o: &Pose) -> Pose {
        let r =
            [0, 1, 2].map(|i| [0, 1, 2].map(|j| (0..3).map(|k| self.r[i][k] * o.r[k][j]).sum()));
        let moved = apply(&self.r, o.t);
        Pose {
            r,
            t: [0, 1, 2].map(|i| self.t[i] + moved[i]),
        }
    }

    /// `o` (in the same frame as this pose) expressed in this pose's frame.
    pub fn relative(&self, o: &Pose) -> Pose {
        let r = [0, 1, 2]
            .map(|i| [0, 1, 2].map(|j| (0..3).map(|k| self.r[k][i] * o.r[k][j]).sum::<f64>()));
        Pose {
            r,
            t: self.local(o.t),
        }
    }

    /// A world point in this pose's frame.
    pub fn local(&self, p: [f64; 3]) -> [f64; 3] {
        apply_inverse(&self.r, [0, 1, 2].map(|i| p[i] - self.t[i]))
    }

    /// Roll, pitch, yaw of the rotation, in the convention of [`Pose::of_rpy`].
    pub fn rpy(&self) -> [f64; 3] {
        let r = &self.r;
        if r[2][0].abs() >= 1.0 - 1e-12 {
            let pitch = -r[2][0].signum() * std::f64::consts::FRAC_PI_2;
            return [0.0, pitch, (-r[0][1]).atan2(r[1][1])];
        }
        [
            r[2][1].atan2(r[2][2]),
            (-r[2][0]).asin(),
            r[1][0].atan2(r[0][0]),
        ]
    }

    /// The rotation as a unit quaternion `[w, x, y, z]` with `w >= 0`.
    pub fn quat(&self) -> [f64; 4] {
        let r = &self.r;
        let trace = r[0][0] + r[1][1] + r[2][2];
        let q = if trace > 0.0 {
            let s = 2.0 * (trace + 1.0).sqrt();
            [
                0.25 * s,
                (r[2][1] - r[1][2]) / s,
                (r[0][2] - r[2][0]) / s,
                (r[1][0] - r[0][1]) / s,
            ]
        } else if r[0][0] > r[1][1] && r[0][0] > r[2][2] {
            let s = 2.0 * (1.0 + r[0][0] - r[1][1] - r[2][2]).sqrt();
            [
                (r[2][1] - r[1][2]) / s,
                0.25 * s,
                (r[0][1] + r[1][0]) / s,
                (r[0][2] + r[2][0]) / s,
            ]
        } else if r[1][1] > r[2][2] {
            let s = 2.0 * (1.0 + r[1][1] - r[0][0] - r[2][2]).sqrt();
            [
                (r[0][2] - r[2][0]) / s,
                (r[0][1] + r[1][0]) / s,
                0.25 * s,
                (r[1][2] + r[2][1]) / s,
            ]
        } else {
            let s = 2.0 * (1.0 + r[2][2] - r[0][0] - r[1][1]).sqrt();
            [
                (r[1][0] - r[0][1]) / s,
                (r[0][2] + r[2][0]) / s,
                (r[1][2] + r[2][1]) / s,
                0.25 * s,
            ]
        };
        if q[0] < 0.0 {
            q.map(|c| -c)
        } else {
            q
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rpy_round_trips_through_the_rotation_even_at_a_pitch_of_90_degrees() {
        let half_pi = std::f64::consts::FRAC_PI_2;
        for rpy in [
            [0.3, -0.7, 2.9],
            [-2.0, 1.2, -0.4],
            [0.0, half_pi, 0.8],
            [0.0, -half_pi, -1.1],
        ] {
            let pose = Pose::of_rpy(rpy, [1.0, 2.0, 3.0]);
            let back = pose.rpy();
            for (a, b) in back.iter().zip(rpy) {
                assert!((a - b).abs() < 1e-6, "{rpy:?} -> {back:?}");
            }
            let p = [0.4, -0.2, 0.9];
            let moved = pose
                .then(&Pose {
                    r: IDENTITY.r,
                    t: p,
                })
                .t;
            let local = pose.local(moved);
            assert!((0..3).all(|i| (local[i] - p[i]).abs() < 1e-12), "{local:?}");
        }
    }

    #[test]
    fn quaternions_and_relative_poses_round_trip() {
        for rpy in [
            [0.3, -0.7, 2.9],
            [-2.0, 1.2, -0.4],
            [3.1, 0.1, -3.0],
            [0.0; 3],
        ] {
            let a = Pose::of_rpy(rpy, [1.0, -2.0, 0.5]);
            let back = Pose::of_quat(a.quat(), a.t);
            let same = (0..3).all(|i| (0..3).all(|j| (a.r[i][j] - back.r[i][j]).abs() < 1e-12));
            assert!(same, "{rpy:?}: {:?} against {:?}", a.r, back.r);
            let b = Pose::of_rpy([0.2, 0.4, -1.0], [0.3, 0.0, 2.0]);
            let again = a.then(&a.relative(&b));
            let same = (0..3).all(|i| {
                (again.t[i] - b.t[i]).abs() < 1e-12
                    && (0..3).all(|j| (again.r[i][j] - b.r[i][j]).abs() < 1e-12)
            });
            assert!(same, "{again:?} against {b:?}");
        }
    }
}
