//! The rigid body's matrices that the parameters' checks and the dynamics both need: a leaf
//! module, so neither depends on the other for them.

use nalgebra::{Matrix3, Matrix6, Vector3};

/// `S(a)` with `S(a) b = a × b`.
pub(crate) fn skew(a: &nalgebra::Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// The rigid-body mass matrix of Eq. 8 on `ν`: `[[m 1, -m S(r_g)], [m S(r_g), I]]`, `I` the
/// inertia tensor about the CB (`[[Ixx, -Ixy, -Ixz], [-Ixy, Iyy, -Iyz], [-Ixz, -Iyz, Izz]]` in
/// Eq. 8's product-of-inertia convention).
pub(crate) fn rigid_body_mass_matrix(
    m: f64,
    r_g: &Vector3<f64>,
    inertia: &Matrix3<f64>,
) -> Matrix6<f64> {
    let s = skew(r_g) * m;
    let mut mm = Matrix6::zeros();
    for i in 0..3 {
        mm[(i, i)] = m;
        for j in 0..3 {
            mm[(i, 3 + j)] = -s[(i, j)];
            mm[(3 + i, j)] = s[(i, j)];
            mm[(3 + i, 3 + j)] = inertia[(i, j)];
        }
    }
    mm
}
