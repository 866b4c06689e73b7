//! The predictor (Fig. 4.4 time update: strapdown mechanisation and covariance propagation)
//! against analytic motion, with every aid off so that only the prediction acts.

mod common;

use auv_estimator::math::{DEG, quaternion_from_euler};
use auv_estimator::{Aid, Config, Estimator, ImuSample, InitialState, Mode};
use common::IMU_DT_NS;
use nalgebra::{UnitQuaternion, Vector3};

const G: f64 = 9.80665;

fn unaided() -> Config {
    let mut c = Config::default();
    c.gravity.enabled = false;
    c.heading.enabled = false;
    c.zero_rate.enabled = false;
    c.gps_position.enabled = false;
    c.gps_velocity.enabled = false;
    c.dvl.enabled = false;
    c.depth.enabled = false;
    c
}

fn start(q: &UnitQuaternion<f64>, velocity: [f64; 3]) -> Estimator {
    Estimator::with_initial_state(
        unaided(),
        InitialState {
            stamp_ns: 0,
            position_ned_m: [1.0, 2.0, 3.0],
            velocity_ned_mps: velocity,
            attitude_wxyz: [q.w, q.i, q.j, q.k],
            gyro_bias_radps: [0.0; 3],
            accel_bias_mps2: [0.0; 3],
        },
    )
    .unwrap()
}

fn sample(k: u64, rate: Vector3<f64>, force: Vector3<f64>) -> ImuSample {
    ImuSample {
        stamp_ns: k * IMU_DT_NS,
        angular_rate_radps: rate.into(),
        specific_force_mps2: force.into(),
        magnetic_field_ut: [30.0, 0.0, 40.0],
    }
}

/// A constant body rate about each axis from a tilted start integrates to `q0 ⊗ Exp(ω t)`.
#[test]
fn constant_rotation_rate_integrates_exactly() {
    let q0 = quaternion_from_euler(10.0 * DEG, -20.0 * DEG, 135.0 * DEG);
    for axis in 0..3 {
        for rate_dps in [45.0, -200.0] {
            let mut w = Vector3::zeros();
            w[axis] = rate_dps * DEG;
            let mut filter = start(&q0, [0.0; 3]);
            let steps = 1000u64; // 10 s: 450° or 2000° of rotation
            for k in 1..=steps {
                let t = k as f64 * 0.01;
                let truth = q0 * UnitQuaternion::from_scaled_axis(w * t);
                // Specific force of a vehicle at rest in that attitude.
                let f = truth.inverse() * Vector3::new(0.0, 0.0, -G);
                filter.process_imu(&sample(k, w, f)).unwrap();
            }
            let out = filter.output();
            let [qw, qx, qy, qz] = out.attitude_wxyz;
            let est = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(qw, qx, qy, qz));
            let truth = q0 * UnitQuaternion::from_scaled_axis(w * (steps as f64 * 0.01));
            let err = est.angle_to(&truth);
            assert!(err < 1e-9, "axis {axis} rate {rate_dps}: {err} rad");
            // The specific force rotates with the body: the INS still sees no acceleration.
            let v = Vector3::from(out.velocity_ned_mps);
            assert!(v.norm() < 1e-6, "axis {axis}: v {v:?}");
            for i in 0..3 {
                assert!((out.body_rate_radps[i] - w[i]).abs() < 1e-12);
            }
        }
    }
}

/// A constant acceleration in a known attitude: `p = p0 + v0 t + ½ a t²`, `v = v0 + a t`.
#[test]
fn constant_acceleration_follows_half_a_t_squared() {
    let q = quaternion_from_euler(5.0 * DEG, 8.0 * DEG, -70.0 * DEG);
    let a = Vector3::new(0.3, -0.2, 0.05);
    let v0 = Vector3::new(1.0, 0.5, 0.0);
    let p0 = Vector3::new(1.0, 2.0, 3.0);
    let f = q.inverse() * (a - Vector3::new(0.0, 0.0, G));
    let mut filter = start(&q, v0.into());
    let steps = 2000u64;
    for k in 1..=steps {
        filter.process_imu(&sample(k, Vector3::zeros(), f)).unwrap();
        if k % 500 == 0 {
            let t = k as f64 * 0.01;
            let out = filter.output();
            let p = Vector3::from(out.position_ned_m);
            let v = Vector3::from(out.velocity_ned_mps);
            let p_true = p0 + v0 * t + a * (0.5 * t * t);
            assert!(
                (p - p_true).norm() < 1e-8 * (1.0 + p_true.norm()),
                "t {t}: {p:?} vs {p_true:?}"
            );
            assert!((v - (v0 + a * t)).norm() < 1e-9, "t {t}");
            let vb = Vector3::from(out.velocity_body_mps);
            assert!((q * vb - v).norm() < 1e-9);
        }
    }
}

/// With no aid the covariance grows, and position σ grows faster than linearly (velocity
/// random walk and tilt error integrated): dead reckoning says honestly what it does not know.
#[test]
fn unaided_covariance_grows() {
    let q = quaternion_from_euler(0.0, 0.0, 0.0);
    let mut config = unaided();
    config.initial.position_sigma_m = [0.01; 3];
    config.initial.velocity_sigma_mps = 0.01;
    let mut filter = Estimator::with_initial_state(
        config,
        InitialState {
            stamp_ns: 0,
            position_ned_m: [0.0; 3],
            velocity_ned_mps: [0.0; 3],
            attitude_wxyz: [q.w, q.i, q.j, q.k],
            gyro_bias_radps: [0.0; 3],
            accel_bias_mps2: [0.0; 3],
        },
    )
    .unwrap();
    let f = Vector3::new(0.0, 0.0, -G);
    let mut sigmas = Vec::new();
    for k in 1..=6000u64 {
        filter.process_imu(&sample(k, Vector3::zeros(), f)).unwrap();
        if k % 1000 == 0 {
            let out = filter.output();
            assert_eq!(out.mode, Mode::DeadReckoning);
            sigmas.push((out.position_sigma_m()[0], out.attitude_sigma_rad()[2]));
        }
    }
    for w in sigmas.windows(2) {
        assert!(w[1].0 > w[0].0 && w[1].1 > w[0].1, "{sigmas:?}");
    }
    // Doubling the time (30 s → 60 s) much more than doubles the position σ.
    assert!(sigmas[5].0 / sigmas[2].0 > 2.5, "{sigmas:?}");
    assert!(!filter.output().aid(Aid::Gravity).valid);
}
