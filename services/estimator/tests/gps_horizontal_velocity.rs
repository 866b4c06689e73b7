//! An NMEA receiver gives speed and course over ground, no vertical velocity: its fixes carry
//! a NaN down velocity, and the filter fuses the horizontal velocity alone. Taking that
//! missing component as 0 (as the driver once did) pulls the vertical velocity of a vehicle
//! that climbs or heaves towards zero.

mod common;

use auv_estimator::{Aid, Mode};
use auv_synthetic::{DepthModel, GpsModel, GpsSpec, ImuModel, ImuSpec, Motion};
use common::{Rng, config_for, imu_step, started_on};
use nalgebra::{UnitQuaternion, Vector3};

const CLIMB_MPS: f64 = 0.2;

/// North at 1 m/s, climbing at 0.2 m/s from 10 m, level.
fn motion(t_s: f64) -> Motion {
    Motion {
        t_s,
        position_ned_m: Vector3::new(t_s, 0.0, 10.0 - CLIMB_MPS * t_s),
        velocity_ned_mps: Vector3::new(1.0, 0.0, -CLIMB_MPS),
        accel_ned_mps2: Vector3::zeros(),
        euler_rad: Vector3::zeros(),
        attitude: UnitQuaternion::identity(),
        body_rate_radps: Vector3::zeros(),
    }
}

/// Worst vertical velocity error (m/s) after 5 s, and the GPS velocity updates taken, with the
/// fixes' down velocity replaced by `down`.
fn fly(down: fn(f64) -> f64) -> (f64, u64) {
    let spec = ImuSpec::default();
    let filter_config = config_for(&spec);
    let mut filter = started_on(filter_config, &motion(0.0));
    let mut imu = ImuModel::new(spec);
    let mut noise = Rng::new(4);
    let mut gps = GpsModel::new(GpsSpec::default(), &mut noise);
    let depth = DepthModel::default();
    let mut worst = 0.0f64;
    for k in 1..=4000u64 {
        let (stamp, t, truth) = imu_step(&mut filter, &mut imu, &mut noise, motion, k);
        if k % 20 == 0 {
            gps.advance(0.2, &mut noise);
            let mut fix = gps.sample(&truth, stamp, &mut noise);
            if let Some(v) = &mut fix.velocity_ned_mps {
                v[2] = down(v[2]);
            }
            filter.update_gps(&fix);
        }
        if k % 5 == 0 {
            filter.update_depth(&depth.sample(&truth, stamp, &mut noise));
        }
        let out = filter.output();
        if t > 5.0 {
            worst = worst.max((out.velocity_ned_mps[2] - truth.velocity_ned_mps.z).abs());
        }
    }
    let out = filter.output();
    assert_eq!(out.mode, Mode::Navigating);
    (worst, out.aids[Aid::GpsVelocity.index()].accepted)
}

#[test]
fn a_horizontal_gps_velocity_is_fused_alone_and_leaves_the_vertical_to_the_depth() {
    let (horizontal_error, horizontal_taken) = fly(|_| f64::NAN);
    let (zero_error, _) = fly(|_| 0.0);
    println!(
        "climbing at {CLIMB_MPS} m/s: vertical velocity error {horizontal_error:.3} m/s with the \
         horizontal velocity alone ({horizontal_taken} GPS velocity updates), \
         {zero_error:.3} m/s with a down velocity of 0"
    );
    assert!(
        horizontal_taken >= 190,
        "{horizontal_taken} GPS velocity updates"
    );
    assert!(
        horizontal_error < 0.08,
        "vertical velocity {horizontal_error:.3} m/s off"
    );
    // What the test guards against is real: a made-up 0 drags the climb.
    assert!(
        zero_error > 2.0 * horizontal_error.max(0.02),
        "{zero_error:.3} m/s"
    );
}
