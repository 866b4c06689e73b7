//! The AHRS (Fig. 4.7) on synthetic IMU data with the simulator's noise (gyro 0.9 °/s white plus
//! bias and walk, accelerometer 9 mg plus 0.02 m/s² bias, magnetometer 0.125 µT): still, then
//! rocking about x and y. Error range (max − min) and RMS of roll, pitch and yaw against the
//! dissertation's figures (static 0.25°, 0.20°, 0.50°; rotating 0.45°, 0.60°, 0.80°).
//!
//! Static, the zero-rate update holds the attitude and the ranges are a fraction of the
//! dissertation's. Rotating, the gyro's white noise is what limits: the optimal filter's tilt σ
//! is about √(N_g N_a / g) ≈ 0.07° (N_g, N_a the gyro and accelerometer noise densities), and a
//! 30-s record of that spans about six σ. So the
//! rotating figures are checked per run against a bound with a margin, and their median over the
//! seeds against the dissertation's figure (docs/navigation.md has the distribution).

mod common;

use auv_estimator::Estimator;
use auv_estimator::metrics::ErrorStats;
use auv_synthetic::{ImuSpec, Path, RockAxis};
use common::{Rng, Sensors, attitude_error_deg, config_for, drive, seeds};

/// Range and RMS per axis (°) of one run over `[from_s, to_s]`.
fn run(path: &Path, seed: u64, from_s: f64, to_s: f64) -> [ErrorStats; 3] {
    let spec = ImuSpec::default();
    let mut filter = Estimator::new(config_for(&spec)).unwrap();
    let mut sensors = Sensors::imu_only(spec);
    let mut stats = [ErrorStats::new(); 3];
    drive(
        &mut filter,
        path,
        &mut sensors,
        &mut Rng::new(seed),
        |_| false,
        |s| {
            if s.t_s >= from_s && s.t_s <= to_s {
                let e = attitude_error_deg(s.out, s.truth);
                for (stat, e) in stats.iter_mut().zip(e) {
                    stat.push(e);
                }
            }
        },
    );
    stats
}

fn report(name: &str, seed: u64, s: &[ErrorStats; 3]) {
    println!(
        "{name} seed {seed}: range roll {:.3}° pitch {:.3}° yaw {:.3}°  RMS roll {:.3}° pitch {:.3}° yaw {:.3}°",
        s[0].range(),
        s[1].range(),
        s[2].range(),
        s[0].rms(),
        s[1].rms(),
        s[2].rms()
    );
}

/// Every run's range below `bound_deg` per axis, and its RMS below `rms_deg`.
fn check(runs: &[(u64, [ErrorStats; 3])], bound_deg: [f64; 3], rms_deg: f64) {
    for (seed, s) in runs {
        for i in 0..3 {
            assert!(
                s[i].range() < bound_deg[i],
                "seed {seed} axis {i}: range {:.3}° vs {:.3}°",
                s[i].range(),
                bound_deg[i]
            );
            assert!(
                s[i].rms() < rms_deg,
                "seed {seed} axis {i}: RMS {:.3}°",
                s[i].rms()
            );
        }
    }
}

/// The median range over the runs below the published figure, per axis.
fn check_median(runs: &[(u64, [ErrorStats; 3])], published: [f64; 3]) {
    for i in 0..3 {
        let mut ranges: Vec<f64> = runs.iter().map(|(_, s)| s[i].range()).collect();
        ranges.sort_by(f64::total_cmp);
        let median = ranges[ranges.len() / 2];
        println!(
            "axis {i}: median range {median:.3}° (published {:.2}°)",
            published[i]
        );
        assert!(median < published[i], "axis {i}: median range {median:.3}°");
    }
}

#[test]
fn ahrs_static_beats_the_dissertation() {
    // 10 s alignment, 5 s settling, 60 s measured.
    let path = Path::new([0.0; 3], [3.0, -2.0, 140.0]).hold(75.0);
    let runs: Vec<_> = seeds()
        .map(|seed| (seed, run(&path, seed, 15.0, 75.0)))
        .collect();
    for (seed, s) in &runs {
        report("ahrs-static", *seed, s);
    }
    // Every run well inside 0.75 × the dissertation's figures.
    check(&runs, [0.1875, 0.15, 0.375], 0.25);
    check_median(&runs, [0.25, 0.20, 0.50]);
}

#[test]
fn ahrs_rotating_beats_the_dissertation() {
    // 10 s alignment, 5 s still, then ±25° about x (period 4 s, peak 39 °/s) three times, a
    // pause, the same about y, and 5 s still; measured from the first motion to the end.
    let path = Path::new([0.0; 3], [0.0, 0.0, -60.0])
        .hold(15.0)
        .rock(RockAxis::Roll, 25.0, 4.0, 3)
        .hold(2.0)
        .rock(RockAxis::Pitch, 25.0, 4.0, 3)
        .hold(5.0);
    let runs: Vec<_> = seeds()
        .map(|seed| (seed, run(&path, seed, 15.0, path.duration_s())))
        .collect();
    for (seed, s) in &runs {
        report("ahrs-rotation", *seed, s);
    }
    // Each run within 1.33×, 1.25× and 1× the dissertation's figures, the median below them
    // (docs/navigation.md has the distribution over the seeds).
    check(&runs, [0.60, 0.75, 0.80], 0.25);
    check_median(&runs, [0.45, 0.60, 0.80]);
}
