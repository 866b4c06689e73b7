//! `auv-dvl` against a pty, in both protocols: PD0 bottom-track ensembles and A50 `wrz`
//! reports (and corrupt ones), samples read on the bus.

mod common;

use auv_wire::a50;
use auv_wire::pd0::{self, BottomTrack, Coordinates, EnsembleSpec, RtcTime};
use common::*;
use ipc_types::topics::DVL;
use ipc_types::{DvlSample, status};
use std::time::Duration;

/// A ship-coordinates ensemble for a vehicle moving `forward_mps` ahead, 0.2 m/s to starboard
/// and 0.05 m/s down, 10 m above the bottom: the bottom moves the other way.
fn ensemble(number: u32, forward_mps: f32) -> Vec<u8> {
    let mut out = Vec::new();
    pd0::encode_ensemble(
        &mut out,
        &EnsembleSpec {
            ensemble_number: number,
            time: RtcTime::at(2026, 6, 15, 3, 0, 0),
            coordinates: Coordinates::Ship,
            speed_of_sound_mps: 1500,
            bottom_track: BottomTrack {
                range_m: [Some(10.0), Some(10.4), Some(9.6), Some(10.0)],
                velocity_mps: [Some(-0.2), Some(-forward_mps), Some(0.05), Some(0.003)],
                correlation: [120; 4],
                eval_amplitude: [90; 4],
                percent_good: [100; 4],
            },
        },
    );
    out
}

/// Forward speed of frame `k`: 1 mm/s apart, so each sample says which frame it came from.
fn forward(k: u32) -> f32 {
    1.0 + 0.001 * k as f32
}

fn frame_of(s: &DvlSample) -> u32 {
    ((s.velocity_body_mps[0] - 1.0) * 1000.0).round() as u32
}

fn stream(
    device: &DeviceEnd,
    dvl: &auv_runtime::Subscriber<DvlSample>,
    frames: impl Iterator<Item = Vec<u8>>,
    samples: &mut Vec<(DvlSample, u64)>,
) {
    for frame in frames {
        device.write(&frame);
        std::thread::sleep(Duration::from_millis(20));
        drain(dvl, samples);
    }
    std::thread::sleep(Duration::from_millis(200));
    drain(dvl, samples);
}

fn start(tag: &str, config: &str) -> (std::path::PathBuf, String, TestBus, DeviceEnd, Driver) {
    let Bench {
        dir,
        domain,
        bus,
        device,
        driver,
    } = Bench::start(tag, "auv-dvl", "dvl", config, &[]);
    (dir, domain, bus, device, driver)
}

#[test]
fn pd0_bottom_track_becomes_body_velocity_and_bad_ensembles_are_counted_not_published() {
    let (_dir, _domain, bus, mut device, driver) = start("dvl-pd0", "[dvl]\nprotocol = \"pd0\"\n");
    let dvl = bus.bus.subscriber(DVL).unwrap();
    let bad = [10u32, 20, 30];
    let frames = (0..60u32).map(|k| match k {
        10 => {
            let mut f = ensemble(k, forward(k));
            f[100] ^= 0x10; // checksum no longer matches
            f
        }
        // 21 knots: faster than a DVL velocity may be.
        20 => ensemble(k, 10.8),
        30 => {
            let mut f = ensemble(k, forward(k));
            f.truncate(150);
            f
        }
        _ => ensemble(k, forward(k)),
    });
    let mut samples = Vec::new();
    stream(&device, &dvl, frames, &mut samples);
    assert!(
        samples.len() >= 50,
        "{} samples: {}",
        samples.len(),
        driver.log()
    );
    for (s, _) in &samples {
        let k = frame_of(s);
        assert!(
            !bad.contains(&k) && k < 60,
            "frame {k} must not be published: {s:?}"
        );
        let v = s.velocity_body_mps;
        assert!((v[0] - f64::from(forward(k))).abs() < 1e-6, "{v:?}");
        assert!(
            (v[1] - 0.2).abs() < 1e-6 && (v[2] - 0.05).abs() < 1e-6,
            "body y starboard, z down: {v:?}"
        );
        assert!((s.altitude_m - 10.0).abs() < 1e-6);
        assert!((s.figure_of_merit_mps - 0.003).abs() < 1e-6);
        assert!(s.velocity_valid && s.altitude_valid && s.header.has(status::VALID));
        assert_eq!(s.beams_valid, 4);
    }
    check_stamps(&samples);
    let health = bus
        .wait_health(driver.pid(), Duration::from_secs(10), |h| {
            counter(h, "range") >= 1 && counter(h, "checksum") >= 1
        })
        .unwrap();
    assert_eq!(counter(&health, "range"), 1, "{:?}", health.counters());
    assert!(counter(&health, "checksum") >= 1, "{:?}", health.counters());
    assert!(counter(&health, "accepted") >= samples.len() as u64);

    device.replug_and_reconnect(Duration::from_millis(300), &driver);
    let mut after = Vec::new();
    stream(
        &device,
        &dvl,
        (100..130u32).map(|k| ensemble(k, forward(k))),
        &mut after,
    );
    assert!(
        after.len() >= 25,
        "publishing did not resume: {}",
        driver.log()
    );
    assert!(after.iter().all(|(s, _)| (100..130).contains(&frame_of(s))));
    bus.assert_reopened_once(&driver);
}

fn wrz(vx: f64, valid: bool) -> Vec<u8> {
    let mut out = Vec::new();
    a50::encode_velocity_report(
        &mut out,
        &a50::VelocityReport {
            valid,
            altitude_m: if valid { 3.25 } else { -1.0 },
            covariance: [1e-6, 0.0, 0.0, 0.0, 1e-6, 0.0, 0.0, 0.0, 1e-6],
            time_of_validity_us: 1_700_000_000_000_000,
            time_of_transmission_us: 1_700_000_000_010_000,
            ..a50::VelocityReport::locked([vx, -0.4, 0.1], 3.25)
        },
    );
    out
}

fn wru(id: u8, distance_m: f64) -> Vec<u8> {
    let mut out = Vec::new();
    a50::encode_transducer_report(
        &mut out,
        &a50::TransducerReport {
            id,
            velocity_mps: 0.5,
            distance_m,
            rssi_dbm: -40.0,
            nsd_dbm: -95.0,
        },
    );
    out
}

#[test]
fn a50_reports_are_rotated_by_the_mounting_and_bad_lines_are_counted() {
    // Mounted turned 90° to starboard: its forward is the body's starboard.
    let (_dir, _domain, bus, device, driver) = start(
        "dvl-a50",
        "[dvl]\nprotocol = \"a50\"\nmounting_rpy_deg = [0.0, 0.0, 90.0]\n",
    );
    let dvl = bus.bus.subscriber(DVL).unwrap();
    let frames = (0..40u32).map(|k| match k {
        5 => {
            let mut f = wrz(1.0 + 0.001 * f64::from(k), true);
            let star = f.iter().position(|&b| b == b'*').unwrap();
            f[star + 1] = if f[star + 1] == b'0' { b'1' } else { b'0' };
            f
        }
        15 => wrz(11.0, true), // 21 knots
        25 => wrz(0.0, false),
        // Three beams see the bottom, then the velocity report.
        35 => [
            wru(0, 3.4),
            wru(1, 3.5),
            wru(2, -1.0),
            wru(3, 3.3),
            wrz(1.035, true),
        ]
        .concat(),
        _ => wrz(1.0 + 0.001 * f64::from(k), true),
    });
    let mut samples = Vec::new();
    stream(&device, &dvl, frames, &mut samples);
    assert!(
        samples.len() >= 35,
        "{} samples: {}",
        samples.len(),
        driver.log()
    );
    let mut invalid = 0;
    for (s, _) in &samples {
        if !s.velocity_valid {
            invalid += 1;
            assert!(
                !s.header.has(status::VALID)
                    && !s.altitude_valid
                    && s.velocity_body_mps[0].is_nan()
            );
            continue;
        }
        // DVL x (forward) → body y; DVL y (right) → body −x.
        let k = ((s.velocity_body_mps[1] - 1.0) * 1000.0).round() as u32;
        assert!(
            k != 5 && k != 15 && k < 40,
            "frame {k} must not be published"
        );
        assert!(
            (s.velocity_body_mps[0] - 0.4).abs() < 1e-9,
            "{:?}",
            s.velocity_body_mps
        );
        assert!((s.velocity_body_mps[2] - 0.1).abs() < 1e-9);
        assert_eq!(s.altitude_m, 3.25);
        assert_eq!(s.figure_of_merit_mps, 0.002);
        assert_eq!(s.beams_valid, if k == 35 { 3 } else { 4 }, "frame {k}");
    }
    assert_eq!(invalid, 1, "the no-lock report is published, invalid");
    check_stamps(&samples);
    let health = bus
        .wait_health(driver.pid(), Duration::from_secs(10), |h| {
            counter(h, "range") >= 1 && counter(h, "checksum") >= 1
        })
        .unwrap();
    assert_eq!(counter(&health, "range"), 1, "{:?}", health.counters());
    assert_eq!(counter(&health, "checksum"), 1, "{:?}", health.counters());
}
