//! The bus contract across process boundaries: a typed round trip through iceoryx2 in both
//! directions, and a refusal with a clear error when two builds disagree on a layout.

use auv_runtime::{Bus, BusError, Domain};
use auv_tests::{bin, unique_domain, wait_until};
use ipc_types::topics::{IMU, TICK};
use ipc_types::{Header, ImuSample, Message, Topic, ZeroCopySend, source};
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn an_imu_sample_crosses_to_another_process_intact() {
    let domain = unique_domain("roundtrip");
    let bus = Bus::open(&Domain::new(&domain).unwrap(), "test-publisher").unwrap();
    let mut publisher = bus.publisher(IMU).unwrap();
    let mut echo = Command::new(bin("auv"))
        .args([
            "echo",
            "sensor/imu",
            "--count",
            "1",
            "--timeout-s",
            "20",
            "--domain",
            &domain,
        ])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let sample = ImuSample {
        header: Header::stamped(123_456_789, source::IMU),
        angular_rate_radps: [0.01, -0.02, 0.5],
        specific_force_mps2: [0.1, 0.2, -9.81],
        magnetic_field_ut: [20.5, -3.25, 43.0],
        temperature_c: 17.5,
        device_counter: 4242,
        reserved: 0,
    };
    // The sensor topic keeps no history: publish until the echo has connected and printed.
    let stdout = echo.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut line = String::new();
        BufReader::new(stdout).read_line(&mut line).unwrap();
        line
    });
    let start = Instant::now();
    while !reader.is_finished() && start.elapsed() < Duration::from_secs(20) {
        publisher.publish(&sample).unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    let line = reader.join().unwrap();
    assert!(echo.wait().unwrap().success());
    let json: serde_json::Value = serde_json::from_str(&line).expect(&line);
    assert_eq!(json["header"]["stamp_ns"], 123_456_789);
    assert_eq!(json["header"]["origin_ns"], 123_456_789);
    assert_eq!(json["header"]["source"], source::IMU);
    assert!(json["header"]["seq"].as_u64().unwrap() >= 1);
    assert!(json["header"]["sent_ns"].as_u64().unwrap() > 0);
    assert_eq!(
        json["angular_rate_radps"],
        serde_json::json!([0.01, -0.02, 0.5])
    );
    assert_eq!(
        json["specific_force_mps2"],
        serde_json::json!([0.1, 0.2, -9.81])
    );
    assert_eq!(
        json["magnetic_field_ut"],
        serde_json::json!([20.5, -3.25, 43.0])
    );
    assert_eq!(json["temperature_c"], 17.5);
    assert_eq!(json["device_counter"], 4242);
}

#[test]
fn ticks_from_a_service_process_arrive_in_order_and_wake_the_subscriber() {
    let domain = unique_domain("ticks");
    let bus = Bus::open(&Domain::new(&domain).unwrap(), "test-subscriber").unwrap();
    let subscriber = bus.subscriber(TICK).unwrap();
    let mut fixture = Command::new(bin("auv-fixture"))
        .args([
            "--name",
            "ticker",
            "--publish-ticks",
            "--period-us",
            "5000",
            "--domain",
            &domain,
        ])
        .spawn()
        .unwrap();
    let mut received = Vec::new();
    let ok = wait_until(Duration::from_secs(20), || {
        // Sleep on the topic's event rather than spin.
        subscriber.wait(50_000_000).unwrap();
        while let Some(tick) = subscriber.receive().unwrap() {
            received.push(*tick);
        }
        received.len() >= 20
    });
    // SIGTERM: the fixture shuts down cleanly and leaves nothing in shared memory.
    // SAFETY: signalling our own child.
    unsafe { libc::kill(fixture.id() as libc::pid_t, libc::SIGTERM) };
    assert!(fixture.wait().unwrap().success());
    assert!(ok, "only {} ticks arrived", received.len());
    for pair in received.windows(2) {
        assert_eq!(
            pair[1].header.seq,
            pair[0].header.seq + 1,
            "a tick was lost or reordered"
        );
        assert_eq!(pair[1].counter, pair[0].counter + 1);
        assert!(pair[1].header.sent_ns > pair[0].header.sent_ns);
    }
    assert!(received.iter().all(|t| t.publisher.as_str() == "ticker"));
}

/// The same topic name as `sensor/imu`, with the layout a later build might have.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[type_name("auv::ImuSample@2")]
#[repr(C)]
struct ImuSampleV2 {
    header: Header,
    angular_rate_radps: [f64; 3],
    quaternion: [f64; 4],
}

impl Message for ImuSampleV2 {
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
}

#[test]
fn a_build_with_another_layout_is_refused_with_a_clear_error() {
    let domain = Domain::new(&unique_domain("schema")).unwrap();
    let bus = Bus::open(&domain, "current-build").unwrap();
    let _current = bus.subscriber(IMU).unwrap();
    let other = Bus::open(&domain, "other-build").unwrap();
    let newer: Topic<ImuSampleV2> = Topic::new(IMU.name, IMU.qos);
    let error = other
        .publisher(newer)
        .expect_err("a different layout must not connect");
    assert!(
        matches!(
            error,
            BusError::SchemaMismatch {
                topic: "sensor/imu",
                ..
            }
        ),
        "{error:?}"
    );
    let message = error.to_string();
    assert!(message.contains("different message layout"), "{message}");
    assert!(message.contains("auv::ImuSample@2"), "{message}");
    // The current build still connects.
    assert!(bus.publisher(IMU).is_ok());
}
