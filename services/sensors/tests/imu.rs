//! `auv-imu` against a pty: the test answers the configuration like an MTi would, streams
//! MTData2 frames (and corrupt ones), and reads the samples on the bus.

mod common;

use auv_sensors::imu::{ImuConfig, ImuDevice};
use auv_wire::xsens::{self, Message, OutputConfiguration, XsensDecoder, data_id, mid};
use common::*;
use ipc_types::topics::IMU;
use ipc_types::{ImuSample, status};
use std::collections::HashMap;
use std::time::Duration;

/// The MTi side: answers GoToConfig, SetOutputConfiguration and GoToMeasurement; returns the
/// configuration asked for once the device is measuring.
fn answer_configuration(device: &mut DeviceEnd) -> OutputConfiguration {
    let mut decoder = XsensDecoder::new();
    let mut asked = None;
    let mut out = Vec::new();
    let measuring = wait_until(Duration::from_secs(20), || {
        for request in device.requests(&mut decoder) {
            out.clear();
            match request.mid() {
                mid::GO_TO_CONFIG | mid::GO_TO_MEASUREMENT => {
                    xsens::encode_ack(&mut out, request.mid(), &[]).unwrap();
                }
                mid::SET_OUTPUT_CONFIGURATION => {
                    asked = Some(OutputConfiguration::parse(request.payload()).unwrap());
                    xsens::encode_ack(&mut out, request.mid(), request.payload()).unwrap();
                }
                other => panic!("unexpected request {other:#x}"),
            }
            device.write(&out);
            if request.mid() == mid::GO_TO_MEASUREMENT {
                return true;
            }
        }
        false
    });
    assert!(measuring, "the driver never finished configuring");
    asked.expect("SetOutputConfiguration came before GoToMeasurement")
}

fn item(out: &mut Vec<u8>, id: u16, data: &[u8]) {
    out.extend_from_slice(&id.to_be_bytes());
    out.push(data.len() as u8);
    out.extend_from_slice(data);
}

fn floats(v: [f32; 3]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_be_bytes()).collect()
}

/// An MTData2 frame as an MTi sends it after the driver's configuration (NED convention).
fn mtdata2(counter: u16, acc: [f32; 3], rate: [f32; 3], mag: [f32; 3]) -> Vec<u8> {
    let mut p = Vec::new();
    item(&mut p, data_id::PACKET_COUNTER, &counter.to_be_bytes());
    item(
        &mut p,
        data_id::SAMPLE_TIME_FINE,
        &(u32::from(counter) * 100).to_be_bytes(),
    );
    item(&mut p, data_id::ACCELERATION | 0x4, &floats(acc));
    item(&mut p, data_id::RATE_OF_TURN | 0x4, &floats(rate));
    item(&mut p, data_id::MAGNETIC_FIELD | 0x4, &floats(mag));
    let mut out = Vec::new();
    xsens::encode_message(&mut out, mid::MT_DATA2, &p).unwrap();
    out
}

fn good_frame(k: u16) -> Vec<u8> {
    let x = f32::from(k) * 1e-3;
    mtdata2(
        k,
        [1.0 + x, 2.0, -9.75],
        [0.125 + x, 0.25, 0.5],
        [0.5, 0.125 + x, 0.75],
    )
}

/// Streams frames `ks` at 100 Hz; frames in `bad` are corrupted by `corrupt`. Returns the write
/// time of each good frame and the samples received meanwhile.
fn stream(
    device: &DeviceEnd,
    imu: &auv_runtime::Subscriber<ImuSample>,
    ks: std::ops::Range<u16>,
    corrupt: &dyn Fn(u16) -> Option<Vec<u8>>,
    samples: &mut Vec<(ImuSample, u64)>,
) -> HashMap<u16, u64> {
    let mut written = HashMap::new();
    for k in ks {
        let frame = corrupt(k).unwrap_or_else(|| good_frame(k));
        let before = auv_runtime::monotonic_ns();
        device.write(&frame);
        if corrupt(k).is_none() {
            written.insert(k, before);
        }
        std::thread::sleep(Duration::from_millis(10));
        drain(imu, samples);
    }
    std::thread::sleep(Duration::from_millis(200));
    drain(imu, samples);
    written
}

#[test]
fn configures_the_mti_publishes_body_frame_samples_counts_bad_frames_and_survives_replugging() {
    // Mounted facing aft (yaw 180°): the sensor's x and y are the body's −x and −y.
    let Bench {
        bus,
        mut device,
        driver,
        ..
    } = Bench::start(
        "imu",
        "auv-imu",
        "imu",
        "[imu]\nmounting_rpy_deg = [0.0, 0.0, 180.0]\nmagnetic_field_ut_per_au = 50.0\n",
        &[],
    );
    let imu = bus.bus.subscriber(IMU).unwrap();

    // The process asks for the outputs its device asks for (their ids and rates are pinned in
    // the device's unit test).
    let asked = answer_configuration(&mut device);
    let device_asks = ImuDevice::new(&ImuConfig::default());
    assert_eq!(
        asked.entries(),
        device_asks.output_configuration().entries()
    );

    // Corrupt frames: a wrong checksum, NaN acceleration, a rate beyond 2000 °/s, a truncated
    // frame followed by garbage. None of them may be published.
    let corrupt = |k: u16| -> Option<Vec<u8>> {
        match k {
            30 => {
                let mut f = good_frame(k);
                *f.last_mut().unwrap() ^= 0x5A;
                Some(f)
            }
            50 => Some(mtdata2(k, [f32::NAN, 0.0, -9.8], [0.0; 3], [0.5; 3])),
            70 => Some(mtdata2(k, [0.0, 0.0, -9.8], [0.0, 0.0, 40.0], [0.5; 3])),
            90 => {
                let mut f = good_frame(k);
                f.truncate(20);
                f.extend_from_slice(b"\x00\x13\x37 line noise \xff\xfe");
                Some(f)
            }
            _ => None,
        }
    };
    let mut samples = Vec::new();
    let written = stream(&device, &imu, 0..120, &corrupt, &mut samples);
    assert!(
        samples.len() >= 100,
        "only {} of 116 good frames arrived: {}",
        samples.len(),
        driver.log()
    );
    for (s, _) in &samples {
        let k = (s.device_counter & 0xFFFF) as u16;
        assert!(
            written.contains_key(&k),
            "frame {k} was corrupt and must not be published"
        );
        let x = f64::from(f32::from(k) * 1e-3);
        let close = |a: [f64; 3], b: [f64; 3]| a.iter().zip(b).all(|(p, q)| (p - q).abs() < 1e-5);
        assert!(
            close(s.specific_force_mps2, [-(1.0 + x), -2.0, -9.75]),
            "{k}: {:?}",
            s.specific_force_mps2
        );
        assert!(
            close(s.angular_rate_radps, [-(0.125 + x), -0.25, 0.5]),
            "{k}: {:?}",
            s.angular_rate_radps
        );
        assert!(
            close(s.magnetic_field_ut, [-25.0, -(0.125 + x) * 50.0, 37.5]),
            "{k}: {:?}",
            s.magnetic_field_ut
        );
        assert!(s.header.has(status::VALID));
        assert!(!s.header.has(status::DEGRADED));
        assert_eq!(s.header.source, ipc_types::source::IMU);
        // Stamped at its first byte's arrival, estimated back from the read at the line rate:
        // around the write (frames read together are spread over their line time).
        assert!(s.header.stamp_ns + 200 * MS >= written[&k], "{k}");
    }
    check_stamps(&samples);

    let health = bus
        .wait_health(driver.pid(), Duration::from_secs(10), |h| {
            counter(h, "range") >= 2 && counter(h, "checksum") >= 1
        })
        .expect("health");
    assert!(
        counter(&health, "accepted") >= samples.len() as u64,
        "{:?}",
        health.counters()
    );
    assert_eq!(counter(&health, "range"), 2, "{:?}", health.counters());
    assert!(counter(&health, "checksum") >= 1, "{:?}", health.counters());
    assert!(
        counter(&health, "framing") + counter(&health, "checksum") >= 2,
        "the truncated frame counts: {:?}",
        health.counters()
    );
    assert_eq!(counter(&health, "reopened"), 0);
    assert_eq!(
        health.state,
        ipc_types::ServiceState::Ready,
        "{:?}",
        health.counters()
    );

    // The port vanishes (a USB adapter pulled, the simulator restarted) and comes back.
    device.replug_and_reconnect(Duration::from_millis(400), &driver);
    answer_configuration(&mut device);
    let mut after = Vec::new();
    stream(&device, &imu, 1000..1050, &|_| None, &mut after);
    assert!(
        after.len() >= 40,
        "publishing did not resume: {} samples; {}",
        after.len(),
        driver.log()
    );
    assert!(
        after
            .iter()
            .all(|(s, _)| (1000..1050).contains(&(s.device_counter & 0xFFFF)))
    );
    bus.assert_reopened_once(&driver);
    assert!(
        driver.log().contains("serial port lost"),
        "{}",
        driver.log()
    );
}

#[test]
fn a_device_that_streams_without_acknowledging_is_used_as_it_is() {
    let Bench {
        bus,
        mut device,
        driver,
        ..
    } = Bench::start(
        "imu-mute",
        "auv-imu",
        "imu",
        "[imu]\nack_timeout_ms = 100\nconfig_retries = 1\n",
        &[],
    );
    let imu = bus.bus.subscriber(IMU).unwrap();
    let mut samples = Vec::new();
    // No acknowledgement, ever: just data, for a second.
    stream(&device, &imu, 0..100, &|_| None, &mut samples);
    let mut decoder = XsensDecoder::new();
    let requests: Vec<Message> = device.requests(&mut decoder);
    assert!(
        requests
            .iter()
            .filter(|m| m.mid() == mid::GO_TO_CONFIG)
            .count()
            >= 2,
        "retried"
    );
    assert!(
        samples.len() >= 80,
        "{} samples; {}",
        samples.len(),
        driver.log()
    );
    let health = bus
        .wait_health(driver.pid(), Duration::from_secs(5), |h| {
            counter(h, "config_retry") >= 1
        })
        .unwrap();
    assert!(
        counter(&health, "config_retry") >= 1,
        "{:?}",
        health.counters()
    );
    assert!(
        driver.log().contains("without acknowledging"),
        "{}",
        driver.log()
    );
}
