//! The attitude aids inside the IMU step: zero angular rate at rest (the gyro reads its bias),
//! gravity (roll and pitch from the accelerometer, Fig. 4.7's AHRS) and the magnetometer's
//! heading.

use super::*;

impl Estimator {
    /// Zero-angular-rate update: while at rest the gyro reads its bias.
    pub(super) fn zero_rate_update(&mut self, cur: &BodySample) {
        let Phase::Running(core) = &self.phase else {
            return;
        };
        if !core.stationary {
            return;
        }
        let sample_var = self.gyro_sample_variance(core);
        let y = cur.rate - core.x.bg;
        let mut h = SMatrix::<f64, 3, N>::zeros();
        h.fixed_view_mut::<3, 3>(0, BG)
            .copy_from(&Matrix3::identity());
        let r = Matrix3::identity() * sample_var;
        let gate = self.config.zero_rate.gate_chi2;
        let limit = self.config.zero_rate.reset_after_rejections;
        let outcome = self.gated::<3>(Aid::ZeroRate, cur.stamp_ns, y, h, r, gate, limit);
        if outcome == UpdateOutcome::Reset
            && let Phase::Running(core) = &mut self.phase
        {
            // The bias is what the gyro read, on average, over the detection window.
            let dt = core.nominal_dt_s.max(1e-4);
            let n = ((self.config.zero_rate.window_s / dt).round() as usize).clamp(1, CAPACITY);
            let stats = core.window.stats(n, &Vector3::zeros());
            core.x.bg = stats.rate_mean;
            reset_block(&mut core.p, BG, &(r / stats.n as f64));
        }
    }

    /// Gravity update: the specific force measures `−Ĉᵀ g + b_a` (Eq. 22 with a_n = 0), behind a
    /// one-sample gate and a gate on the windowed mean (docs/navigation.md, "Gravity").
    pub(super) fn gravity_update(&mut self, cur: &BodySample, velocity_aided: bool) {
        let Phase::Running(core) = &mut self.phase else {
            return;
        };
        let aid = Aid::Gravity;
        let c = self.config.gravity;
        if self.status[aid.index()].enabled && tilt_lost(core, &self.config) {
            self.relevel(cur);
            return;
        }
        if !self.status[aid.index()].enabled || (velocity_aided && !c.use_when_velocity_aided) {
            self.status[aid.index()].skipped += 1;
            core.gravity_window.clear();
            return;
        }
        let rot = *core.x.q.to_rotation_matrix().matrix();
        let rate = cur.rate - core.x.bg;
        // The centripetal term ω × v_b with the filter's velocity while it is known (aided, or
        // dead reckoning not long since): in a turn it is what the accelerometer reads beside
        // gravity (1.5 m/s at 0.25 rad/s: 0.375 m/s², 2° of tilt), too small for the window gate
        // to refuse at a tilt σ of 0.1°, and taken for tilt update after update.
        let velocity_var = (VEL..VEL + 3).map(|i| core.p[(i, i)]).fold(0.0, f64::max);
        let centripetal =
            if velocity_aided || velocity_var <= c.centripetal_max_velocity_sigma_mps.powi(2) {
                rate.cross(&(rot.transpose() * core.x.v))
            } else {
                Vector3::zeros()
            };
        let z = cur.force - centripetal;
        let g = self.config.gravity_mps2;
        let predicted = -(rot.transpose() * self.gravity_ned) + core.x.ba;
        let y = z - predicted;
        core.gravity_window.push(rot * y);
        if ((z - core.x.ba).norm() - g).abs() > c.norm_tolerance_mps2 {
            self.status[aid.index()].skipped += 1;
            return;
        }
        let mut h = SMatrix::<f64, 3, N>::zeros();
        h.fixed_view_mut::<3, 3>(0, ATT)
            .copy_from(&(-(rot.transpose() * skew(&self.gravity_ned))));
        h.fixed_view_mut::<3, 3>(0, BA)
            .copy_from(&Matrix3::identity());
        let var = c.sigma_mps2 * c.sigma_mps2;
        let r = Matrix3::identity() * var;
        // The window gate: mean innovation over the window against H P Hᵀ + R / n, in NED.
        let dt = core.nominal_dt_s.max(1e-4);
        let wanted = ((c.window_s / dt).round() as usize).clamp(1, CAPACITY);
        let (mean, n) = core.gravity_window.mean(wanted);
        // Only on a full window: the one-sample gate alone passes any acceleration within the
        // tilt's σ and, sample after sample, would shrink that σ onto it (after a gap or a
        // re-levelling the window starts empty).
        if n < wanted {
            self.status[aid.index()].skipped += 1;
            return;
        }
        let window_ok = {
            let s_state = h * core.p * h.transpose();
            let s_mean = rot * s_state * rot.transpose() + Matrix3::identity() * (var / n as f64);
            match s_mean.cholesky() {
                Some(chol) => mean.dot(&chol.solve(&mean)) <= c.window_gate_chi2,
                None => false,
            }
        };
        let limit = c.reset_after_rejections;
        let outcome = if window_ok {
            self.gated::<3>(aid, cur.stamp_ns, y, h, r, c.gate_chi2, limit)
        } else {
            self.reject(aid, cur.stamp_ns, &y, limit)
        };
        if outcome == UpdateOutcome::Reset
            && let Phase::Running(core) = &mut self.phase
        {
            // Roll and pitch from the accelerometer (Eq. 25), heading kept.
            let (roll, pitch) = tilt_from_specific_force(&(z - core.x.ba));
            let yaw = crate::math::euler_from_quaternion(&core.x.q).z;
            core.x.q = quaternion_from_euler(roll, pitch, yaw);
            reset_rows(&mut core.p, &[ATT, ATT + 1], var / (g * g));
            core.gravity_window.clear();
        }
    }

    /// Re-levelling while the tilt is lost (`gravity.relevel_*`): an update from one sample
    /// would take whatever the vehicle accelerates by then, under a prior of tens of degrees,
    /// for its tilt. Instead roll and pitch come from the window's mean specific force (Eq. 25),
    /// heading kept, once the window is full and the vehicle calm in it.
    fn relevel(&mut self, cur: &BodySample) {
        let Phase::Running(core) = &mut self.phase else {
            return;
        };
        let aid = Aid::Gravity;
        let c = self.config.gravity;
        let g = self.config.gravity_mps2;
        let dt = core.nominal_dt_s.max(1e-4);
        let wanted = ((c.window_s / dt).round() as usize).clamp(1, CAPACITY);
        let stats = core.window.stats(wanted, &core.x.bg);
        // Each sample's centripetal term ω × v_b is removed with the DVL's velocity when fresh.
        // The window is calm when the mean rate is small, or when that term is (a slow turn):
        // the velocity may change in the window, so a large term is not trusted to cancel.
        let dvl_velocity = self.dvl_body_velocity.and_then(|(v, stamp)| {
            (signed_dt_s(cur.stamp_ns, stamp).abs() <= self.config.dvl.timeout_s).then_some(v)
        });
        let velocity_body = dvl_velocity.unwrap_or_else(Vector3::zeros);
        let force = core
            .window
            .force_mean_in_newest_axes(wanted, &core.x.bg, &velocity_body)
            - core.x.ba;
        let slow_turn = dvl_velocity
            .is_some_and(|v| stats.rate_mean.cross(&v).norm() <= c.relevel_max_centripetal_mps2);
        let calm = stats.n >= wanted
            && (stats.rate_mean.norm() <= c.relevel_max_rate_dps * DEG || slow_turn)
            && (force.norm() - g).abs() <= c.norm_tolerance_mps2;
        if !calm {
            self.status[aid.index()].skipped += 1;
            return;
        }
        let (roll, pitch) = tilt_from_specific_force(&force);
        let yaw = crate::math::euler_from_quaternion(&core.x.q).z;
        core.x.q = quaternion_from_euler(roll, pitch, yaw);
        reset_rows(
            &mut core.p,
            &[ATT, ATT + 1],
            (c.relevel_sigma_deg * DEG).powi(2),
        );
        core.gravity_window.clear();
        self.count_reset(aid, cur.stamp_ns);
    }

    /// Magnetometer heading: the tilt-compensated heading of Eq. 33, computed with the filter's
    /// own roll and pitch, against the filter's yaw. Not while the tilt is lost: the heading
    /// would be wrong with it, and the update would move the tilt too.
    pub(super) fn heading_update(&mut self, cur: &BodySample) {
        let Phase::Running(core) = &mut self.phase else {
            return;
        };
        let aid = Aid::Heading;
        if tilt_lost(core, &self.config) {
            self.status[aid.index()].skipped += 1;
            return;
        }
        if !self.status[aid.index()].enabled {
            self.status[aid.index()].skipped += 1;
            return;
        }
        let Some(field) = cur.field else {
            self.status[aid.index()].invalid_inputs += 1;
            return;
        };
        let c = &self.config.heading;
        let field_n = core.x.q * field;
        let declination = self.declination_rad;
        let reference = *core
            .field_ref_ned_ut
            .get_or_insert_with(|| reference_field(&field_n, declination));
        let horizontal = reference.x.hypot(reference.y);
        let measured_horizontal = field_n.x.hypot(field_n.y);
        if measured_horizontal < c.min_horizontal_field_ut
            || (field.norm() - reference.norm()).abs() > c.max_field_deviation * reference.norm()
        {
            self.status[aid.index()].skipped += 1;
            return;
        }
        // y = ψ_Eq33(m_b; φ̂, θ̂) − ψ̂ = δ − atan2(m̂_n,y, m̂_n,x)  (docs/navigation.md). The
        // Jacobian is taken at the reference field, not the measured one: a Jacobian built from
        // the noisy sample correlates with the innovation and biases the tilt over time.
        let y = SVector::<f64, 1>::new(wrap_pi(declination - field_n.y.atan2(field_n.x)));
        let tan_incl = reference.z / horizontal;
        let mut h = SMatrix::<f64, 1, N>::zeros();
        h[(0, ATT)] = -tan_incl * declination.cos();
        h[(0, ATT + 1)] = -tan_incl * declination.sin();
        h[(0, ATT + 2)] = 1.0;
        let var = (c.field_noise_ut / horizontal).powi(2) + (c.floor_sigma_deg * DEG).powi(2);
        let r = SMatrix::<f64, 1, 1>::new(var);
        let (gate, limit) = (c.gate_chi2, c.reset_after_rejections);
        if self.gated::<1>(aid, cur.stamp_ns, y, h, r, gate, limit) == UpdateOutcome::Reset
            && let Phase::Running(core) = &mut self.phase
        {
            core.x.q = exp_rotation(&Vector3::new(0.0, 0.0, y[0])) * core.x.q;
            reset_rows(&mut core.p, &[ATT + 2], var);
        }
    }
}

/// The tilt is lost: roll's or pitch's σ above `lost_attitude_sigma_deg`.
fn tilt_lost(core: &Core, config: &Config) -> bool {
    let limit = (config.lost_attitude_sigma_deg * DEG).powi(2);
    core.p[(ATT, ATT)] > limit || core.p[(ATT + 1, ATT + 1)] > limit
}

/// The attitude is lost: any axis's σ above `lost_attitude_sigma_deg`.
pub(super) fn attitude_lost(core: &Core, config: &Config) -> bool {
    let limit = (config.lost_attitude_sigma_deg * DEG).powi(2);
    (ATT..ATT + 3).any(|i| core.p[(i, i)] > limit)
}

/// With the attitude lost, a position or velocity aid must not move it (its linearisation is
/// tens of degrees off): its attitude columns leave `H`, and what the attitude's uncertainty
/// does to the measurement goes into `R` instead (`R += H_θ P_θθ H_θᵀ`).
pub(super) fn consider_lost_attitude<const M: usize>(
    core: &Core,
    config: &Config,
    h: &mut SMatrix<f64, M, N>,
    r: &mut SMatrix<f64, M, M>,
) {
    if !attitude_lost(core, config) {
        return;
    }
    let h_att = h.fixed_view::<M, 3>(0, ATT).into_owned();
    let p_att = core.p.fixed_view::<3, 3>(ATT, ATT).into_owned();
    *r += h_att * p_att * h_att.transpose();
    h.fixed_view_mut::<M, 3>(0, ATT).fill(0.0);
}
