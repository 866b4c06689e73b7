//! The DVL aid: bottom-track velocity in the DVL frame, with its mounting and lever arm.

use super::*;

impl Estimator {
    /// DVL bottom-track velocity in the DVL frame: `z = C_dᵀ (Ĉᵀ v + ω × l)`.
    pub fn update_dvl(&mut self, sample: &DvlSample) -> UpdateOutcome {
        let aid = Aid::Dvl;
        let c = self.config.dvl;
        if let Some(altitude) = sample.altitude_m
            && altitude.is_finite()
            && sample.valid
        {
            self.altitude = Some((altitude, sample.stamp_ns));
        }
        if !all_finite(&sample.velocity_mps) {
            return self.invalid(aid, "velocity_mps");
        }
        if let Some(outcome) = self.precheck(aid, sample.stamp_ns, c.max_age_s) {
            return outcome;
        }
        if !sample.valid {
            return self.skip(aid);
        }
        let z = Vector3::from(sample.velocity_mps);
        self.dvl_body_velocity = Some((self.dvl_rotation * z, sample.stamp_ns));
        let Phase::Running(core) = &self.phase else {
            return self.skip(aid);
        };
        // With the attitude lost (a long IMU gap) the update's attitude columns are linearised
        // tens of degrees from the truth and would collapse the attitude's σ onto a wrong
        // value; the velocity waits for the attitude (the gravity aid re-levels it).
        if attitude_lost(core, &self.config) {
            return self.skip(aid);
        }
        let rot = *core.x.q.to_rotation_matrix().matrix();
        let mount_t = self.dvl_rotation.matrix().transpose();
        let rate = core.last.map_or(Vector3::zeros(), |s| s.rate) - core.x.bg;
        let lever = self.dvl_lever_arm_m;
        let v_body = rot.transpose() * core.x.v;
        let predicted = mount_t * (v_body + rate.cross(&lever));
        let y = z - predicted;
        let mut h = SMatrix::<f64, 3, N>::zeros();
        h.fixed_view_mut::<3, 3>(0, VEL)
            .copy_from(&(mount_t * rot.transpose()));
        h.fixed_view_mut::<3, 3>(0, ATT)
            .copy_from(&(mount_t * rot.transpose() * skew(&core.x.v)));
        h.fixed_view_mut::<3, 3>(0, BG)
            .copy_from(&(mount_t * skew(&lever)));
        // σ from the predicted speed: one from the measured speed would correlate with the
        // innovation.
        let sigma = c.scale_sigma * predicted.norm() + c.offset_sigma_mps;
        // The lever-arm term uses one gyro sample: its noise adds C_dᵀ [l×] σ_ω² [l×]ᵀ C_d.
        let lx = mount_t * skew(&lever);
        let r = Matrix3::identity() * sigma * sigma
            + lx * lx.transpose() * self.gyro_sample_variance(core);
        let (gate, limit) = (c.gate_chi2, c.reset_after_rejections);
        let outcome = self.gated::<3>(aid, sample.stamp_ns, y, h, r, gate, limit);
        if outcome == UpdateOutcome::Reset
            && let Phase::Running(core) = &mut self.phase
        {
            core.x.v = rot * (self.dvl_rotation * z - rate.cross(&lever));
            reset_block(&mut core.p, VEL, &r);
            core.velocity_stale = false;
        }
        outcome
    }
}
