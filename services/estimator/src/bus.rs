//! Between the bus and the filter, as pure functions: bus samples to the filter's inputs, and
//! the filter's output to `nav/state`.

use crate::types::{Aid, DepthSample, DvlSample, GpsFix, GpsQuality, ImuSample, Mode, NavOutput};
use ipc_types::{GpsFixQuality, Header, NavMode, NavState, aid, source, status};

/// The filter's IMU input for a bus sample (already SI and in body axes).
pub fn imu_from_bus(sample: &ipc_types::ImuSample) -> ImuSample {
    ImuSample {
        stamp_ns: sample.header.stamp_ns,
        angular_rate_radps: sample.angular_rate_radps,
        specific_force_mps2: sample.specific_force_mps2,
        magnetic_field_ut: sample.magnetic_field_ut,
    }
}

/// The filter's GPS input for a bus fix; `None` without a fix.
pub fn gps_from_bus(fix: &ipc_types::GpsFix) -> Option<GpsFix> {
    let quality = match fix.fix_quality {
        GpsFixQuality::NoFix => return None,
        GpsFixQuality::Gps | GpsFixQuality::DeadReckoning => GpsQuality::Fix,
        GpsFixQuality::Dgps | GpsFixQuality::Rtk | GpsFixQuality::FloatRtk => {
            GpsQuality::Differential
        }
    };
    if !fix.header.has(status::VALID) {
        return None;
    }
    Some(GpsFix {
        stamp_ns: fix.header.stamp_ns,
        position_ned_m: fix.position_ned_m,
        // North and east, and down where the receiver gives it (NaN: not measured).
        velocity_ned_mps: (fix.velocity_ned_mps[0].is_finite()
            && fix.velocity_ned_mps[1].is_finite())
        .then_some(fix.velocity_ned_mps),
        quality: Some(quality),
    })
}

/// The filter's DVL input. The driver has already rotated the velocity into body axes, so the
/// filter's DVL mounting must be the identity; its lever arm (which needs ω) is the filter's.
/// The filter's view of a DVL sample; `None` when the driver did not vouch for it (no
/// `status::VALID`: stuck readings, a degraded link), so it is not fused.
pub fn dvl_from_bus(sample: &ipc_types::DvlSample) -> Option<DvlSample> {
    sample.header.has(status::VALID).then(|| DvlSample {
        stamp_ns: sample.header.stamp_ns,
        velocity_mps: sample.velocity_body_mps,
        valid: sample.velocity_valid,
        altitude_m: sample.altitude_valid.then_some(sample.altitude_m),
    })
}

/// The filter's view of a depth sample; `None` without `status::VALID` (stuck readings).
pub fn depth_from_bus(sample: &ipc_types::DepthSample) -> Option<DepthSample> {
    sample.header.has(status::VALID).then_some(DepthSample {
        stamp_ns: sample.header.stamp_ns,
        depth_m: sample.depth_m,
    })
}

/// The bus aid index of a filter aid, for `Command` `EnableAid`/`DisableAid` (`arg` is the
/// bus index: 0 GPS, 1 DVL, 2 depth); GPS switches position and velocity together.
pub fn aids_for_bus_index(index: u32) -> &'static [Aid] {
    match index as usize {
        aid::GPS => &[Aid::GpsPosition, Aid::GpsVelocity],
        aid::DVL => &[Aid::Dvl],
        aid::DEPTH => &[Aid::Depth],
        _ => &[],
    }
}

fn nav_mode(mode: Mode) -> NavMode {
    match mode {
        Mode::Aligning => NavMode::Aligning,
        Mode::Navigating => NavMode::Navigating,
        Mode::DeadReckoning => NavMode::DeadReckoning,
        Mode::Invalid => NavMode::Invalid,
    }
}

/// `nav/state` for a filter output. `origin_ns` is the origin of the IMU sample behind it;
/// VALID while navigating or dead reckoning, DEGRADED when propagated past a silent IMU.
pub fn nav_to_bus(output: &NavOutput, origin_ns: u64) -> NavState {
    let mut flags = 0;
    if matches!(output.mode, Mode::Navigating | Mode::DeadReckoning) {
        flags |= status::VALID;
    }
    if output.propagated {
        flags |= status::DEGRADED;
    }
    let mut nav = NavState {
        header: Header {
            stamp_ns: output.stamp_ns,
            origin_ns,
            source: source::ESTIMATOR,
            status: flags,
            ..Header::default()
        },
        position_ned_m: output.position_ned_m,
        velocity_ned_mps: output.velocity_ned_mps,
        velocity_body_mps: output.velocity_body_mps,
        attitude_q: output.attitude_wxyz,
        euler_rad: output.euler_rad,
        body_rate_radps: output.body_rate_radps,
        altitude_m: output.altitude_m.unwrap_or(f64::NAN),
        covariance_diag: output.covariance_diag,
        mode: nav_mode(output.mode),
        ..NavState::default()
    };
    for (bus_index, filter_aid) in [
        (aid::GPS, Aid::GpsPosition),
        (aid::DVL, Aid::Dvl),
        (aid::DEPTH, Aid::Depth),
    ] {
        let s = &output.aids[filter_aid.index()];
        nav.aids[bus_index] = ipc_types::AidStatus {
            enabled: s.enabled,
            valid: s.valid,
            reserved: [0; 2],
            accepted: s.accepted.min(u32::MAX as u64) as u32,
            rejected: s.rejected.min(u32::MAX as u64) as u32,
            since_update_s: s.since_update_s as f32,
        };
    }
    nav
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Config, Estimator};

    #[test]
    fn dvl_and_depth_samples_their_driver_did_not_vouch_for_are_not_inputs() {
        let mut depth = ipc_types::DepthSample {
            depth_m: 2.0,
            ..Default::default()
        };
        let mut dvl = ipc_types::DvlSample {
            velocity_body_mps: [1.0, 0.0, 0.0],
            velocity_valid: true,
            ..Default::default()
        };
        // Stuck readings go out without VALID.
        assert!(depth_from_bus(&depth).is_none());
        assert!(dvl_from_bus(&dvl).is_none());
        depth.header.status = status::VALID;
        dvl.header.status = status::VALID;
        assert_eq!(depth_from_bus(&depth).map(|d| d.depth_m), Some(2.0));
        assert!(dvl_from_bus(&dvl).is_some_and(|d| d.valid));
    }

    #[test]
    fn gps_without_a_fix_or_validity_is_not_an_input() {
        let mut fix = ipc_types::GpsFix {
            fix_quality: GpsFixQuality::Gps,
            position_ned_m: [1.0, 2.0, 0.0],
            ..ipc_types::GpsFix::default()
        };
        assert!(gps_from_bus(&fix).is_none(), "not flagged VALID");
        fix.header.status = status::VALID;
        let input = gps_from_bus(&fix).unwrap();
        assert_eq!(input.position_ned_m, [1.0, 2.0, 0.0]);
        fix.fix_quality = GpsFixQuality::NoFix;
        assert!(gps_from_bus(&fix).is_none());
    }

    #[test]
    fn an_aligning_filter_publishes_invalid_navigation_with_its_origin() {
        let estimator = Estimator::new(Config::default()).unwrap();
        let nav = nav_to_bus(&estimator.output(), 42);
        assert_eq!(nav.mode, NavMode::Aligning);
        assert!(!nav.header.has(status::VALID));
        assert_eq!(nav.header.origin_ns, 42);
        assert!(nav.aids[aid::GPS].enabled);
    }

    #[test]
    fn bus_aid_indices_select_filter_aids() {
        assert_eq!(aids_for_bus_index(0), &[Aid::GpsPosition, Aid::GpsVelocity]);
        assert_eq!(aids_for_bus_index(1), &[Aid::Dvl]);
        assert_eq!(aids_for_bus_index(2), &[Aid::Depth]);
        assert!(aids_for_bus_index(9).is_empty());
    }
}
