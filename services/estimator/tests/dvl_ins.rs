//! DVL-INS: the dissertation's tank run (Fig. 4.20: A(0,0) → B(0,1.4) → C(2.6,1.4) → B → A with
//! DVL, depth and compass), and a long submerged lawn-mower with DVL and depth only (no GPS):
//! drift as a percentage of the distance travelled (target ≤ 0.5 %).

mod common;

use auv_estimator::{Aid, Config, Estimator, Mode};
use auv_synthetic::{
    DepthModel, DvlModel, DvlSpec, ImuModel, ImuSpec, LineProfile, Path, tank_run,
};
use common::{Rng, Sensors, config_for, drive, horizontal_error_m, seeds};

fn dvl_config(spec: &ImuSpec, start: [f64; 3]) -> Config {
    let mut config = config_for(spec);
    config.initial.position_ned_m = start;
    config.initial.position_sigma_m = [0.01, 0.01, 0.1];
    config.gps_position.enabled = false;
    config.gps_velocity.enabled = false;
    config
}

fn dvl_sensors(spec: ImuSpec, altitude_m: f64) -> Sensors {
    Sensors {
        imu: ImuModel::new(spec),
        gps: None,
        dvl: Some(DvlModel::new(DvlSpec::default())),
        altitude_m,
        depth: Some(DepthModel::default()),
    }
}

#[test]
fn dvl_ins_tank_waypoints() {
    let (path, marks) = tank_run();
    let mut worst = 0.0f64;
    for seed in seeds() {
        let spec = ImuSpec::default();
        let mut filter = Estimator::new(dvl_config(&spec, [0.0, 0.0, 0.5])).unwrap();
        let mut sensors = dvl_sensors(spec, 1.0);
        let mut errors = Vec::new();
        let mut noise = Rng::new(seed);
        drive(
            &mut filter,
            &path,
            &mut sensors,
            &mut noise,
            |_| false,
            |s| {
                if marks.iter().any(|m| (m.t_s - s.t_s).abs() < 0.005) {
                    errors.push(horizontal_error_m(s.out, s.truth));
                }
                if s.t_s > 12.0 {
                    assert_eq!(s.out.mode, Mode::Navigating, "t {}", s.t_s);
                }
            },
        );
        let out = filter.output();
        // No outliers here: a rejection is a false alarm of the 3-DOF gate (p ≈ 1e-4 each).
        assert!(out.aid(Aid::Dvl).rejected <= 2, "seed {seed}");
        let text: Vec<String> = marks
            .iter()
            .zip(&errors)
            .map(|(m, e)| format!("{} {:.3} m", m.name, e))
            .collect();
        println!("dvl-ins-tank seed {seed}: error at {}", text.join(", "));
        worst = errors.iter().copied().fold(worst, f64::max);
    }
    println!("dvl-ins-tank: worst waypoint error {worst:.3} m (dissertation about 0.2 m)");
    assert!(worst < 0.1, "worst waypoint error {worst} m");
}

/// A lawn-mower at 1.5 m/s, 10 m deep, 20 m above the bottom: `legs` legs of `leg_m` metres
/// north and south, joined by half circles of 15 m radius.
fn lawn_mower(legs: usize, leg_m: f64) -> Path {
    let v = 1.5;
    let z = 10.0;
    let mut path = Path::new([0.0, 0.0, z], [0.0, 0.0, 0.0]).hold(15.0);
    let mut north = 0.0;
    let mut east = 0.0;
    for i in 0..legs {
        let heading_north = i % 2 == 0;
        north += if heading_north { leg_m } else { -leg_m };
        let last = i + 1 == legs;
        path = path.line(
            [north, east, z],
            LineProfile {
                speed_mps: v,
                ramp_s: 5.0,
                ramp_in: i == 0,
                ramp_out: last,
            },
        );
        if !last {
            // Turn 180° towards the east: to starboard when heading north.
            let angle = if heading_north { 180.0 } else { -180.0 };
            path = path.arc(15.0, angle, v);
            east += 30.0;
        }
    }
    path.hold(5.0)
}

/// Drift of the run as % of the distance travelled, and the largest error over the run (m).
fn long_run(path: &Path, seed: u64) -> (f64, f64, f64) {
    let spec = ImuSpec::default();
    let mut filter = Estimator::new(dvl_config(&spec, [0.0, 0.0, 10.0])).unwrap();
    let mut sensors = dvl_sensors(spec, 20.0);
    let mut noise = Rng::new(seed);
    let mut final_err = 0.0;
    let mut max_err = 0.0f64;
    let mut sigma = 0.0;
    drive(
        &mut filter,
        path,
        &mut sensors,
        &mut noise,
        |_| false,
        |s| {
            final_err = horizontal_error_m(s.out, s.truth);
            max_err = max_err.max(final_err);
            let p = s.out.position_sigma_m();
            sigma = p[0].hypot(p[1]);
            assert!(s.out.position_ned_m.iter().all(|v| v.is_finite()));
        },
    );
    let distance = path.distance_m();
    (100.0 * final_err / distance, max_err, sigma)
}

fn check_long(name: &str, path: &Path, seeds: impl Iterator<Item = u64>) {
    let distance = path.distance_m();
    for seed in seeds {
        let (drift_pct, max_err, sigma) = long_run(path, seed);
        println!(
            "{name} seed {seed}: {distance:.0} m in {:.0} s: drift {drift_pct:.3} % of distance, max error {max_err:.2} m, final σ {sigma:.2} m",
            path.duration_s()
        );
        assert!(
            drift_pct < 0.5,
            "seed {seed}: drift {drift_pct} % (target 0.5 %)"
        );
    }
}

/// A shortened lawn-mower (3 legs of 150 m, about 540 m) that runs in the default test pass.
#[test]
fn dvl_ins_lawn_mower_short() {
    let path = lawn_mower(3, 150.0);
    check_long("dvl-ins-long (short)", &path, seeds().take(2));
}

/// The full ~2 km lawn-mower (8 legs of 225 m); about 2 s with the dev profile's optimised
/// numeric crates (`cargo test -p auv-estimator --test dvl_ins -- --nocapture` prints the
/// figures; `AUV_EST_SEEDS=40` runs more seeds).
#[test]
fn dvl_ins_lawn_mower_2km() {
    let path = lawn_mower(8, 225.0);
    check_long("dvl-ins-long", &path, seeds());
}

/// Position error at the end of a turn-in-place and a short run, with the DVL mounted turned
/// and offset, when the filter is told (`configured`) or not.
fn mounted_run(configured: bool, seed: u64) -> (f64, u64) {
    let spec = ImuSpec::default();
    let mount = [180.0, 0.0, 45.0];
    let lever = [0.5, 0.1, 0.3];
    let mut config = dvl_config(&spec, [0.0, 0.0, 3.0]);
    if configured {
        config.dvl.mounting_rpy_deg = mount;
        config.dvl.lever_arm_m = lever;
    }
    let mut filter = Estimator::new(config).unwrap();
    let mut sensors = dvl_sensors(spec, 5.0);
    sensors.dvl = Some(DvlModel::new(DvlSpec {
        mounting_rpy_deg: mount,
        lever_arm_m: lever,
        ..DvlSpec::default()
    }));
    // Turning in place makes the lever arm move: ω × l is up to 0.5 m × 60 °/s ≈ 0.5 m/s.
    let path = Path::new([0.0, 0.0, 3.0], [0.0, 0.0, 0.0])
        .hold(12.0)
        .turn(180.0, 6.0)
        .turn(-90.0, 3.0)
        .line_to([0.0, 20.0, 3.0], 1.0, 2.0)
        .hold(2.0);
    let mut noise = Rng::new(seed);
    let mut err = 0.0;
    drive(
        &mut filter,
        &path,
        &mut sensors,
        &mut noise,
        |_| false,
        |s| {
            err = horizontal_error_m(s.out, s.truth);
        },
    );
    (err, filter.output().aid(Aid::Dvl).rejected)
}

#[test]
fn dvl_mounting_rotation_and_lever_arm_are_applied() {
    for seed in seeds().take(3) {
        let (good, rejected) = mounted_run(true, seed);
        let (bad, _) = mounted_run(false, seed);
        println!("dvl mounting seed {seed}: error {good:.3} m configured, {bad:.3} m not");
        assert!(good < 0.1, "seed {seed}: {good} m");
        assert_eq!(rejected, 0);
        assert!(
            bad > 1.0,
            "seed {seed}: an unconfigured mounting should show: {bad} m"
        );
    }
}
