//! Multivariable sliding-mode control design for a single-input, third-order linear model
//! (dissertation Eq. 34-44).
//!
//! For `ẋ = A x + B u + d` (Eq. 34) and chosen sliding poles `(p1, p2, 0)`:
//!
//! 1. `k` places the eigenvalues of `A_c = A − B k` at the poles (Ackermann's formula,
//!    [`ackermann`]);
//! 2. the sliding surface `S` is the left eigenvector of `A_c` for the zero eigenvalue
//!    (`S A_c = 0`, the eigenvector of `A_cᵀ` of Eq. 42), scaled to unit length with its
//!    largest component positive (the dissertation's Eq. 45 and Eq. 48 vectors have unit length
//!    and that sign), [`zero_left_eigenvector`];
//! 3. the control law (Eq. 40 with the boundary layer of section 5.1) is
//!    `u = −k x + (S B)⁻¹ [S ẋ_d − η tanh(S x̃ / φ)]`, where `x̃ = x − x_d` and, because
//!    `S A_c = 0`, `k = (S B)⁻¹ S A` as Eq. 40 writes it ([`SmcLaw`]).
//!
//! Along the surface `Ṡ = −η tanh(S/φ) + S (d̂ − d)` (Eq. 42), so the surface is reached when
//! `η > ‖S‖ ‖d̂ − d‖` (Eq. 44); `‖S‖ = 1` here, so η bounds the tolerated disturbance directly.

use nalgebra::{Matrix3, RowVector3, Vector3};
use serde::{Deserialize, Serialize};

/// Why a design failed.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum DesignError {
    #[error("the model or the poles contain a non-finite number")]
    NonFinite,
    #[error("the sliding poles must contain exactly one zero pole, got {0:?}")]
    ZeroPole([f64; 3]),
    #[error(
        "sliding pole {0} is not strictly negative: the motion on the surface would not converge"
    )]
    UnstablePole(f64),
    #[error("(A, B) is not controllable: det [B AB A²B] = {0:e}")]
    NotControllable(f64),
    #[error("A − B k has no simple zero eigenvalue (rank {0}): the sliding surface is not unique")]
    SurfaceNotUnique(usize),
    #[error("S·B = {0:e}: the input does not move the sliding surface")]
    SurfaceBlindToInput(f64),
    #[error("the sliding poles must contain exactly one zero pole, got {0} zeros")]
    ZeroPoles(usize),
}

/// The result of [`design_smc`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmcDesign {
    /// The sliding poles the design placed.
    pub poles: [f64; 3],
    /// State-feedback gain `k` (row), `eig(A − B k) = poles`.
    pub k: RowVector3<f64>,
    /// Closed-loop matrix `A_c = A − B k`.
    pub a_c: Matrix3<f64>,
    /// Sliding surface `S` (row), `S A_c = 0`, `‖S‖ = 1`.
    pub s: RowVector3<f64>,
    /// `S B`.
    pub sb: f64,
}

impl SmcDesign {
    /// The control law of Eq. 40 built from this design.
    pub fn law(&self) -> SmcLaw {
        SmcLaw {
            k: [self.k[0], self.k[1], self.k[2]],
            s: [self.s[0], self.s[1], self.s[2]],
            sb_inv: 1.0 / self.sb,
        }
    }
}

/// Coefficients `[c0, c1, c2]` of `(s − p1)(s − p2)(s − p3) = s³ + c2 s² + c1 s + c0`.
pub fn characteristic_coefficients(poles: [f64; 3]) -> [f64; 3] {
    let [p1, p2, p3] = poles;
    [-p1 * p2 * p3, p1 * p2 + p1 * p3 + p2 * p3, -(p1 + p2 + p3)]
}

/// Ackermann's formula for a single-input third-order system:
/// `k = [0 0 1] [B AB A²B]⁻¹ φ(A)`, where φ is the desired characteristic polynomial.
pub fn ackermann(
    a: &Matrix3<f64>,
    b: &Vector3<f64>,
    poles: [f64; 3],
) -> Result<RowVector3<f64>, DesignError> {
    if a.iter()
        .chain(b.iter())
        .chain(poles.iter())
        .any(|v| !v.is_finite())
    {
        return Err(DesignError::NonFinite);
    }
    let ab = a * b;
    let a2b = a * ab;
    let c = Matrix3::from_columns(&[*b, ab, a2b]);
    let det = c.determinant();
    let scale = b.norm() * ab.norm() * a2b.norm();
    if scale == 0.0 || det.abs() <= 1e-10 * scale {
        return Err(DesignError::NotControllable(det));
    }
    let c_inv = c.try_inverse().ok_or(DesignError::NotControllable(det))?;
    let [c0, c1, c2] = characteristic_coefficients(poles);
    let a2 = a * a;
    let phi = a2 * a + a2 * c2 + a * c1 + Matrix3::identity() * c0;
    Ok(c_inv.row(2) * phi)
}

/// The left eigenvector of `a_c` for its zero eigenvalue: the unit row `S` with `S a_c = 0`,
/// largest-magnitude component positive.
///
/// `S` is orthogonal to every column of `a_c`, so it is the normalised cross product of the two
/// columns spanning the column space (rank must be exactly 2).
pub fn zero_left_eigenvector(a_c: &Matrix3<f64>) -> Result<RowVector3<f64>, DesignError> {
    if a_c.iter().any(|v| !v.is_finite()) {
        return Err(DesignError::NonFinite);
    }
    let cols = [
        a_c.column(0).into_owned(),
        a_c.column(1).into_owned(),
        a_c.column(2).into_owned(),
    ];
    let candidates = [
        cols[0].cross(&cols[1]),
        cols[0].cross(&cols[2]),
        cols[1].cross(&cols[2]),
    ];
    let mut best = candidates[0];
    for c in &candidates[1..] {
        if c.norm() > best.norm() {
            best = *c;
        }
    }
    let scale = a_c.norm();
    if scale == 0.0 {
        return Err(DesignError::SurfaceNotUnique(0));
    }
    if best.norm() <= 1e-9 * scale * scale {
        return Err(DesignError::SurfaceNotUnique(1));
    }
    let mut s = best / best.norm();
    // Rank 3 (no zero eigenvalue): S is then not orthogonal to the remaining column.
    let residual = (s.transpose() * a_c).norm();
    if residual > 1e-7 * scale {
        return Err(DesignError::SurfaceNotUnique(3));
    }
    let imax = s.iamax();
    if s[imax] < 0.0 {
        s = -s;
    }
    Ok(s.transpose())
}

/// The design of Eq. 34-44: pole placement, the zero-eigenvalue left eigenvector as the sliding
/// surface, and `S B`.
///
/// `poles` must hold exactly one zero and two strictly negative poles (the zero pole is the
/// sliding surface itself; the other two are the dynamics on it).
pub fn design_smc(
    a: &Matrix3<f64>,
    b: &Vector3<f64>,
    poles: [f64; 3],
) -> Result<SmcDesign, DesignError> {
    if poles.iter().any(|p| !p.is_finite()) {
        return Err(DesignError::NonFinite);
    }
    let zeros = poles.iter().filter(|p| p.abs() <= 1e-12).count();
    if zeros != 1 {
        return Err(DesignError::ZeroPole(poles));
    }
    if let Some(p) = poles.iter().find(|p| p.abs() > 1e-12 && **p >= 0.0) {
        return Err(DesignError::UnstablePole(*p));
    }
    let k = ackermann(a, b, poles)?;
    let a_c = a - b * k;
    let s = zero_left_eigenvector(&a_c)?;
    let sb = (s * b)[0];
    if sb.abs() <= 1e-9 * b.norm() {
        return Err(DesignError::SurfaceBlindToInput(sb));
    }
    Ok(SmcDesign {
        poles,
        k,
        a_c,
        s,
        sb,
    })
}

/// A sliding-mode law `u = −k x + sb_inv [S ẋ_d − η tanh(S x̃ / φ)]` (Eq. 40, boundary layer φ).
///
/// The dissertation prints its laws as `u = −k x + c η tanh(S x̃/φ)`: its `c` is
/// [`SmcLaw::switching_gain`] `= −sb_inv`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SmcLaw {
    /// State-feedback gain `k`.
    pub k: [f64; 3],
    /// Sliding surface `S`.
    pub s: [f64; 3],
    /// `(S B)⁻¹`.
    pub sb_inv: f64,
}

impl SmcLaw {
    /// `S x̃`.
    pub fn surface(&self, x_err: &Vector3<f64>) -> f64 {
        Vector3::from(self.s).dot(x_err)
    }

    /// The coefficient in front of `η tanh(S x̃/φ)` as the dissertation prints it (`−(S B)⁻¹`).
    pub fn switching_gain(&self) -> f64 {
        -self.sb_inv
    }

    /// Eq. 40 with `sign` replaced by `tanh(·/φ)`: `x` enters `−k x`, `x_err = x − x_d` the
    /// surface, `x_d_dot` the feed-forward `S ẋ_d`. Unsaturated.
    pub fn control(
        &self,
        x: &Vector3<f64>,
        x_err: &Vector3<f64>,
        x_d_dot: &Vector3<f64>,
        eta: f64,
        phi: f64,
    ) -> f64 {
        let s = Vector3::from(self.s);
        let sigma = s.dot(x_err);
        -Vector3::from(self.k).dot(x) + self.sb_inv * (s.dot(x_d_dot) - eta * (sigma / phi).tanh())
    }

    /// The same law for the input with the opposite sign (`u' = −u`, `B' = −B`): `k` and
    /// `(S B)⁻¹` change sign, `S` does not.
    pub fn negate_input(self) -> Self {
        Self {
            k: [-self.k[0], -self.k[1], -self.k[2]],
            s: self.s,
            sb_inv: -self.sb_inv,
        }
    }

    /// All numbers finite and `sb_inv ≠ 0`.
    pub fn is_valid(&self) -> bool {
        self.k.iter().chain(self.s.iter()).all(|v| v.is_finite())
            && self.sb_inv.is_finite()
            && self.sb_inv != 0.0
    }
}

/// The coefficients `[c0, c1, …, c_{N−1}]` of `Π (s − p_i) = s^N + c_{N−1} s^{N−1} + … + c0`.
pub fn characteristic_coefficients_n<const N: usize>(poles: [f64; N]) -> [f64; N] {
    // Multiply out the monic polynomial, lowest power first.
    let mut c = vec![1.0];
    for p in poles {
        let mut next = vec![0.0; c.len() + 1];
        for (i, ci) in c.iter().enumerate() {
            next[i + 1] += ci;
            next[i] -= p * ci;
        }
        c = next;
    }
    let mut out = [0.0; N];
    out.copy_from_slice(&c[..N]);
    out
}

/// [`design_smc`] for a single-input model of any order `N` (the diving law on the plant's
/// heave-pitch-depth model with an integral state, [`crate::gains::HeaveIntegralModel`], is
/// fifth order). Design-time only (it allocates): Ackermann's formula
/// `k = e_Nᵀ [B AB … A^{N−1}B]⁻¹ φ(A)`, and `S` the left singular vector of `A_c` for its
/// smallest singular value, which must be the only one that vanishes (`S A_c = 0`, Eq. 42), unit
/// length, largest component positive.
pub fn design_smc_n<const N: usize>(
    a: &[[f64; N]; N],
    b: &[f64; N],
    poles: [f64; N],
) -> Result<SmcLawN<N>, DesignError> {
    use nalgebra::{DMatrix, DVector};
    if a.iter()
        .flatten()
        .chain(b.iter())
        .chain(poles.iter())
        .any(|v| !v.is_finite())
    {
        return Err(DesignError::NonFinite);
    }
    let zeros = poles.iter().filter(|p| p.abs() <= 1e-12).count();
    if zeros != 1 {
        return Err(DesignError::ZeroPoles(zeros));
    }
    if let Some(p) = poles.iter().find(|p| p.abs() > 1e-12 && **p >= 0.0) {
        return Err(DesignError::UnstablePole(*p));
    }
    let am = DMatrix::from_fn(N, N, |i, j| a[i][j]);
    let bm = DVector::from_column_slice(b);
    let mut ctrb = DMatrix::zeros(N, N);
    let mut col = bm.clone();
    for j in 0..N {
        ctrb.set_column(j, &col);
        col = &am * col;
    }
    let det = ctrb.determinant();
    let scale: f64 = ctrb.column_iter().map(|c| c.norm()).product();
    if scale == 0.0 || det.abs() <= 1e-12 * scale {
        return Err(DesignError::NotControllable(det));
    }
    let inv = ctrb
        .try_inverse()
        .ok_or(DesignError::NotControllable(det))?;
    let c = characteristic_coefficients_n(poles);
    // φ(A) = A^N + c_{N−1} A^{N−1} + … + c0 I, by Horner.
    let mut phi = DMatrix::<f64>::identity(N, N);
    for i in (0..N).rev() {
        phi = &am * phi + DMatrix::<f64>::identity(N, N) * c[i];
    }
    let k = inv.row(N - 1) * phi;
    let a_c = &am - &bm * &k;
    let svd = a_c.clone().svd(true, false);
    let u = svd.u.ok_or(DesignError::SurfaceNotUnique(N))?;
    let mut order: Vec<usize> = (0..N).collect();
    order.sort_by(|&i, &j| svd.singular_values[i].total_cmp(&svd.singular_values[j]));
    let norm = a_c.norm().max(1e-300);
    let (smallest, next) = (svd.singular_values[order[0]], svd.singular_values[order[1]]);
    if smallest > 1e-7 * norm {
        return Err(DesignError::SurfaceNotUnique(N));
    }
    if next <= 1e-9 * norm {
        return Err(DesignError::SurfaceNotUnique(N - 2));
    }
    let mut s_vec = u.column(order[0]).into_owned();
    let imax = s_vec.iamax();
    if s_vec[imax] < 0.0 {
        s_vec = -s_vec;
    }
    let sb = s_vec.dot(&bm);
    if sb.abs() <= 1e-9 * bm.norm() {
        return Err(DesignError::SurfaceBlindToInput(sb));
    }
    let mut law = SmcLawN {
        k: [0.0; N],
        s: [0.0; N],
        sb_inv: 1.0 / sb,
    };
    for i in 0..N {
        law.k[i] = k[i];
        law.s[i] = s_vec[i];
    }
    Ok(law)
}

/// Eq. 40 for an `N`-state model: `u = −k x + (S B)⁻¹ [S ẋ_d − η tanh(S x̃ / φ)]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmcLawN<const N: usize> {
    pub k: [f64; N],
    pub s: [f64; N],
    pub sb_inv: f64,
}

impl<const N: usize> SmcLawN<N> {
    /// `S x̃`.
    pub fn surface(&self, x_err: &[f64; N]) -> f64 {
        self.s.iter().zip(x_err).map(|(s, x)| s * x).sum()
    }

    /// The law, unsaturated; `x` enters `−k x`.
    pub fn control(
        &self,
        x: &[f64; N],
        x_err: &[f64; N],
        x_d_dot: &[f64; N],
        eta: f64,
        phi: f64,
    ) -> f64 {
        let kx: f64 = self.k.iter().zip(x).map(|(k, x)| k * x).sum();
        let sxd: f64 = self.s.iter().zip(x_d_dot).map(|(s, x)| s * x).sum();
        -kx + self.sb_inv * (sxd - eta * (self.surface(x_err) / phi).tanh())
    }

    /// All numbers finite and `sb_inv ≠ 0`.
    pub fn is_valid(&self) -> bool {
        self.k.iter().chain(self.s.iter()).all(|v| v.is_finite())
            && self.sb_inv.is_finite()
            && self.sb_inv != 0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Complex;

    #[test]
    fn the_n_state_design_agrees_with_the_third_order_one() {
        let a = Matrix3::new(-0.8, -0.6, 0.0, -4.6, -0.5, 0.0, 0.0, 1.0, 0.0);
        let b = Vector3::new(0.29, -1.69, 0.0);
        let poles = [-1.4, -1.55, 0.0];
        let d3 = design_smc(&a, &b, poles).unwrap().law();
        let rows = [0, 1, 2].map(|i| [a[(i, 0)], a[(i, 1)], a[(i, 2)]]);
        let dn = design_smc_n(&rows, &[b[0], b[1], b[2]], poles).unwrap();
        for i in 0..3 {
            assert!((d3.k[i] - dn.k[i]).abs() < 1e-9, "{d3:?} {dn:?}");
            assert!((d3.s[i] - dn.s[i]).abs() < 1e-9, "{d3:?} {dn:?}");
        }
        assert!((d3.sb_inv - dn.sb_inv).abs() < 1e-9);
    }

    #[test]
    fn a_fifth_order_design_places_its_poles() {
        // Four integrators in a chain behind the input, and one more: x1' = u, x2' = x1, …
        let mut a = [[0.0; 5]; 5];
        for i in 1..5 {
            a[i][i - 1] = 1.0;
        }
        let b = [1.0, 0.0, 0.0, 0.0, 0.0];
        let poles = [-1.0, -2.0, -3.0, -4.0, 0.0];
        let law = design_smc_n(&a, &b, poles).unwrap();
        // A − B k is the companion matrix of s (s+1)(s+2)(s+3)(s+4) = s⁵ + 10 s⁴ + 35 s³ + 50 s² + 24 s.
        let expect = [10.0, 35.0, 50.0, 24.0, 0.0];
        for (k, e) in law.k.iter().zip(expect) {
            assert!((k - e).abs() < 1e-9, "{law:?}");
        }
        // S A_c = 0: S ∝ [1, 10, 35, 50, 24] (the surface's own dynamics are the four poles).
        let n = (1.0f64 + 100.0 + 1225.0 + 2500.0 + 576.0).sqrt();
        for (s, e) in law.s.iter().zip([1.0, 10.0, 35.0, 50.0, 24.0]) {
            assert!((s - e / n).abs() < 1e-9, "{law:?}");
        }
        assert!(matches!(
            design_smc_n(&a, &b, [-1.0, -2.0, -3.0, -4.0, -5.0]),
            Err(DesignError::ZeroPoles(0))
        ));
        assert_eq!(
            characteristic_coefficients_n([-1.0, -2.0, 0.0]),
            [0.0, 2.0, 3.0]
        );
    }

    /// q̇ = u, θ̇ = q, ż = θ: a double integrator (θ) with an integrator (z) behind it.
    fn chain() -> (Matrix3<f64>, Vector3<f64>) {
        let a = Matrix3::new(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0);
        (a, Vector3::new(1.0, 0.0, 0.0))
    }

    #[test]
    fn hand_computed_surface_of_an_integrator_chain() {
        // Poles (−1, −2, 0): det(sI − A_c) = s³ + k1 s² + k2 s + k3 = s(s + 1)(s + 2)
        // → k = [3, 2, 0]; S A_c = 0 → S = [1, 3, 2]/√14, i.e. z̈ + 3ż + 2z = 0 on S = 0.
        let (a, b) = chain();
        let d = design_smc(&a, &b, [-1.0, -2.0, 0.0]).unwrap();
        assert!(
            (d.k - RowVector3::new(3.0, 2.0, 0.0)).norm() < 1e-12,
            "k = {}",
            d.k
        );
        let expect = RowVector3::new(1.0, 3.0, 2.0) / 14f64.sqrt();
        assert!((d.s - expect).norm() < 1e-12, "S = {}", d.s);
        assert!((d.sb - 1.0 / 14f64.sqrt()).abs() < 1e-12);
        // Eq. 40: k = (S B)⁻¹ S A.
        let k40 = d.s * a / d.sb;
        assert!((k40 - d.k).norm() < 1e-12);
    }

    #[test]
    fn placed_poles_are_the_eigenvalues() {
        let a = Matrix3::new(-0.8, -0.6, 0.0, -4.6, -0.5, 0.0, 0.0, 1.0, 0.0);
        let b = Vector3::new(0.29, -1.69, 0.0);
        let d = design_smc(&a, &b, [-1.4, -1.55, 0.0]).unwrap();
        let mut eig: Vec<Complex<f64>> = d.a_c.complex_eigenvalues().iter().copied().collect();
        eig.sort_by(|x, y| x.re.partial_cmp(&y.re).unwrap());
        for (e, p) in eig.iter().zip([-1.55, -1.4, 0.0]) {
            assert!((e.re - p).abs() < 1e-9 && e.im.abs() < 1e-9, "{eig:?}");
        }
        assert!((d.s * d.a_c).norm() < 1e-10);
        assert!((d.s.norm() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn rejects_bad_poles_and_uncontrollable_models() {
        let (a, b) = chain();
        assert!(matches!(
            design_smc(&a, &b, [-1.0, -2.0, -3.0]),
            Err(DesignError::ZeroPole(_))
        ));
        assert!(matches!(
            design_smc(&a, &b, [0.0, -2.0, 0.0]),
            Err(DesignError::ZeroPole(_))
        ));
        assert!(matches!(
            design_smc(&a, &b, [1.0, -2.0, 0.0]),
            Err(DesignError::UnstablePole(_))
        ));
        assert!(matches!(
            design_smc(&a, &b, [f64::NAN, -2.0, 0.0]),
            Err(DesignError::NonFinite)
        ));
        // Input acting on z only: q and θ are unreachable.
        let b_bad = Vector3::new(0.0, 0.0, 1.0);
        assert!(matches!(
            design_smc(&a, &b_bad, [-1.0, -2.0, 0.0]),
            Err(DesignError::NotControllable(_))
        ));
        // A full-rank matrix has no zero left eigenvector.
        assert!(matches!(
            zero_left_eigenvector(&Matrix3::identity()),
            Err(DesignError::SurfaceNotUnique(3))
        ));
    }

    #[test]
    fn law_is_invariant_to_the_sign_of_s_and_negates_with_the_input() {
        let law = SmcLaw {
            k: [0.8, -0.682, 0.0],
            s: [0.056, 0.477, 0.877],
            sb_inv: -1.868,
        };
        let flipped = SmcLaw {
            k: law.k,
            s: [-0.056, -0.477, -0.877],
            sb_inv: 1.868,
        };
        let x = Vector3::new(0.1, -0.05, 0.2);
        let xe = Vector3::new(0.1, -0.05, -0.3);
        let xd = Vector3::zeros();
        let u = law.control(&x, &xe, &xd, 0.5, 0.1);
        assert!((u - flipped.control(&x, &xe, &xd, 0.5, 0.1)).abs() < 1e-12);
        assert!((u + law.negate_input().control(&x, &xe, &xd, 0.5, 0.1)).abs() < 1e-12);
        // As printed: δ = −0.8 v + 0.682 r + 1.868 η tanh(S/φ).
        let sigma = law.surface(&xe);
        let printed = -0.8 * 0.1 + 0.682 * -0.05 + 1.868 * 0.5 * (sigma / 0.1).tanh();
        assert!((u - printed).abs() < 1e-12);
        assert!((law.switching_gain() - 1.868).abs() < 1e-12);
    }
}
