//! Every emulator through its pty: the test opens the slave as a driver would, talks to the
//! device, and checks the answers and the streamed frames with the wire crate's decoders and
//! with the independent reference decoders of `reference/mod.rs`. The simulator is stepped
//! directly (faster than real time); `tests/sim_process.rs` runs the real-time process.

mod reference;

use auv_sim::Simulator;
use auv_sim::config::SimConfig;
use auv_sim::link::DevicePorts;
use auv_sim::plant::{Obstacle, VehicleParams};
use auv_sim::sim::fault;
use auv_wire::{Decoded, DecoderExt, Reject};
use ipc_types::SimDevice;
use reference as r;
use std::f64::consts::FRAC_1_SQRT_2;
use std::fs::File;
use std::io::{Read, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

/// A simulator on ptys in a temporary directory, with the slaves the test opened.
struct Bench {
    sim: Simulator,
    dir: PathBuf,
    slaves: Vec<Option<File>>,
    got: Vec<Vec<u8>>,
}

impl Bench {
    fn new(config: &SimConfig) -> Self {
        static N: AtomicU32 = AtomicU32::new(0);
        let dir = std::env::temp_dir().join(format!(
            "auv-sim-emulators-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let ports = DevicePorts::ptys(&dir).unwrap();
        let sim = Simulator::new(config, VehicleParams::default(), ports).unwrap();
        Self {
            sim,
            dir,
            slaves: SimDevice::ALL.iter().map(|_| None).collect(),
            got: vec![Vec::new(); SimDevice::ALL.len()],
        }
    }

    /// Opens `device`'s link as its driver would (raw already: the pty is made raw).
    fn open(&mut self, device: SimDevice) {
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK)
            .open(self.dir.join(device.name()))
            .unwrap();
        self.slaves[device as usize] = Some(file);
    }

    fn send(&mut self, device: SimDevice, bytes: &[u8]) {
        self.slaves[device as usize]
            .as_mut()
            .unwrap()
            .write_all(bytes)
            .unwrap();
        // The pty hands the bytes over asynchronously (a kworker at normal priority moves
        // them to the master's side), so the simulator sees them only after that has run,
        // which on a loaded 2-core machine can take several ms.
        std::thread::sleep(Duration::from_millis(25));
    }

    fn drain(&mut self) {
        for (slave, got) in self.slaves.iter_mut().zip(&mut self.got) {
            let Some(slave) = slave else { continue };
            let mut buffer = [0u8; 4096];
            while let Ok(n) = slave.read(&mut buffer) {
                if n == 0 {
                    break;
                }
                got.extend_from_slice(&buffer[..n]);
            }
        }
    }

    /// Steps `seconds` of simulated time, reading the open slaves as it goes.
    fn run(&mut self, seconds: f64) {
        let mut left = seconds;
        while left > 1e-9 {
            let chunk = left.min(0.02);
            self.sim.run_for(chunk, |_| {});
            left -= chunk;
            self.drain();
        }
    }

    /// What `device` sent since the last take.
    fn take(&mut self, device: SimDevice) -> Vec<u8> {
        // The same handover the other way: drained until nothing more has come for 25 ms.
        let mut had = usize::MAX;
        let until = std::time::Instant::now() + Duration::from_millis(500);
        while self.got[device as usize].len() != had && std::time::Instant::now() < until {
            had = self.got[device as usize].len();
            std::thread::sleep(Duration::from_millis(25));
            self.drain();
        }
        std::mem::take(&mut self.got[device as usize])
    }
}

impl Drop for Bench {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn wire<D: DecoderExt>(mut decoder: D, bytes: &[u8]) -> (Vec<D::Frame>, Vec<Reject>) {
    let (mut frames, mut rejects) = (Vec::new(), Vec::new());
    decoder.feed(bytes, |d| match d {
        Decoded::Frame(f) => frames.push(f),
        Decoded::Rejected(why) => rejects.push(why),
    });
    (frames, rejects)
}

fn near(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn the_reference_checksums_match_their_check_values() {
    assert_eq!(r::sums::crc8_07(b"123456789"), 0xF4);
    assert_eq!(r::sums::crc16_modbus(b"123456789"), 0x4B37);
    assert_eq!(r::sums::crc16_ccitt_false(b"123456789"), 0x29B1);
    // The check vectors of wire-protocols.md and docs/protocols.md.
    assert_eq!(r::xbus_frame(0x30, &[]), [0xFA, 0xFF, 0x30, 0x00, 0xD1]);
    assert_eq!(r::xbus_frame(0x10, &[]), [0xFA, 0xFF, 0x10, 0x00, 0xF1]);
    let gga = b"$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47\r\n";
    assert_eq!(r::nmea(gga).frames.len(), 1);
    assert_eq!(
        r::ping_frame(6, 0, 0, &1211u16.to_le_bytes()),
        [
            0x42, 0x52, 0x02, 0x00, 0x06, 0x00, 0x00, 0x00, 0xbb, 0x04, 0x5b, 0x01
        ]
    );
    assert_eq!(
        r::thruster_command(12.5, 7),
        [
            0xA5, 0x5A, 0x06, 0x10, 0x00, 0x00, 0x48, 0x41, 0x07, 0x00, 0xDB, 0xDE
        ]
    );
    assert_eq!(
        r::shifter_command(1, -20.0, 300),
        [
            0xA5, 0x5A, 0x07, 0x20, 0x01, 0x00, 0x00, 0xA0, 0xC1, 0x2C, 0x01, 0xCB, 0xC2
        ]
    );
    assert_eq!(r::a50(b"wru,0,0.070,1.10,-40,-95*9c\r\n").frames.len(), 1);
    assert_eq!(
        r::dxl_instruction(1, 1, &[]),
        [0xFF, 0xFF, 0x01, 0x02, 0x01, 0xFB]
    );
}

#[test]
fn imu_streams_mtdata2_and_follows_the_configuration_handshake() {
    use auv_wire::xsens::{MtData2, XsensDecoder, data_id, mid};
    let mut bench = Bench::new(&SimConfig::default());
    bench.open(SimDevice::Imu);
    bench.run(1.0);
    let bytes = bench.take(SimDevice::Imu);
    let scan = r::xbus(&bytes);
    assert_eq!(scan.bad, 0);
    assert_eq!(scan.frames.len(), 100, "100 Hz for 1 s");
    let (frames, rejects) = wire(XsensDecoder::new(), &bytes);
    assert!(rejects.is_empty());
    assert_eq!(frames.len(), 100);
    for (reference, decoded) in scan.frames.iter().zip(&frames) {
        assert_eq!(reference.mid, mid::MT_DATA2);
        let items = r::mtdata2(&reference.payload).unwrap();
        let parsed = MtData2::parse(decoded.payload()).unwrap();
        assert_eq!(items.counter, parsed.packet_counter);
        assert_eq!(items.acceleration, parsed.acceleration_mps2);
        // Upright at rest: the specific force points up (+z), ≈ g.
        let a = items.acceleration.unwrap();
        assert!(near(f64::from(a[2]), 9.81, 0.45), "{a:?}");
        // ENU quaternion, heading north: yaw +90° about up, w = x... = cos 45°.
        let (id, q) = items.quaternion.unwrap();
        assert_eq!(id, data_id::QUATERNION);
        assert!(
            near(f64::from(q[0]), FRAC_1_SQRT_2, 0.03)
                && near(f64::from(q[3]), FRAC_1_SQRT_2, 0.03),
            "{q:?}"
        );
        let m = items.magnetic.unwrap();
        let norm = m.iter().map(|v| f64::from(*v).powi(2)).sum::<f64>().sqrt();
        assert!(near(norm, 1.0, 0.05), "{m:?}");
        assert_eq!(items.status, Some(0b11));
    }
    let counters: Vec<u16> = frames
        .iter()
        .map(|f| MtData2::parse(f.payload()).unwrap().packet_counter.unwrap())
        .collect();
    assert!(counters.windows(2).all(|w| w[1] == w[0].wrapping_add(1)));

    // GoToConfig: acked, streaming stops.
    bench.send(SimDevice::Imu, &r::xbus_frame(0x30, &[]));
    bench.run(0.2);
    assert_eq!(bench.take(SimDevice::Imu), [0xFA, 0xFF, 0x31, 0x00, 0xD0]);
    // SetOutputConfiguration: counter with every packet, Euler NED at 50 Hz, an unsupported id.
    let mut config = Vec::new();
    for (id, hz) in [(0x1020u16, 0xFFFFu16), (0x2034, 50), (0x5042, 100)] {
        config.extend_from_slice(&id.to_be_bytes());
        config.extend_from_slice(&hz.to_be_bytes());
    }
    bench.send(SimDevice::Imu, &r::xbus_frame(0xC0, &config));
    bench.run(0.01);
    let ack = r::xbus(&bench.take(SimDevice::Imu));
    assert_eq!(ack.frames.len(), 1);
    assert_eq!(ack.frames[0].mid, 0xC1);
    assert_eq!(
        ack.frames[0].payload,
        config[..8],
        "the unsupported entry is left out"
    );
    // GoToMeasurement: acked, 50 Hz of counter + Euler.
    bench.send(SimDevice::Imu, &r::xbus_frame(0x10, &[]));
    bench.run(1.0);
    let scan = r::xbus(&bench.take(SimDevice::Imu));
    assert_eq!(
        scan.frames[0],
        r::XbusMessage {
            mid: 0x11,
            payload: vec![]
        }
    );
    let data = &scan.frames[1..];
    assert!((49..=51).contains(&data.len()), "{}", data.len());
    for frame in data {
        let items = r::mtdata2(&frame.payload).unwrap();
        assert_eq!(items.ids, [0x1020, 0x2034]);
        // NED with the case upright: the sensor's z is up, so roll reads 180°.
        let (_, [roll, pitch, yaw]) = items.euler.unwrap();
        assert!(near(f64::from(roll.abs()), 180.0, 3.0), "{roll}");
        assert!(near(f64::from(pitch), 0.0, 3.0) && near(f64::from(yaw), 0.0, 4.0));
    }
    // ReqDID and an unknown message.
    bench.send(SimDevice::Imu, &r::xbus_frame(0x00, &[]));
    bench.send(SimDevice::Imu, &r::xbus_frame(0x77, &[]));
    bench.run(0.005);
    let replies: Vec<_> = r::xbus(&bench.take(SimDevice::Imu))
        .frames
        .into_iter()
        .filter(|m| m.mid != 0x36)
        .collect();
    assert_eq!(replies[0].mid, 0x01);
    assert_eq!(replies[0].payload.len(), 4);
    assert_eq!(
        replies[1],
        r::XbusMessage {
            mid: 0x42,
            payload: vec![4]
        }
    );
}

#[test]
fn gps_talks_with_and_without_a_fix_and_glitches() {
    use auv_wire::nmea::{NmeaDecoder, Sentence};
    let mut bench = Bench::new(&SimConfig::default());
    bench.open(SimDevice::Gps);
    bench.run(2.0);
    let bytes = bench.take(SimDevice::Gps);
    let scan = r::nmea(&bytes);
    assert_eq!(scan.bad, 0);
    assert_eq!(scan.frames.len(), 30, "GGA, RMC, VTG at 5 Hz for 2 s");
    let (frames, rejects) = wire(NmeaDecoder::new(), &bytes);
    assert!(rejects.is_empty(), "{rejects:?}");
    assert_eq!(frames.len(), 30);
    let ggas: Vec<_> = scan
        .frames
        .iter()
        .filter(|s| s.address == "GPGGA")
        .collect();
    assert_eq!(ggas.len(), 10);
    // Acquiring for the first second out of the water: quality 0, empty position.
    assert_eq!(ggas[0].fields[5], "0");
    assert_eq!(ggas[0].fields[1], "");
    assert!(ggas[0].fields[0].starts_with("030000"), "{:?}", ggas[0]);
    let fix = ggas.last().unwrap();
    assert_eq!(fix.fields[5], "1");
    let lat = r::nmea_angle(&fix.fields[1], &fix.fields[2], 2).unwrap();
    let lon = r::nmea_angle(&fix.fields[3], &fix.fields[4], 3).unwrap();
    assert!(
        near(lat, 35.1, 3e-5) && near(lon, 129.1, 3e-5),
        "{lat} {lon}"
    );
    let rmc = scan
        .frames
        .iter()
        .rev()
        .find(|s| s.address == "GPRMC")
        .unwrap();
    assert_eq!(
        (rmc.fields[1].as_str(), rmc.fields[8].as_str()),
        ("A", "150626")
    );
    let decoded_fix = frames.iter().rev().find_map(|s| match s {
        Sentence::Gga(g) => Some(*g),
        _ => None,
    });
    assert_eq!(decoded_fix.unwrap().fix_quality, 1);

    // A 100 m glitch moves the position north by about 0.0009°.
    bench
        .sim
        .apply_fault(&fault("gps", "glitch", 1.0, 100.0).unwrap());
    bench.run(0.5);
    let scan = r::nmea(&bench.take(SimDevice::Gps));
    let gga = scan
        .frames
        .iter()
        .rev()
        .find(|s| s.address == "GPGGA")
        .unwrap();
    let lat = r::nmea_angle(&gga.fields[1], &gga.fields[2], 2).unwrap();
    assert!(near(lat - 35.1, 100.0 / 111_000.0, 3e-5), "{lat}");

    // Submerged: the receiver keeps talking, without a fix.
    let mut config = SimConfig::default();
    config.initial.depth_m = Some(3.0);
    let mut bench = Bench::new(&config);
    bench.open(SimDevice::Gps);
    bench.run(1.0);
    let scan = r::nmea(&bench.take(SimDevice::Gps));
    assert_eq!(scan.frames.len(), 15);
    for s in &scan.frames {
        match s.address.as_str() {
            "GPGGA" => assert_eq!((s.fields[5].as_str(), s.fields[6].as_str()), ("0", "00")),
            "GPRMC" => assert_eq!((s.fields[1].as_str(), s.fields[2].as_str()), ("V", "")),
            "GPVTG" => assert_eq!(s.fields.last().unwrap(), "N"),
            other => panic!("{other}"),
        }
    }
}

#[test]
fn dvl_pd0_bottom_track_and_loss_of_lock() {
    use auv_wire::pd0::{Coordinates, Pd0Decoder};
    let mut bench = Bench::new(&SimConfig::default());
    bench.open(SimDevice::Dvl);
    bench.run(1.0);
    let bytes = bench.take(SimDevice::Dvl);
    let scan = r::pd0(&bytes);
    assert_eq!((scan.frames.len(), scan.bad), (5, 0), "5 Hz for 1 s");
    let (frames, rejects) = wire(Pd0Decoder::new(), &bytes);
    assert!(rejects.is_empty());
    assert_eq!(frames.len(), 5);
    let depth = bench.sim.truth().position_ned_m[2];
    let slant_cm = (50.0 - depth) / 30f64.to_radians().cos() * 100.0;
    for (k, (e, d)) in scan.frames.iter().zip(&frames).enumerate() {
        assert_eq!(e.ids, [0x0000, 0x0080, 0x0600]);
        assert_eq!(e.beams, 4);
        assert_eq!(e.ex >> 3 & 0b11, 0b10, "ship coordinates");
        assert_eq!(e.ensemble, k as u32 + 1);
        for beam in 0..4 {
            assert!(
                near(f64::from(e.bt_range_cm[beam]), slant_cm, 20.0),
                "{e:?}"
            );
            assert!(i32::from(e.bt_velocity_mmps[beam]).abs() < 30, "{e:?}");
            assert_eq!(e.bt_percent_good[beam], 100);
        }
        assert_eq!(d.coordinates, Some(Coordinates::Ship));
        let bt = d.bottom_track.unwrap();
        assert_eq!(
            bt.velocity_mps[1].map(|v| (v * 1000.0).round() as i16),
            Some(e.bt_velocity_mmps[1])
        );
    }
    // Drifting north with a 0.5 m/s current, heading east: over the bottom the vehicle moves
    // to its port side, so the bottom moves to starboard relative to the instrument (RDI's
    // sign, ship coordinates: starboard, forward, up).
    let mut drifting = SimConfig::default();
    drifting.environment.current_ned_mps = [0.5, 0.0, 0.0];
    drifting.initial.heading_deg = 90.0;
    let mut drift = Bench::new(&drifting);
    drift.open(SimDevice::Dvl);
    drift.run(0.6);
    let scan = r::pd0(&drift.take(SimDevice::Dvl));
    assert_eq!(scan.frames.len(), 3);
    for e in &scan.frames {
        let v = e.bt_velocity_mmps.map(i32::from);
        assert!(
            (v[0] - 500).abs() < 30 && v[1].abs() < 30 && v[2].abs() < 30,
            "{v:?}"
        );
    }
    bench
        .sim
        .apply_fault(&fault("dvl", "bottom-lock-loss", 0.0, 0.0).unwrap());
    bench.run(0.4);
    let scan = r::pd0(&bench.take(SimDevice::Dvl));
    assert_eq!(scan.frames.len(), 2);
    for e in &scan.frames {
        assert_eq!(e.bt_velocity_mmps, [-32768; 4]);
        assert_eq!(e.bt_range_cm, [0; 4]);
    }
}

#[test]
fn dvl_a50_reports_wrz() {
    use auv_sim::emulators::dvl::DvlProtocol;
    use auv_wire::a50::{A50Decoder, Report};
    let mut config = SimConfig::default();
    config.dvl.protocol = DvlProtocol::A50;
    // Drifting with a current from astern: the vehicle's own velocity, forward (x).
    config.environment.current_ned_mps = [0.3, 0.0, 0.0];
    let mut bench = Bench::new(&config);
    bench.open(SimDevice::Dvl);
    bench.run(1.0);
    let bytes = bench.take(SimDevice::Dvl);
    let scan = r::a50(&bytes);
    assert_eq!((scan.frames.len(), scan.bad), (5, 0));
    for fields in &scan.frames {
        assert_eq!(fields[0], "wrz");
        assert_eq!(fields[4], "y");
        let altitude: f64 = fields[5].parse().unwrap();
        assert!(near(altitude, 50.0, 0.2), "{fields:?}");
        let vx: f64 = fields[1].parse().unwrap();
        let vy: f64 = fields[2].parse().unwrap();
        assert!(near(vx, 0.3, 0.03) && vy.abs() < 0.03, "{fields:?}");
    }
    let (frames, rejects) = wire(A50Decoder::new(), &bytes);
    assert!(rejects.is_empty());
    assert!(
        frames
            .iter()
            .all(|f| matches!(f, Report::Velocity(v) if v.valid))
    );
}

#[test]
fn depth_keller_answers_polls_initialise_read_and_exceptions() {
    let mut bench = Bench::new(&SimConfig::default());
    bench.open(SimDevice::Depth);
    bench.run(0.1);
    assert!(
        bench.take(SimDevice::Depth).is_empty(),
        "it speaks only when asked"
    );
    // Before function 48: not initialised.
    bench.send(SimDevice::Depth, &r::keller_request(&[1, 73, 1]));
    bench.run(0.005);
    let scan = r::keller_replies(&bench.take(SimDevice::Depth));
    assert_eq!(
        scan.frames,
        [r::KellerReply {
            address: 1,
            function: 73 | 0x80,
            data: vec![32]
        }]
    );
    // Function 48: identification, state 1 at the first initialise.
    bench.send(SimDevice::Depth, &r::keller_request(&[1, 48]));
    bench.run(0.005);
    let scan = r::keller_replies(&bench.take(SimDevice::Depth));
    assert_eq!(scan.frames.len(), 1);
    assert_eq!(scan.frames[0].data, [5, 20, 18, 40, 10, 1]);
    // Function 73, P1 and T, twenty polls.
    let depth = bench.sim.truth().position_ned_m[2];
    let expected_bar = (101_325.0 + 1025.0 * 9.80665 * depth) / 1e5;
    let mut pressures = Vec::new();
    for _ in 0..20 {
        bench.send(SimDevice::Depth, &r::keller_request(&[1, 73, 1]));
        bench.run(0.05);
        let bytes = bench.take(SimDevice::Depth);
        let scan = r::keller_replies(&bytes);
        assert_eq!(scan.frames.len(), 1);
        pressures.push(f64::from(scan.frames[0].value()));
        let (frames, rejects) = wire(auv_wire::keller::ReplyDecoder::new(), &bytes);
        assert!(rejects.is_empty() && frames.len() == 1);
    }
    let mean = pressures.iter().sum::<f64>() / 20.0;
    assert!(
        near(mean, expected_bar, 0.006),
        "{mean} bar, expected {expected_bar}"
    );
    bench.send(SimDevice::Depth, &r::keller_request(&[1, 73, 4]));
    bench.run(0.005);
    let t = r::keller_replies(&bench.take(SimDevice::Depth)).frames[0].value();
    assert_eq!(t, 15.0);
    // A channel it does not have; another address (silence); the transparent address; a
    // function it does not implement (69, read serial number).
    bench.send(SimDevice::Depth, &r::keller_request(&[1, 73, 5]));
    bench.send(SimDevice::Depth, &r::keller_request(&[7, 73, 1]));
    bench.send(SimDevice::Depth, &r::keller_request(&[250, 48]));
    bench.run(0.01);
    bench.send(SimDevice::Depth, &r::keller_request(&[1, 69]));
    bench.run(0.01);
    let scan = r::keller_replies(&bench.take(SimDevice::Depth));
    assert_eq!(scan.bad, 0);
    let functions: Vec<(u8, u8, Vec<u8>)> = scan
        .frames
        .iter()
        .map(|f| {
            (
                f.address,
                f.function,
                if f.function & 0x80 != 0 {
                    f.data.clone()
                } else {
                    vec![]
                },
            )
        })
        .collect();
    assert_eq!(
        functions,
        [
            (1, 73 | 0x80, vec![2]),
            (1, 48, vec![]),
            (1, 69 | 0x80, vec![1])
        ]
    );
}

#[test]
fn sonar_ping360_answers_transducer_after_the_travel_time() {
    use auv_wire::ping360::{Message, PingDecoder};
    let mut config = SimConfig::default();
    config.environment.obstacles.push(Obstacle::Box {
        min_ned: [20.0, -10.0, 0.0],
        max_ned: [21.0, 10.0, 50.0],
    });
    let mut bench = Bench::new(&config);
    bench.open(SimDevice::Sonar);
    // 1200 samples over 50 m: 2222 ticks of 25 ns per sample; the ping lasts 66.8 ms.
    let request = r::ping_frame(2601, 0, 2, &r::transducer_payload(200, 100, 2222, 1200));
    bench.send(SimDevice::Sonar, &request);
    bench.run(0.03);
    assert!(
        bench.take(SimDevice::Sonar).is_empty(),
        "still listening for echoes"
    );
    bench.run(0.05);
    let bytes = bench.take(SimDevice::Sonar);
    let scan = r::ping(&bytes);
    assert_eq!((scan.frames.len(), scan.bad), (1, 0));
    let reply = &scan.frames[0];
    assert_eq!((reply.id, reply.src, reply.dst), (2300, 2, 0));
    let data = r::device_data(&reply.payload).unwrap();
    assert_eq!(
        (
            data.mode,
            data.angle,
            data.sample_period,
            data.number_of_samples
        ),
        (1, 200, 2222, 1200)
    );
    assert_eq!(data.data.len(), 1200);
    let bin_m = 2222.0 * 25e-9 * 1500.0 / 2.0;
    let first_echo = (20..1200)
        .find(|&i| data.data[i] > 100)
        .unwrap_or_else(|| panic!("no echo: {:?}", &data.data[400..520]));
    assert!(
        near(first_echo as f64 * bin_m, 20.0 - 0.75, 0.15),
        "echo at bin {first_echo}"
    );
    assert!(data.data[0] > 150, "ringdown");
    let (frames, rejects) = wire(PingDecoder::new(), &bytes);
    assert!(rejects.is_empty());
    let Message::DeviceData { samples, .. } = frames[0].message else {
        panic!("{:?}", frames[0]);
    };
    assert_eq!(samples.as_slice(), data.data.as_slice());
    // Dead astern is outside the field of view: noise only.
    bench.send(
        SimDevice::Sonar,
        &r::ping_frame(2601, 0, 2, &r::transducer_payload(0, 100, 2222, 1200)),
    );
    bench.run(0.1);
    let data = r::device_data(&r::ping(&bench.take(SimDevice::Sonar)).frames[0].payload).unwrap();
    assert!(data.data[100..].iter().all(|&v| v < 40));
    // device_information, and a nack for what it does not do.
    bench.send(
        SimDevice::Sonar,
        &r::ping_frame(6, 0, 2, &4u16.to_le_bytes()),
    );
    bench.send(
        SimDevice::Sonar,
        &r::ping_frame(6, 0, 2, &1211u16.to_le_bytes()),
    );
    bench.run(0.005);
    let scan = r::ping(&bench.take(SimDevice::Sonar));
    assert_eq!(scan.frames[0].id, 4);
    assert_eq!(scan.frames[0].payload[0], 2, "Ping360");
    assert_eq!(scan.frames[1].id, 2);
    assert_eq!(scan.frames[1].payload[..2], 1211u16.to_le_bytes());
}

#[test]
fn rudder_dynamixel_moves_the_plant_rudder() {
    use auv_wire::dynamixel::{StatusDecoder, position_to_rad};
    let mut bench = Bench::new(&SimConfig::default());
    bench.open(SimDevice::Rudder);
    bench.send(SimDevice::Rudder, &r::dxl_instruction(1, 1, &[]));
    bench.run(0.002);
    let bytes = bench.take(SimDevice::Rudder);
    assert_eq!(bytes, [0xFF, 0xFF, 0x01, 0x02, 0x00, 0xFC]);
    // Model number 28.
    bench.send(SimDevice::Rudder, &r::dxl_instruction(1, 2, &[0, 2]));
    bench.run(0.002);
    assert_eq!(
        r::dynamixel(&bench.take(SimDevice::Rudder)).frames[0].params,
        [28, 0]
    );
    // Goal 546: +10°.
    let goal = 546u16;
    let [lo, hi] = goal.to_le_bytes();
    bench.send(SimDevice::Rudder, &r::dxl_instruction(1, 3, &[30, lo, hi]));
    bench.run(0.3);
    let status = r::dynamixel(&bench.take(SimDevice::Rudder));
    assert_eq!(
        status.frames,
        [r::DxlStatus {
            id: 1,
            error: 0,
            params: vec![]
        }]
    );
    let rudder = bench.sim.truth().rudder_rad;
    assert!(
        near(rudder, position_to_rad(goal), 1e-6),
        "{}°",
        rudder.to_degrees()
    );
    // Present position, speed, load.
    bench.send(SimDevice::Rudder, &r::dxl_instruction(1, 2, &[36, 6]));
    bench.run(0.002);
    let bytes = bench.take(SimDevice::Rudder);
    let status = &r::dynamixel(&bytes).frames[0];
    assert_eq!(
        u16::from_le_bytes([status.params[0], status.params[1]]),
        goal
    );
    assert_eq!(
        u16::from_le_bytes([status.params[2], status.params[3]]) & 0x3FF,
        0,
        "at rest"
    );
    let mut decoder = StatusDecoder::new();
    decoder.expect_params(Some(6));
    let (frames, rejects) = wire(decoder, &bytes);
    assert!(rejects.is_empty());
    assert_eq!(frames[0].u16_at(0), Some(goal));
    // Torque enable is 1 now; a read past the table is a range error; a broadcast gets no status.
    bench.send(SimDevice::Rudder, &r::dxl_instruction(1, 2, &[24, 1]));
    bench.send(SimDevice::Rudder, &r::dxl_instruction(1, 2, &[45, 10]));
    bench.send(
        SimDevice::Rudder,
        &r::dxl_instruction(254, 3, &[30, 0x00, 0x02]),
    );
    bench.run(0.3);
    let scan = r::dynamixel(&bench.take(SimDevice::Rudder));
    assert_eq!(scan.frames.len(), 2);
    assert_eq!(scan.frames[0].params, [1]);
    assert_eq!(scan.frames[1].error, 0x08);
    assert!(
        bench.sim.truth().rudder_rad.abs() < 1e-6,
        "the broadcast centred it"
    );
    // A bad checksum is ignored.
    let mut bad = r::dxl_instruction(1, 1, &[]);
    *bad.last_mut().unwrap() ^= 0x55;
    bench.send(SimDevice::Rudder, &bad);
    bench.run(0.002);
    assert!(bench.take(SimDevice::Rudder).is_empty());
}

#[test]
fn thruster_auvbus_drives_the_plant_and_its_watchdog_stops_it() {
    use auv_wire::auvbus::{AuvbusDecoder, Message, thruster_fault};
    let mut bench = Bench::new(&SimConfig::default());
    bench.open(SimDevice::Thruster);
    let mut statuses = Vec::new();
    for seq in 1..=30u16 {
        bench.send(SimDevice::Thruster, &r::thruster_command(20.0, seq));
        bench.run(0.1);
        statuses.extend(r::auvbus(&bench.take(SimDevice::Thruster)).frames);
    }
    assert_eq!(statuses.len(), 30, "one status per command");
    let last = statuses.last().unwrap();
    assert_eq!((last.id, last.u16_at(14)), (0x11, 30));
    assert!(
        near(f64::from(last.f32_at(0)), 20.0, 0.1),
        "thrust {}",
        last.f32_at(0)
    );
    assert!(last.f32_at(4) > 1000.0, "rpm {}", last.f32_at(4));
    assert_eq!(last.u16_at(12), 0, "no faults");
    assert!(statuses[0].u16_at(12) & thruster_fault::COMMAND_TIMEOUT == 0);
    let speed = bench.sim.truth().velocity_body_mps[0];
    assert!(speed > 0.5, "surge {speed} m/s after 3 s at 20 N");
    // A command beyond the limits is refused and flagged; a bad CRC is flagged next time.
    bench.send(SimDevice::Thruster, &r::thruster_command(150.0, 31));
    bench.run(0.01);
    let mut corrupted = r::thruster_command(5.0, 32);
    corrupted[5] ^= 0x10;
    bench.send(SimDevice::Thruster, &corrupted);
    bench.send(SimDevice::Thruster, &r::thruster_command(20.0, 33));
    bench.run(0.01);
    let bytes = bench.take(SimDevice::Thruster);
    let scan = r::auvbus(&bytes);
    assert_eq!(scan.frames.len(), 2);
    assert_eq!(scan.frames[0].u16_at(12), thruster_fault::COMMAND_REJECTED);
    assert_eq!(
        scan.frames[0].u16_at(14),
        30,
        "the refused command's seq is not taken"
    );
    assert_eq!(scan.frames[1].u16_at(12), thruster_fault::RX_ERROR);
    let (frames, _) = wire(AuvbusDecoder::new(), &bytes);
    assert!(matches!(frames[1], Message::ThrusterStatus(s) if s.seq == 33));
    // Silence: after 500 ms the board stops the motor.
    bench.run(0.45);
    assert!(bench.sim.inputs().thrust_cmd_n == 20.0);
    bench.run(0.1);
    assert_eq!(bench.sim.inputs().thrust_cmd_n, 0.0);
    bench.run(1.0);
    assert!(bench.sim.truth().thrust_n.abs() < 0.1);
    bench.send(SimDevice::Thruster, &r::thruster_command(0.0, 34));
    bench.run(0.01);
    let status = &r::auvbus(&bench.take(SimDevice::Thruster)).frames[0];
    assert_eq!(
        status.u16_at(12),
        0,
        "the timeout clears with the next command"
    );
}

#[test]
fn mass_shifter_auvbus_runs_homes_and_stops_at_the_limits() {
    use auv_wire::auvbus::{AuvbusDecoder, Message, shifter_flag};
    let mut bench = Bench::new(&SimConfig::default());
    bench.open(SimDevice::MassShifter);
    let mut last = None;
    for seq in 1..=10u16 {
        bench.send(SimDevice::MassShifter, &r::shifter_command(1, 20.0, seq));
        bench.run(0.1);
        let bytes = bench.take(SimDevice::MassShifter);
        let (frames, rejects) = wire(AuvbusDecoder::new(), &bytes);
        assert!(rejects.is_empty());
        assert!(matches!(frames[..], [Message::ShifterStatus(s)] if s.seq == seq));
        last = r::auvbus(&bytes).frames.pop();
    }
    let status = last.take().unwrap();
    assert_eq!((status.id, status.u16_at(14)), (0x21, 10));
    assert!(
        near(f64::from(status.f32_at(0)), 0.1, 0.001),
        "at the forward stop: {}",
        status.f32_at(0)
    );
    let flags = status.u16_at(12);
    assert!(flags & shifter_flag::LIMIT_FORWARD != 0 && flags & shifter_flag::HOMED == 0);
    assert_eq!(
        bench.sim.inputs().mass_motor_force_n,
        0.0,
        "the switch cuts the force"
    );
    // Homing: aft to the switch, then referenced.
    for seq in 11..=25u16 {
        bench.send(SimDevice::MassShifter, &r::shifter_command(2, 0.0, seq));
        bench.run(0.1);
        last = r::auvbus(&bench.take(SimDevice::MassShifter)).frames.pop();
    }
    let status = last.unwrap();
    let flags = status.u16_at(12);
    assert!(flags & shifter_flag::HOMED != 0, "{flags:#x}");
    assert!(flags & shifter_flag::LIMIT_AFT != 0 && flags & shifter_flag::HOMING == 0);
    assert!(near(bench.sim.truth().mass_position_m, -0.1, 0.001));
}

#[test]
fn hull_monitor_reports_the_battery_a_leak_and_an_overheat_and_releases_the_drop_weight() {
    let mut bench = Bench::new(&SimConfig::default());
    bench.open(SimDevice::Hull);
    // One command, one status, carrying the last valid command's seq.
    let status_after = |bench: &mut Bench, actions: u8, seq: u16, valid_seq: u16| {
        bench.send(SimDevice::Hull, &r::hull_command(actions, seq));
        bench.run(0.01);
        let scan = r::auvbus(&bench.take(SimDevice::Hull));
        assert_eq!(
            (scan.frames.len(), scan.bad),
            (1, 0),
            "one status per command"
        );
        let frame = scan.frames.into_iter().next().unwrap();
        assert_eq!((frame.id, frame.payload.len()), (0x31, 20));
        assert_eq!(frame.u16_at(18), valid_seq);
        frame
    };
    let status = |bench: &mut Bench, actions: u8, seq: u16| status_after(bench, actions, seq, seq);
    // Sealed, dry, full: 101.3 kPa at the water's 15 °C, 16.8 V less the hotel load's drop.
    let first = status(&mut bench, 0, 1);
    assert_eq!((first.payload[0], first.payload[1]), (0, 0));
    assert!(
        near(f64::from(first.f32_at(2)), 101.3, 0.1),
        "{}",
        first.f32_at(2)
    );
    assert!(near(f64::from(first.f32_at(6)), 15.0, 0.1));
    assert!(near(f64::from(first.f32_at(10)), 16.8 - 0.05 * 1.5, 0.01));
    assert!(near(f64::from(first.f32_at(14)), 1.5, 1e-6));
    // A leak of 10 ml/s: the first detector (5 ml) after 0.5 s, the second (50 ml) after 5 s;
    // the water takes air, so the pressure rises.
    bench
        .sim
        .apply_fault(&fault("hull", "leak", 2.0, 10.0).unwrap());
    bench.run(1.0);
    let wet = status(&mut bench, 0, 2);
    assert_eq!(wet.payload[0], 0b01);
    assert!(wet.f32_at(2) > first.f32_at(2));
    bench.run(4.5);
    assert_eq!(
        status(&mut bench, 0, 3).payload[0],
        0b01,
        "the leak stopped at 20 ml"
    );
    // Battery down to 10 %: the voltage near the end of the curve.
    bench
        .sim
        .apply_fault(&fault("hull", "battery", 0.0, 0.1).unwrap());
    bench.run(0.01);
    let flat = status(&mut bench, 0, 4);
    assert!(flat.f32_at(10) < 13.0, "{} V at 10 %", flat.f32_at(10));
    // Overheat: 30 °C over the air while it lasts.
    bench
        .sim
        .apply_fault(&fault("hull", "overheat", 1.0, 30.0).unwrap());
    bench.run(0.01);
    assert!(status(&mut bench, 0, 5).f32_at(6) > 44.0);
    // A stuck release does not fire; a free one fires for good.
    bench
        .sim
        .apply_fault(&fault("hull", "drop-weight-stuck", 0.5, 0.0).unwrap());
    bench.run(0.01);
    assert_eq!(status(&mut bench, 1, 6).payload[1] & 1, 0);
    bench.run(1.0);
    assert_eq!(status(&mut bench, 1, 7).payload[1] & 1, 1);
    assert_eq!(
        status(&mut bench, 0, 8).payload[1] & 1,
        1,
        "released for good"
    );
    // A reserved action bit is refused, flagged and not acted on.
    let refused = status_after(&mut bench, 0x80, 9, 8);
    assert_eq!(refused.payload[1] & 0b100, 0b100);
}

/// A release command over auvbus lets the plant's drop weight go before its next step: the
/// vehicle is then 1 kg lighter and `sim/truth` says so; with `drop-weight-stuck` the command is
/// answered and nothing drops. In-memory lines, so the steps are counted exactly.
#[test]
fn hull_release_command_drops_the_plant_weight_unless_the_release_is_stuck() {
    use auv_sim::plant::DropWeightState;
    use auv_wire::auvbus::{hull_action, hull_flag};
    let (ports, hosts) = DevicePorts::memory();
    let mut sim = Simulator::new(&SimConfig::default(), VehicleParams::default(), ports).unwrap();
    let hull = &hosts[SimDevice::Hull as usize];
    let released_flag = |bytes: &[u8]| {
        let scan = r::auvbus(bytes);
        assert_eq!(
            (scan.frames.len(), scan.bad),
            (1, 0),
            "one status per command"
        );
        scan.frames[0].payload[1] & hull_flag::DROP_WEIGHT_RELEASED
    };
    let mass_kg = |sim: &Simulator| sim.plant().params().mass_kg(sim.plant().drop_weight());
    sim.run_for(0.1, |_| {});
    assert_eq!(sim.plant().drop_weight(), DropWeightState::Attached);

    sim.apply_fault(&fault("hull", "drop-weight-stuck", 0.0, 0.0).unwrap());
    hull.send(&r::hull_command(hull_action::RELEASE_DROP_WEIGHT, 1));
    sim.run_for(0.5, |_| {});
    assert_eq!(released_flag(&hull.take()), 0);
    assert_eq!(sim.plant().drop_weight(), DropWeightState::Attached);
    assert!(!sim.truth().drop_weight_released);
    assert_eq!(mass_kg(&sim), 31.5);

    sim.apply_fault(&fault("hull", "clear", 0.0, 0.0).unwrap());
    hull.send(&r::hull_command(hull_action::RELEASE_DROP_WEIGHT, 2));
    // The command is read at the start of the cycle; the plant lets go before that cycle's first
    // step.
    sim.advance(1, |_| {});
    assert_eq!(released_flag(&hull.take()), hull_flag::DROP_WEIGHT_RELEASED);
    assert_eq!(sim.plant().drop_weight(), DropWeightState::Released);
    assert!(sim.truth().drop_weight_released);
    assert!((mass_kg(&sim) - 30.5).abs() < 1e-12, "{}", mass_kg(&sim));
    // For good: a plain command later still finds it gone.
    hull.send(&r::hull_command(0, 3));
    sim.run_for(0.1, |_| {});
    assert_eq!(released_flag(&hull.take()), hull_flag::DROP_WEIGHT_RELEASED);
    assert_eq!(sim.plant().drop_weight(), DropWeightState::Released);
}

#[test]
fn wire_faults_corrupt_truncate_silence_and_nan() {
    use auv_wire::xsens::{MtData2, XsensDecoder};
    let mut bench = Bench::new(&SimConfig::default());
    bench.open(SimDevice::Imu);
    bench.open(SimDevice::Depth);
    bench.run(0.1);
    bench.take(SimDevice::Imu);
    // Corruption: a frame survives with probability (1 - p)^88.
    let p = 0.005;
    bench
        .sim
        .apply_fault(&fault("imu", "corrupt", 3.0, p).unwrap());
    bench.run(3.0);
    let bytes = bench.take(SimDevice::Imu);
    let scan = r::xbus(&bytes);
    let good = scan.frames.iter().filter(|f| f.mid == 0x36).count() as f64 / 300.0;
    let expected = (1.0 - p).powi(88);
    assert!(
        near(good, expected, 0.1),
        "{good} of frames intact, expected {expected}"
    );
    assert!(scan.bad > 50, "{} bad checksums", scan.bad);
    let (_, rejects) = wire(XsensDecoder::new(), &bytes);
    assert!(rejects.iter().filter(|r| **r == Reject::Checksum).count() > 50);
    // Truncation: no frame is whole.
    // (A fault ends at its instant: the frame due then is whole.)
    bench
        .sim
        .apply_fault(&fault("imu", "truncate", 0.6, 0.0).unwrap());
    bench.run(0.5);
    let bytes = bench.take(SimDevice::Imu);
    assert!(!bytes.is_empty());
    assert_eq!(r::xbus(&bytes).frames, [], "{} bytes", bytes.len());
    // NaN: well-formed frames (checksums right) whose floats are NaN; the driver's decoder
    // refuses their values.
    bench.run(0.1);
    bench.take(SimDevice::Imu);
    bench
        .sim
        .apply_fault(&fault("imu", "nan", 0.6, 0.0).unwrap());
    bench.run(0.5);
    let bytes = bench.take(SimDevice::Imu);
    let scan = r::xbus(&bytes);
    assert_eq!((scan.frames.len(), scan.bad), (50, 0));
    for frame in &scan.frames {
        let items = r::mtdata2(&frame.payload).unwrap();
        assert!(items.acceleration.unwrap().iter().all(|v| v.is_nan()));
        assert!(items.counter.is_some());
        assert_eq!(MtData2::parse(&frame.payload), Err(Reject::Range));
    }
    // Stuck: the same measurement again and again.
    bench.run(0.1);
    bench.take(SimDevice::Imu);
    bench
        .sim
        .apply_fault(&fault("imu", "stuck", 0.4, 0.0).unwrap());
    bench.run(0.3);
    let scan = r::xbus(&bench.take(SimDevice::Imu));
    let rates: Vec<_> = scan
        .frames
        .iter()
        .map(|f| r::mtdata2(&f.payload).unwrap().rate_of_turn)
        .collect();
    assert!(rates.len() >= 29 && rates.windows(2).all(|w| w[0] == w[1]));
    // Dropout: silence, and the depth sensor does not hear its polls either.
    bench
        .sim
        .apply_fault(&fault("depth", "dropout", 0.5, 0.0).unwrap());
    bench.send(SimDevice::Depth, &r::keller_request(&[1, 48]));
    bench.run(0.1);
    assert!(bench.take(SimDevice::Depth).is_empty());
    bench.run(0.5);
    bench.send(SimDevice::Depth, &r::keller_request(&[1, 48]));
    bench.run(0.01);
    assert_eq!(
        r::keller_replies(&bench.take(SimDevice::Depth))
            .frames
            .len(),
        1
    );
    // Clear ends every fault of a device.
    bench
        .sim
        .apply_fault(&fault("imu", "corrupt", 0.0, 1.0).unwrap());
    bench
        .sim
        .apply_fault(&fault("imu", "clear", 0.0, 0.0).unwrap());
    bench.run(0.1);
    assert_eq!(r::xbus(&bench.take(SimDevice::Imu)).bad, 0);
}
