//! The drivers' steady state allocates nothing on the heap: each device's logic, through the
//! same [`Engine`] the processes run, decodes, converts, stamps, checks and queues its requests
//! for hundreds of frames without one allocation (counted by a global allocator). Publishing is
//! shown allocation-free in `services/runtime/tests/zero_alloc.rs`.

use auv_sensors::depth::{DepthConfig, DepthDevice};
use auv_sensors::driver::{Device, Engine, HealthLimits};
use auv_sensors::dvl::{DvlConfig, DvlDevice, DvlProtocol};
use auv_sensors::gps::{GpsConfig, GpsDevice};
use auv_sensors::imu::{ImuConfig, ImuDevice};
use auv_sensors::serial::PortSettings;
use auv_sensors::sonar::{SonarConfig, SonarDevice};
use auv_wire::{a50, keller, nmea, pd0, ping360, xsens};

#[global_allocator]
static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;

/// This thread's allocations so far (other tests' threads do not count).
fn allocations() -> u64 {
    auv_runtime::alloc::thread_allocations()
}

const MS: u64 = 1_000_000;

/// Runs `device` for `warm_up` then `measured` cycles; each cycle the device's requests are
/// answered by `answer` (which appends the device's bytes to a pre-allocated buffer) and the
/// engine is ticked. Returns (samples published, allocations in the measured cycles).
fn steady<D: Device>(
    device: D,
    warm_up: usize,
    measured: usize,
    mut answer: impl FnMut(&[u8], &mut Vec<u8>),
) -> (u64, u64) {
    let mut engine = Engine::new(
        device,
        HealthLimits::default(),
        &PortSettings::with_baud(115_200),
    );
    let mut wire = Vec::with_capacity(64 * 1024);
    let mut published = 0u64;
    let mut now = 1_000 * MS;
    engine.on_open(now);
    let mut before = 0;
    for cycle in 0..warm_up + measured {
        if cycle == warm_up {
            before = allocations();
        }
        wire.clear();
        answer(engine.requests().as_slice(), &mut wire);
        engine.requests().clear();
        engine.push_bytes(&wire, now, &mut |_| published += 1);
        now += 10 * MS;
        engine.tick(now, true, &mut |_| published += 1);
        let _ = engine.take_tally();
    }
    (published, allocations() - before)
}

/// A source of pre-encoded frames, handed out in turn.
fn cycle_frames(frames: Vec<Vec<u8>>) -> impl FnMut(&[u8], &mut Vec<u8>) {
    let mut k = 0;
    move |_requests, out| {
        out.extend_from_slice(&frames[k % frames.len()]);
        k += 1;
    }
}

#[test]
fn imu_steady_state_allocates_nothing() {
    let frames: Vec<Vec<u8>> = (0..16u16)
        .map(|k| {
            let mut out = Vec::new();
            xsens::encode_mtdata2(
                &mut out,
                &xsens::MtData2 {
                    packet_counter: Some(k),
                    sample_time_fine: Some(u32::from(k)),
                    acceleration_mps2: Some([0.01 * f32::from(k), 0.0, 9.8]),
                    rate_of_turn_radps: Some([0.0, 0.001 * f32::from(k), 0.0]),
                    magnetic_field_au: Some([0.5, 0.0, 0.8]),
                    ..Default::default()
                },
            );
            out
        })
        .collect();
    let config = ImuConfig {
        configure: false,
        ..ImuConfig::default()
    };
    let (published, allocated) = steady(ImuDevice::new(&config), 50, 500, cycle_frames(frames));
    assert!(published >= 540, "{published}");
    assert_eq!(allocated, 0);
}

#[test]
fn dvl_steady_state_allocates_nothing_in_both_protocols() {
    let pd0_frames: Vec<Vec<u8>> = (0..16u32)
        .map(|k| {
            let mut out = Vec::new();
            pd0::encode_ensemble(
                &mut out,
                &pd0::EnsembleSpec {
                    ensemble_number: k,
                    time: pd0::RtcTime::at(2026, 1, 1, 0, 0, 0),
                    coordinates: pd0::Coordinates::Ship,
                    speed_of_sound_mps: 1500,
                    bottom_track: pd0::BottomTrack {
                        range_m: [Some(5.0 + k as f32 * 0.01); 4],
                        velocity_mps: [
                            Some(0.1),
                            Some(-1.0 - k as f32 * 0.001),
                            Some(0.0),
                            Some(0.002),
                        ],
                        ..Default::default()
                    },
                },
            );
            out
        })
        .collect();
    let (published, allocated) = steady(
        DvlDevice::new(&DvlConfig::default()),
        50,
        500,
        cycle_frames(pd0_frames),
    );
    assert!(published >= 540);
    assert_eq!(allocated, 0);

    let a50_frames: Vec<Vec<u8>> = (0..16)
        .map(|k| {
            let mut out = Vec::new();
            a50::encode_transducer_report(
                &mut out,
                &a50::TransducerReport {
                    id: 0,
                    velocity_mps: 0.1,
                    distance_m: 3.0,
                    rssi_dbm: -40.0,
                    nsd_dbm: -95.0,
                },
            );
            a50::encode_velocity_report(
                &mut out,
                &a50::VelocityReport::locked([1.0 + f64::from(k) * 0.001, 0.0, 0.0], 3.0),
            );
            out
        })
        .collect();
    let config = DvlConfig {
        protocol: DvlProtocol::A50,
        ..DvlConfig::default()
    };
    let (published, allocated) = steady(DvlDevice::new(&config), 50, 500, cycle_frames(a50_frames));
    assert!(published >= 540);
    assert_eq!(allocated, 0);
}

#[test]
fn gps_steady_state_allocates_nothing() {
    let frames: Vec<Vec<u8>> = (0..16)
        .map(|k| {
            let mut out = Vec::new();
            let f = nmea::NmeaFormat::PRECISE;
            nmea::encode_vtg(
                &mut out,
                &nmea::Vtg {
                    talker: nmea::Talker::GN,
                    course_true_deg: Some(45.0),
                    course_magnetic_deg: None,
                    speed_knots: Some(1.5),
                    speed_kmh: None,
                    mode: Some(b'A'),
                },
                &f,
            );
            nmea::encode_gga(
                &mut out,
                &nmea::Gga {
                    talker: nmea::Talker::GN,
                    time_s: Some(100.0 + f64::from(k)),
                    latitude_deg: Some(35.1 + f64::from(k) * 1e-6),
                    longitude_deg: Some(129.1),
                    fix_quality: 1,
                    satellites: Some(9),
                    hdop: Some(0.9),
                    altitude_m: Some(0.2),
                    geoid_separation_m: Some(25.0),
                    dgps_age_s: None,
                    dgps_station: None,
                },
                &f,
            );
            out
        })
        .collect();
    let (published, allocated) = steady(
        GpsDevice::new(&GpsConfig::default()),
        50,
        500,
        cycle_frames(frames),
    );
    assert!(published >= 540);
    assert_eq!(allocated, 0);
}

#[test]
fn depth_steady_state_allocates_nothing() {
    // A transmitter: answers each request it finds in the driver's bytes.
    let mut decoder = keller::RequestDecoder::new();
    let mut k = 0u32;
    let answer = move |requests: &[u8], out: &mut Vec<u8>| {
        for &byte in requests {
            if let Some(auv_wire::Decoded::Frame(request)) =
                auv_wire::Decoder::push(&mut decoder, byte)
            {
                match request {
                    keller::Request::Initialise { .. } => {
                        keller::encode_initialise_reply(out, 1, &keller::DeviceInfo::default())
                    }
                    keller::Request::ReadChannel {
                        channel: keller::P1,
                        ..
                    } => {
                        k += 1;
                        keller::encode_channel_reply(out, 1, 2.0 + k as f32 * 1e-5, 0)
                    }
                    keller::Request::ReadChannel { .. } => {
                        keller::encode_channel_reply(out, 1, 15.0, 0)
                    }
                }
            }
        }
    };
    let config = DepthConfig {
        rate_hz: 100.0,
        reply_timeout_ms: 5,
        ..DepthConfig::default()
    };
    let (published, allocated) = steady(DepthDevice::new(&config), 50, 500, answer);
    assert!(published >= 400, "{published}");
    assert_eq!(allocated, 0);
}

#[test]
fn sonar_steady_state_allocates_nothing() {
    let mut decoder = ping360::PingDecoder::new();
    let samples: Vec<u8> = (0..1200)
        .map(|i| if (400..410).contains(&i) { 220 } else { 8 })
        .collect();
    let samples = ping360::Samples::new(&samples).unwrap();
    let answer = move |requests: &[u8], out: &mut Vec<u8>| {
        for &byte in requests {
            if let Some(auv_wire::Decoded::Frame(ping360::Packet {
                message: ping360::Message::Transducer { settings, .. },
                ..
            })) = auv_wire::Decoder::push(&mut decoder, byte)
            {
                let packet = ping360::Packet {
                    src: 2,
                    dst: 0,
                    message: ping360::Message::DeviceData { settings, samples },
                };
                let _ = ping360::encode(out, &packet);
            }
        }
    };
    let (published, allocated) = steady(SonarDevice::new(&SonarConfig::default()), 50, 500, answer);
    assert!(published >= 540, "{published}");
    assert_eq!(allocated, 0);
}

/// The serial link itself, on a real pseudo-terminal: reading when nothing is waiting (what a
/// 500 Hz servo loop does whenever the board's reply is late), reading data, and writing
/// requests, thousands of times, allocate nothing (through serialport's `Read` every empty
/// read would cost three allocations: a boxed "Operation timed out" error, converted twice).
#[test]
fn the_serial_link_reads_and_writes_a_pty_without_allocating() {
    use auv_sensors::serial::{ReadOutcome, SerialLink, WriteOutcome};
    let pty = auv_sim::pty::Pty::open(None).expect("a pseudo-terminal");
    let settings = PortSettings {
        path: pty.slave_path().display().to_string(),
        ..PortSettings::with_baud(115_200)
    };
    let mut link = SerialLink::new(settings);
    assert!(link.try_open(0), "{:?}", link.last_error());
    let mut buffer = [0u8; 512];
    let request = [0xA5u8; 12];
    let mut from_link = [0u8; 64];
    // The device end takes each request before the next is written, as a board would: the
    // pty's kernel buffers fill when the kworker that moves the bytes falls behind a tight
    // loop on a loaded machine, and a full buffer is a dropped write (which the link reports).
    let take_request = |from_link: &mut [u8]| {
        let since = std::time::Instant::now();
        let mut taken = 0;
        while taken < request.len() {
            let n = pty.read(from_link);
            if n == 0 {
                assert!(
                    since.elapsed() < std::time::Duration::from_secs(5),
                    "the request did not reach the device end"
                );
                std::thread::yield_now();
            }
            taken += n;
        }
    };
    // Warm-up: the first calls may set up what tracing or the port keep.
    for _ in 0..10 {
        let _ = link.read(&mut buffer, 0);
        assert_eq!(link.write(&request, 0), WriteOutcome::Written);
        take_request(&mut from_link);
    }
    let before = allocations();
    let (mut empty, mut data) = (0, 0);
    for i in 0..2000u32 {
        match link.read(&mut buffer, 0) {
            ReadOutcome::Nothing => empty += 1,
            ReadOutcome::Data(_) => data += 1,
            ReadOutcome::Lost => panic!("the pty was lost"),
        }
        if i % 2 == 0 {
            assert_eq!(pty.write(&request), request.len());
        }
        assert_eq!(link.write(&request, 0), WriteOutcome::Written);
        take_request(&mut from_link);
    }
    let allocated = allocations() - before;
    assert!(
        empty > 100 && data > 100,
        "{empty} empty reads, {data} with data"
    );
    assert_eq!(
        allocated, 0,
        "{allocated} allocations in 2000 reads and writes"
    );
}

#[test]
fn the_counting_allocator_sees_this_threads_allocations() {
    let before = allocations();
    let boxed = std::hint::black_box(Box::new([0u8; 64]));
    assert_eq!(allocations(), before + 1, "{}", boxed.len());
}
