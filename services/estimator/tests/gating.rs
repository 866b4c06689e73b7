//! Innovation gating: an injected 20 m GPS jump is rejected and counted; a jump that persists
//! (the GPS was right) is re-admitted by a reset after the configured run of rejections; DVL,
//! depth and magnetometer outliers are rejected.

mod common;

use auv_estimator::{Aid, Estimator, GpsFix, NavOutput, UpdateOutcome};
use auv_synthetic::{DepthModel, DvlModel, DvlSpec, GpsModel, GpsSpec, ImuModel, ImuSpec, Path};
use common::{IMU_DT_NS, Rng, config_for};

/// Runs a still vehicle with GPS (white noise only) for `seconds`, calling `fix_hook` on every
/// fix before it is given to the filter.
fn gps_run(
    seed: u64,
    seconds: f64,
    mut fix_hook: impl FnMut(f64, &mut GpsFix),
    mut each: impl FnMut(f64, &NavOutput, UpdateOutcome),
) {
    let spec = ImuSpec::default();
    let mut filter = Estimator::new(config_for(&spec)).unwrap();
    let path = Path::new([0.0; 3], [0.0, 0.0, 20.0]).hold(seconds);
    let mut imu = ImuModel::new(spec);
    let mut noise = Rng::new(seed);
    let mut gps = GpsModel::new(
        GpsSpec {
            drift_sigma_m: 0.0,
            ..GpsSpec::default()
        },
        &mut noise,
    );
    let steps = (seconds * 100.0) as u64;
    for k in 0..=steps {
        let t = k as f64 * 0.01;
        let m = path.motion(t);
        filter
            .process_imu(&imu.sample(&m, k * IMU_DT_NS, 0.01, &mut noise))
            .unwrap();
        if k % 20 == 0 {
            let mut fix = gps.sample(&m, k * IMU_DT_NS, &mut noise);
            fix_hook(t, &mut fix);
            let outcome = filter.update_gps(&fix).position;
            each(t, &filter.output(), outcome);
        }
    }
}

#[test]
fn a_single_20_m_gps_jump_is_rejected_and_counted() {
    for seed in 1..=3 {
        let mut before = [0.0; 3];
        let mut rejected_before = 0;
        let mut checked = false;
        gps_run(
            seed,
            40.0,
            |t, fix| {
                if (t - 30.0).abs() < 1e-6 {
                    fix.position_ned_m[0] += 20.0;
                }
            },
            |t, out, outcome| {
                if (t - 29.8).abs() < 1e-6 {
                    before = out.position_ned_m;
                    rejected_before = out.aid(Aid::GpsPosition).rejected;
                }
                if (t - 30.0).abs() < 1e-6 {
                    assert_eq!(outcome, UpdateOutcome::Rejected, "seed {seed}");
                    let s = out.aid(Aid::GpsPosition);
                    assert_eq!(s.rejected, rejected_before + 1);
                    assert_eq!(s.consecutive_rejections, 1);
                    assert!(s.last.nis > 100.0 && !s.last.accepted);
                    assert!((s.last.residual[0] - 20.0).abs() < 3.0);
                    // The state did not move towards the jump.
                    assert!((out.position_ned_m[0] - before[0]).abs() < 0.05);
                    checked = true;
                }
                if t > 30.1 {
                    assert_eq!(outcome, UpdateOutcome::Accepted, "seed {seed} t {t}");
                    assert_eq!(out.aid(Aid::GpsPosition).resets, 0);
                }
            },
        );
        assert!(checked);
    }
}

#[test]
fn a_sustained_gps_jump_is_readmitted_after_the_configured_run() {
    let run_length = ImuSpec::default();
    let n = config_for(&run_length).gps_position.reset_after_rejections as usize;
    for seed in 1..=3 {
        let mut outcomes = Vec::new();
        let mut last = None;
        gps_run(
            seed,
            50.0,
            |t, fix| {
                if t >= 30.0 {
                    fix.position_ned_m[0] += 20.0;
                }
            },
            |t, out, outcome| {
                if t >= 30.0 - 1e-9 {
                    outcomes.push(outcome);
                }
                last = Some(*out);
            },
        );
        // n − 1 rejections, the n-th resets, then accepted at the new place.
        assert!(
            outcomes[..n - 1]
                .iter()
                .all(|o| *o == UpdateOutcome::Rejected),
            "seed {seed}: {outcomes:?}"
        );
        assert_eq!(outcomes[n - 1], UpdateOutcome::Reset, "seed {seed}");
        assert!(
            outcomes[n + 1..]
                .iter()
                .all(|o| *o == UpdateOutcome::Accepted),
            "seed {seed}: {outcomes:?}"
        );
        let out = last.unwrap();
        let s = out.aid(Aid::GpsPosition);
        assert_eq!(s.resets, 1);
        assert_eq!(s.rejected, (n) as u64);
        assert!(s.valid);
        assert!(
            (out.position_ned_m[0] - 20.0).abs() < 0.5,
            "{:?}",
            out.position_ned_m
        );
    }
}

/// A DVL and depth run with outliers injected, or with those samples left out; the same seed
/// gives the same noise either way (injecting draws nothing).
fn dvl_depth_run(seed: u64, inject: bool) -> (NavOutput, (u64, u64)) {
    let spec = ImuSpec::default();
    let mut config = config_for(&spec);
    config.initial.position_ned_m = [0.0, 0.0, 5.0];
    config.initial.position_sigma_m = [0.01, 0.01, 0.1];
    let mut filter = Estimator::new(config).unwrap();
    let path = Path::new([0.0, 0.0, 5.0], [0.0, 0.0, 0.0])
        .hold(12.0)
        .line_to([60.0, 0.0, 5.0], 1.5, 3.0)
        .hold(2.0);
    let mut imu = ImuModel::new(spec);
    let dvl = DvlModel::new(DvlSpec::default());
    let depth = DepthModel::default();
    let mut noise = Rng::new(seed);
    let mut injected = (0u64, 0u64);
    let steps = (path.duration_s() * 100.0) as u64;
    for k in 0..=steps {
        let t = k as f64 * 0.01;
        let m = path.motion(t);
        filter
            .process_imu(&imu.sample(&m, k * IMU_DT_NS, 0.01, &mut noise))
            .unwrap();
        if k % 20 == 10 {
            let mut s = dvl.sample(&m, 20.0, k * IMU_DT_NS, &mut noise);
            let outlier = t > 15.0 && k % 200 == 10;
            if outlier {
                s.velocity_mps[k as usize % 3] += 0.5;
                injected.0 += 1;
            }
            let outcome = if outlier && !inject {
                UpdateOutcome::Rejected
            } else {
                filter.update_dvl(&s)
            };
            if outlier {
                assert_eq!(outcome, UpdateOutcome::Rejected, "seed {seed} t {t}");
            } else if t > 11.0 {
                assert_eq!(outcome, UpdateOutcome::Accepted, "seed {seed} t {t}");
            }
        }
        if k % 5 == 0 {
            let mut s = depth.sample(&m, k * IMU_DT_NS, &mut noise);
            let outlier = t > 15.0 && k % 300 == 0;
            if outlier {
                s.depth_m += 3.0;
                injected.1 += 1;
            }
            let outcome = if outlier && !inject {
                UpdateOutcome::Rejected
            } else {
                filter.update_depth(&s)
            };
            if outlier {
                assert_eq!(outcome, UpdateOutcome::Rejected, "seed {seed} t {t}");
            }
        }
    }
    (filter.output(), injected)
}

#[test]
fn dvl_and_depth_outliers_are_rejected() {
    for seed in 1..=3 {
        let (clean, _) = dvl_depth_run(seed, false);
        let (out, injected) = dvl_depth_run(seed, true);
        assert!(injected.0 >= 10 && injected.1 >= 10);
        assert_eq!(out.aid(Aid::Dvl).rejected, injected.0);
        assert_eq!(out.aid(Aid::Depth).rejected, injected.1);
        assert_eq!(
            clean.aid(Aid::Dvl).rejected + clean.aid(Aid::Depth).rejected,
            0
        );
        assert_eq!(clean.aid(Aid::Dvl).accepted, out.aid(Aid::Dvl).accepted);
        assert_eq!(out.aid(Aid::Dvl).resets + out.aid(Aid::Depth).resets, 0);
        // Rejected samples never touched the state: the run is the run that never saw them.
        assert_eq!(out.position_ned_m, clean.position_ned_m, "seed {seed}");
        assert_eq!(out.attitude_wxyz, clean.attitude_wxyz, "seed {seed}");
    }
}

#[test]
fn a_disturbed_magnetometer_does_not_turn_the_heading() {
    let spec = ImuSpec::default();
    let mut filter = Estimator::new(config_for(&spec)).unwrap();
    let path = Path::new([0.0; 3], [0.0, 0.0, 60.0]).hold(40.0);
    let mut imu = ImuModel::new(spec);
    let mut noise = Rng::new(11);
    let disturbance = nalgebra::Rotation3::from_euler_angles(0.0, 0.0, 0.5);
    let mut yaw_before = 0.0;
    for k in 0..=4000u64 {
        let t = k as f64 * 0.01;
        let m = path.motion(t);
        let mut s = imu.sample(&m, k * IMU_DT_NS, 0.01, &mut noise);
        if (20.0..21.0).contains(&t) {
            // A 29° rotation of the field (a magnet nearby) for one second.
            s.magnetic_field_ut =
                (disturbance * nalgebra::Vector3::from(s.magnetic_field_ut)).into();
        }
        filter.process_imu(&s).unwrap();
        if (t - 19.99).abs() < 1e-6 {
            yaw_before = filter.output().euler_rad[2];
        }
    }
    let out = filter.output();
    let h = out.aid(Aid::Heading);
    assert!(h.rejected >= 99, "{h:?}");
    assert_eq!(h.resets, 0);
    assert!((out.euler_rad[2] - yaw_before).abs() < 0.2f64.to_radians());
}
