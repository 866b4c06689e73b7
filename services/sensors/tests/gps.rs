//! `auv-gps` against a pty: GGA + RMC + VTG epochs from a GN receiver (and corrupt sentences,
//! and epochs without a fix), fixes read on the bus.

mod common;

use auv_wire::nmea::{self, Gga, NmeaFormat, Rmc, Talker, Vtg};
use common::*;
use ipc_types::geo::Origin;
use ipc_types::topics::GPS;
use ipc_types::{GpsFix, GpsFixQuality, status};
use std::time::Duration;

const ORIGIN: Origin = Origin {
    latitude_deg: 35.1,
    longitude_deg: 129.1,
    altitude_m: 0.0,
};

/// One epoch: VTG (2 knots, course 90°), GGA at (100 + k) m north and 50 m west of the
/// origin, then RMC. `fix = false`: a receiver without satellites (empty fields).
fn epoch(k: u32, fix: bool) -> Vec<u8> {
    let (lat, lon) = ORIGIN.to_geodetic(100.0 + f64::from(k), -50.0);
    let time_s = 3.0 * 3600.0 + f64::from(k) * 0.2;
    let mut out = Vec::new();
    nmea::encode_vtg(
        &mut out,
        &Vtg {
            talker: Talker::GN,
            course_true_deg: Some(90.0),
            course_magnetic_deg: Some(98.0),
            speed_knots: Some(2.0),
            speed_kmh: Some(3.704),
            mode: Some(b'A'),
        },
        &NmeaFormat::PRECISE,
    );
    nmea::encode_gga(
        &mut out,
        &Gga {
            talker: Talker::GN,
            time_s: Some(time_s),
            latitude_deg: fix.then_some(lat),
            longitude_deg: fix.then_some(lon),
            fix_quality: if fix { 2 } else { 0 },
            satellites: Some(if fix { 11 } else { 0 }),
            hdop: fix.then_some(0.8),
            altitude_m: fix.then_some(0.5),
            geoid_separation_m: fix.then_some(25.0),
            dgps_age_s: None,
            dgps_station: None,
        },
        &NmeaFormat::PRECISE,
    );
    nmea::encode_rmc(
        &mut out,
        &Rmc {
            talker: Talker::GN,
            time_s: Some(time_s),
            valid: fix,
            latitude_deg: fix.then_some(lat),
            longitude_deg: fix.then_some(lon),
            speed_knots: Some(2.0),
            course_true_deg: Some(90.0),
            date: Some(nmea::NmeaDate {
                day: 15,
                month: 6,
                year_yy: 26,
            }),
            magnetic_variation_deg: Some(-8.0),
            mode: Some(b'D'),
            nav_status: None,
        },
        &NmeaFormat::PRECISE,
    );
    out
}

fn stream(
    device: &DeviceEnd,
    gps: &auv_runtime::Subscriber<GpsFix>,
    frames: impl Iterator<Item = Vec<u8>>,
    samples: &mut Vec<(GpsFix, u64)>,
) {
    for frame in frames {
        device.write(&frame);
        std::thread::sleep(Duration::from_millis(25));
        drain(gps, samples);
    }
    std::thread::sleep(Duration::from_millis(200));
    drain(gps, samples);
}

#[test]
fn gga_rmc_vtg_become_ned_fixes_without_fix_is_invalid_and_corrupt_sentences_are_counted() {
    let Bench {
        bus,
        mut device,
        driver,
        ..
    } = Bench::start(
        "gps",
        "auv-gps",
        "gps",
        "[gps]\norigin_latitude_deg = 35.1\norigin_longitude_deg = 129.1\norigin_altitude_m = 0.0\n",
        &["--baud", "115200"],
    );
    let gps = bus.bus.subscriber(GPS).unwrap();
    let frames = (0..50u32).map(|k| match k {
        7 => {
            // A flipped bit in the GGA: its checksum fails.
            let mut e = epoch(k, true);
            let gga = e.windows(6).position(|w| w == b"$GNGGA").unwrap();
            e[gga + 20] ^= 0x01;
            e
        }
        20..=24 => epoch(k, false),
        _ => epoch(k, true),
    });
    let mut samples = Vec::new();
    stream(&device, &gps, frames, &mut samples);
    assert!(
        samples.len() >= 45,
        "{} fixes: {}",
        samples.len(),
        driver.log()
    );
    let mut without_fix = 0;
    for (f, _) in &samples {
        if !f.header.has(status::VALID) {
            without_fix += 1;
            assert_eq!(f.fix_quality, GpsFixQuality::NoFix);
            assert!(f.latitude_deg.is_nan() && f.position_ned_m[0].is_nan());
            continue;
        }
        let k = (f.position_ned_m[0] - 100.0).round() as u32;
        assert!(k != 7 && k < 50, "fix {k} must not be published");
        assert!(
            (f.position_ned_m[0] - (100.0 + f64::from(k))).abs() < 0.05,
            "{:?}",
            f.position_ned_m
        );
        assert!(
            (f.position_ned_m[1] + 50.0).abs() < 0.05,
            "{:?}",
            f.position_ned_m
        );
        assert!(
            (f.position_ned_m[2] + 0.5).abs() < 1e-9,
            "0.5 m above MSL is −0.5 m down"
        );
        assert_eq!(f.fix_quality, GpsFixQuality::Dgps);
        assert_eq!((f.satellites, f.hdop), (11, 0.8));
        // 2 knots due east.
        let v = f.velocity_ned_mps;
        assert!(
            v[0].abs() < 1e-9 && (v[1] - 2.0 * 1852.0 / 3600.0).abs() < 1e-9 && v[2].is_nan(),
            "{v:?}"
        );
        assert_eq!(f.header.source, ipc_types::source::GPS);
    }
    assert_eq!(without_fix, 5);
    check_stamps(&samples);
    let health = bus
        .wait_health(driver.pid(), Duration::from_secs(10), |h| {
            counter(h, "checksum") >= 1
        })
        .unwrap();
    assert_eq!(counter(&health, "checksum"), 1, "{:?}", health.counters());
    // Per epoch: GGA, RMC and VTG each used (the RMC completes the fix).
    assert!(
        counter(&health, "accepted") >= 3 * samples.len() as u64 - 10,
        "{:?}",
        health.counters()
    );
    assert!(
        driver.log().contains("baud=115200"),
        "--baud overrides: {}",
        driver.log()
    );

    device.replug_and_reconnect(Duration::from_millis(300), &driver);
    let mut after = Vec::new();
    stream(
        &device,
        &gps,
        (100..120u32).map(|k| epoch(k, true)),
        &mut after,
    );
    assert!(
        after.len() >= 15,
        "publishing did not resume: {}",
        driver.log()
    );
    bus.assert_reopened_once(&driver);
}

/// A fix far from the configured origin is refused, and says so: counted by its reason,
/// logged (rate-limited) with the distance and the limit, and the reason is the note of the
/// degraded driver's health (what `auv status` shows).
#[test]
fn a_fix_far_from_the_origin_is_refused_counted_logged_and_noted() {
    let Bench {
        bus,
        device,
        driver,
        ..
    } = Bench::start(
        "gps-far",
        "auv-gps",
        "gps",
        "[gps]\norigin_latitude_deg = 35.1\norigin_longitude_deg = 129.1\nmax_distance_from_origin_m = 50000.0\n\n[gps.health]\nsilence_ms = 500\n",
        &[],
    );
    let gps = bus.bus.subscriber(GPS).unwrap();
    // 212 km north of the origin, 10 fixes a second for 2 s.
    let (lat, lon) = ORIGIN.to_geodetic(212_000.0, 0.0);
    let far = |k: u32| {
        let mut out = Vec::new();
        nmea::encode_gga(
            &mut out,
            &Gga {
                talker: Talker::GN,
                time_s: Some(3.0 * 3600.0 + f64::from(k) * 0.1),
                latitude_deg: Some(lat),
                longitude_deg: Some(lon),
                fix_quality: 1,
                satellites: Some(9),
                hdop: Some(0.9),
                altitude_m: Some(0.5),
                geoid_separation_m: Some(25.0),
                dgps_age_s: None,
                dgps_station: None,
            },
            &NmeaFormat::PRECISE,
        );
        out
    };
    let mut samples = Vec::new();
    for k in 0..20 {
        device.write(&far(k));
        std::thread::sleep(Duration::from_millis(100));
        drain(&gps, &mut samples);
    }
    assert!(samples.is_empty(), "a far fix must not be published");
    let health = bus
        .wait_health(driver.pid(), Duration::from_secs(10), |h| {
            h.state == ipc_types::ServiceState::Degraded && !h.note.is_empty()
        })
        .unwrap();
    assert_eq!(health.state, ipc_types::ServiceState::Degraded);
    assert_eq!(
        health.note.as_str(),
        "gps: fix 212 km from the origin (limit 50 km)",
        "{:?}",
        health.counters()
    );
    assert!(
        counter(&health, "far_origin") >= 15,
        "{:?}",
        health.counters()
    );
    assert_eq!(
        counter(&health, "range"),
        counter(&health, "far_origin"),
        "{:?}",
        health.counters()
    );
    // Logged with the value and the limit, at most once per 5 s (with the count since).
    let log = driver.log();
    let refused: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("sample refused"))
        .collect();
    let field = |line: &str, name: &str| -> f64 {
        let at = line.find(name).map_or(line.len(), |i| i + name.len());
        let text = &line[at..];
        text[..text.find(' ').unwrap_or(text.len())]
            .parse()
            .unwrap_or(f64::NAN)
    };
    assert!(
        refused.len() == 1
            && refused[0].contains("reason=\"far_origin\"")
            && (field(refused[0], "value=") - 212.0).abs() < 0.5
            && field(refused[0], "limit=") == 50.0
            && field(refused[0], "count=") == 1.0,
        "{} refusal lines: {log}",
        refused.len()
    );
}
