//! Dead reckoning through a turn: the DVL loses the bottom for 5 s while the vehicle turns at
//! 0.1 rad/s at 1.5 m/s (0.15 m/s² towards the centre, too little for the gravity aid's window
//! gate to refuse) and its hull rolls ±15°, as `auv chaos` seed 7009 met it after a bottom-lock
//! loss. With no velocity aid the gravity aid levels the attitude; it must not take the turn's
//! acceleration for tilt, or the velocity runs away and the returning DVL is refused.

mod common;

use auv_estimator::{Aid, Mode};
use auv_synthetic::{DepthModel, DvlModel, DvlSpec, ImuModel, ImuSpec, Motion};
use common::{Rng, attitude_error_deg, config_for, imu_step, started_on};
use nalgebra::{UnitQuaternion, Vector3};
use std::f64::consts::PI;

const SPEED_MPS: f64 = 1.5;
const YAW_RATE_RADPS: f64 = 0.1;
const ROLL_DEG: f64 = 15.0;
const ROLL_PERIOD_S: f64 = 2.0;
const DEPTH_M: f64 = 10.0;

/// The turning, rolling vehicle at `t_s`: on a circle, heading along it.
fn motion(t_s: f64) -> Motion {
    let psi = YAW_RATE_RADPS * t_s;
    let w = 2.0 * PI / ROLL_PERIOD_S;
    let roll = ROLL_DEG.to_radians() * (w * t_s).sin();
    let roll_rate = ROLL_DEG.to_radians() * w * (w * t_s).cos();
    let radius = SPEED_MPS / YAW_RATE_RADPS;
    let euler = Vector3::new(roll, 0.0, psi);
    Motion {
        t_s,
        position_ned_m: Vector3::new(radius * psi.sin(), radius * (1.0 - psi.cos()), DEPTH_M),
        velocity_ned_mps: Vector3::new(SPEED_MPS * psi.cos(), SPEED_MPS * psi.sin(), 0.0),
        accel_ned_mps2: Vector3::new(-psi.sin(), psi.cos(), 0.0) * SPEED_MPS * YAW_RATE_RADPS,
        euler_rad: euler,
        attitude: UnitQuaternion::from_euler_angles(roll, 0.0, psi),
        body_rate_radps: auv_synthetic::body_rate_from_euler_rates(
            &euler,
            &Vector3::new(roll_rate, 0.0, YAW_RATE_RADPS),
        ),
    }
}

#[test]
fn dead_reckoning_through_a_rolling_turn_keeps_the_tilt_and_the_dvl_is_taken_back() {
    let spec = ImuSpec::default();
    let mut config = config_for(&spec);
    config.gps_position.enabled = false;
    config.gps_velocity.enabled = false;
    let mut filter = started_on(config, &motion(0.0));
    let mut imu = ImuModel::new(spec);
    let dvl = DvlModel::new(DvlSpec::default());
    let depth = DepthModel::default();
    let mut noise = Rng::new(5);
    // DVL aided for 20 s, dead reckoning for 5 s, aided again for 20 s.
    let (lost_s, back_s, end_s) = (20.0, 25.0, 45.0);
    let mut worst_tilt_deg = 0.0f64;
    let mut velocity_error_at_return_mps = 0.0;
    let mut rejected_at_return = 0;
    for k in 1..=(end_s * 100.0) as u64 {
        let (stamp, t, truth) = imu_step(&mut filter, &mut imu, &mut noise, motion, k);
        if k % 20 == 10 && !(lost_s..back_s).contains(&t) {
            if rejected_at_return == 0 && t >= back_s {
                let out = filter.output();
                velocity_error_at_return_mps = (0..3)
                    .map(|i| (out.velocity_ned_mps[i] - truth.velocity_ned_mps[i]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                rejected_at_return = out.aids[Aid::Dvl.index()].rejected + 1;
            }
            filter.update_dvl(&dvl.sample(&truth, 8.0, stamp, &mut noise));
        }
        if k % 5 == 0 {
            filter.update_depth(&depth.sample(&truth, stamp, &mut noise));
        }
        let out = filter.output();
        if t > 1.0 {
            let e = attitude_error_deg(&out, &truth);
            worst_tilt_deg = worst_tilt_deg.max(e[0].abs().max(e[1].abs()));
        }
    }
    let out = filter.output();
    let dvl_status = out.aids[Aid::Dvl.index()];
    let rejected_after = dvl_status.rejected - (rejected_at_return - 1);
    println!(
        "turn at {YAW_RATE_RADPS} rad/s, roll ±{ROLL_DEG}°, DVL lost {lost_s}-{back_s} s: worst tilt \
         error {worst_tilt_deg:.2}°, velocity error when the DVL came back \
         {velocity_error_at_return_mps:.3} m/s, DVL refused {rejected_after} times after, \
         {} resets",
        dvl_status.resets
    );
    assert!(worst_tilt_deg < 0.6, "tilt {worst_tilt_deg:.2}° off");
    assert!(
        velocity_error_at_return_mps < 0.15,
        "velocity {velocity_error_at_return_mps:.3} m/s off after 5 s of dead reckoning"
    );
    assert_eq!(dvl_status.resets, 0, "the returning DVL was refused");
    assert_eq!(out.mode, Mode::Navigating);
}
