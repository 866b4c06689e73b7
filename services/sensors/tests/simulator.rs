//! The six drivers (two sonars) against the simulator's device emulators (`auv-sim`), compared with the
//! simulator's truth (`sim/truth`). The `auv-sim` binary of the other package is built (with
//! every workspace binary) by `auv_tests::bin` on first use.

mod common;

use common::*;
use ipc_types::topics::{DEPTH, DVL, GPS, IMU, SIM_TRUTH, SONAR, SONAR_VERTICAL};
use ipc_types::{ServiceState, SimTruth, status};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// `auv-sim`, built with the workspace's binaries.
fn sim_binary() -> PathBuf {
    auv_tests::bin("auv-sim")
}

fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    sum / n.max(1) as f64
}

#[test]
fn every_driver_reads_its_emulated_device_and_agrees_with_the_truth() {
    let dir = temp_dir("sim");
    let domain = unique_domain("sim");
    let ptys = dir.join("pty");
    // The emulated PD0 DVL sends slant ranges along its beams (see docs/drivers.md).
    std::fs::write(
        dir.join("drivers.toml"),
        "[dvl]\npd0_range_is_slant = true\n",
    )
    .unwrap();
    let config = dir.join("drivers.toml");
    let bus = TestBus::open(&domain);
    let truth = bus.bus.subscriber(SIM_TRUTH).unwrap();
    let imu = bus.bus.subscriber(IMU).unwrap();
    let dvl = bus.bus.subscriber(DVL).unwrap();
    let gps = bus.bus.subscriber(GPS).unwrap();
    let depth = bus.bus.subscriber(DEPTH).unwrap();
    let sonar = bus.bus.subscriber(SONAR).unwrap();
    let sonar_vertical = bus.bus.subscriber(SONAR_VERTICAL).unwrap();
    let log = std::fs::File::create(dir.join("sim.log")).unwrap();
    let mut sim = std::process::Command::new(sim_binary())
        .args(["--domain", &domain, "--pty-dir", ptys.to_str().unwrap()])
        .current_dir(&dir)
        .stdout(log.try_clone().unwrap())
        .stderr(log)
        .spawn()
        .unwrap();
    assert!(
        wait_until(Duration::from_secs(30), || ptys
            .join("sonar-vertical")
            .exists()),
        "no ptys"
    );
    let mut drivers = Vec::new();
    for name in ["imu", "dvl", "gps", "depth", "sonar", "sonar-vertical"] {
        let port = ptys.join(name);
        drivers.push(Driver::spawn(
            &format!("auv-{name}"),
            &[
                "--port",
                port.to_str().unwrap(),
                "--domain",
                &domain,
                "--config",
                config.to_str().unwrap(),
            ],
            &dir,
        ));
    }
    let mut vertical_pings = Vec::new();
    let (mut truths, mut imus, mut dvls, mut fixes, mut depths, mut pings) = (
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
    );
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(8) {
        drain(&truth, &mut truths);
        drain(&imu, &mut imus);
        drain(&dvl, &mut dvls);
        drain(&gps, &mut fixes);
        drain(&depth, &mut depths);
        drain(&sonar, &mut pings);
        drain(&sonar_vertical, &mut vertical_pings);
        std::thread::sleep(Duration::from_millis(5));
    }
    let states: Vec<(String, Option<ServiceState>, String)> = drivers
        .iter()
        .map(|d| {
            (
                d.log_path.display().to_string(),
                bus.health_of(d.pid(), Duration::from_secs(2))
                    .map(|h| h.state),
                d.log(),
            )
        })
        .collect();
    // SAFETY: signalling our own child.
    unsafe { libc::kill(sim.id() as libc::pid_t, libc::SIGTERM) };
    let _ = sim.wait();
    drop(drivers);
    let sim_log = std::fs::read_to_string(dir.join("sim.log")).unwrap_or_default();
    println!(
        "over 8 s: {} truth, {} imu, {} dvl, {} gps, {} depth, {} sonar",
        truths.len(),
        imus.len(),
        dvls.len(),
        fixes.len(),
        depths.len(),
        pings.len()
    );
    for (log, state, text) in &states {
        let warnings: Vec<&str> = text.lines().filter(|l| l.contains("WARN")).collect();
        println!("{log}: {state:?}; warnings: {warnings:#?}");
    }
    assert!(truths.len() > 10, "no truth: {sim_log}");
    let truth_of = |stamp_ns: u64| -> &SimTruth {
        &truths
            .iter()
            .min_by_key(|(t, _)| t.header.stamp_ns.abs_diff(stamp_ns))
            .expect("truth")
            .0
    };
    // The device rates, loosely: 100 Hz, 5 Hz, 20 Hz over the last 6 s at least.
    assert!(imus.len() > 300, "{} IMU samples", imus.len());
    assert!(depths.len() > 60, "{} depth samples", depths.len());
    assert!(dvls.len() > 15, "{} DVL samples", dvls.len());
    assert!(pings.len() > 5, "{} sonar pings", pings.len());
    assert!(
        vertical_pings.len() > 5,
        "{} vertical sonar pings",
        vertical_pings.len()
    );
    // IMU: specific force and rate against the truth, averaged (the noise is ~0.09 m/s², 0.9 °/s).
    for axis in 0..3 {
        let measured = mean(imus.iter().map(|(s, _)| s.specific_force_mps2[axis]));
        let expected = mean(
            imus.iter()
                .map(|(s, _)| truth_of(s.header.stamp_ns).specific_force_body_mps2[axis]),
        );
        assert!(
            (measured - expected).abs() < 0.1,
            "specific force axis {axis}: {measured} vs {expected}"
        );
        let measured = mean(imus.iter().map(|(s, _)| s.angular_rate_radps[axis]));
        let expected = mean(
            imus.iter()
                .map(|(s, _)| truth_of(s.header.stamp_ns).body_rate_radps[axis]),
        );
        assert!(
            (measured - expected).abs() < 0.01,
            "rate axis {axis}: {measured} vs {expected}"
        );
    }
    assert!(imus.iter().all(|(s, _)| s.header.has(status::VALID)));
    // Depth: against the truth's down position (σ about 7.5 cm per reading).
    let error = mean(
        depths
            .iter()
            .map(|(s, _)| s.depth_m - truth_of(s.header.stamp_ns).position_ned_m[2]),
    );
    assert!(error.abs() < 0.05, "depth error {error} m");
    // DVL, while it has bottom lock: velocity and altitude.
    let locked: Vec<_> = dvls.iter().filter(|(s, _)| s.velocity_valid).collect();
    if !locked.is_empty() {
        for axis in 0..3 {
            let error = mean(locked.iter().map(|(s, _)| {
                s.velocity_body_mps[axis] - truth_of(s.header.stamp_ns).velocity_body_mps[axis]
            }));
            assert!(error.abs() < 0.03, "DVL axis {axis}: error {error} m/s");
        }
        let error = mean(
            locked
                .iter()
                .map(|(s, _)| s.altitude_m - truth_of(s.header.stamp_ns).altitude_m),
        );
        assert!(error.abs() < 0.2, "altitude error {error} m");
    }
    // GPS, while the antenna is dry: position against the truth (σ 0.6 m + drift).
    let with_fix: Vec<_> = fixes
        .iter()
        .filter(|(f, _)| f.header.has(status::VALID))
        .collect();
    for (f, _) in &with_fix {
        let t = truth_of(f.header.stamp_ns);
        let dn = f.position_ned_m[0] - t.position_ned_m[0];
        let de = f.position_ned_m[1] - t.position_ned_m[1];
        assert!(dn.hypot(de) < 5.0, "GPS {dn}, {de} m off");
    }
    // Sonar: bearings inside the ±60° sector.
    for (p, _) in &pings {
        assert!(
            f64::from(p.beam_bearing_rad).abs() <= 61f64.to_radians(),
            "{}",
            p.beam_bearing_rad
        );
    }
    // The head scanning the vertical plane: elevations inside its ±20° sector, bearing 0, and
    // both ways of the sweep.
    for (p, _) in &vertical_pings {
        assert_eq!(p.beam_bearing_rad, 0.0);
        assert!(
            f64::from(p.beam_elevation_rad).abs() <= 21f64.to_radians(),
            "{}",
            p.beam_elevation_rad
        );
        for c in p.contacts() {
            assert_eq!(
                (c.bearing_rad, c.elevation_rad),
                (0.0, p.beam_elevation_rad)
            );
        }
    }
    let elevations: Vec<f32> = vertical_pings
        .iter()
        .map(|(p, _)| p.beam_elevation_rad)
        .collect();
    assert!(
        elevations.iter().any(|&e| e < -0.1) && elevations.iter().any(|&e| e > 0.1),
        "the sweep covers up and down: {elevations:?}"
    );
    println!(
        "DVL locked {} of {}, GPS fixes {} of {}, sonar contacts {}",
        locked.len(),
        dvls.len(),
        with_fix.len(),
        fixes.len(),
        pings.iter().map(|(p, _)| p.count).sum::<u32>()
    );
    for (log, state, _) in &states {
        assert!(
            matches!(state, Some(ServiceState::Ready)),
            "{log}: {state:?}"
        );
    }
}
