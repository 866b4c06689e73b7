//! The `auv-sim` process for a few seconds, as a stack would run it: every device emits at its
//! rate with valid checksums, `sim/truth` comes at 100 Hz with the vehicle floating at rest,
//! thruster commands make it move, a corruption fault on the bus damages the IMU stream at about
//! its rate, a dropout silences a device for its duration, and SIGTERM ends it cleanly (links
//! removed, nothing left in shared memory). Bounds are generous: the machine may be loaded.

mod reference;

use auv_runtime::{Bus, Domain};
use auv_tests::wait_until;
use auv_wire::{Decoded, Decoder, DecoderExt, Reject};
use ipc_types::topics::{SIM_FAULT, SIM_TRUTH};
use ipc_types::{SimDevice, SimFault, SimFaultKind, source};
use reference as r;
use std::fs::File;
use std::io::{Read, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const CONFIG: &str = r#"
[sim]
seed = 11

[environment.seafloor]
kind = "flat"
depth_m = 40.0

[[environment.obstacles]]
kind = "box"
min_ned = [25.0, -20.0, 0.0]
max_ned = [27.0, 20.0, 40.0]
"#;

/// The spawned process, killed if the test fails half-way.
struct Sim {
    child: Option<Child>,
    log: PathBuf,
}

impl Sim {
    fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// What the test reads from one device, decoded as it arrives.
struct Stream {
    file: File,
    bytes: Vec<u8>,
    /// Arrival time of each frame the wire decoder accepted.
    frames: Vec<Instant>,
    rejects: Vec<(Instant, Reject)>,
}

/// A wire decoder for whatever the device speaks, type-erased for the loop.
type Feed = Box<dyn FnMut(u8) -> Vec<Result<(), Reject>>>;

fn feeder<D: Decoder + DecoderExt + 'static>(mut decoder: D) -> Feed {
    Box::new(move |byte| {
        let mut out = Vec::new();
        let mut next = decoder.push(byte);
        while let Some(result) = next {
            out.push(match result {
                Decoded::Frame(_) => Ok(()),
                Decoded::Rejected(why) => Err(why),
            });
            next = decoder.poll();
        }
        out
    })
}

fn open_slave(path: &Path) -> File {
    std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK)
        .open(path)
        .unwrap()
}

struct Rig {
    streams: Vec<Stream>,
    feeds: Vec<Feed>,
}

impl Rig {
    fn pump(&mut self) {
        let now = Instant::now();
        for (stream, feed) in self.streams.iter_mut().zip(&mut self.feeds) {
            let mut buffer = [0u8; 8192];
            while let Ok(n) = stream.file.read(&mut buffer) {
                if n == 0 {
                    break;
                }
                stream.bytes.extend_from_slice(&buffer[..n]);
                for &byte in &buffer[..n] {
                    for result in feed(byte) {
                        match result {
                            Ok(()) => stream.frames.push(now),
                            Err(why) => stream.rejects.push((now, why)),
                        }
                    }
                }
            }
        }
    }

    fn send(&mut self, device: SimDevice, bytes: &[u8]) {
        self.streams[device as usize].file.write_all(bytes).unwrap();
    }

    fn stream(&self, device: SimDevice) -> &Stream {
        &self.streams[device as usize]
    }

    /// Frames of `device` that arrived in `[from, to)`.
    fn count(&self, device: SimDevice, from: Instant, to: Instant) -> usize {
        self.stream(device)
            .frames
            .iter()
            .filter(|t| **t >= from && **t < to)
            .count()
    }

    fn offset(&self, device: SimDevice) -> usize {
        self.stream(device).bytes.len()
    }
}

#[test]
fn the_process_runs_every_device_in_real_time_and_stops_cleanly() {
    let pid = std::process::id();
    let domain_name = format!("simproc-{pid}");
    let base = std::env::temp_dir().join(format!("auv-sim-process-{pid}"));
    std::fs::create_dir_all(&base).unwrap();
    let dir = base.join("ptys");
    let config = base.join("simulator.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let log = base.join("auv-sim.log");
    let child = Command::new(env!("CARGO_BIN_EXE_auv-sim"))
        .args(["--domain", &domain_name, "--pty-dir"])
        .arg(&dir)
        .arg("--config")
        .arg(&config)
        .stdout(Stdio::null())
        .stderr(File::create(&log).unwrap())
        .spawn()
        .unwrap();
    let child_pid = child.id();
    let mut sim = Sim {
        child: Some(child),
        log,
    };
    let links: Vec<PathBuf> = SimDevice::ALL.iter().map(|d| dir.join(d.name())).collect();
    assert!(
        wait_until(Duration::from_secs(30), || links.iter().all(|l| l.exists())),
        "no ptys:\n{}",
        sim.log()
    );
    let domain = Domain::new(&domain_name).unwrap();
    let bus = Bus::open(&domain, "sim-process-test").unwrap();
    let truth = bus.subscriber(SIM_TRUTH).unwrap();
    let fault_records = bus.subscriber(SIM_FAULT).unwrap();
    let mut faults = bus.publisher(SIM_FAULT).unwrap();
    assert!(
        wait_until(Duration::from_secs(10), || truth
            .receive()
            .ok()
            .flatten()
            .is_some()),
        "no sim/truth:\n{}",
        sim.log()
    );

    let feeds: Vec<Feed> = vec![
        feeder(auv_wire::xsens::XsensDecoder::new()),
        feeder(auv_wire::pd0::Pd0Decoder::new()),
        feeder(auv_wire::nmea::NmeaDecoder::new()),
        feeder(auv_wire::keller::ReplyDecoder::new()),
        feeder(auv_wire::ping360::PingDecoder::new()),
        feeder(auv_wire::dynamixel::StatusDecoder::new()),
        feeder(auv_wire::auvbus::AuvbusDecoder::new()),
        feeder(auv_wire::auvbus::AuvbusDecoder::new()),
    ];
    let streams = links
        .iter()
        .map(|l| Stream {
            file: open_slave(l),
            bytes: Vec::new(),
            frames: Vec::new(),
            rejects: Vec::new(),
        })
        .collect();
    let mut rig = Rig { streams, feeds };
    let mut truths: Vec<(Instant, ipc_types::SimTruth)> = Vec::new();
    let drain_truth = |truths: &mut Vec<(Instant, ipc_types::SimTruth)>| {
        while let Ok(Some(sample)) = truth.receive() {
            let t: &ipc_types::SimTruth = &sample;
            truths.push((Instant::now(), *t));
        }
    };

    // Phase 1 (4 s): listen to everything; poll the depth sensor at 20 Hz and ping the sonar.
    rig.send(SimDevice::Depth, &r::keller_request(&[1, 48]));
    let start = Instant::now();
    let mut polls = 0;
    let mut pings = 0;
    let mut next_poll = start + Duration::from_millis(100);
    let mut next_ping = start;
    let mut sonar_replies_before = 0;
    let mut angle = 170u16;
    while start.elapsed() < Duration::from_secs(4) {
        rig.pump();
        drain_truth(&mut truths);
        let now = Instant::now();
        if now >= next_poll {
            rig.send(SimDevice::Depth, &r::keller_request(&[1, 73, 1]));
            polls += 1;
            next_poll += Duration::from_millis(50);
        }
        // The next ping when the last one is answered (or after 500 ms without an answer).
        let replies = rig.stream(SimDevice::Sonar).frames.len();
        if now >= next_ping || replies > sonar_replies_before {
            sonar_replies_before = replies;
            let payload = r::transducer_payload(angle, 100, 2222, 1200);
            rig.send(SimDevice::Sonar, &r::ping_frame(2601, 0, 2, &payload));
            pings += 1;
            angle = if angle >= 230 { 170 } else { angle + 5 };
            next_ping = now + Duration::from_millis(500);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    std::thread::sleep(Duration::from_millis(100));
    rig.pump();
    drain_truth(&mut truths);
    let (from, to) = (
        start + Duration::from_secs(1),
        start + Duration::from_secs(4),
    );
    let window = 3.0;
    let rate = |device| rig.count(device, from, to) as f64 / window;
    let imu_hz = rate(SimDevice::Imu);
    let dvl_hz = rate(SimDevice::Dvl);
    let gps_hz = rate(SimDevice::Gps) / 3.0;
    let depth_replies = rig.stream(SimDevice::Depth).frames.len();
    let sonar_replies = rig.stream(SimDevice::Sonar).frames.len();
    let truth_hz = truths.iter().filter(|(t, _)| *t >= from && *t < to).count() as f64 / window;
    eprintln!(
        "measured: imu {imu_hz:.1} Hz, dvl {dvl_hz:.1} Hz, gps {gps_hz:.1} Hz (epochs), \
         depth {depth_replies} replies to {} requests, sonar {sonar_replies} replies to {pings} \
         pings, truth {truth_hz:.1} Hz",
        polls + 1
    );
    assert!(
        (80.0..=120.0).contains(&imu_hz),
        "imu {imu_hz} Hz\n{}",
        sim.log()
    );
    assert!((4.0..=6.0).contains(&dvl_hz), "dvl {dvl_hz} Hz");
    assert!((4.0..=6.0).contains(&gps_hz), "gps {gps_hz} Hz");
    assert!((80.0..=120.0).contains(&truth_hz), "truth {truth_hz} Hz");
    assert!(
        depth_replies + 2 > polls && depth_replies <= polls + 1,
        "{depth_replies} of {polls}"
    );
    assert!(
        sonar_replies + 2 >= pings && pings >= 6,
        "{sonar_replies} of {pings}"
    );
    for device in SimDevice::ALL {
        assert!(
            rig.stream(device).rejects.is_empty(),
            "{device:?}: {:?}",
            rig.stream(device).rejects
        );
    }
    // The reference decoders agree, checksum for checksum.
    let imu = r::xbus(&rig.stream(SimDevice::Imu).bytes);
    assert_eq!(
        (imu.frames.len(), imu.bad),
        (rig.stream(SimDevice::Imu).frames.len(), 0)
    );
    let dvl = r::pd0(&rig.stream(SimDevice::Dvl).bytes);
    assert_eq!(
        (dvl.frames.len(), dvl.bad),
        (rig.stream(SimDevice::Dvl).frames.len(), 0)
    );
    let gps = r::nmea(&rig.stream(SimDevice::Gps).bytes);
    assert_eq!(
        (gps.frames.len(), gps.bad),
        (rig.stream(SimDevice::Gps).frames.len(), 0)
    );
    let depth = r::keller_replies(&rig.stream(SimDevice::Depth).bytes);
    assert_eq!((depth.frames.len(), depth.bad), (depth_replies, 0));
    assert!(
        depth.frames[1..]
            .iter()
            .all(|f| f.function == 73 && (1.0..1.1).contains(&f.value()))
    );
    let sonar = r::ping(&rig.stream(SimDevice::Sonar).bytes);
    assert_eq!((sonar.frames.len(), sonar.bad), (sonar_replies, 0));
    let echoes = sonar
        .frames
        .iter()
        .filter_map(|m| r::device_data(&m.payload))
        .filter(|d| d.angle == 200)
        .collect::<Vec<_>>();
    if let Some(d) = echoes.first() {
        let bin_m = 2222.0 * 25e-9 * 1500.0 / 2.0;
        let first = (20..1200)
            .find(|&i| d.data[i] > 100)
            .map(|i| i as f64 * bin_m);
        assert!(
            first.is_some_and(|m| (m - 24.25).abs() < 0.3),
            "wall echo at {first:?}"
        );
    }
    // At rest, floating.
    let (_, rest) = *truths.last().unwrap();
    let speed = rest
        .velocity_ned_mps
        .iter()
        .map(|v| v * v)
        .sum::<f64>()
        .sqrt();
    assert!(
        speed < 0.05 && rest.gps_antenna_dry && rest.position_ned_m[2] < 0.2,
        "{rest:?}"
    );
    assert!(
        (rest.nearest_obstacle_m - 25.0).abs() < 0.5,
        "{}",
        rest.nearest_obstacle_m
    );
    assert!((rest.altitude_m - (40.0 - rest.position_ned_m[2])).abs() < 1e-6);

    // Phase 2 (3 s): thrust 20 N at 10 Hz: the vehicle moves.
    let statuses_before = rig.stream(SimDevice::Thruster).frames.len();
    let phase = Instant::now();
    let mut seq = 0u16;
    let mut next_command = phase;
    while phase.elapsed() < Duration::from_secs(3) {
        if Instant::now() >= next_command {
            seq += 1;
            rig.send(SimDevice::Thruster, &r::thruster_command(20.0, seq));
            next_command += Duration::from_millis(100);
        }
        rig.pump();
        drain_truth(&mut truths);
        std::thread::sleep(Duration::from_millis(2));
    }
    std::thread::sleep(Duration::from_millis(50));
    rig.pump();
    drain_truth(&mut truths);
    let statuses = rig.stream(SimDevice::Thruster).frames.len() - statuses_before;
    assert!(
        statuses + 1 >= usize::from(seq),
        "{statuses} statuses for {seq} commands"
    );
    let (_, moving) = *truths.last().unwrap();
    eprintln!(
        "thrust: {statuses} statuses for {seq} commands, surge {:.2} m/s, thrust {:.1} N",
        moving.velocity_body_mps[0], moving.thrust_n
    );
    assert!(
        moving.velocity_body_mps[0] > 0.5 && moving.thrust_n > 15.0,
        "after 3 s at 20 N: {moving:?}"
    );

    // Phase 3: corruption on the IMU through the bus, p = 0.005 per byte for 2 s.
    let p = 0.005;
    faults
        .publish(&SimFault {
            device: SimDevice::Imu,
            kind: SimFaultKind::Corrupt,
            duration_s: 2.0,
            value: p,
            ..SimFault::default()
        })
        .unwrap();
    let fault_at = Instant::now();
    let mut begin = None;
    let mut end = None;
    while fault_at.elapsed() < Duration::from_millis(2500) {
        let elapsed = fault_at.elapsed();
        if begin.is_none() && elapsed >= Duration::from_millis(200) {
            begin = Some(rig.offset(SimDevice::Imu));
        }
        if end.is_none() && elapsed >= Duration::from_millis(1800) {
            end = Some(rig.offset(SimDevice::Imu));
        }
        rig.pump();
        drain_truth(&mut truths);
        std::thread::sleep(Duration::from_millis(2));
    }
    let (begin, end) = (begin.unwrap(), end.unwrap());
    let scan = r::xbus(&rig.stream(SimDevice::Imu).bytes[begin..end]);
    let good = scan.frames.iter().filter(|f| f.mid == 0x36).count();
    let intact = good as f64 / (good + scan.bad) as f64;
    let expected = (1.0 - p).powi(88);
    eprintln!(
        "corruption: {good} intact, {} bad, {intact:.2} intact (expected {expected:.2})",
        scan.bad
    );
    assert!(
        (intact - expected).abs() < 0.15,
        "{intact} intact, expected {expected}"
    );
    let checksum_errors = rig
        .stream(SimDevice::Imu)
        .rejects
        .iter()
        .filter(|(t, why)| *t >= fault_at && *why == Reject::Checksum)
        .count();
    assert!(checksum_errors > 30, "{checksum_errors} checksum errors");
    // The simulator published its record of the fault.
    let mut records = Vec::new();
    while let Ok(Some(sample)) = fault_records.receive() {
        let f: &SimFault = &sample;
        records.push(*f);
    }
    assert!(
        records
            .iter()
            .any(|f| f.header.source == source::SIMULATOR && f.kind == SimFaultKind::Corrupt),
        "{records:?}"
    );

    // Phase 4: a 1 s dropout of the GPS: silence for that long, then it talks again.
    let gps_before = rig.stream(SimDevice::Gps).frames.len();
    faults
        .publish(&SimFault {
            device: SimDevice::Gps,
            kind: SimFaultKind::Dropout,
            duration_s: 1.0,
            ..SimFault::default()
        })
        .unwrap();
    let phase = Instant::now();
    while phase.elapsed() < Duration::from_millis(2500) {
        rig.pump();
        std::thread::sleep(Duration::from_millis(2));
    }
    let times = &rig.stream(SimDevice::Gps).frames[gps_before.saturating_sub(1)..];
    let gap = times
        .windows(2)
        .map(|w| w[1] - w[0])
        .max()
        .unwrap_or_default()
        .as_secs_f64();
    eprintln!("gps dropout: longest silence {gap:.2} s");
    assert!((0.8..=1.5).contains(&gap), "longest GPS silence {gap} s");
    assert!(
        *times.last().unwrap() > phase + Duration::from_millis(1200),
        "it talks again"
    );

    // SIGTERM: a clean exit, links gone, nothing left in shared memory.
    drop((truth, fault_records, faults, bus));
    drop(rig);
    // SAFETY: signalling the child this test started.
    unsafe { libc::kill(child_pid as libc::pid_t, libc::SIGTERM) };
    let mut child = sim.child.take().unwrap();
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if start.elapsed() > Duration::from_secs(15) {
            let _ = child.kill();
            panic!("auv-sim did not stop on SIGTERM:\n{}", sim.log());
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let log = sim.log();
    assert!(status.success(), "{status}:\n{log}");
    assert!(log.contains("stopped"), "{log}");
    assert!(
        links.iter().all(|l| !l.exists()) && !dir.exists(),
        "links left behind"
    );
    assert!(
        wait_until(Duration::from_secs(5), || domain
            .resource_files()
            .is_empty()),
        "left in shared memory: {:?}",
        domain.resource_files()
    );
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn a_bad_config_stops_the_process_with_an_error_naming_the_field() {
    let pid = std::process::id();
    let base = std::env::temp_dir().join(format!("auv-sim-badconfig-{pid}"));
    std::fs::create_dir_all(&base).unwrap();
    let config = base.join("bad.toml");
    std::fs::write(&config, "[dvl]\nprotocol = \"pd9\"\n").unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_auv-sim"))
        .args(["--domain", &format!("simbad-{pid}"), "--pty-dir"])
        .arg(base.join("ptys"))
        .arg("--config")
        .arg(&config)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(
        stderr.contains("bad.toml:2: section [dvl], field `protocol`"),
        "{stderr}"
    );
    assert!(!base.join("ptys").exists());
    let domain = Domain::new(&format!("simbad-{pid}")).unwrap();
    assert!(wait_until(Duration::from_secs(5), || domain
        .resource_files()
        .is_empty()));
    let _ = std::fs::remove_dir_all(&base);
}
