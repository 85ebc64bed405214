//! Small symmetric 3×3 eigen solver, transcribed from the algorithm of PCL's `pcl::eigen33`
//! (closed-form roots of the characteristic polynomial, eigenvector by row cross products), in
//! f32 so a refitted plane matches PCL's to a few ulp.

/// Unit eigenvector of the smallest eigenvalue of a symmetric matrix.
pub(crate) fn eigen33_smallest(m: &[[f32; 3]; 3]) -> [f32; 3] {
    let mut scale = 0f32;
    for r in m {
        for v in r {
            scale = scale.max(v.abs());
        }
    }
    if scale <= f32::MIN_POSITIVE {
        scale = 1.0;
    }
    let mut s = [[0f32; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            s[i][j] = m[i][j] / scale;
        }
    }
    let roots = compute_roots(&s);
    for (i, row) in s.iter_mut().enumerate() {
        row[i] -= roots[0];
    }
    let v1 = cross(s[0], s[1]);
    let v2 = cross(s[0], s[2]);
    let v3 = cross(s[1], s[2]);
    let l1 = sq(v1);
    let l2 = sq(v2);
    let l3 = sq(v3);
    let (v, l) = if l1 >= l2 && l1 >= l3 {
        (v1, l1)
    } else if l2 >= l1 && l2 >= l3 {
        (v2, l2)
    } else {
        (v3, l3)
    };
    let r = l.sqrt();
    [v[0] / r, v[1] / r, v[2] / r]
}

fn sq(v: [f32; 3]) -> f32 {
    (v[0] * v[0] + v[1] * v[1]) + v[2] * v[2]
}

fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn roots2(b: f32, c: f32) -> [f32; 3] {
    let mut d = b * b - 4.0 * c;
    if d < 0.0 {
        d = 0.0;
    }
    let sd = d.sqrt();
    [0.0, 0.5 * (b - sd), 0.5 * (b + sd)]
}

fn compute_roots(m: &[[f32; 3]; 3]) -> [f32; 3] {
    let c0 = m[0][0] * m[1][1] * m[2][2] + 2.0 * m[0][1] * m[0][2] * m[1][2]
        - m[0][0] * m[1][2] * m[1][2]
        - m[1][1] * m[0][2] * m[0][2]
        - m[2][2] * m[0][1] * m[0][1];
    let c1 = m[0][0] * m[1][1] - m[0][1] * m[0][1] + m[0][0] * m[2][2] - m[0][2] * m[0][2]
        + m[1][1] * m[2][2]
        - m[1][2] * m[1][2];
    let c2 = m[0][0] + m[1][1] + m[2][2];
    if c0.abs() < f32::EPSILON {
        return roots2(c2, c1);
    }
    let inv3 = 1.0f32 / 3.0;
    let sqrt3 = 3.0f32.sqrt();
    let c2_3 = c2 * inv3;
    let mut a_3 = (c1 - c2 * c2_3) * inv3;
    if a_3 > 0.0 {
        a_3 = 0.0;
    }
    let half_b = 0.5 * (c0 + c2_3 * (2.0 * c2_3 * c2_3 - c1));
    let mut q = half_b * half_b + a_3 * a_3 * a_3;
    if q > 0.0 {
        q = 0.0;
    }
    let rho = (-a_3).sqrt();
    let theta = (-q).sqrt().atan2(half_b) * inv3;
    let (st, ct) = theta.sin_cos();
    let mut r = [
        c2_3 + 2.0 * rho * ct,
        c2_3 - rho * (ct + sqrt3 * st),
        c2_3 - rho * (ct - sqrt3 * st),
    ];
    if r[0] >= r[1] {
        r.swap(0, 1);
    }
    if r[1] >= r[2] {
        r.swap(1, 2);
        if r[0] >= r[1] {
            r.swap(0, 1);
        }
    }
    if r[0] <= 0.0 {
        return roots2(c2, c1);
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn smallest_eigenvector_of_a_diagonal_plus_rotation(a in 0.5f32..4.0, b in 0.5f32..4.0, c in 0.001f32..0.1, t in 0.0f32..3.0) {
            // R·diag(a, b, c)·Rᵀ, R about x by t: the smallest eigenvector is R·e_z.
            let (s, co) = t.sin_cos();
            let r = [[1.0, 0.0, 0.0], [0.0, co, -s], [0.0, s, co]];
            let d = [a, b, c];
            let mut m = [[0f32; 3]; 3];
            for i in 0..3 { for j in 0..3 { for k in 0..3 { m[i][j] += r[i][k] * d[k] * r[j][k]; } } }
            let v = eigen33_smallest(&m);
            let e = [r[0][2], r[1][2], r[2][2]];
            let dot = (v[0]*e[0] + v[1]*e[1] + v[2]*e[2]).abs();
            prop_assert!(dot > 0.999, "v {:?} e {:?}", v, e);
        }
    }
}
