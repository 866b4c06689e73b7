//! `auv-sonar` against a pty: the test answers `transducer` requests like a Ping360 (a profile
//! with an echo at 10 m on every bearing; a corrupt one, and a request left unanswered), and
//! reads the contacts on the bus.

mod common;

use auv_wire::ping360::{self, Message, Packet, PingDecoder, Samples};
use common::*;
use ipc_types::topics::SONAR;
use ipc_types::{SonarContacts, status};
use std::time::{Duration, Instant};

/// A profile with ringdown and an echo at `echo_m`.
fn samples(n: usize, period_ticks: u16, echo_m: f64) -> Vec<u8> {
    let dr = ping360::sample_range_m(1, period_ticks, 1500.0);
    let mut s = vec![12u8; n];
    for x in s.iter_mut().take(15) {
        *x = 255;
    }
    let i = (echo_m / dr).round() as usize;
    for x in s.iter_mut().skip(i - 2).take(5) {
        *x = 220;
    }
    s
}

struct Sonar {
    decoder: PingDecoder,
    angles: Vec<u16>,
    requests: u32,
}

impl Sonar {
    /// Answers every transducer request; the n-th may be answered corrupt (`Some(true)`) or not
    /// at all (`Some(false)`).
    fn serve(&mut self, device: &mut DeviceEnd, misbehave: &dyn Fn(u32) -> Option<bool>) {
        let mut out = Vec::new();
        for packet in device.requests(&mut self.decoder) {
            let Message::Transducer { settings, transmit } = packet.message else {
                panic!("unexpected {packet:?}");
            };
            assert!(transmit);
            self.requests += 1;
            self.angles.push(settings.angle_grad);
            let n = usize::from(settings.number_of_samples);
            let data = samples(n, settings.sample_period_ticks, 10.0);
            out.clear();
            ping360::encode(
                &mut out,
                &Packet {
                    src: 2,
                    dst: 0,
                    message: Message::DeviceData {
                        settings,
                        samples: Samples::new(&data).unwrap(),
                    },
                },
            )
            .unwrap();
            match misbehave(self.requests) {
                Some(false) => continue,
                Some(true) => {
                    let mid = out.len() / 2;
                    out[mid] ^= 0x40;
                }
                None => {}
            }
            device.write(&out);
        }
    }
}

#[test]
fn steers_across_the_sector_turns_profiles_into_contacts_and_counts_bad_replies() {
    let Bench {
        bus,
        mut device,
        driver,
        ..
    } = Bench::start(
        "sonar",
        "auv-sonar",
        "sonar",
        "[sonar]\nsector_center_deg = 0.0\nsector_half_width_deg = 60.0\nstep_grad = 10\nrange_m = 30.0\nnumber_of_samples = 600\nreply_timeout_ms = 300\n",
        &[],
    );
    let sonar = bus.bus.subscriber(SONAR).unwrap();
    let mut emulator = Sonar {
        decoder: PingDecoder::new(),
        angles: Vec::new(),
        requests: 0,
    };
    // Request 5: a corrupted reply. Request 9: no reply (the driver times out and asks again).
    let misbehave = |n: u32| match n {
        5 => Some(true),
        9 => Some(false),
        _ => None,
    };
    let mut samples: Vec<(SonarContacts, u64)> = Vec::new();
    let start = Instant::now();
    while emulator.requests < 40 && start.elapsed() < Duration::from_secs(30) {
        emulator.serve(&mut device, &misbehave);
        drain(&sonar, &mut samples);
        std::thread::sleep(Duration::from_millis(3));
    }
    std::thread::sleep(Duration::from_millis(100));
    drain(&sonar, &mut samples);
    assert!(
        emulator.requests >= 40,
        "{} requests: {}",
        emulator.requests,
        driver.log()
    );
    // ±60° is ±67 gradians around head angle 200 (ahead with the default mounting): every
    // angle inside, both edges reached, and the sweep turns back.
    let signed: Vec<i32> = emulator
        .angles
        .iter()
        .map(|&a| i32::from(a) - 200)
        .collect();
    assert!(signed.iter().all(|a| a.abs() <= 67), "{signed:?}");
    assert_eq!(signed[0], -67, "{signed:?}");
    assert!(
        signed.iter().any(|&a| a >= 60) && signed.windows(2).any(|w| w[1] < w[0]),
        "{signed:?}"
    );
    // A time-out repeats the same angle.
    assert_eq!(emulator.angles[8], emulator.angles[9], "{signed:?}");
    assert!(
        samples.len() >= 35,
        "{} pings published: {}",
        samples.len(),
        driver.log()
    );
    for (ping, _) in &samples {
        assert!(ping.header.has(status::VALID));
        assert_eq!(
            ping.count,
            1,
            "one echo, the ringdown skipped: {:?}",
            ping.contacts()
        );
        let c = ping.contacts()[0];
        assert!((c.range_m - 10.0).abs() < 0.1, "{c:?}");
        assert_eq!(c.bearing_rad, ping.beam_bearing_rad);
        assert_eq!(c.elevation_rad, 0.0);
        assert!((c.strength - 220.0 / 255.0).abs() < 1e-6);
        assert!(
            ping.beam_bearing_rad.abs() <= 60.4f32.to_radians(),
            "{}",
            ping.beam_bearing_rad
        );
        assert!(
            (ping.max_range_m - 30.0).abs() < 0.1,
            "{}",
            ping.max_range_m
        );
    }
    // The bearings published are the angles pinged, converted (gradians → rad, ahead = 0).
    let first = f64::from(samples[0].0.beam_bearing_rad);
    assert!(
        (first - ping360::gradians_to_rad(-67.0)).abs() < 1e-5,
        "{first}"
    );
    check_stamps(&samples);
    let health = bus
        .wait_health(driver.pid(), Duration::from_secs(10), |h| {
            counter(h, "checksum") >= 1 && counter(h, "timeout") >= 2
        })
        .unwrap();
    assert!(counter(&health, "checksum") >= 1, "{:?}", health.counters());
    // Request 5's corrupt reply is never followed by one, and request 9 got none.
    assert!(counter(&health, "timeout") >= 2, "{:?}", health.counters());

    device.replug_and_reconnect(Duration::from_millis(300), &driver);
    let mut after = Vec::new();
    let before = emulator.requests;
    let start = Instant::now();
    emulator.decoder = PingDecoder::new();
    while emulator.requests < before + 10 && start.elapsed() < Duration::from_secs(20) {
        emulator.serve(&mut device, &|_| None);
        drain(&sonar, &mut after);
        std::thread::sleep(Duration::from_millis(3));
    }
    std::thread::sleep(Duration::from_millis(100));
    drain(&sonar, &mut after);
    assert!(
        after.len() >= 8,
        "publishing did not resume: {}",
        driver.log()
    );
    bus.assert_reopened_once(&driver);
}
