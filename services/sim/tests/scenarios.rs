//! The scenario runner's experiments (issues 5 and 6) as tests: each scenario run in-process
//! on the stack's own configs, on several seeds, with the targets it meets asserted by name.
//! Scenarios that do not meet every target yet (gps-ins-walk; docs/results.md says why) are
//! still run: their runs must finish, produce every figure, and stay free of NaN.

use auv_sim::scenario::{self, Configs, Options, Report};
use std::path::Path;

fn configs() -> Configs {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    Configs::load(&root.join("configs"), &root.join("missions")).expect("the stack's configs load")
}

fn run(name: &str, seed: u64, length: f64) -> Report {
    let options = Options {
        length,
        ..Options::new(seed, configs())
    };
    scenario::run(name, &options).unwrap_or_else(|e| panic!("{name} seed {seed}: {e}"))
}

/// Every named check exists and passes; nothing is NaN.
fn assert_meets(report: &Report, figures: &[&str]) {
    for figure in figures {
        let check = report
            .checks
            .iter()
            .find(|c| c.figure == *figure)
            .unwrap_or_else(|| {
                panic!(
                    "{}: no check on {figure}\n{}",
                    report.scenario,
                    report.text()
                )
            });
        assert!(
            check.pass,
            "{} seed {}: {figure} = {} misses {} {}\n{}",
            report.scenario,
            report.seed,
            check.value,
            check.op,
            check.target,
            report.text()
        );
    }
    assert_no_nan(report);
}

fn assert_no_nan(report: &Report) {
    if let Some(nan) = report.value("nan_count") {
        assert_eq!(nan, 0.0, "{}", report.text());
    }
    let json = report.to_json();
    assert!(json.get("figures").is_some(), "{json}");
}

const SEEDS: [u64; 3] = [1, 2, 3];

#[test]
fn ahrs_cases_beat_the_dissertation() {
    for seed in SEEDS {
        for name in ["ahrs-static", "ahrs-rotation"] {
            let r = run(name, seed, 1.0);
            assert_meets(
                &r,
                &[
                    "roll_err_range_deg",
                    "pitch_err_range_deg",
                    "yaw_err_range_deg",
                ],
            );
            for f in ["roll_rms_deg", "pitch_rms_deg", "yaw_rms_deg"] {
                assert!(r.value(f).is_some_and(f64::is_finite), "{f}\n{}", r.text());
            }
        }
    }
}

#[test]
fn dvl_ins_tank_and_long_run_meet_their_targets() {
    for seed in SEEDS {
        assert_meets(&run("dvl-ins-tank", seed, 1.0), &["max_err_at_waypoints_m"]);
        assert_meets(&run("dvl-ins-long", seed, 1.0), &["drift_pct_dt"]);
    }
}

#[test]
fn gps_ins_walk_runs_and_reports_its_error() {
    // Its 0.2 m target is not met (0.4-0.6 m, the receiver's slow error); the run itself must
    // be sound and the filter's σ must own up to the error.
    for seed in SEEDS {
        let r = run("gps-ins-walk", seed, 1.0);
        assert!(
            r.value("max_pos_err_m")
                .is_some_and(|e| e.is_finite() && e < 5.0),
            "{}",
            r.text()
        );
        assert!(
            r.value("max_err_over_sigma")
                .is_some_and(|e| e.is_finite() && e < 3.0),
            "{}",
            r.text()
        );
        // The settings reported are those of the main run (the receiver's slow error on), not
        // of the white-only run that follows it.
        let drift = r.settings["gps"]["position_drift_m"].as_f64();
        assert!(drift.is_some_and(|d| d > 0.0), "{}", r.settings);
        assert_no_nan(&r);
    }
}

#[test]
fn heading_step_waypoint_square_depth_step_and_heading_depth_meet_their_targets() {
    for seed in SEEDS {
        assert_meets(
            &run("heading-step", seed, 1.0),
            &["overshoot_deg", "max_rudder_deg"],
        );
        assert_meets(
            &run("waypoint-square", seed, 1.0),
            &["waypoints_reached", "waypoints_captured"],
        );
        assert_meets(
            &run("depth-step", seed, 1.0),
            &["settled_err_m", "max_abs_mass_m"],
        );
        assert_meets(
            &run("heading-depth", seed, 1.0),
            &["overshoot_deg", "settled_err_m", "max_abs_mass_m"],
        );
    }
}

#[test]
fn horizontal_obstacle_avoidance_clears_every_obstacle() {
    for seed in SEEDS {
        assert_meets(
            &run("oa-square", seed, 1.0),
            &[
                "collisions",
                "min_clearance_m",
                "max_rudder_deg",
                "waypoints_reached",
            ],
        );
        assert_meets(
            &run("oa-zigzag", seed, 1.0),
            &["collisions", "min_clearance_m", "waypoints_reached"],
        );
    }
    for seed in SEEDS {
        assert_meets(
            &run("oa-timed", seed, 1.0),
            &["collisions", "min_clearance_m", "abs_time_err_pct"],
        );
    }
}

#[test]
fn the_default_mission_misses_the_obstacle_keeps_its_depth_and_its_filter_stays_within_2_5_m() {
    // Seed 13 too: there what the filter leaves of an earlier term, were it taken for a side,
    // would lead the `edges` rule round the far side of the pile and into it.
    for seed in SEEDS.into_iter().chain([13]) {
        let r = run("default-mission", seed, 1.0);
        assert_meets(
            &r,
            &[
                "waypoints_reached",
                "collisions",
                "min_clearance_m",
                "depth_err_max_m",
                "nav_err_max_m",
            ],
        );
    }
}

#[test]
fn after_an_imu_outage_mid_mission_the_filter_is_never_valid_off_and_the_depth_is_kept() {
    for seed in SEEDS {
        let r = run("imu-outage", seed, 1.0);
        assert_meets(
            &r,
            &[
                "waypoints_reached",
                "invalid_after_outage_s",
                "tilt_err_max_valid_deg",
                "velocity_err_max_valid_mps",
                "depth_excess_after_outage_m",
            ],
        );
        // The outage did leave the attitude unknown for a while: the check above saw the
        // recovery, not a run the outage never touched.
        let invalid_s = r.value("invalid_after_outage_s").unwrap_or(0.0);
        assert!(
            invalid_s > 1.0,
            "seed {seed}: invalid for {invalid_s} s only"
        );
    }
}

#[test]
fn vertical_obstacle_avoidance_climbs_over_every_block_and_ridge() {
    for (name, seed) in SEEDS
        .into_iter()
        .map(|s| ("oa-vertical-a", s))
        .chain(SEEDS.into_iter().map(|s| ("oa-vertical-b", s)))
    {
        let r = run(name, seed, 1.0);
        assert_meets(&r, &["collisions", "min_altitude_m"]);
        for case in ["single", "multiple"] {
            let complete = &r.figures[&format!("{case}_complete")];
            assert!(
                complete.as_bool() == Some(true),
                "{name} {case} did not reach its waypoint\n{}",
                r.text()
            );
        }
    }
}
