//! Initial alignment (section 4.1.2): tilt from the averaged accelerometer (Eq. 25), heading
//! from the tilt-compensated magnetometer with the declination (Eq. 33), gyro bias from the
//! averaged gyro; through the library functions and end to end through `Estimator`.

mod common;

use auv_estimator::alignment::{heading_from_magnetic_field, tilt_from_specific_force};
use auv_estimator::math::{DEG, wrap_pi};
use auv_estimator::{Estimator, ImuStep, Mode};
use auv_synthetic::{ImuModel, ImuSpec, Path, RockAxis};
use common::{IMU_DT_NS, Rng, config_for, seeds};
use nalgebra::{Rotation3, Vector3};

/// Attitudes (roll, pitch, yaw in degrees): non-zero roll and pitch, yaw in all four quadrants
/// and on the axes.
const ATTITUDES: [[f64; 3]; 10] = [
    [0.0, 0.0, 0.0],
    [10.0, -5.0, 30.0],
    [-25.0, 15.0, 120.0],
    [35.0, 20.0, -150.0],
    [-5.0, -30.0, -60.0],
    [60.0, 10.0, 90.0],
    [-15.0, 40.0, 180.0],
    [5.0, 5.0, -90.0],
    [20.0, -20.0, 179.0],
    [-40.0, -10.0, -1.0],
];

fn err_deg(a: f64, b: f64) -> f64 {
    wrap_pi(a - b).abs() / DEG
}

#[test]
fn noise_free_gravity_and_field_give_the_exact_attitude() {
    let spec = ImuSpec::noiseless();
    let field_ned = Vector3::from(spec.field_ned_ut);
    for declination_deg in [spec.declination_rad() / DEG, 0.0, 12.5] {
        // A field whose horizontal part points along the declination.
        let h = field_ned.x.hypot(field_ned.y);
        let dec = declination_deg * DEG;
        let field = Vector3::new(h * dec.cos(), h * dec.sin(), field_ned.z);
        for [r, p, y] in ATTITUDES {
            let c_bn = Rotation3::from_euler_angles(r * DEG, p * DEG, y * DEG);
            let f_b = c_bn.inverse() * Vector3::new(0.0, 0.0, -9.80665);
            let m_b = c_bn.inverse() * field;
            let (roll, pitch) = tilt_from_specific_force(&f_b);
            let yaw = heading_from_magnetic_field(&m_b, roll, pitch, dec);
            assert!(
                err_deg(roll, r * DEG) < 1e-9,
                "{r} {p} {y}: roll {}",
                roll / DEG
            );
            assert!(
                err_deg(pitch, p * DEG) < 1e-9,
                "{r} {p} {y}: pitch {}",
                pitch / DEG
            );
            assert!(
                err_deg(yaw, y * DEG) < 1e-9,
                "{r} {p} {y} dec {declination_deg}: yaw {}",
                yaw / DEG
            );
        }
    }
}

/// Feeds `duration_s` of IMU data at attitude `euler_deg` at rest; returns the filter.
fn align(spec: ImuSpec, euler_deg: [f64; 3], seed: u64) -> Estimator {
    let mut filter = Estimator::new(config_for(&spec)).unwrap();
    let path = Path::new([0.0; 3], euler_deg).hold(12.0);
    let mut imu = ImuModel::new(spec);
    let mut noise = Rng::new(seed);
    let mut aligned_at = None;
    for k in 0..=1100u64 {
        let m = path.motion(k as f64 * 0.01);
        let sample = imu.sample(&m, k * IMU_DT_NS, 0.01, &mut noise);
        if filter.process_imu(&sample).unwrap() == ImuStep::Aligned {
            aligned_at = Some(k);
            break;
        }
    }
    // 10 s of samples: the first at 0, the last at 10.00 s.
    assert_eq!(aligned_at, Some(1000));
    filter
}

#[test]
fn the_estimator_aligns_exactly_on_noise_free_data() {
    for attitude in ATTITUDES {
        let mut spec = ImuSpec::noiseless();
        spec.gyro_bias_dps = [0.05, -0.04, 0.08];
        let filter = align(spec, attitude, 0);
        let out = filter.output();
        assert_eq!(out.mode, Mode::DeadReckoning);
        for i in 0..3 {
            assert!(
                err_deg(out.euler_rad[i], attitude[i] * DEG) < 1e-7,
                "{attitude:?}: {:?}",
                out.euler_rad.map(|a| a / DEG)
            );
            assert!((out.gyro_bias_radps[i] / DEG - spec.gyro_bias_dps[i]).abs() < 1e-9);
        }
    }
}

#[test]
fn alignment_with_the_spec_noise_is_within_0_3_degrees() {
    // The simulator's IMU: gyro 0.9 °/s, accelerometer 9 mg and a 0.02 m/s² bias (which no
    // alignment at rest can tell from tilt: about 0.1°), magnetometer 0.125 µT.
    let mut worst = [0.0f64; 3];
    for seed in seeds() {
        for attitude in ATTITUDES {
            let filter = align(ImuSpec::default(), attitude, seed);
            let out = filter.output();
            for i in 0..3 {
                worst[i] = worst[i].max(err_deg(out.euler_rad[i], attitude[i] * DEG));
            }
            // The gyro bias from the 10 s mean: σ = 0.9 °/s / √1001 ≈ 0.028 °/s.
            let truth = ImuSpec::default().gyro_bias_dps;
            for (estimate, truth) in out.gyro_bias_radps.iter().zip(truth) {
                assert!((estimate / DEG - truth).abs() < 0.12, "seed {seed}");
            }
        }
    }
    println!(
        "alignment, spec noise: worst error roll {:.3}° pitch {:.3}° yaw {:.3}°",
        worst[0], worst[1], worst[2]
    );
    assert!(worst.iter().all(|&w| w < 0.3), "{worst:?}");
}

#[test]
fn alignment_restarts_while_the_vehicle_moves() {
    let spec = ImuSpec::default();
    let mut filter = Estimator::new(config_for(&spec)).unwrap();
    // Rocked about x for the first 8 s, then still.
    let path = Path::new([0.0; 3], [0.0, 0.0, 45.0])
        .rock(RockAxis::Roll, 20.0, 4.0, 2)
        .hold(30.0);
    let mut imu = ImuModel::new(spec);
    let mut noise = Rng::new(3);
    let mut aligned_at = None;
    for k in 0..3000u64 {
        let m = path.motion(k as f64 * 0.01);
        let sample = imu.sample(&m, k * IMU_DT_NS, 0.01, &mut noise);
        if filter.process_imu(&sample).unwrap() == ImuStep::Aligned {
            aligned_at = Some(k as f64 * 0.01);
            break;
        }
    }
    let out = filter.output();
    assert!(out.imu.alignment_restarts >= 1);
    let t = aligned_at.expect("aligned once still");
    assert!(t >= 18.0, "aligned at {t} s");
    assert!(err_deg(out.euler_rad[2], 45.0 * DEG) < 0.5);
}

#[test]
fn the_imu_mounting_rotation_is_applied() {
    // An IMU mounted upside down and turned 90°: the filter reports the body attitude.
    let mut spec = ImuSpec::noiseless();
    spec.mounting_rpy_deg = [180.0, 0.0, 90.0];
    let mut config = config_for(&spec);
    config.imu.mounting_rpy_deg = spec.mounting_rpy_deg;
    let mut filter = Estimator::new(config).unwrap();
    let attitude = [10.0, -20.0, 135.0];
    let path = Path::new([0.0; 3], attitude).hold(11.0);
    let mut imu = ImuModel::new(spec);
    for k in 0..=1000u64 {
        let m = path.motion(k as f64 * 0.01);
        filter
            .process_imu(&imu.sample(&m, k * IMU_DT_NS, 0.01, &mut Rng::new(0)))
            .unwrap();
    }
    let out = filter.output();
    for (estimate, truth) in out.euler_rad.iter().zip(attitude) {
        assert!(
            err_deg(*estimate, truth * DEG) < 1e-7,
            "{:?}",
            out.euler_rad
        );
    }
}

/// The hull pitching while the window is averaged (as it does at power-up, when the mass
/// shifter drives to its stop), slowly enough to pass the still check: the window's mean tilt
/// is not the tilt at its end. The filter must start as uncertain as that, not 0.05° sure of
/// the mean: an overconfident tilt made it reject the DVL once the vehicle moved off, take the
/// acceleration for tilt, and lose its velocity (the default mission's first dive, 48° of pitch).
#[test]
fn a_tilt_that_changes_while_aligning_is_reported_as_uncertain() {
    let spec = ImuSpec::default();
    for seed in seeds() {
        for amplitude_deg in [2.0, 4.0] {
            let mut filter = Estimator::new(config_for(&spec)).unwrap();
            // Up and back through half a 20 s cycle in the window, still after it.
            let path = Path::new([0.0; 3], [0.0, 0.0, 30.0])
                .rock(RockAxis::Pitch, amplitude_deg, 20.0, 1)
                .hold(10.0);
            let mut imu = ImuModel::new(spec);
            let mut noise = Rng::new(seed);
            let mut aligned_at = None;
            for k in 0..3000u64 {
                let t = k as f64 * 0.01;
                let sample = imu.sample(&path.motion(t), k * IMU_DT_NS, 0.01, &mut noise);
                if filter.process_imu(&sample).unwrap() == ImuStep::Aligned {
                    aligned_at = Some(t);
                    break;
                }
            }
            let t = aligned_at.expect("aligns: the rocking passes the still check");
            assert_eq!(filter.output().imu.alignment_restarts, 0);
            let out = filter.output();
            let truth = path.motion(t).euler_rad;
            let error_deg = err_deg(out.euler_rad[1], truth.y);
            // Pitch with the heading at 30°: the tilt about N and E together.
            let [sn, se, _] = out.attitude_sigma_rad();
            let sigma_deg = sn.hypot(se) / DEG;
            println!(
                "seed {seed}, ±{amplitude_deg}°: pitch error {error_deg:.2}°, reported σ {sigma_deg:.2}°"
            );
            assert!(
                error_deg > 0.3,
                "the case must hold a real error: {error_deg}°"
            );
            assert!(
                error_deg <= 3.0 * sigma_deg,
                "seed {seed}, ±{amplitude_deg}°: error {error_deg:.2}° against σ {sigma_deg:.2}°"
            );
        }
    }
}
