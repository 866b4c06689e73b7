//! `auv-depth` against a pty: the test answers the Keller bus requests like a transmitter
//! would (initialise, pressure, temperature; and a corrupt reply, a missing one, an
//! exception), and reads the depth samples on the bus.

mod common;

use auv_wire::keller::{self, DeviceInfo, Request, RequestDecoder};
use common::*;
use ipc_types::status;
use ipc_types::topics::DEPTH;
use std::time::{Duration, Instant};

const ADDRESS: u8 = 1;

/// What the emulated transmitter did.
#[derive(Default)]
struct Transmitter {
    initialised: bool,
    initialise_requests: u32,
    pressure_polls: u32,
    temperature_polls: u32,
    /// Pressure (bar) of the next answer.
    pressure_bar: f32,
}

impl Transmitter {
    /// Answers every request waiting; `misbehave(n)` may replace the answer to the n-th
    /// pressure poll (None: answer normally; Some(bytes): send those instead).
    fn serve(
        &mut self,
        device: &mut DeviceEnd,
        decoder: &mut RequestDecoder,
        misbehave: &dyn Fn(u32) -> Option<Vec<u8>>,
    ) {
        let mut out = Vec::new();
        for request in device.requests(decoder) {
            out.clear();
            match request {
                Request::Initialise { address } => {
                    assert_eq!(address, ADDRESS);
                    self.initialise_requests += 1;
                    self.initialised = true;
                    keller::encode_initialise_reply(
                        &mut out,
                        ADDRESS,
                        &DeviceInfo {
                            class: 5,
                            group: 20,
                            year: 21,
                            week: 10,
                            buffer: 10,
                            state: 0,
                        },
                    );
                }
                Request::ReadChannel { channel, .. } if !self.initialised => {
                    keller::encode_exception_reply(
                        &mut out,
                        ADDRESS,
                        keller::FN_READ_CHANNEL,
                        keller::EXC_NOT_INITIALISED,
                    );
                    let _ = channel;
                }
                Request::ReadChannel {
                    channel: keller::P1,
                    ..
                } => {
                    self.pressure_polls += 1;
                    match misbehave(self.pressure_polls) {
                        Some(bytes) => out = bytes,
                        None => {
                            keller::encode_channel_reply(&mut out, ADDRESS, self.pressure_bar, 0)
                        }
                    }
                    self.pressure_bar += 0.0001;
                }
                Request::ReadChannel {
                    channel: keller::T, ..
                } => {
                    self.temperature_polls += 1;
                    keller::encode_channel_reply(&mut out, ADDRESS, 15.5, 0);
                }
                other => panic!("unexpected request {other:?}"),
            }
            device.write(&out);
        }
    }
}

fn depth_of(p_bar: f64) -> f64 {
    (p_bar * 1e5 - 101_325.0) / (1025.0 * 9.80665) - 0.1
}

#[test]
fn initialises_polls_at_the_rate_converts_to_depth_and_counts_bad_replies() {
    let Bench {
        bus,
        mut device,
        driver,
        ..
    } = Bench::start(
        "depth",
        "auv-depth",
        "depth",
        "[depth]\naddress = 1\nrate_hz = 20.0\ntemperature_period_ms = 500\nsensor_offset_z_m = 0.1\n[depth.serial]\nbaud = 9600\n",
        &[],
    );
    let depth = bus.bus.subscriber(DEPTH).unwrap();
    let mut decoder = RequestDecoder::new();
    let mut t = Transmitter {
        pressure_bar: 2.0,
        ..Transmitter::default()
    };
    // Poll 10: a corrupted CRC. Poll 20: no answer at all. Poll 30: "not initialised".
    let misbehave = |n: u32| -> Option<Vec<u8>> {
        let mut out = Vec::new();
        match n {
            10 => {
                keller::encode_channel_reply(&mut out, ADDRESS, 2.5, 0);
                *out.last_mut().unwrap() ^= 0xFF;
                Some(out)
            }
            20 => Some(Vec::new()),
            30 => {
                keller::encode_exception_reply(
                    &mut out,
                    ADDRESS,
                    keller::FN_READ_CHANNEL,
                    keller::EXC_NOT_INITIALISED,
                );
                Some(out)
            }
            _ => None,
        }
    };
    let mut samples = Vec::new();
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(3) {
        t.serve(&mut device, &mut decoder, &misbehave);
        drain(&depth, &mut samples);
        std::thread::sleep(Duration::from_millis(2));
    }
    let rate = samples.len() as f64 / 3.0;
    assert!(
        (12.0..=22.0).contains(&rate),
        "{rate} Hz ({} samples): {}",
        samples.len(),
        driver.log()
    );
    assert!(
        t.initialise_requests >= 2,
        "initialised again after 'not initialised'"
    );
    assert!(
        t.temperature_polls >= 4,
        "{} temperature polls",
        t.temperature_polls
    );
    let mut temperature_seen = false;
    for (s, _) in &samples {
        let p_bar = s.pressure_pa / 1e5;
        assert!(
            (2.0..2.1).contains(&p_bar) && (p_bar - 2.5).abs() > 0.1,
            "the corrupt 2.5 bar reply is not published: {p_bar}"
        );
        assert!((s.depth_m - depth_of(p_bar)).abs() < 1e-9, "{s:?}");
        assert!(s.header.has(status::VALID));
        temperature_seen |= s.temperature_c == 15.5;
    }
    assert!(temperature_seen);
    check_stamps(&samples);
    let health = bus
        .wait_health(driver.pid(), Duration::from_secs(10), |h| {
            counter(h, "checksum") >= 1
                && counter(h, "timeout") >= 1
                && counter(h, "exception") >= 1
        })
        .unwrap();
    // Keller frames have no start marker: the bytes of a corrupt reply can make more than one
    // candidate, each failing its CRC.
    assert!(
        (1..=3).contains(&counter(&health, "checksum")),
        "{:?}",
        health.counters()
    );
    assert!(counter(&health, "timeout") >= 1, "{:?}", health.counters());
    assert_eq!(counter(&health, "exception"), 1, "{:?}", health.counters());

    // Replugged: the transmitter lost power too; the driver initialises it again.
    t.initialised = false;
    let before = t.initialise_requests;
    device.replug_and_reconnect(Duration::from_millis(300), &driver);
    let mut after = Vec::new();
    let start = Instant::now();
    let mut decoder = RequestDecoder::new();
    while start.elapsed() < Duration::from_secs(1) {
        t.serve(&mut device, &mut decoder, &|_| None);
        drain(&depth, &mut after);
        std::thread::sleep(Duration::from_millis(2));
    }
    assert!(
        after.len() >= 10,
        "publishing did not resume: {}",
        driver.log()
    );
    assert!(t.initialise_requests > before);
    bus.assert_reopened_once(&driver);
}
