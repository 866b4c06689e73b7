//! The dissertation's linearised models about straight, level flight at surge speed `U`
//! (its §3.4), with every entry taken from [`VehicleParams`]. The moving mass is at the centre
//! of its stroke (`x_g = x_g0`, which the shipped file has at 0, as Eq. 12 assumes), the drop
//! weight is attached (the vehicle as launched), and the inertias are the shipped ones (Eq. 11's
//! assumption that the moving mass barely changes them).

use nalgebra::{Matrix3, Vector3};

use super::params::{DropWeightState, VehicleParams};

/// Diving model, Eq. 13: `ẋ = A x + B x_m` on `x = [q, θ, z]`, input the mass position `x_m`.
///
/// ```text
///     | M_q/(I_y - M_q̇)   -W z_g/(I_y - M_q̇)   0 |        | M_xm/(I_y - M_q̇) |
/// A = | 1                  0                     0 |    B = | 0                 |
///     | 0                 -U                     0 |        | 0                 |
/// ```
/// with `M_q = U · m_uq`, `M_q̇ = m_qdot` (the added-mass term), `I_y = inertia_kg_m2[1]`,
/// `z_g = cg_body_m[2]`, `W = m g` and `M_xm = -W m_m / m` (Eq. 12 in `M_HS = -x_g W`).
pub fn linearised_diving(p: &VehicleParams, u_mps: f64) -> (Matrix3<f64>, Vector3<f64>) {
    let h = &p.hydrodynamics;
    let w = p.weight_n(DropWeightState::Attached);
    let iy = p.rigid_body.inertia_kg_m2[1] - h.m_qdot;
    let m_q = u_mps * h.m_uq;
    let z_g = p.rigid_body.cg_body_m[2];
    let m_xm = -w * p.mass_shifter.mass_kg / p.rigid_body.mass_kg;
    let a = Matrix3::new(
        m_q / iy,
        -w * z_g / iy,
        0.0,
        1.0,
        0.0,
        0.0,
        0.0,
        -u_mps,
        0.0,
    );
    let b = Vector3::new(m_xm / iy, 0.0, 0.0);
    (a, b)
}

/// Steering model, Eq. 15 solved for `[v̇, ṙ, ψ̇]`: `ẋ = A x + B δr` on `x = [v, r, ψ]`.
///
/// ```text
/// | m - Y_v̇   -Y_ṙ       0 | ẋ = | Y_v   Y_r - m U   0 | x + | Y_δ | δr
/// | -N_v̇      I_z - N_ṙ  0 |     | N_v   N_r         0 |     | N_δ |
/// | 0         0          1 |     | 0     1           0 |     | 0   |
/// ```
/// with `Y_v = U y_uv`, `Y_r = U y_ur`, `N_v = U n_uv`, `N_r = U n_ur`, `Y_δ = U² y_uudr`,
/// `N_δ = U² n_uudr`, `I_z = inertia_kg_m2[2]`; `A` and `B` are the left matrix's inverse times
/// the right-hand ones.
pub fn linearised_steering(p: &VehicleParams, u_mps: f64) -> (Matrix3<f64>, Vector3<f64>) {
    let h = &p.hydrodynamics;
    let m = p.rigid_body.mass_kg;
    let iz = p.rigid_body.inertia_kg_m2[2];
    let lhs = Matrix3::new(
        m - h.y_vdot,
        -h.y_rdot,
        0.0,
        -h.n_vdot,
        iz - h.n_rdot,
        0.0,
        0.0,
        0.0,
        1.0,
    );
    let rhs = Matrix3::new(
        u_mps * h.y_uv,
        u_mps * h.y_ur - m * u_mps,
        0.0,
        u_mps * h.n_uv,
        u_mps * h.n_ur,
        0.0,
        0.0,
        1.0,
        0.0,
    );
    let input = Vector3::new(u_mps * u_mps * h.y_uudr, u_mps * u_mps * h.n_uudr, 0.0);
    // The 2x2 block is positive definite for validated parameters (it is part of the mass
    // matrix), so the inverse exists; fall back to the identity rather than panic.
    let inv = lhs.try_inverse().unwrap_or_else(Matrix3::identity);
    (inv * rhs, inv * input)
}
