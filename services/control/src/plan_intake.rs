//! Which of the plans on `mission/plan` control flies. Several processes publish plans (the
//! launcher from a mission file, the ground link from an upload, tools), each with its own
//! latched history, so a control started late receives several at once and in no set order.
//! The newest (by stamp) wins; the same plan again is a duplicate; a plan that reuses the id of
//! the one held but differs from it is taken as new, never silently skipped (an accepted upload
//! must fly).

use ipc_types::{MissionItem, MissionPlan};

/// What became of an offered plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanDecision {
    /// Taken: a plan other than the one held, and not older than it.
    New,
    /// Taken: the held plan's id with other items (a publisher reusing ids).
    Rewritten,
    /// The plan held, again (another publisher's copy, or the history replayed).
    Duplicate,
    /// Stamped before the plan held: an older plan from another publisher's history.
    Older,
}

impl PlanDecision {
    pub fn taken(self) -> bool {
        matches!(self, Self::New | Self::Rewritten)
    }
}

/// The plan held, to tell what an offered one is.
#[derive(Debug, Clone, Copy, Default)]
pub struct PlanIntake {
    held: Option<MissionPlan>,
}

/// The same items, bit for bit: a NaN (the altitude of a depth leg) equals itself here.
fn same_items(a: &MissionPlan, b: &MissionPlan) -> bool {
    let bits = |i: &MissionItem| {
        [
            i.north_m,
            i.east_m,
            i.depth_m,
            i.altitude_m,
            i.speed_mps,
            i.segment_time_s,
            i.acceptance_radius_m,
        ]
        .map(f64::to_bits)
    };
    a.count == b.count
        && a.items()
            .iter()
            .zip(b.items())
            .all(|(x, y)| x.kind == y.kind && bits(x) == bits(y))
}

impl PlanIntake {
    /// The id of the plan held, if any.
    pub fn held_id(&self) -> Option<u32> {
        self.held.map(|p| p.mission_id)
    }

    /// Decides on `plan`; a plan to take becomes the one held once [`Self::hold`] is called
    /// (after it passed validation: a refused plan leaves the one flown held).
    pub fn decide(&self, plan: &MissionPlan) -> PlanDecision {
        match &self.held {
            None => PlanDecision::New,
            Some(held) if held.mission_id == plan.mission_id && same_items(held, plan) => {
                PlanDecision::Duplicate
            }
            Some(held) if plan.header.stamp_ns < held.header.stamp_ns => PlanDecision::Older,
            Some(held) if held.mission_id == plan.mission_id => PlanDecision::Rewritten,
            Some(_) => PlanDecision::New,
        }
    }

    /// `plan` is now the one flown.
    pub fn hold(&mut self, plan: &MissionPlan) {
        self.held = Some(*plan);
    }

    /// [`Self::decide`], then [`Self::hold`] what is to be taken.
    pub fn offer(&mut self, plan: &MissionPlan) -> PlanDecision {
        let decision = self.decide(plan);
        if decision.taken() {
            self.hold(plan);
        }
        decision
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::{Header, MissionItemKind, source};

    fn plan(id: u32, stamp_ns: u64, north_m: f64) -> MissionPlan {
        let mut plan = MissionPlan {
            header: Header::stamped(stamp_ns, source::TOOL),
            mission_id: id,
            count: 1,
            ..MissionPlan::default()
        };
        plan.items[0].kind = MissionItemKind::Waypoint;
        plan.items[0].north_m = north_m;
        plan
    }

    /// A restarted ground link that numbered its first upload as its predecessor did: the
    /// new plan has the id control holds, and must still be flown.
    #[test]
    fn a_plan_reusing_the_held_id_with_other_items_is_taken() {
        let mut intake = PlanIntake::default();
        assert_eq!(intake.offer(&plan(7, 100, 10.0)), PlanDecision::New);
        assert_eq!(intake.offer(&plan(7, 100, 10.0)), PlanDecision::Duplicate);
        assert_eq!(intake.offer(&plan(7, 200, 10.0)), PlanDecision::Duplicate);
        assert_eq!(intake.offer(&plan(7, 300, 55.0)), PlanDecision::Rewritten);
        assert_eq!(intake.held_id(), Some(7));
    }

    /// A depth leg's altitude is NaN: the same plan published again (as `auv chaos` and
    /// `auv run` do until control flies it) is a duplicate, not a rewrite that would start
    /// the mission over.
    #[test]
    fn the_same_plan_with_nan_fields_published_again_is_a_duplicate() {
        let mut intake = PlanIntake::default();
        let mut depth_leg = plan(9, 100, 10.0);
        depth_leg.items[0].altitude_m = f64::NAN;
        depth_leg.items[0].depth_m = 2.0;
        assert_eq!(intake.offer(&depth_leg), PlanDecision::New);
        assert_eq!(intake.offer(&depth_leg), PlanDecision::Duplicate);
        let mut altitude_leg = depth_leg;
        altitude_leg.items[0].depth_m = f64::NAN;
        altitude_leg.items[0].altitude_m = 3.0;
        assert_eq!(intake.offer(&altitude_leg), PlanDecision::Rewritten);
        assert_eq!(intake.offer(&altitude_leg), PlanDecision::Duplicate);
    }

    #[test]
    fn of_the_plans_a_late_control_receives_the_newest_wins() {
        let mut intake = PlanIntake::default();
        // The ground link's upload (newer) arrives before the launcher's mission file (older).
        assert_eq!(intake.offer(&plan(0xa1, 500, 1.0)), PlanDecision::New);
        assert_eq!(intake.offer(&plan(0x33, 100, 2.0)), PlanDecision::Older);
        assert_eq!(intake.held_id(), Some(0xa1));
        // Refused after the decision (out of limits): the plan flown stays held.
        assert_eq!(intake.decide(&plan(0x44, 900, 3.0)), PlanDecision::New);
        assert_eq!(intake.held_id(), Some(0xa1));
    }
}
