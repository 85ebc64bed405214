//! OctoMap's float pose maths (`octomath::Quaternion`, `Pose6D`), operation for operation,
//! so that scan points and sensor origins transform to the same `f32` bits.

/// A quaternion `(u, x, y, z)` in `f32`, as `octomath::Quaternion`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quat(pub [f32; 4]);

impl Quat {
    /// The identity rotation.
    pub const IDENTITY: Quat = Quat([1.0, 0.0, 0.0, 0.0]);

    /// Quaternion product, evaluated left to right as `Quaternion::operator*`.
    #[inline]
    pub fn product(self, b: Quat) -> Quat {
        let [u1, x1, y1, z1] = self.0;
        let [u2, x2, y2, z2] = b.0;
        Quat([
            u1 * u2 - x1 * x2 - y1 * y2 - z1 * z2,
            y1 * z2 - y2 * z1 + u1 * x2 + u2 * x1,
            z1 * x2 - z2 * x1 + u1 * y2 + u2 * y1,
            x1 * y2 - x2 * y1 + u1 * z2 + u2 * z1,
        ])
    }

    /// `inv()`: the conjugate (no normalisation).
    #[inline]
    pub fn inv(self) -> Quat {
        let [u, x, y, z] = self.0;
        Quat([u, -x, -y, -z])
    }

    /// `norm()`: float squares summed in `f64`, double square root, cast to `f32`.
    pub fn norm(self) -> f32 {
        let mut n = 0.0f64;
        for c in self.0 {
            n += f64::from(c * c);
        }
        n.sqrt() as f32
    }

    /// `normalized()`: each component divided by [`Quat::norm`] (if positive).
    pub fn normalized(self) -> Quat {
        let len = f64::from(self.norm());
        if len > 0.0 {
            let l = len as f32;
            Quat([self.0[0] / l, self.0[1] / l, self.0[2] / l, self.0[3] / l])
        } else {
            self
        }
    }

    /// `rotate(v)`: `(q * (0, v)) * q.inv()`, keeping x, y, z.
    #[inline]
    pub fn rotate(self, v: [f32; 3]) -> [f32; 3] {
        let q = self
            .product(Quat([0.0, v[0], v[1], v[2]]))
            .product(self.inv());
        [q.0[1], q.0[2], q.0[3]]
    }
}

/// A pose (translation + rotation) in `f32`, as `octomath::Pose6D`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose6D {
    /// Translation.
    pub trans: [f32; 3],
    /// Rotation.
    pub rot: Quat,
}

impl Pose6D {
    /// The identity pose.
    pub const IDENTITY: Pose6D = Pose6D {
        trans: [0.0; 3],
        rot: Quat::IDENTITY,
    };

    /// `transform(v) = rot.rotate(v) + trans`.
    #[inline]
    pub fn transform(&self, v: [f32; 3]) -> [f32; 3] {
        let r = self.rot.rotate(v);
        [
            r[0] + self.trans[0],
            r[1] + self.trans[1],
            r[2] + self.trans[2],
        ]
    }

    /// `inv()`: `q' = rot.inv().normalized()`, `t' = q'.rotate(-trans)`.
    pub fn inv(&self) -> Pose6D {
        let q = self.rot.inv().normalized();
        let t = q.rotate([-self.trans[0], -self.trans[1], -self.trans[2]]);
        Pose6D { trans: t, rot: q }
    }
}
