//! The depth aid: `z = p_D`.

use super::*;

impl Estimator {
    /// Depth: `z = p_D`.
    pub fn update_depth(&mut self, sample: &DepthSample) -> UpdateOutcome {
        let aid = Aid::Depth;
        let c = self.config.depth;
        if !sample.depth_m.is_finite() {
            return self.invalid(aid, "depth_m");
        }
        if let Some(outcome) = self.precheck(aid, sample.stamp_ns, c.max_age_s) {
            return outcome;
        }
        let Phase::Running(core) = &self.phase else {
            return self.skip(aid);
        };
        let y = SVector::<f64, 1>::new(sample.depth_m - core.x.p.z);
        let mut h = SMatrix::<f64, 1, N>::zeros();
        h[(0, POS + 2)] = 1.0;
        let var = c.sigma_m * c.sigma_m;
        let r = SMatrix::<f64, 1, 1>::new(var);
        let (gate, limit) = (c.gate_chi2, c.reset_after_rejections);
        let outcome = self.gated::<1>(aid, sample.stamp_ns, y, h, r, gate, limit);
        if outcome == UpdateOutcome::Reset
            && let Phase::Running(core) = &mut self.phase
        {
            core.x.p.z = sample.depth_m;
            reset_rows(&mut core.p, &[POS + 2], var);
        }
        outcome
    }
}
