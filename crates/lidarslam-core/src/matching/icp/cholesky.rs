//! Step 5's small linear algebra: Cholesky factors and solves of 3x3 normal equations.

/// Cholesky factor `L` of a symmetric 3x3 matrix, or `None` if it is not positive definite.
pub(super) fn cholesky(a: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let mut l = [[0.0; 3]; 3];
    let scale = a[0][0].abs().max(a[1][1].abs()).max(a[2][2].abs());
    for i in 0..3 {
        for j in 0..=i {
            let s = a[i][j] - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>();
            if i == j {
                if !s.is_finite() || s <= 1e-14 * scale {
                    return None;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    Some(l)
}

/// Solves `L L^T x = b`.
pub(super) fn solve(l: &[[f64; 3]; 3], b: [f64; 3]) -> [f64; 3] {
    let mut y = [0.0; 3];
    for i in 0..3 {
        y[i] = (b[i] - (0..i).map(|k| l[i][k] * y[k]).sum::<f64>()) / l[i][i];
    }
    let mut x = [0.0; 3];
    for i in (0..3).rev() {
        x[i] = (y[i] - (i + 1..3).map(|k| l[k][i] * x[k]).sum::<f64>()) / l[i][i];
    }
    x
}

/// Cholesky of `h`, adding a tiny ridge (relative 1e-9 of its trace) if `h` is singular.
pub(super) fn factor(h: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    cholesky(h).or_else(|| {
        let ridge = 1e-9 * (h[0][0] + h[1][1] + h[2][2]).max(1e-12);
        let mut r = *h;
        (0..3).for_each(|i| r[i][i] += ridge);
        cholesky(&r)
    })
}
