//! Bad input and bad timing: non-finite values never reach the state, odd time steps do not
//! blow it up, a quiet IMU is reported, the same input gives bit-identical output; run-time
//! switching of aids; configuration parsing.

mod common;

use auv_estimator::{
    Aid, Config, ConfigError, DepthSample, DvlSample, Estimator, GpsFix, ImuSample, ImuStep,
    InputError, Mode, NavOutput, UpdateOutcome,
};
use auv_synthetic::{DepthModel, DvlModel, DvlSpec, GpsModel, GpsSpec, ImuModel, ImuSpec, Path};
use common::{IMU_DT_NS, Rng, config_for};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

/// Every f64 of an output, as bits.
fn bits(o: &NavOutput) -> Vec<u64> {
    let mut v: Vec<f64> = Vec::new();
    v.extend(o.position_ned_m);
    v.extend(o.velocity_ned_mps);
    v.extend(o.velocity_body_mps);
    v.extend(o.attitude_wxyz);
    v.extend(o.euler_rad);
    v.extend(o.body_rate_radps);
    v.extend(o.gyro_bias_radps);
    v.extend(o.accel_bias_mps2);
    v.extend(o.covariance_diag);
    v.push(o.altitude_m.unwrap_or(-1.0));
    for a in &o.aids {
        v.push(a.since_update_s);
        v.push(a.last.nis);
        v.extend(a.last.residual);
    }
    let mut b: Vec<u64> = v.iter().map(|x| x.to_bits()).collect();
    b.push(o.stamp_ns);
    b.push(o.mode as u64);
    for a in &o.aids {
        b.extend([
            a.accepted,
            a.rejected,
            a.resets,
            a.invalid_inputs,
            a.skipped,
        ]);
    }
    b
}

fn all_finite(o: &NavOutput) -> bool {
    o.position_ned_m
        .iter()
        .chain(&o.velocity_ned_mps)
        .chain(&o.velocity_body_mps)
        .chain(&o.attitude_wxyz)
        .chain(&o.euler_rad)
        .chain(&o.body_rate_radps)
        .chain(&o.gyro_bias_radps)
        .chain(&o.accel_bias_mps2)
        .chain(&o.covariance_diag)
        .all(|v| v.is_finite())
}

/// A moving vehicle with every sensor; `corrupt(k, rng)` may spoil the inputs of step `k`.
fn full_run(
    seed: u64,
    mut corrupt: impl FnMut(&mut Inputs, &mut Xoshiro256PlusPlus),
    mut each: impl FnMut(&NavOutput),
) -> Estimator {
    let spec = ImuSpec::default();
    let mut config = config_for(&spec);
    config.initial.position_ned_m = [0.0, 0.0, 2.0];
    let mut filter = Estimator::new(config).unwrap();
    let path = Path::new([0.0, 0.0, 2.0], [0.0, 0.0, 0.0])
        .hold(12.0)
        .line_to([20.0, 0.0, 2.0], 1.0, 2.0)
        .turn(90.0, 4.0)
        .line_to([20.0, 15.0, 2.0], 1.0, 2.0)
        .hold(2.0);
    let mut imu = ImuModel::new(spec);
    let mut noise = Rng::new(seed);
    let mut gps = GpsModel::new(GpsSpec::default(), &mut noise);
    let dvl = DvlModel::new(DvlSpec::default());
    let depth = DepthModel::default();
    let mut chaos = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0xA5A5);
    let steps = (path.duration_s() * 100.0) as u64;
    for k in 0..=steps {
        let m = path.motion(k as f64 * 0.01);
        let stamp = k * IMU_DT_NS;
        let mut inputs = Inputs {
            imu: imu.sample(&m, stamp, 0.01, &mut noise),
            gps: (k % 20 == 0).then(|| gps.sample(&m, stamp, &mut noise)),
            dvl: (k % 20 == 10).then(|| dvl.sample(&m, 5.0, stamp, &mut noise)),
            depth: (k % 5 == 0).then(|| depth.sample(&m, stamp, &mut noise)),
        };
        corrupt(&mut inputs, &mut chaos);
        let _ = filter.process_imu(&inputs.imu);
        if let Some(f) = &inputs.gps {
            filter.update_gps(f);
        }
        if let Some(d) = &inputs.dvl {
            filter.update_dvl(d);
        }
        if let Some(d) = &inputs.depth {
            filter.update_depth(d);
        }
        each(&filter.output());
        each(&filter.propagate_to(stamp + 15_000_000));
    }
    filter
}

struct Inputs {
    imu: ImuSample,
    gps: Option<GpsFix>,
    dvl: Option<DvlSample>,
    depth: Option<DepthSample>,
}

fn bad(rng: &mut Xoshiro256PlusPlus) -> f64 {
    [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][rng.random_range(0..3usize)]
}

#[test]
fn non_finite_inputs_are_refused_counted_and_never_reach_the_state() {
    let mut spoiled = [0u64; 5];
    let filter = full_run(
        7,
        |i, rng| {
            if rng.random::<f64>() < 0.02 {
                let which = rng.random_range(0..3usize);
                match which {
                    0 => i.imu.angular_rate_radps[rng.random_range(0..3usize)] = bad(rng),
                    1 => i.imu.specific_force_mps2[rng.random_range(0..3usize)] = bad(rng),
                    _ => i.imu.magnetic_field_ut[rng.random_range(0..3usize)] = bad(rng),
                }
                spoiled[if which < 2 { 0 } else { 1 }] += 1;
            }
            if let Some(g) = &mut i.gps
                && rng.random::<f64>() < 0.2
            {
                g.position_ned_m[rng.random_range(0..3usize)] = bad(rng);
                spoiled[2] += 1;
            }
            if let Some(d) = &mut i.dvl
                && rng.random::<f64>() < 0.2
            {
                d.velocity_mps[rng.random_range(0..3usize)] = bad(rng);
                spoiled[3] += 1;
            }
            if let Some(d) = &mut i.depth
                && rng.random::<f64>() < 0.2
            {
                d.depth_m = bad(rng);
                spoiled[4] += 1;
            }
        },
        |o| assert!(all_finite(o), "{o:?}"),
    );
    let out = filter.output();
    assert!(spoiled.iter().all(|&n| n > 0), "{spoiled:?}");
    assert_eq!(out.imu.non_finite, spoiled[0]);
    assert_eq!(out.imu.non_finite_field, spoiled[1]);
    assert_eq!(out.aid(Aid::GpsPosition).invalid_inputs, spoiled[2]);
    assert_eq!(out.aid(Aid::Dvl).invalid_inputs, spoiled[3]);
    assert_eq!(out.aid(Aid::Depth).invalid_inputs, spoiled[4]);
    assert_eq!(out.mode, Mode::Navigating);
}

#[test]
fn each_non_finite_field_is_refused_with_its_name() {
    let mut filter = Estimator::new(Config::default()).unwrap();
    let good = ImuSample {
        stamp_ns: 0,
        angular_rate_radps: [0.0; 3],
        specific_force_mps2: [0.0, 0.0, -9.80665],
        magnetic_field_ut: [30.4, -4.3, 39.6],
    };
    let mut s = good;
    s.angular_rate_radps[1] = f64::NAN;
    assert_eq!(
        filter.process_imu(&s),
        Err(InputError::NonFinite {
            field: "angular_rate_radps"
        })
    );
    let mut s = good;
    s.specific_force_mps2[2] = f64::INFINITY;
    assert!(matches!(
        filter.process_imu(&s),
        Err(InputError::NonFinite { .. })
    ));
    for k in 0..=1000 {
        filter
            .process_imu(&ImuSample {
                stamp_ns: k * IMU_DT_NS,
                ..good
            })
            .unwrap();
    }
    let stamp = 1000 * IMU_DT_NS;
    let fix = GpsFix {
        stamp_ns: stamp,
        position_ned_m: [0.0, f64::NAN, 0.0],
        velocity_ned_mps: Some([f64::NAN, 0.0, 0.0]),
        quality: None,
    };
    let o = filter.update_gps(&fix);
    assert!(matches!(
        o.position,
        UpdateOutcome::Invalid(InputError::NonFinite { .. })
    ));
    assert!(matches!(
        o.velocity,
        UpdateOutcome::Invalid(InputError::NonFinite { .. })
    ));
    let o = filter.update_depth(&DepthSample {
        stamp_ns: stamp,
        depth_m: f64::NEG_INFINITY,
    });
    assert!(matches!(o, UpdateOutcome::Invalid(_)));
    assert!(all_finite(&filter.output()));
}

#[test]
fn odd_time_steps_are_handled() {
    let spec = ImuSpec::default();
    let mut filter = Estimator::new(config_for(&spec)).unwrap();
    let mut imu = ImuModel::new(spec);
    let mut noise = Rng::new(5);
    let path = Path::new([0.0; 3], [5.0, 2.0, 100.0]).hold(1e7);
    let mut stamp = 0u64;
    let mut feed = |filter: &mut Estimator, stamp: u64| {
        let m = path.motion(stamp as f64 * 1e-9);
        filter.process_imu(&imu.sample(&m, stamp, 0.01, &mut noise))
    };
    for _ in 0..=1100 {
        feed(&mut filter, stamp).unwrap();
        stamp += IMU_DT_NS;
    }
    let before = filter.output();
    // The same stamp again, and one from the past: refused, nothing changes.
    let last = stamp - IMU_DT_NS;
    assert!(
        matches!(feed(&mut filter, last), Err(InputError::NonIncreasingStamp { dt_s }) if dt_s == 0.0)
    );
    assert!(
        matches!(feed(&mut filter, last - 5 * IMU_DT_NS), Err(InputError::NonIncreasingStamp { dt_s }) if dt_s < 0.0)
    );
    assert_eq!(bits(&filter.output()), bits(&before));
    assert_eq!(filter.output().imu.non_increasing_stamp, 2);
    // A 3 s gap: coasted, covariance grown (an unknown 1 m/s² over 3 s: 3 m/s, 4.5 m), still
    // finite; the attitude is lost (invalid) until a full gravity window (0.5 s) of the
    // vehicle at rest re-levels it and the magnetometer gives the heading; then normal steps.
    stamp += 3_000_000_000;
    assert_eq!(feed(&mut filter, stamp).unwrap(), ImuStep::Gap);
    let after = filter.output();
    assert_eq!(after.imu.gaps, 1);
    assert!(all_finite(&after));
    assert!(after.attitude_sigma_rad()[0] > before.attitude_sigma_rad()[0]);
    assert!(
        after.covariance_diag[3].sqrt() > 2.9,
        "{:?}",
        after.covariance_diag
    );
    assert!(after.position_sigma_m()[0] > 4.4);
    assert_eq!(after.mode, Mode::Invalid);
    let mut invalid_steps = 0;
    for _ in 0..500 {
        stamp += IMU_DT_NS;
        assert_eq!(feed(&mut filter, stamp).unwrap(), ImuStep::Integrated);
        invalid_steps += u32::from(filter.output().mode == Mode::Invalid);
    }
    assert!(
        (45..=60).contains(&invalid_steps),
        "invalid for {invalid_steps} steps after the gap"
    );
    let recovered = filter.output();
    assert_eq!(recovered.mode, Mode::DeadReckoning);
    assert!(recovered.attitude_sigma_rad()[0] < 0.5f64.to_radians());
    // An absurd gap (a year): still finite, covariance clamped, no panic.
    stamp += 365 * 86_400 * 1_000_000_000;
    assert_eq!(feed(&mut filter, stamp).unwrap(), ImuStep::Gap);
    let o = filter.output();
    assert!(all_finite(&o));
    assert!(o.position_sigma_m()[0] <= 1.0e4 + 1e-6);
    for _ in 0..1000 {
        stamp += IMU_DT_NS;
        feed(&mut filter, stamp).unwrap();
    }
    assert!(all_finite(&filter.output()));
}

#[test]
fn a_quiet_imu_is_propagated_then_reported_invalid() {
    let spec = ImuSpec::default();
    let mut filter = Estimator::new(config_for(&spec)).unwrap();
    let mut imu = ImuModel::new(spec);
    let mut noise = Rng::new(9);
    // Moving at 1 m/s east with DVL when the IMU stops.
    let path =
        Path::new([0.0; 3], [0.0, 0.0, 90.0])
            .hold(12.0)
            .line_to([0.0, 100.0, 0.0], 1.0, 1.0);
    let dvl = DvlModel::new(DvlSpec::default());
    let mut last = 0;
    for k in 0..=2000u64 {
        let m = path.motion(k as f64 * 0.01);
        last = k * IMU_DT_NS;
        filter
            .process_imu(&imu.sample(&m, last, 0.01, &mut noise))
            .unwrap();
        if k % 20 == 10 {
            filter.update_dvl(&dvl.sample(&m, 5.0, last, &mut noise));
        }
    }
    let now = filter.output();
    assert_eq!(now.mode, Mode::Navigating);
    assert!(!now.propagated);
    // 20 ms late: extrapolated, flagged, still valid; the filter itself is unchanged.
    let p = filter.propagate_to(last + 20_000_000);
    assert!(p.propagated);
    assert_eq!(p.stamp_ns, last + 20_000_000);
    assert_eq!(p.imu_stamp_ns, last);
    assert_eq!(p.mode, Mode::Navigating);
    assert!((p.position_ned_m[1] - now.position_ned_m[1] - 0.02).abs() < 0.002);
    assert!(p.covariance_diag[0] > now.covariance_diag[0]);
    assert_eq!(bits(&filter.output()), bits(&now));
    // Past the time-out (0.25 s): invalid.
    let late = filter.propagate_to(last + 300_000_000);
    assert_eq!(late.mode, Mode::Invalid);
    assert!(late.propagated && all_finite(&late));
    // A stamp at or before the newest sample: the current output.
    assert_eq!(bits(&filter.propagate_to(last)), bits(&now));
}

#[test]
fn the_same_input_gives_bit_identical_output() {
    let mut a = Vec::new();
    let mut b = Vec::new();
    full_run(3, |_, _| {}, |o| a.push(bits(o)));
    full_run(3, |_, _| {}, |o| b.push(bits(o)));
    assert_eq!(a.len(), b.len());
    assert!(a == b, "runs differ");
    let mut c = Vec::new();
    full_run(4, |_, _| {}, |o| c.push(bits(o)));
    assert!(a != c);
}

#[test]
fn aids_can_be_switched_at_run_time() {
    let spec = ImuSpec::default();
    let mut filter = Estimator::new(config_for(&spec)).unwrap();
    let mut imu = ImuModel::new(spec);
    let mut noise = Rng::new(2);
    let path = Path::new([0.0; 3], [0.0, 0.0, 0.0])
        .hold(12.0)
        .line_to([60.0, 0.0, 0.0], 1.0, 1.0);
    let dvl = DvlModel::new(DvlSpec::default());
    for k in 0..=6000u64 {
        let m = path.motion(k as f64 * 0.01);
        let stamp = k * IMU_DT_NS;
        filter
            .process_imu(&imu.sample(&m, stamp, 0.01, &mut noise))
            .unwrap();
        if k == 2000 {
            filter.set_aid_enabled(Aid::Dvl, false);
        }
        if k == 4000 {
            filter.set_aid_enabled(Aid::Dvl, true);
        }
        if k % 20 == 10 {
            let o = filter.update_dvl(&dvl.sample(&m, 5.0, stamp, &mut noise));
            if (2000..4000).contains(&k) {
                assert_eq!(o, UpdateOutcome::Disabled);
            } else if k > 1010 {
                assert_eq!(o, UpdateOutcome::Accepted, "k {k}");
            }
        }
        let out = filter.output();
        match k {
            1500 | 5000 => {
                assert_eq!(out.mode, Mode::Navigating);
                assert!(out.aid(Aid::Dvl).enabled && out.aid(Aid::Dvl).valid);
            }
            3500 => {
                assert_eq!(out.mode, Mode::DeadReckoning);
                let s = out.aid(Aid::Dvl);
                assert!(!s.enabled && !s.valid);
                assert!(
                    (s.since_update_s - 15.0).abs() < 0.3,
                    "{}",
                    s.since_update_s
                );
            }
            _ => {}
        }
    }
    assert!(
        !filter.aid_enabled(Aid::GpsPosition)
            || filter.output().aid(Aid::GpsPosition).accepted == 0
    );
}

#[test]
fn config_parses_from_toml_and_refuses_unknown_fields_and_bad_values() {
    let text = r#"
        declination_deg = -7.5
        [alignment]
        duration_s = 20.0
        [dvl]
        mounting_rpy_deg = [0.0, 0.0, 45.0]
        lever_arm_m = [0.3, 0.0, 0.1]
        gate_chi2 = 16.27
        [gps_position]
        enabled = false
    "#;
    let c: Config = toml::from_str(text).unwrap();
    assert_eq!(c.declination_deg, -7.5);
    assert_eq!(c.alignment.duration_s, 20.0);
    assert_eq!(c.dvl.lever_arm_m, [0.3, 0.0, 0.1]);
    assert!(!c.gps_position.enabled);
    assert_eq!(c.depth, Config::default().depth);
    assert!(Estimator::new(c).is_ok());
    let err = toml::from_str::<Config>("[dvl]\nlever_arm = [0.0, 0.0, 0.0]\n").unwrap_err();
    assert!(err.to_string().contains("lever_arm"), "{err}");
    assert!(toml::from_str::<Config>("declination = 1.0\n").is_err());
    let mut bad_config = Config::default();
    bad_config.depth.sigma_m = -1.0;
    assert_eq!(
        Estimator::new(bad_config).unwrap_err(),
        ConfigError::NotPositive {
            field: "depth.sigma_m",
            value: -1.0
        }
    );
    let mut bad_config = Config::default();
    bad_config.gps_position.reset_after_rejections = 0;
    assert!(matches!(
        Estimator::new(bad_config),
        Err(ConfigError::ZeroCount { .. })
    ));
}

#[test]
fn stale_and_future_aid_samples_are_refused() {
    let mut filter = Estimator::new(Config::default()).unwrap();
    let imu = |k: u64| ImuSample {
        stamp_ns: k * IMU_DT_NS,
        angular_rate_radps: [0.0; 3],
        specific_force_mps2: [0.0, 0.0, -9.80665],
        magnetic_field_ut: [30.4, -4.3, 39.6],
    };
    // While aligning, aids are skipped.
    filter.process_imu(&imu(0)).unwrap();
    let depth = |stamp_ns| DepthSample {
        stamp_ns,
        depth_m: 0.0,
    };
    assert_eq!(filter.update_depth(&depth(0)), UpdateOutcome::Skipped);
    for k in 1..=1500 {
        filter.process_imu(&imu(k)).unwrap();
    }
    let now = 1500 * IMU_DT_NS;
    assert_eq!(filter.update_depth(&depth(now)), UpdateOutcome::Accepted);
    assert!(matches!(
        filter.update_depth(&depth(now - 2_000_000_000)),
        UpdateOutcome::Invalid(InputError::Stale { .. })
    ));
    assert!(matches!(
        filter.update_depth(&depth(now + 1_000_000_000)),
        UpdateOutcome::Invalid(InputError::Future { .. })
    ));
    let out = filter.output();
    assert_eq!(out.aid(Aid::Depth).invalid_inputs, 2);
    assert_eq!(out.aid(Aid::Depth).skipped, 1);
    // DVL without bottom lock is skipped, not rejected.
    let o = filter.update_dvl(&DvlSample {
        stamp_ns: now,
        velocity_mps: [0.0; 3],
        valid: false,
        altitude_m: None,
    });
    assert_eq!(o, UpdateOutcome::Skipped);
}
