//! The autopilot's parameters a ground station may tune while the vehicle runs (MAVLink
//! PARAM protocol, through `auv-telemetry`): the sliding-mode laws' η and φ (Eq. 45, Eq. 48,
//! Eq. 57), the actuator and attitude limits, the speed limits (Eq. 61-62), the LOS radii
//! (Eq. 47, Eq. 51) and the dead-reckoning budget. The laws' gains, poles and the depth law are
//! fixed at start (they are designed from the model then); see docs/telemetry.md for the table.

use crate::autopilot::AutopilotConfig;
use auv_runtime::params::{ParamSpec, Tunable};

static SPECS: [ParamSpec; 26] = [
    ParamSpec::real("STR_ETA", 0.0, 5.0),
    ParamSpec::real("STR_PHI", 0.001, 2.0),
    ParamSpec::real("STR_RUDDER_MAX", 0.01, 0.7),
    ParamSpec::real("STR_RATE_MAX", 0.0, 2.0),
    ParamSpec::real("DIV_ETA", 0.0, 5.0),
    ParamSpec::real("DIV_PHI", 0.001, 2.0),
    ParamSpec::real("DIV_MASS_MAX", 0.005, 0.1),
    ParamSpec::real("DIV_PITCH_MAX", 0.05, 1.0),
    ParamSpec::real("DIV_HI_ETA", 0.0, 2.0),
    ParamSpec::real("DIV_HI_PHI", 0.001, 2.0),
    ParamSpec::real("DIV_GLIDE_PITCH", 0.02, 0.8),
    ParamSpec::real("DIV_CLIMB_RATE", 0.005, 1.0),
    ParamSpec::real("DIV_DIVE_RATE", 0.005, 2.0),
    ParamSpec::real("SPD_ETA", 0.0, 5.0),
    ParamSpec::real("SPD_PHI", 0.01, 2.0),
    ParamSpec::real("SPD_THRUST_MAX", 0.0, 100.0),
    ParamSpec::real("SPD_MAX", 0.0, 3.0),
    ParamSpec::real("SPD_MAX_OBST", 0.0, 3.0),
    ParamSpec::real("SPD_TURN_SLOW", 0.0, 1.0),
    ParamSpec::real("LOS_ACCEPT_M", 0.1, 50.0),
    ParamSpec::real("LOS_LOOKAHEAD_M", 0.5, 100.0),
    ParamSpec::real("LOS_PASS_M", 0.0, 100.0),
    ParamSpec::flag("LOS_XTRACK"),
    ParamSpec::real("MIS_MAX_SIGMA_M", 0.5, 1000.0),
    ParamSpec::real("CTL_NAV_TMO_S", 0.05, 5.0),
    ParamSpec::real("CTL_SAFE_MASS_M", -0.1, 0.1),
];

/// Each parameter's field, as a reader and a writer (one table, so they cannot disagree).
macro_rules! fields {
    ($config:ident, $index:expr, $body:ident) => {
        match $index {
            0 => $body!($config.steering.eta),
            1 => $body!($config.steering.phi),
            2 => $body!($config.steering.rudder_limit_rad),
            3 => $body!($config.steering.max_turn_rate_radps),
            4 => $body!($config.diving.eta),
            5 => $body!($config.diving.phi),
            6 => $body!($config.diving.mass_limit_m),
            7 => $body!($config.diving.pitch_limit_rad),
            8 => $body!($config.diving.heave_eta),
            9 => $body!($config.diving.heave_phi),
            10 => $body!($config.diving.glide_pitch_rad),
            11 => $body!($config.diving.max_climb_rate_mps),
            12 => $body!($config.diving.max_dive_rate_mps),
            13 => $body!($config.surge.eta),
            14 => $body!($config.surge.phi_mps),
            15 => $body!($config.surge.thrust_max_n),
            16 => $body!($config.speed.max_free_mps),
            17 => $body!($config.speed.max_obstacle_mps),
            18 => $body!($config.speed.turn_slowdown),
            19 => $body!($config.los.acceptance_radius_m),
            20 => $body!($config.los.lookahead_m),
            21 => $body!($config.los.pass_radius_m),
            23 => $body!($config.max_position_sigma_m),
            24 => $body!($config.nav_timeout_s),
            25 => $body!($config.safe_mass_position_m),
            _ => unreachable_field!(),
        }
    };
}

impl Tunable for AutopilotConfig {
    fn specs() -> &'static [ParamSpec] {
        &SPECS
    }

    fn get(&self, index: usize) -> f64 {
        if index == 22 {
            return f64::from(u8::from(self.los.cross_track));
        }
        let config = self;
        macro_rules! read {
            ($field:expr) => {
                $field
            };
        }
        macro_rules! unreachable_field {
            () => {
                f64::NAN
            };
        }
        fields!(config, index, read)
    }

    fn set(&mut self, index: usize, value: f64) {
        if index == 22 {
            self.los.cross_track = value != 0.0;
            return;
        }
        let config = self;
        macro_rules! write {
            ($field:expr) => {
                $field = value
            };
        }
        macro_rules! unreachable_field {
            () => {
                ()
            };
        }
        fields!(config, index, write)
    }

    fn check(&self) -> Result<(), String> {
        self.validate().map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_parameter_reads_back_what_was_set_and_names_fit_mavlink() {
        let mut config = AutopilotConfig::default();
        for (i, spec) in SPECS.iter().enumerate() {
            assert!(spec.id.len() <= 16, "{} is too long for MAVLink", spec.id);
            assert!(
                spec.admits(config.get(i)),
                "{}: the default {} is outside [{}, {}]",
                spec.id,
                config.get(i),
                spec.min,
                spec.max
            );
            let value = match spec.kind {
                ipc_types::ParamKind::Flag => 1.0 - config.get(i),
                ipc_types::ParamKind::Real => spec.min + 0.37 * (spec.max - spec.min),
            };
            config.set(i, value);
            assert_eq!(config.get(i), value, "{}", spec.id);
        }
        // Each parameter is its own field: setting one leaves the others.
        let base = AutopilotConfig::default();
        for (i, spec) in SPECS.iter().enumerate() {
            let mut one = base;
            one.set(
                i,
                if spec.min == base.get(i) {
                    spec.max
                } else {
                    spec.min
                },
            );
            let changed = (0..SPECS.len())
                .filter(|&j| one.get(j) != base.get(j))
                .count();
            assert_eq!(changed, 1, "{} changes {changed} parameters", spec.id);
        }
    }
}
