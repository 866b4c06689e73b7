//! GPS fixes that reach the filter late, on a hull that rolls at the surface: the NMEA receiver's
//! fix is a few hundred milliseconds old when it is fused (its sentences take that long on a
//! 9600-baud line), and in that time a hull rolling at 1 rad/s has changed its antenna's
//! lever-arm velocity by a tenth of a metre per second, ten times the velocity's σ. The filter
//! must take each fix against its state at the fix's time, not the newest one. The case that
//! showed it (`auv chaos` seed 7009): after an IMU gap at the surface the tilt is re-levelled
//! with a σ of 3°, and the first late fixes, taken against the newest state, moved it by 2°
//! and shrank its σ to 0.4°; the DVL was then refused and the vehicle dived on a wrong velocity.

mod common;

use auv_estimator::{Aid, Mode};
use auv_synthetic::{
    DepthModel, DvlModel, DvlSpec, GpsModel, GpsSpec, ImuModel, ImuSpec, Motion,
    body_rate_from_euler_rates,
};
use common::{IMU_DT_NS, Rng, attitude_error_deg, config_for, started_on};
use nalgebra::{UnitQuaternion, Vector3};
use std::collections::VecDeque;
use std::f64::consts::PI;

const ROLL_DEG: f64 = 20.0;
const ROLL_PERIOD_S: f64 = 1.5;
const DEPTH_M: f64 = 0.1;
/// How long after its stamp each fix reaches the filter (s).
const FIX_DELAY_S: f64 = 0.3;
/// The antenna in body axes (m), as on the vehicle (configs/vehicle.toml).
const LEVER_ARM_M: [f64; 3] = [0.25, 0.0, -0.14];

/// Heading north on the surface, surging 0.6 ± 0.2 m/s and rolling ±20°.
fn motion(t_s: f64) -> Motion {
    let w = 2.0 * PI / ROLL_PERIOD_S;
    let roll = ROLL_DEG.to_radians() * (w * t_s).sin();
    let roll_rate = ROLL_DEG.to_radians() * w * (w * t_s).cos();
    let (a, ws) = (0.2, 0.7);
    let euler = Vector3::new(roll, 0.0, 0.0);
    Motion {
        t_s,
        position_ned_m: Vector3::new(0.6 * t_s + a / ws * (1.0 - (ws * t_s).cos()), 0.0, DEPTH_M),
        velocity_ned_mps: Vector3::new(0.6 + a * (ws * t_s).sin(), 0.0, 0.0),
        accel_ned_mps2: Vector3::new(a * ws * (ws * t_s).cos(), 0.0, 0.0),
        euler_rad: euler,
        attitude: UnitQuaternion::from_euler_angles(roll, 0.0, 0.0),
        body_rate_radps: body_rate_from_euler_rates(&euler, &Vector3::new(roll_rate, 0.0, 0.0)),
    }
}

#[test]
fn late_gps_fixes_on_a_rolling_hull_are_taken_at_their_own_time() {
    let spec = ImuSpec::default();
    let mut config = config_for(&spec);
    config.gps_position.lever_arm_m = LEVER_ARM_M;
    let mut filter = started_on(config, &motion(0.0));
    let mut imu = ImuModel::new(spec);
    let mut noise = Rng::new(11);
    let mut gps = GpsModel::new(
        GpsSpec {
            lever_arm_m: LEVER_ARM_M,
            ..GpsSpec::default()
        },
        &mut noise,
    );
    let dvl = DvlModel::new(DvlSpec::default());
    let depth = DepthModel::default();
    // The IMU falls silent for 3 s at 20 s: the tilt is lost and re-levelled on the surface.
    let (gap_s, end_s) = ((20.0, 23.0), 45.0);
    let mut in_flight = VecDeque::new();
    let mut worst_valid_tilt_deg = 0.0f64;
    let mut worst_at_s = 0.0;
    // While the attitude is lost after the gap the velocity coasts, and the GPS velocity must
    // still hold it: no tilt error grows into a coasting velocity.
    let mut worst_invalid_velocity_mps = 0.0f64;
    let mut invalid_steps = 0u32;
    let mut last_invalid_velocity_mps = 0.0;
    for k in 1..=(end_s * 100.0) as u64 {
        let stamp = k * IMU_DT_NS;
        let t = k as f64 * 0.01;
        let truth = motion(t);
        let sample = imu.sample(&truth, stamp, 0.01, &mut noise);
        if k % 20 == 0 {
            gps.advance(0.2, &mut noise);
            in_flight.push_back((t + FIX_DELAY_S, gps.sample(&truth, stamp, &mut noise)));
        }
        if (gap_s.0..gap_s.1).contains(&t) {
            continue;
        }
        filter.process_imu(&sample).expect("finite IMU sample");
        while in_flight.front().is_some_and(|(due, _)| *due <= t + 1e-9) {
            let (_, fix) = in_flight.pop_front().unwrap();
            filter.update_gps(&fix);
        }
        if k % 20 == 10 {
            filter.update_dvl(&dvl.sample(&truth, 8.0, stamp, &mut noise));
        }
        if k % 5 == 0 {
            filter.update_depth(&depth.sample(&truth, stamp, &mut noise));
        }
        let out = filter.output();
        if out.mode == Mode::Invalid && t > gap_s.1 {
            invalid_steps += 1;
            let dv = (0..2)
                .map(|i| (out.velocity_ned_mps[i] - truth.velocity_ned_mps[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            worst_invalid_velocity_mps = worst_invalid_velocity_mps.max(dv);
            last_invalid_velocity_mps = dv;
        }
        if t > 2.0 && out.mode != Mode::Invalid {
            let e = attitude_error_deg(&out, &truth);
            let tilt = e[0].abs().max(e[1].abs());
            if tilt > worst_valid_tilt_deg {
                (worst_valid_tilt_deg, worst_at_s) = (tilt, t);
            }
        }
    }
    let out = filter.output();
    let velocity = out.aids[Aid::GpsVelocity.index()];
    let dvl_status = out.aids[Aid::Dvl.index()];
    println!(
        "fixes {FIX_DELAY_S} s late on a hull rolling ±{ROLL_DEG}° every {ROLL_PERIOD_S} s: \
         worst tilt error while valid {worst_valid_tilt_deg:.2}° at {worst_at_s:.2} s; GPS \
         velocity {} taken, {} refused, {} resets; DVL {} taken, {} refused; invalid for \
         {:.2} s after the gap, horizontal velocity within {worst_invalid_velocity_mps:.3} m/s, \
         {last_invalid_velocity_mps:.3} m/s at its end",
        velocity.accepted,
        velocity.rejected,
        velocity.resets,
        dvl_status.accepted,
        dvl_status.rejected,
        f64::from(invalid_steps) * 0.01
    );
    // The gap leaves the velocity what the surge changed in 3 s off (0.31 m/s here); the GPS
    // must bring it in, not drive it further off.
    assert!(
        worst_invalid_velocity_mps < 0.6 && last_invalid_velocity_mps < 0.2,
        "horizontal velocity up to {worst_invalid_velocity_mps:.3} m/s off while the attitude \
         was lost, {last_invalid_velocity_mps:.3} m/s when it was found"
    );
    assert_eq!(out.mode, Mode::Navigating);
    assert!(
        worst_valid_tilt_deg < 1.0,
        "tilt {worst_valid_tilt_deg:.2}° off at {worst_at_s:.2} s"
    );
    assert!(
        velocity.rejected * 20 <= velocity.accepted,
        "GPS velocity refused {} times, taken {}",
        velocity.rejected,
        velocity.accepted
    );
}
