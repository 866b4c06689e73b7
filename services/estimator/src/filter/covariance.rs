//! The covariance: the block transition Φ and its `Φ P Φᵀ`, the prediction, the coasting over
//! a gap, the Kalman update shared by every aid, the error injection, the resets to an aid and
//! the repair of a covariance that lost its symmetry or its positive diagonal.

use super::*;

/// A state transition matrix Φ that is the identity but for some 3×3 blocks of the error
/// state (`POS`, `VEL`, …), as the strapdown error model's is: 9 of its 36 blocks differ from
/// the identity's. [`Transition::propagate`] computes `Φ P Φᵀ` from those blocks alone, a
/// quarter of the dense product's multiplications.
#[derive(Debug, Clone, Copy)]
pub(super) struct Transition {
    /// `Φ − I` by block (row block, column block): `None` where zero.
    off_identity: [[Option<Matrix3<f64>>; N / 3]; N / 3],
}

impl Transition {
    pub(super) fn identity() -> Self {
        Self {
            off_identity: [[None; N / 3]; N / 3],
        }
    }

    /// Sets Φ's block at block offsets `row`, `col` (multiples of 3) to `block`.
    pub(super) fn set(&mut self, row: usize, col: usize, block: Matrix3<f64>) {
        let identity = if row == col {
            Matrix3::identity()
        } else {
            Matrix3::zeros()
        };
        self.off_identity[row / 3][col / 3] = Some(block - identity);
    }

    /// `Φ P Φᵀ`, as `A = P + M P`, then `A + A Mᵀ`, with `M = Φ − I` by its non-zero blocks.
    pub(super) fn propagate(&self, p: &MatN) -> MatN {
        let mut a = *p;
        for (r, row) in self.off_identity.iter().enumerate() {
            for (c, m) in row.iter().enumerate() {
                if let Some(m) = m {
                    let rows = m * p.fixed_view::<3, N>(3 * c, 0);
                    let mut target = a.fixed_view_mut::<3, N>(3 * r, 0);
                    target += rows;
                }
            }
        }
        let mut out = a;
        for (r, row) in self.off_identity.iter().enumerate() {
            for (c, m) in row.iter().enumerate() {
                if let Some(m) = m {
                    let columns = a.fixed_view::<N, 3>(0, 3 * c) * m.transpose();
                    let mut target = out.fixed_view_mut::<N, 3>(0, 3 * r);
                    target += columns;
                }
            }
        }
        out
    }

    /// Φ as a dense matrix (for the tests).
    #[cfg(test)]
    pub(super) fn dense(&self) -> MatN {
        let mut phi = MatN::identity();
        for (r, row) in self.off_identity.iter().enumerate() {
            for (c, m) in row.iter().enumerate() {
                if let Some(m) = m {
                    let mut block = phi.fixed_view_mut::<3, 3>(3 * r, 3 * c);
                    block += m;
                }
            }
        }
        phi
    }
}

/// The time update of Fig. 4.4 for the nominal state (strapdown mechanisation, trapezoidal in
/// the rate and the specific force) and the error covariance `P ← Φ P Φᵀ + Q`.
///
/// `hold` (at rest): the attitude is not integrated, and the attitude error does not depend on
/// the gyro bias during the step.
pub(super) fn predict(
    core: &mut Core,
    config: &Config,
    gravity_ned: &Vector3<f64>,
    prev: &BodySample,
    cur: &BodySample,
    dt: f64,
    hold: bool,
) {
    let first = core.last.is_none();
    let x = core.x;
    let (gps_decay, gps_added) = gps_bias_transition(config, dt);
    let rate = 0.5 * (prev.rate + cur.rate) - x.bg;
    let q0 = x.q;
    let (q_mid, q1) = if hold {
        (q0, q0)
    } else {
        (
            q0 * exp_rotation(&(rate * (0.5 * dt))),
            q0 * exp_rotation(&(rate * dt)),
        )
    };
    let f0 = prev.force - x.ba;
    let f1 = cur.force - x.ba;
    let a1 = q1 * f1 + gravity_ned;
    // With no previous sample (right after `with_initial_state`) the newest specific force is
    // held over the step, in the attitude it was measured in.
    let a0 = if first { a1 } else { q0 * f0 + gravity_ned };
    let v1 = x.v + (a0 + a1) * (0.5 * dt);
    let p1 = x.p + (x.v + v1) * (0.5 * dt);
    let next = Nominal {
        p: p1,
        v: v1,
        q: UnitQuaternion::new_normalize(*q1.quaternion()),
        bg: x.bg,
        ba: x.ba,
        gps_bias: x.gps_bias * gps_decay,
    };
    if !next.is_finite() {
        return;
    }
    core.x = next;

    // Φ = I + F dt + F² dt²/2 (+ the dt³ term of δp ← δb_g), F of docs/navigation.md.
    let rot = *q_mid.to_rotation_matrix().matrix();
    let f_n = rot * (0.5 * (f0 + f1));
    let fx = skew(&f_n);
    let i3 = Matrix3::<f64>::identity();
    let dt2 = dt * dt;
    let mut phi = Transition::identity();
    phi.set(POS, VEL, i3 * dt);
    phi.set(GPS_BIAS, GPS_BIAS, i3 * gps_decay);
    phi.set(POS, ATT, -fx * (0.5 * dt2));
    phi.set(POS, BA, -rot * (0.5 * dt2));
    phi.set(VEL, ATT, -fx * dt);
    phi.set(VEL, BA, -rot * dt);
    if !hold {
        phi.set(ATT, BG, -rot * dt);
        phi.set(VEL, BG, fx * rot * (0.5 * dt2));
        phi.set(POS, BG, fx * rot * (dt2 * dt / 6.0));
    }
    let pn = &config.process_noise;
    let na2 = pn.accel_noise_mps2_per_sqrt_hz.powi(2);
    let ng2 = if hold {
        (config.zero_rate.residual_rate_dps_per_sqrt_hz * DEG).powi(2)
    } else {
        (pn.gyro_noise_dps_per_sqrt_hz * DEG).powi(2)
    };
    let nbg2 = (pn.gyro_bias_walk_dps_per_sqrt_s * DEG).powi(2);
    let nba2 = pn.accel_bias_walk_mps2_per_sqrt_s.powi(2);
    let mut p = phi.propagate(&core.p);
    for i in 0..3 {
        p[(POS + i, POS + i)] += na2 * dt2 * dt / 3.0;
        p[(POS + i, VEL + i)] += na2 * dt2 / 2.0;
        p[(VEL + i, POS + i)] += na2 * dt2 / 2.0;
        p[(VEL + i, VEL + i)] += na2 * dt;
        p[(ATT + i, ATT + i)] += ng2 * dt;
        p[(BG + i, BG + i)] += nbg2 * dt;
        p[(BA + i, BA + i)] += nba2 * dt;
        p[(GPS_BIAS + i, GPS_BIAS + i)] += gps_added[i];
    }
    core.p = p;
}

/// Coasting over `dt` seconds without IMU data: position at constant velocity, attitude and
/// velocity held; the covariance grows as if an unknown constant rate and acceleration of the
/// configured gap σ acted over the gap.
pub(super) fn coast(core: &mut Core, config: &Config, dt: f64) {
    let p1 = core.x.p + core.x.v * dt;
    if all_finite(p1.as_slice()) {
        core.x.p = p1;
    }
    let (gps_decay, gps_added) = gps_bias_transition(config, dt);
    core.x.gps_bias *= gps_decay;
    let mut phi = Transition::identity();
    phi.set(POS, VEL, Matrix3::identity() * dt);
    phi.set(GPS_BIAS, GPS_BIAS, Matrix3::identity() * gps_decay);
    let mut p = phi.propagate(&core.p);
    let pn = &config.process_noise;
    let w = (pn.gap_rate_sigma_dps * DEG * dt).powi(2)
        + (pn.gyro_noise_dps_per_sqrt_hz * DEG).powi(2) * dt;
    let a2 = pn.gap_accel_sigma_mps2.powi(2);
    for i in 0..3 {
        p[(POS + i, POS + i)] += a2 * dt.powi(4) / 4.0;
        p[(POS + i, VEL + i)] += a2 * dt.powi(3) / 2.0;
        p[(VEL + i, POS + i)] += a2 * dt.powi(3) / 2.0;
        p[(VEL + i, VEL + i)] += a2 * dt * dt;
        p[(ATT + i, ATT + i)] += w;
        p[(BG + i, BG + i)] += (pn.gyro_bias_walk_dps_per_sqrt_s * DEG).powi(2) * dt;
        p[(BA + i, BA + i)] += pn.accel_bias_walk_mps2_per_sqrt_s.powi(2) * dt;
        p[(GPS_BIAS + i, GPS_BIAS + i)] += gps_added[i];
    }
    core.p = p;
}

/// Fig. 4.4 measurement update with the gate: `S = H P Hᵀ + R`, NIS = `yᵀ S⁻¹ y`; if within the
/// gate, `K = P Hᵀ S⁻¹`, `δx = K y`, `P ← P − K S Kᵀ`, and `δx` is folded into the nominal state.
pub(super) fn kalman_update<const M: usize>(
    core: &mut Core,
    y: &SVector<f64, M>,
    h: &SMatrix<f64, M, N>,
    r: &SMatrix<f64, M, M>,
    gate: f64,
    nis_out: &mut f64,
) -> Gate {
    let pht = core.p * h.transpose();
    let mut s = h * pht + r;
    s = 0.5 * (s + s.transpose());
    let Some(chol) = s.cholesky() else {
        *nis_out = f64::NAN;
        return Gate::Failed;
    };
    let s_inv_y = chol.solve(y);
    let nis = y.dot(&s_inv_y);
    *nis_out = nis;
    if !nis.is_finite() {
        return Gate::Failed;
    }
    if nis > gate {
        return Gate::Rejected;
    }
    // K = P Hᵀ S⁻¹, as the transpose of S⁻¹ (P Hᵀ)ᵀ.
    let k = chol.solve(&pht.transpose()).transpose();
    let dx: VecN = k * y;
    if !all_finite(dx.as_slice()) {
        return Gate::Failed;
    }
    let mut p = core.p - k * pht.transpose();
    p = 0.5 * (p + p.transpose());
    core.p = p;
    inject(&mut core.x, &dx);
    Gate::Accepted
}

/// Folds an error-state correction into the nominal state.
pub(super) fn inject(x: &mut Nominal, dx: &VecN) {
    x.p += dx.fixed_rows::<3>(POS);
    x.v += dx.fixed_rows::<3>(VEL);
    let dtheta: Vector3<f64> = dx.fixed_rows::<3>(ATT).into();
    x.q = UnitQuaternion::new_normalize(*(exp_rotation(&dtheta) * x.q).quaternion());
    x.bg += dx.fixed_rows::<3>(BG);
    x.ba += dx.fixed_rows::<3>(BA);
    x.gps_bias += dx.fixed_rows::<3>(GPS_BIAS);
}

/// Sets the 3×3 block at `offset` to `r` and clears its correlations with everything else.
pub(super) fn reset_block(p: &mut MatN, offset: usize, r: &Matrix3<f64>) {
    for i in offset..offset + 3 {
        for j in 0..N {
            p[(i, j)] = 0.0;
            p[(j, i)] = 0.0;
        }
    }
    p.fixed_view_mut::<3, 3>(offset, offset).copy_from(r);
}

/// Sets the listed error states to independent variance `var`.
pub(super) fn reset_rows(p: &mut MatN, rows: &[usize], var: f64) {
    for &i in rows {
        for j in 0..N {
            p[(i, j)] = 0.0;
            p[(j, i)] = 0.0;
        }
        p[(i, i)] = var;
    }
}

/// Zeroes the attitude's covariances with every other state, its own 3×3 block kept.
pub(super) fn decouple_attitude(p: &mut MatN) {
    for i in ATT..ATT + 3 {
        for j in (0..N).filter(|j| !(ATT..ATT + 3).contains(j)) {
            p[(i, j)] = 0.0;
            p[(j, i)] = 0.0;
        }
    }
}

/// Keeps the covariance usable: symmetric, finite, every variance within its floor and limit
/// (a variance beyond its limit is scaled back with its row and column, which keeps `P` positive
/// semi-definite). Returns true when something had to be changed beyond symmetrisation.
pub(super) fn repair(p: &mut MatN) -> bool {
    let mut repaired = false;
    if !all_finite(p.as_slice()) {
        *p = MatN::zeros();
        for i in 0..N {
            p[(i, i)] = SIGMA_MAX[i / 3].powi(2);
        }
        return true;
    }
    for i in 0..N {
        let max = SIGMA_MAX[i / 3].powi(2);
        let d = p[(i, i)];
        if d > max {
            let scale = (max / d).sqrt();
            for j in 0..N {
                p[(i, j)] *= scale;
                p[(j, i)] *= scale;
            }
            repaired = true;
        } else if d < VARIANCE_FLOOR {
            p[(i, i)] = VARIANCE_FLOOR;
            repaired = d < 0.0;
        }
    }
    repaired
}
