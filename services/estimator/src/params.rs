//! The estimator's parameters a ground station may change while it runs (MAVLink PARAM
//! protocol, through `auv-telemetry`): which aids the filter takes, as the dissertation's
//! operator selects the sensors before a run, and the GPS and depth measurement noise
//! (the R of the aiding updates). See docs/telemetry.md for the table.

use crate::config::Config;
use crate::types::Aid;
use auv_runtime::params::{ParamSpec, Tunable};

static SPECS: [ParamSpec; 8] = [
    ParamSpec::flag("NAV_USE_GPS"),
    ParamSpec::flag("NAV_USE_GPS_VEL"),
    ParamSpec::flag("NAV_USE_DVL"),
    ParamSpec::flag("NAV_USE_DEPTH"),
    ParamSpec::flag("NAV_USE_MAG"),
    ParamSpec::flag("NAV_USE_GRAVITY"),
    ParamSpec::real("NAV_GPS_SIG_M", 0.05, 100.0),
    ParamSpec::real("NAV_DEPTH_SIG_M", 0.001, 10.0),
];

/// The aid a flag parameter switches (indices 0-5, in [`Aid::ALL`] order).
pub fn aid_of(index: usize) -> Option<Aid> {
    Aid::ALL.get(index).copied().filter(|_| index < 6)
}

/// The flag parameter of `aid`, if it has one.
pub fn index_of_aid(aid: Aid) -> Option<usize> {
    (aid.index() < 6).then_some(aid.index())
}

fn flag(on: bool) -> f64 {
    f64::from(u8::from(on))
}

impl Tunable for Config {
    fn specs() -> &'static [ParamSpec] {
        &SPECS
    }

    fn get(&self, index: usize) -> f64 {
        match index {
            0 => flag(self.gps_position.enabled),
            1 => flag(self.gps_velocity.enabled),
            2 => flag(self.dvl.enabled),
            3 => flag(self.depth.enabled),
            4 => flag(self.heading.enabled),
            5 => flag(self.gravity.enabled),
            // Horizontal: north and east are set together.
            6 => self.gps_position.sigma_m[0],
            7 => self.depth.sigma_m,
            _ => f64::NAN,
        }
    }

    fn set(&mut self, index: usize, value: f64) {
        let on = value != 0.0;
        match index {
            0 => self.gps_position.enabled = on,
            1 => self.gps_velocity.enabled = on,
            2 => self.dvl.enabled = on,
            3 => self.depth.enabled = on,
            4 => self.heading.enabled = on,
            5 => self.gravity.enabled = on,
            6 => {
                self.gps_position.sigma_m[0] = value;
                self.gps_position.sigma_m[1] = value;
            }
            7 => self.depth.sigma_m = value,
            _ => {}
        }
    }

    fn check(&self) -> Result<(), String> {
        self.validate().map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_parameter_reads_back_and_flags_map_to_their_aids() {
        let mut config = Config::default();
        for (i, spec) in SPECS.iter().enumerate() {
            assert!(spec.id.len() <= 16, "{}", spec.id);
            assert!(
                spec.admits(config.get(i)),
                "{}: default outside range",
                spec.id
            );
            let value = match spec.kind {
                ipc_types::ParamKind::Flag => 1.0 - config.get(i),
                ipc_types::ParamKind::Real => spec.min + 0.37 * (spec.max - spec.min),
            };
            config.set(i, value);
            assert_eq!(config.get(i), value, "{}", spec.id);
        }
        assert_eq!(aid_of(2), Some(Aid::Dvl));
        assert_eq!(aid_of(6), None);
        assert_eq!(index_of_aid(Aid::Heading), Some(4));
        assert_eq!(index_of_aid(Aid::ZeroRate), None);
    }
}
