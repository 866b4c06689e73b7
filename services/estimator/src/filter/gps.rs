//! The GPS aid: position and velocity, each with its own gate; the position through the
//! receiver's slow error state and the antenna's lever arm.

use super::*;

impl Estimator {
    /// GPS fix: position and (if given) velocity, each its own aid with its own gate.
    pub fn update_gps(&mut self, fix: &GpsFix) -> GpsOutcome {
        let position = self.gps_position(fix);
        let velocity = match fix.velocity_ned_mps {
            Some(v) => self.gps_velocity(fix.stamp_ns, &v, fix.quality),
            None => UpdateOutcome::Skipped,
        };
        GpsOutcome { position, velocity }
    }

    fn gps_position(&mut self, fix: &GpsFix) -> UpdateOutcome {
        let aid = Aid::GpsPosition;
        let c = self.config.gps_position;
        if !all_finite(&fix.position_ned_m) {
            return self.invalid(aid, "position_ned_m");
        }
        if let Some(outcome) = self.precheck(aid, fix.stamp_ns, c.max_age_s) {
            return outcome;
        }
        if fix.quality == Some(GpsQuality::NoFix) {
            return self.skip(aid);
        }
        let Phase::Running(core) = &self.phase else {
            return self.skip(aid);
        };
        // z = p + C l + b_gps + white noise (l the antenna's lever arm), all at the fix's
        // time; with C = Exp(δθ) Ĉ, δ(C l) = −[(Ĉ l)×] δθ, and p then = p now − v Δt.
        let then = Then::of(core, &self.config, fix.stamp_ns, &self.gravity_ned);
        let z = Vector3::from(fix.position_ned_m);
        let lever_ned = then.rot * Vector3::from(c.lever_arm_m);
        let y = z - (core.x.p - then.position_change) - lever_ned - core.x.gps_bias;
        let mut h = SMatrix::<f64, 3, N>::zeros();
        h.fixed_view_mut::<3, 3>(0, POS)
            .copy_from(&Matrix3::identity());
        h.fixed_view_mut::<3, 3>(0, VEL)
            .copy_from(&(-Matrix3::identity() * then.dt_s));
        h.fixed_view_mut::<3, 3>(0, ATT)
            .copy_from(&(-skew(&lever_ned)));
        h.fixed_view_mut::<3, 3>(0, GPS_BIAS)
            .copy_from(&Matrix3::identity());
        let mut r = Matrix3::from_diagonal(&Vector3::from(c.sigma_m).map(|s| s * s));
        consider_lost_attitude(core, &self.config, &mut h, &mut r);
        let (gate, limit) = (c.gate_chi2, c.reset_after_rejections);
        let outcome = self.gated::<3>(aid, fix.stamp_ns, y, h, r, gate, limit);
        if outcome == UpdateOutcome::Reset
            && let Phase::Running(core) = &mut self.phase
        {
            // The fix is taken as it is: its error is the white noise and the receiver's slow
            // error, which starts again from its prior.
            core.x.p = z - lever_ned + then.position_change;
            core.x.gps_bias = Vector3::zeros();
            let slow = Matrix3::from_diagonal(&Vector3::from(c.slow_error_sigma_m).map(|s| s * s));
            reset_block(&mut core.p, POS, &(r + slow));
            reset_block(&mut core.p, GPS_BIAS, &slow);
            core.p
                .fixed_view_mut::<3, 3>(POS, GPS_BIAS)
                .copy_from(&(-slow));
            core.p
                .fixed_view_mut::<3, 3>(GPS_BIAS, POS)
                .copy_from(&(-slow));
        }
        outcome
    }

    fn gps_velocity(
        &mut self,
        stamp_ns: u64,
        v: &[f64; 3],
        quality: Option<GpsQuality>,
    ) -> UpdateOutcome {
        let aid = Aid::GpsVelocity;
        let c = self.config.gps_velocity;
        // NaN down: the receiver measured the horizontal velocity only (NMEA).
        let horizontal_only = v[2].is_nan();
        if !v[0].is_finite() || !v[1].is_finite() || v[2].is_infinite() {
            return self.invalid(aid, "velocity_ned_mps");
        }
        if let Some(outcome) = self.precheck(aid, stamp_ns, c.max_age_s) {
            return outcome;
        }
        if quality == Some(GpsQuality::NoFix) {
            return self.skip(aid);
        }
        let Phase::Running(core) = &self.phase else {
            return self.skip(aid);
        };
        // z = v + C ((ω − b_g) × l), the antenna's velocity, all at the fix's time: H_v = I,
        // H_θ = −[(Ĉ (ω × l))×], H_bg = Ĉ [l×] (as the DVL's lever arm). The velocity then is
        // the velocity now less what the IMU added since, whose error grows by
        // (−[f_n×] δθ − Ĉ δb_a) Δt, f_n ≈ −g: H_θ gains [f_n×] Δt and H_ba Ĉ Δt.
        let then = Then::of(core, &self.config, stamp_ns, &self.gravity_ned);
        let z = Vector3::new(v[0], v[1], if horizontal_only { 0.0 } else { v[2] });
        let lever = Vector3::from(self.config.gps_position.lever_arm_m);
        let lever_velocity = then.rot * then.rate.cross(&lever);
        let y = z - (core.x.v - then.velocity_change) - lever_velocity;
        let mut h = SMatrix::<f64, 3, N>::zeros();
        h.fixed_view_mut::<3, 3>(0, VEL)
            .copy_from(&Matrix3::identity());
        h.fixed_view_mut::<3, 3>(0, ATT)
            .copy_from(&(-skew(&lever_velocity) + skew(&then.force_ned) * then.coupling_s));
        let rot_now = *core.x.q.to_rotation_matrix().matrix();
        h.fixed_view_mut::<3, 3>(0, BA)
            .copy_from(&(rot_now * then.coupling_s));
        let lx = then.rot * skew(&lever);
        h.fixed_view_mut::<3, 3>(0, BG).copy_from(&lx);
        // The lever-arm term uses one gyro sample: its noise adds Ĉ [l×] σ_ω² [l×]ᵀ Ĉᵀ.
        let mut r = Matrix3::from_diagonal(&Vector3::from(c.sigma_mps).map(|s| s * s))
            + lx * lx.transpose() * self.gyro_sample_variance(core);
        let outcome = if horizontal_only {
            let mut h = h.fixed_rows::<2>(0).into_owned();
            let mut r = r.fixed_view::<2, 2>(0, 0).into_owned();
            consider_lost_attitude(core, &self.config, &mut h, &mut r);
            let y = y.fixed_rows::<2>(0).into_owned();
            let gate = c.gate_chi2_horizontal;
            self.gated::<2>(aid, stamp_ns, y, h, r, gate, c.reset_after_rejections)
        } else {
            consider_lost_attitude(core, &self.config, &mut h, &mut r);
            self.gated::<3>(
                aid,
                stamp_ns,
                y,
                h,
                r,
                c.gate_chi2,
                c.reset_after_rejections,
            )
        };
        if outcome == UpdateOutcome::Reset
            && let Phase::Running(core) = &mut self.phase
        {
            let v_now = z - lever_velocity + then.velocity_change;
            core.velocity_stale = false;
            if horizontal_only {
                // North and east only; the down velocity keeps its state and correlations.
                core.x.v.x = v_now.x;
                core.x.v.y = v_now.y;
                for i in VEL..VEL + 2 {
                    for j in 0..N {
                        core.p[(i, j)] = 0.0;
                        core.p[(j, i)] = 0.0;
                    }
                }
                core.p
                    .fixed_view_mut::<2, 2>(VEL, VEL)
                    .copy_from(&r.fixed_view::<2, 2>(0, 0));
            } else {
                core.x.v = v_now;
                reset_block(&mut core.p, VEL, &r);
            }
        }
        outcome
    }
}

/// The state at a fix's time, from the filter's history ([`History`]): the newest state if
/// the fix is not older than the newest IMU sample (or there is no history yet).
struct Then {
    /// From the fix's time to the newest IMU sample (s).
    dt_s: f64,
    /// What the IMU steps since changed: v now − v then, p now − p then.
    velocity_change: Vector3<f64>,
    position_change: Vector3<f64>,
    /// Body → NED then.
    rot: Matrix3<f64>,
    /// The gyro's rate then, bias removed (rad/s).
    rate: Vector3<f64>,
    /// The specific force over the delay, NED (m/s²), taken as gravity's (−g): a tilt error
    /// grows into the velocity at g·δθ, and one IMU sample that is wrong but passed its
    /// checks cannot make the coupling huge.
    force_ned: Vector3<f64>,
    /// How long tilt and accelerometer-bias errors grew into the velocity over the delay (s):
    /// the delay, but zero while the attitude is lost (the velocity coasts then, and neither
    /// the tilt nor the bias moves it).
    coupling_s: f64,
}

impl Then {
    fn of(core: &Core, config: &Config, stamp_ns: u64, gravity_ned: &Vector3<f64>) -> Self {
        let coasting = attitude_lost(core, config);
        match core.history.at(stamp_ns) {
            Some(past) => Self {
                dt_s: past.dt_s,
                velocity_change: past.velocity_change,
                position_change: past.position_change,
                rot: *(core.x.q * past.rotation_since.inverse())
                    .to_rotation_matrix()
                    .matrix(),
                rate: past.rate - core.x.bg,
                force_ned: -gravity_ned,
                coupling_s: if coasting { 0.0 } else { past.dt_s },
            },
            None => Self {
                dt_s: 0.0,
                velocity_change: Vector3::zeros(),
                position_change: Vector3::zeros(),
                rot: *core.x.q.to_rotation_matrix().matrix(),
                rate: core.last.map_or(Vector3::zeros(), |s| s.rate) - core.x.bg,
                force_ned: -gravity_ned,
                coupling_s: 0.0,
            },
        }
    }
}
