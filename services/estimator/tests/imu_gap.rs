//! An IMU silent for 3 s in a turn (a corrupted serial line, as `auv chaos` injects it): the
//! filter coasts, so its tilt is lost when the IMU comes back, and the vehicle is still
//! turning. It must not report a valid state with the tilt or the velocity wrong (control
//! would fly on it), and it must find them again once the vehicle is calm, or turning slowly.

mod common;

use auv_estimator::{Estimator, Mode, NavOutput};
use auv_synthetic::{DepthModel, DvlModel, DvlSpec, ImuModel, ImuSpec, LineProfile, Motion, Path};
use common::{IMU_DT_NS, Rng, attitude_error_deg, config_for};

fn tilt_error_deg(out: &NavOutput, truth: &Motion) -> f64 {
    let e = attitude_error_deg(out, truth);
    e[0].abs().max(e[1].abs())
}

fn velocity_error_mps(out: &NavOutput, truth: &Motion) -> f64 {
    (0..3)
        .map(|i| (out.velocity_ned_mps[i] - truth.velocity_ned_mps[i]).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Flies `path` at depth `z` with the IMU (100 Hz), the DVL (5 Hz, 8 m above the bottom) and
/// the depth sensor (20 Hz), the GPS off and the IMU silent over `gap_s`; calls `each` with
/// the time, the output and the truth after every IMU sample the filter took.
fn fly_with_a_gap(
    path: &Path,
    z: f64,
    gap_s: (f64, f64),
    seed: u64,
    mut each: impl FnMut(f64, &NavOutput, &Motion),
) {
    let spec = ImuSpec::default();
    let mut config = config_for(&spec);
    config.initial.position_ned_m = [0.0, 0.0, z];
    config.gps_position.enabled = false;
    config.gps_velocity.enabled = false;
    let mut filter = Estimator::new(config).unwrap();
    let mut imu = ImuModel::new(spec);
    let dvl = DvlModel::new(DvlSpec::default());
    let depth = DepthModel::default();
    let mut noise = Rng::new(seed);
    let steps = (path.duration_s() * 100.0).round() as u64;
    for k in 0..=steps {
        let stamp = k * IMU_DT_NS;
        let t = k as f64 * 0.01;
        let truth = path.motion(t);
        let sample = imu.sample(&truth, stamp, 0.01, &mut noise);
        if (gap_s.0..gap_s.1).contains(&t) {
            continue;
        }
        filter.process_imu(&sample).expect("finite IMU sample");
        if k % 20 == 10 {
            filter.update_dvl(&dvl.sample(&truth, 8.0, stamp, &mut noise));
        }
        if k % 5 == 0 {
            filter.update_depth(&depth.sample(&truth, stamp, &mut noise));
        }
        each(t, &filter.output(), &truth);
    }
}

#[test]
fn after_an_imu_gap_in_a_turn_the_state_is_invalid_until_the_tilt_is_found_again() {
    let z = 10.0;
    let v = 2.0;
    let cruise = |ramp_in, ramp_out| LineProfile {
        speed_mps: v,
        ramp_s: 3.0,
        ramp_in,
        ramp_out,
    };
    // Aligned at rest, 40 m north, a full circle of 5 m radius to starboard (0.8 m/s² towards
    // its centre, 23°/s of yaw), then 40 m east and stop.
    let path = Path::new([0.0, 0.0, z], [0.0, 0.0, 0.0])
        .hold(15.0)
        .line([40.0, 0.0, z], cruise(true, false))
        .arc(5.0, 360.0, v)
        .line([40.0, 40.0, z], cruise(false, true))
        .hold(10.0);
    let (arc_start_s, arc_end_s) = path.leg_times().nth(2).expect("the arc leg");
    let gap_s = (arc_start_s + 2.0, arc_start_s + 5.0);
    let mut worst_valid_tilt_deg = 0.0f64;
    let mut worst_valid_at_s = 0.0;
    let mut invalid_after_gap_s = 0.0;
    let mut last = None;
    fly_with_a_gap(&path, z, gap_s, 3, |t, out, truth| {
        if t < gap_s.1 {
            if t > 20.0 {
                assert_eq!(out.mode, Mode::Navigating, "before the gap, at {t:.2} s");
            }
            return;
        }
        if out.mode == Mode::Invalid {
            invalid_after_gap_s += 0.01;
        } else {
            let tilt = tilt_error_deg(out, truth);
            if tilt > worst_valid_tilt_deg {
                worst_valid_tilt_deg = tilt;
                worst_valid_at_s = t;
            }
        }
        last = Some((t, *out, *truth));
    });
    let (t_end, out, truth) = last.expect("samples after the gap");
    println!(
        "gap {:.1}-{:.1} s in the arc ({arc_start_s:.1}-{arc_end_s:.1} s): invalid for {invalid_after_gap_s:.2} s; \
         worst tilt error while reported valid {worst_valid_tilt_deg:.2}° at {worst_valid_at_s:.2} s; \
         at {t_end:.1} s tilt error {:.2}°, velocity error {:.3} m/s",
        gap_s.0,
        gap_s.1,
        tilt_error_deg(&out, &truth),
        velocity_error_mps(&out, &truth),
    );
    assert!(
        worst_valid_tilt_deg <= 2.0,
        "a valid state {worst_valid_tilt_deg:.2}° off in tilt at {worst_valid_at_s:.2} s"
    );
    assert!(
        invalid_after_gap_s > 0.0,
        "the gap left the tilt unknown, yet the state was never invalid"
    );
    assert!(
        invalid_after_gap_s < arc_end_s - gap_s.1 + 5.0,
        "still invalid {invalid_after_gap_s:.1} s after the gap: the tilt was not found again"
    );
    assert_eq!(out.mode, Mode::Navigating);
    assert!(tilt_error_deg(&out, &truth) < 1.0);
    assert!(velocity_error_mps(&out, &truth) < 0.1);
}

/// A slow turn (8°/s at 0.4 m/s, as a hull drifting round at the surface): after an IMU gap
/// the DVL's velocity bounds the turn's centripetal acceleration (0.06 m/s²), so the tilt is
/// found again from the first full window instead of waiting for the turn to end.
#[test]
fn after_an_imu_gap_in_a_slow_turn_with_the_dvl_the_tilt_is_found_within_seconds() {
    let z = 10.0;
    let v = 0.4;
    let yaw_rate_dps: f64 = 8.0;
    let radius_m = v / yaw_rate_dps.to_radians();
    let path = Path::new([0.0, 0.0, z], [0.0, 0.0, 0.0])
        .hold(15.0)
        .line(
            [10.0, 0.0, z],
            LineProfile {
                speed_mps: v,
                ramp_s: 3.0,
                ramp_in: true,
                ramp_out: false,
            },
        )
        .arc(radius_m, 720.0, v);
    let (arc_start_s, arc_end_s) = path.leg_times().nth(2).expect("the arc leg");
    let gap_s = (arc_start_s + 10.0, arc_start_s + 13.0);
    let mut found_after_s = None;
    let mut worst_valid_tilt_deg = 0.0f64;
    let mut worst_valid_velocity_mps = 0.0f64;
    fly_with_a_gap(&path, z, gap_s, 5, |t, out, truth| {
        if t >= gap_s.1 && out.mode != Mode::Invalid {
            found_after_s.get_or_insert(t - gap_s.1);
            worst_valid_tilt_deg = worst_valid_tilt_deg.max(tilt_error_deg(out, truth));
            worst_valid_velocity_mps = worst_valid_velocity_mps.max(velocity_error_mps(out, truth));
        }
    });
    println!(
        "gap {:.1}-{:.1} s in an {yaw_rate_dps}°/s turn ({arc_start_s:.1}-{arc_end_s:.1} s): \
         valid again {} s after it; worst error while valid: tilt \
         {worst_valid_tilt_deg:.2}°, velocity {worst_valid_velocity_mps:.3} m/s",
        gap_s.0,
        gap_s.1,
        found_after_s.map_or("never".into(), |s| format!("{s:.2}")),
    );
    let found_after_s = found_after_s.expect("the tilt was never found again");
    assert!(
        found_after_s < 3.0,
        "invalid for {found_after_s:.1} s after the gap in a slow turn"
    );
    assert!(
        worst_valid_tilt_deg <= 2.0,
        "a valid state {worst_valid_tilt_deg:.2}° off in tilt"
    );
    // The velocity coasted through the gap and the lost attitude (28° of turn): not valid
    // until the DVL has given it again.
    assert!(
        worst_valid_velocity_mps <= 0.05,
        "a valid state {worst_valid_velocity_mps:.3} m/s off in velocity"
    );
}
