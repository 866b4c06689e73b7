//! GPS-INS walk (the dissertation's Fig. 4.18-4.19): a cart pushed between A and B, 18.5 m
//! apart, at walking speed, GPS (5 Hz, the simulator's noise) on except for one leg.
//!
//! The GPS's own error has a white part (0.6 m σ per horizontal axis) that the filter averages
//! away, and a slow part (0.3 m σ, 60 s correlation) that no filter can tell from motion: the
//! position error while the GPS is on is bounded below by that slow error. So each seed runs
//! twice: with the simulator's GPS model, and with its slow part switched off (what the filter
//! itself adds to a GPS that has only white noise).

mod common;

use auv_estimator::{Aid, Estimator, Mode};
use auv_synthetic::{GpsModel, GpsSpec, ImuSpec, Path};
use common::{Rng, Sensors, config_for, drive, horizontal_error_m, seeds};

struct Walk {
    path: Path,
    off_from_s: f64,
    off_to_s: f64,
}

fn walk() -> Walk {
    let a = [0.0, 0.0, 0.0];
    let b = [0.0, 18.5, 0.0];
    let path = Path::new(a, [0.0, 0.0, 90.0])
        .hold(20.0)
        .line_to(b, 1.2, 2.0)
        .hold(3.0)
        .turn(180.0, 3.0)
        .hold(4.0)
        .line_to(a, 1.2, 2.0)
        .hold(3.0)
        .turn(-180.0, 3.0)
        .hold(4.0);
    let off_from_s = path.duration_s();
    let path = path.line_to(b, 1.2, 2.0);
    let off_to_s = path.duration_s();
    Walk {
        path: path.hold(15.0),
        off_from_s,
        off_to_s,
    }
}

#[derive(Debug, Default)]
struct Figures {
    max_err_gps_on_m: f64,
    err_at_gps_off_m: f64,
    max_err_gps_off_m: f64,
    err_at_end_of_off_leg_m: f64,
    sigma_at_end_of_off_leg_m: f64,
    max_err_after_return_m: f64,
    /// The largest horizontal error over the horizontal σ the filter reports, GPS on.
    max_err_over_sigma_gps_on: f64,
}

fn run(seed: u64, slow_error: bool) -> Figures {
    let w = walk();
    let spec = ImuSpec::default();
    let mut filter = Estimator::new(config_for(&spec)).unwrap();
    let mut noise = Rng::new(seed);
    let mut sensors = Sensors::imu_only(spec);
    let gps = GpsSpec {
        drift_sigma_m: if slow_error { 0.3 } else { 0.0 },
        ..GpsSpec::default()
    };
    sensors.gps = Some(GpsModel::new(gps, &mut noise));
    let mut f = Figures::default();
    let (off_from, off_to) = (w.off_from_s, w.off_to_s);
    drive(
        &mut filter,
        &w.path,
        &mut sensors,
        &mut noise,
        |t| !(off_from..off_to).contains(&t),
        |s| {
            if s.t_s < 20.0 {
                return;
            }
            let err = horizontal_error_m(s.out, s.truth);
            let sigma = s.out.position_sigma_m();
            if s.t_s < off_from || s.t_s > off_to + 3.0 {
                f.max_err_over_sigma_gps_on = f
                    .max_err_over_sigma_gps_on
                    .max(err / sigma[0].hypot(sigma[1]));
            }
            if s.t_s < off_from {
                f.max_err_gps_on_m = f.max_err_gps_on_m.max(err);
                f.err_at_gps_off_m = err;
                assert_eq!(s.out.mode, Mode::Navigating, "t {}", s.t_s);
            } else if s.t_s < off_to {
                f.max_err_gps_off_m = f.max_err_gps_off_m.max(err);
                f.err_at_end_of_off_leg_m = err;
                let sigma = s.out.position_sigma_m();
                f.sigma_at_end_of_off_leg_m = sigma[0].hypot(sigma[1]);
            } else if s.t_s > off_to + 3.0 {
                f.max_err_after_return_m = f.max_err_after_return_m.max(err);
                f.max_err_gps_on_m = f.max_err_gps_on_m.max(err);
            }
            if s.t_s > off_from + 1.5 && s.t_s < off_to {
                assert_eq!(s.out.mode, Mode::DeadReckoning, "t {}", s.t_s);
                assert!(!s.out.aid(Aid::GpsPosition).valid);
            }
        },
    );
    f
}

#[test]
fn gps_ins_walk() {
    let w = walk();
    println!(
        "gps-ins-walk: {:.1} s, GPS off {:.1}..{:.1} s (one 18.5 m leg)",
        w.path.duration_s(),
        w.off_from_s,
        w.off_to_s
    );
    let runs: Vec<_> = seeds()
        .map(|seed| (seed, run(seed, true), run(seed, false)))
        .collect();
    for (seed, f, white) in &runs {
        println!(
            "gps-ins-walk seed {seed}: max err GPS on {:.3} m (white-only GPS {:.3} m), max err/σ {:.2}; off leg: drift {:.3} m (white-only {:.3} m), max {:.3} m, σ {:.3} m; after return max {:.3} m",
            f.max_err_gps_on_m,
            white.max_err_gps_on_m,
            f.max_err_over_sigma_gps_on,
            f.err_at_end_of_off_leg_m - f.err_at_gps_off_m,
            white.err_at_end_of_off_leg_m - white.err_at_gps_off_m,
            f.max_err_gps_off_m,
            f.sigma_at_end_of_off_leg_m,
            f.max_err_after_return_m
        );
    }
    for (seed, f, white) in &runs {
        assert!(f.max_err_gps_on_m < 1.5, "seed {seed}: {f:?}");
        assert!(white.max_err_gps_on_m < 0.5, "seed {seed}: {white:?}");
        assert!(f.max_err_gps_off_m < 2.5, "seed {seed}: {f:?}");
        // Honest uncertainty: the receiver's slow error is in the reported σ. A filter that
        // averaged it like white noise reports centimetres against errors of decimetres.
        assert!(f.max_err_over_sigma_gps_on < 3.0, "seed {seed}: {f:?}");
        assert!(
            (white.err_at_end_of_off_leg_m - white.err_at_gps_off_m).abs() < 2.5,
            "seed {seed}: {white:?}"
        );
    }
}

/// The fixes are of the antenna, 1 m ahead of the IMU and 0.3 m above it; the cart turns in
/// place (the antenna swings 2 m) and walks. With the lever arm configured the filter's position
/// is that of the IMU; without it the fixes pull it towards the antenna.
#[test]
fn the_antennas_lever_arm_is_removed() {
    let lever_arm_m = [1.0, 0.0, -0.3];
    let path = Path::new([0.0, 0.0, 0.0], [0.0, 0.0, 90.0])
        .hold(20.0)
        .turn(180.0, 4.0)
        .hold(10.0)
        .turn(-180.0, 4.0)
        .hold(5.0)
        .line_to([0.0, 18.5, 0.0], 1.2, 2.0)
        .hold(10.0);
    let max_error = |seed: u64, configured: bool| {
        let spec = ImuSpec::default();
        let mut config = config_for(&spec);
        if configured {
            config.gps_position.lever_arm_m = lever_arm_m;
        }
        let mut filter = Estimator::new(config).unwrap();
        let mut noise = Rng::new(seed);
        let mut sensors = Sensors::imu_only(spec);
        let gps = GpsSpec {
            drift_sigma_m: 0.0,
            lever_arm_m,
            ..GpsSpec::default()
        };
        sensors.gps = Some(GpsModel::new(gps, &mut noise));
        let mut max_err = 0f64;
        drive(
            &mut filter,
            &path,
            &mut sensors,
            &mut noise,
            |_| true,
            |s| {
                if s.t_s >= 20.0 {
                    max_err = max_err.max(horizontal_error_m(s.out, s.truth));
                }
            },
        );
        max_err
    };
    for seed in seeds().take(3) {
        let (with, without) = (max_error(seed, true), max_error(seed, false));
        println!("lever arm seed {seed}: max error {with:.3} m configured, {without:.3} m not");
        assert!(with < 0.4, "seed {seed}: {with} m");
        assert!(
            without > with + 0.3,
            "seed {seed}: {without} against {with} m"
        );
    }
}
