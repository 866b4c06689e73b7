//! The ground link against a MAVLink peer in the test (the `mavlink` crate on the other end,
//! over real UDP): telemetry at its rates, a mission upload the vehicle then flies, commands
//! and their acks, and a command from a foreign system refused.

use auv_tests::{Healths, Stack, unique_domain, workspace_root};
use mavlink::dialects::common::*;
use mavlink::{
    MAVLinkMessageRaw, MavHeader, MavlinkReader, MavlinkVersion, Message, SigningConfig,
    SigningData,
};
use std::collections::BTreeMap;
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

/// A ground station: listens on an ephemeral port, answers to where telemetry comes from.
struct Peer {
    socket: UdpSocket,
    vehicle: Option<SocketAddr>,
    sequence: u8,
    /// Every message received, with when.
    log: Vec<(Instant, MavHeader, MavMessage)>,
    /// Signs what it sends, and checks what it receives, with the vehicle's key.
    signing: SigningData,
    /// Received frames without a valid signature.
    unsigned: usize,
}

impl Peer {
    fn new() -> Self {
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        socket
            .set_read_timeout(Some(Duration::from_millis(50)))
            .unwrap();
        Self {
            socket,
            vehicle: None,
            sequence: 0,
            log: Vec::new(),
            signing: SigningData::from_config(SigningConfig::new(key(), 1, true, false)),
            unsigned: 0,
        }
    }

    /// Discards what queued up while nobody read (the seconds of alignment).
    fn drain(&mut self) {
        self.socket.set_nonblocking(true).unwrap();
        let mut buf = [0u8; 2048];
        while self.socket.recv_from(&mut buf).is_ok() {}
        self.socket.set_nonblocking(false).unwrap();
        self.socket
            .set_read_timeout(Some(Duration::from_millis(50)))
            .unwrap();
    }

    fn port(&self) -> u16 {
        self.socket.local_addr().unwrap().port()
    }

    /// Receives for up to `timeout`, returning at the first message `stop` accepts.
    fn receive_until(
        &mut self,
        timeout: Duration,
        mut stop: impl FnMut(&MavMessage) -> bool,
    ) -> Option<MavMessage> {
        let start = Instant::now();
        let mut buf = [0u8; 2048];
        while start.elapsed() < timeout {
            let Ok((n, from)) = self.socket.recv_from(&mut buf) else {
                continue;
            };
            self.vehicle = Some(from);
            let mut reader = MavlinkReader::new(&buf[..n]);
            while let Ok(raw) = reader.read_any_raw_message::<MavMessage>() {
                let (version, signed) = match &raw {
                    MAVLinkMessageRaw::V1(_) => (MavlinkVersion::V1, false),
                    MAVLinkMessageRaw::V2(v2) => {
                        (MavlinkVersion::V2, self.signing.verify_signature(v2))
                    }
                };
                if !signed {
                    self.unsigned += 1;
                }
                let Ok(message) = MavMessage::parse(version, raw.message_id(), raw.payload())
                else {
                    continue;
                };
                let header = MavHeader {
                    system_id: raw.system_id(),
                    component_id: raw.component_id(),
                    sequence: raw.sequence(),
                };
                self.log.push((Instant::now(), header, message.clone()));
                if stop(&message) {
                    return Some(message);
                }
            }
        }
        None
    }

    fn send_as(&mut self, system_id: u32, message: &MavMessage) {
        self.send_with(system_id, message, true);
    }

    fn send_with(&mut self, system_id: u32, message: &MavMessage, signed: bool) {
        let header = MavHeader {
            system_id,
            component_id: 190,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        let mut bytes = Vec::new();
        let signing = signed.then_some(&self.signing);
        mavlink::write_v2_msg_signed(&mut bytes, header, message, signing).unwrap();
        self.socket
            .send_to(&bytes, self.vehicle.expect("heard from the vehicle"))
            .unwrap();
    }

    fn send(&mut self, message: &MavMessage) {
        self.send_as(255, message);
    }
}

fn command(command: MavCmd, params: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: params[0],
        param2: params[1],
        param3: params[2],
        param4: params[3],
        param5: params[4],
        param6: params[5],
        param7: params[6],
        command,
        target_system: 1,
        target_component: 1,
        confirmation: 0,
    })
}

fn name(message: &MavMessage) -> &'static str {
    message.message_name()
}

const PASSPHRASE: &str = "a test passphrase for the ground link";

/// The key QGroundControl and MAVProxy derive from the passphrase: its SHA-256.
fn key() -> [u8; 32] {
    use sha2::Digest;
    sha2::Sha256::digest(PASSPHRASE.as_bytes()).into()
}

/// A pseudo-terminal standing in for the RF modem: the vehicle opens the slave by its path, the
/// test reads and writes the master.
struct Modem {
    master: i32,
    slave: i32,
    path: String,
}

impl Modem {
    fn open() -> Self {
        let (mut master, mut slave) = (0, 0);
        // SAFETY: openpty writes two descriptors; the name, termios and winsize are not asked.
        let rc = unsafe {
            libc::openpty(
                &mut master,
                &mut slave,
                std::ptr::null_mut(),
                std::ptr::null(),
                std::ptr::null(),
            )
        };
        assert_eq!(rc, 0, "openpty");
        // ttyname_r, not ttyname: the tests of this file run in parallel, and ttyname's static
        // buffer would hand two of them the same name.
        let mut name = [0 as libc::c_char; 128];
        // SAFETY: ttyname_r on the slave descriptor just opened, into a local buffer of its size.
        let rc = unsafe { libc::ttyname_r(slave, name.as_mut_ptr(), name.len()) };
        assert_eq!(rc, 0, "ttyname_r");
        // SAFETY: ttyname_r wrote a NUL-terminated name into `name`.
        let path = unsafe { std::ffi::CStr::from_ptr(name.as_ptr()) }
            .to_string_lossy()
            .into_owned();
        // SAFETY: fcntl on our own descriptor.
        unsafe { libc::fcntl(master, libc::F_SETFL, libc::O_NONBLOCK) };
        Self {
            master,
            slave,
            path,
        }
    }

    /// Everything that arrives within `duration`.
    fn read_for(&self, duration: Duration) -> Vec<u8> {
        let start = Instant::now();
        let mut out = Vec::new();
        let mut buf = [0u8; 4096];
        while start.elapsed() < duration {
            // SAFETY: reading into a local buffer of its size.
            let n = unsafe { libc::read(self.master, buf.as_mut_ptr().cast(), buf.len()) };
            if n > 0 {
                out.extend_from_slice(&buf[..n as usize]);
            } else {
                std::thread::sleep(Duration::from_millis(10));
            }
        }
        out
    }

    fn write(&self, bytes: &[u8]) {
        // SAFETY: writing a local buffer.
        let n = unsafe { libc::write(self.master, bytes.as_ptr().cast(), bytes.len()) };
        assert_eq!(n, bytes.len() as isize);
    }
}

impl Drop for Modem {
    fn drop(&mut self) {
        // SAFETY: closing our own descriptors once.
        unsafe {
            libc::close(self.master);
            libc::close(self.slave);
        }
    }
}

/// The messages in a byte stream.
fn parse_stream(bytes: &[u8]) -> Vec<MavMessage> {
    let mut reader = MavlinkReader::new(bytes);
    let mut out = Vec::new();
    while let Ok((_, message)) = reader.read_any_message::<MavMessage>() {
        out.push(message);
    }
    out
}

/// The simulated stack with its ground link pointed at `port` and at the modem `serial`,
/// signing with the test's key (a copy of configs/telemetry.toml with [signing] and [serial]).
fn stack_config(domain: &str, port: u16, serial: &str) -> String {
    let dir = std::env::temp_dir().join(format!("auv-test-{domain}"));
    std::fs::create_dir_all(&dir).unwrap();
    let key_file = dir.join("signing.key");
    std::fs::write(&key_file, format!("{PASSPHRASE}\n")).unwrap();
    let telemetry = dir.join("telemetry.toml");
    let config = std::fs::read_to_string(workspace_root().join("configs/telemetry.toml")).unwrap();
    // Signed: the simulator's insecure switch goes.
    assert!(config.contains("\ninsecure = true\n"));
    let mut config = config.replace("\ninsecure = true\n", "\n");
    config += &format!(
        "\n[signing]\nkey_file = \"{}\"\n\n[serial]\npath = \"{serial}\"\nbaud = 57600\n",
        key_file.display()
    );
    std::fs::write(&telemetry, config).unwrap();
    let text = std::fs::read_to_string(workspace_root().join("configs/sim.toml")).unwrap();
    let from = r#"args = ["--config", "configs/telemetry.toml", "#;
    assert!(text.contains(from));
    text.replace(
        from,
        &format!(
            r#"args = ["--config", "{}", "--udp-remote", "127.0.0.1:{port}", "#,
            telemetry.display()
        ),
    )
}

/// A stack in a domain of its own for `tag`, its ground link on UDP to a new peer and on a
/// modem pty, once the link, navigation and control are ready.
fn linked_stack(tag: &str) -> (Peer, Modem, Stack) {
    let peer = Peer::new();
    let domain = unique_domain(tag);
    let modem = Modem::open();
    let stack = Stack::up(&domain, &stack_config(&domain, peer.port(), &modem.path));
    assert!(
        stack.wait_ready(
            &["telemetry", "estimator", "control"],
            Duration::from_secs(180)
        ),
        "{}",
        stack.log()
    );
    (peer, modem, stack)
}

#[test]
fn a_ground_station_sees_the_vehicle_uploads_a_mission_it_flies_and_commands_it() {
    let (mut peer, modem, stack) = linked_stack("telemetry");
    let domain = stack.domain.clone();

    // 1. Telemetry at its rates, once navigation runs.
    assert!(
        peer.receive_until(Duration::from_secs(10), |m| matches!(
            m,
            MavMessage::ATTITUDE(_)
        ))
        .is_some(),
        "no ATTITUDE from the vehicle"
    );
    peer.drain();
    peer.log.clear();
    let window = Duration::from_secs(5);
    peer.receive_until(window, |_| false);
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    for (_, header, message) in &peer.log {
        assert_eq!(header.system_id, 1);
        *counts.entry(name(message)).or_default() += 1;
    }
    let rate = |name: &str| counts.get(name).copied().unwrap_or(0) as f64 / window.as_secs_f64();
    for (message, hz) in [
        ("HEARTBEAT", 1.0),
        ("SYS_STATUS", 1.0),
        ("ATTITUDE", 10.0),
        ("LOCAL_POSITION_NED", 10.0),
        ("GLOBAL_POSITION_INT", 10.0),
        ("VFR_HUD", 10.0),
        ("NAMED_VALUE_FLOAT", 20.0),
    ] {
        let measured = rate(message);
        assert!(
            measured >= 0.6 * hz && measured <= 1.4 * hz,
            "{message}: {measured:.1} Hz, not {hz} Hz ({counts:?})"
        );
    }
    let heartbeat = peer
        .log
        .iter()
        .find_map(|(_, _, m)| match m {
            MavMessage::HEARTBEAT(h) => Some(h.clone()),
            _ => None,
        })
        .unwrap();
    assert_eq!(heartbeat.mavtype, MavType::MAV_TYPE_SUBMARINE);
    let names: Vec<String> = peer
        .log
        .iter()
        .filter_map(|(_, _, m)| match m {
            MavMessage::NAMED_VALUE_FLOAT(v) => Some(
                v.name
                    .to_str()
                    .unwrap_or("")
                    .trim_end_matches('\0')
                    .to_owned(),
            ),
            _ => None,
        })
        .collect();
    assert!(
        names.iter().any(|n| n == "mass_m") && names.iter().any(|n| n == "rudder_deg"),
        "{names:?}"
    );
    let global = peer
        .log
        .iter()
        .rev()
        .find_map(|(_, _, m)| match m {
            MavMessage::GLOBAL_POSITION_INT(g) => Some(g.clone()),
            _ => None,
        })
        .unwrap();
    // At the surface near the origin (35.1 N, 129.1 E).
    assert!((global.lat as f64 / 1e7 - 35.1).abs() < 0.001, "{global:?}");
    assert!(
        (global.lon as f64 / 1e7 - 129.1).abs() < 0.001,
        "{global:?}"
    );

    // 2. A foreign system's command is refused: no ack, a STATUSTEXT, no mode change.
    peer.send_as(
        42,
        &command(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, 2.0, 90.0, 0.0, 1.0, 0.0, 0.0],
        ),
    );
    let reply = peer.receive_until(Duration::from_secs(3), |m| {
        matches!(m, MavMessage::COMMAND_ACK(_))
            || matches!(m, MavMessage::STATUSTEXT(t) if t.text.to_str().unwrap_or("").starts_with("refused"))
    });
    assert!(
        matches!(reply, Some(MavMessage::STATUSTEXT(_))),
        "a foreign command was not refused: {reply:?}"
    );

    // An unsigned command from the ground station's own id is refused too.
    peer.send_with(
        255,
        &command(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, 2.0, 90.0, 0.0, 1.0, 0.0, 0.0],
        ),
        false,
    );
    let reply = peer.receive_until(Duration::from_secs(3), |m| {
        matches!(m, MavMessage::COMMAND_ACK(_))
            || matches!(m, MavMessage::STATUSTEXT(t) if t.text.to_str().unwrap_or("").contains("unsigned"))
    });
    assert!(
        matches!(reply, Some(MavMessage::STATUSTEXT(_))),
        "an unsigned command was not refused: {reply:?}"
    );

    // 3. Mission upload: two waypoints at 1 m depth, in the global frame.
    let origin = ipc_types::geo::Origin {
        latitude_deg: 35.1,
        longitude_deg: 129.1,
        altitude_m: 0.0,
    };
    let waypoints = [(20.0, 0.0), (20.0, 15.0)];
    peer.send(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: 2,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    }));
    for seq in 0..2u16 {
        let request = peer.receive_until(Duration::from_secs(3), |m| {
            matches!(m, MavMessage::MISSION_REQUEST_INT(_))
        });
        match request {
            Some(MavMessage::MISSION_REQUEST_INT(r)) => assert_eq!(r.seq, seq),
            other => panic!("no MISSION_REQUEST_INT {seq}: {other:?}"),
        }
        let (north, east) = waypoints[seq as usize];
        let (lat, lon) = origin.to_geodetic(north, east);
        #[allow(deprecated)]
        peer.send(&MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            param1: 0.0,
            param2: 3.0,
            param3: 0.0,
            param4: 0.0,
            x: (lat * 1e7).round() as i32,
            y: (lon * 1e7).round() as i32,
            z: -1.0,
            seq,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            target_system: 1,
            target_component: 1,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            current: u8::from(seq == 0),
            autocontinue: 1,
            ..Default::default()
        }));
    }
    let ack = peer.receive_until(Duration::from_secs(3), |m| {
        matches!(m, MavMessage::MISSION_ACK(_))
    });
    match ack {
        Some(MavMessage::MISSION_ACK(a)) => {
            assert_eq!(a.mavtype, MavMissionResult::MAV_MISSION_ACCEPTED)
        }
        other => panic!("no MISSION_ACK: {other:?}"),
    }
    // Read back.
    peer.send(&MavMessage::MISSION_REQUEST_LIST(
        MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            ..Default::default()
        },
    ));
    match peer.receive_until(Duration::from_secs(3), |m| {
        matches!(m, MavMessage::MISSION_COUNT(_))
    }) {
        Some(MavMessage::MISSION_COUNT(c)) => assert_eq!(c.count, 2),
        other => panic!("no MISSION_COUNT: {other:?}"),
    }

    // 4. Start it: acked, the heartbeat says mission (custom mode 4), both waypoints reached.
    peer.send(&command(MavCmd::MAV_CMD_MISSION_START, [0.0; 7]));
    match peer.receive_until(Duration::from_secs(3), |m| {
        matches!(m, MavMessage::COMMAND_ACK(_))
    }) {
        Some(MavMessage::COMMAND_ACK(a)) => {
            assert_eq!(a.command, MavCmd::MAV_CMD_MISSION_START);
            assert_eq!(a.result, MavResult::MAV_RESULT_ACCEPTED);
        }
        other => panic!("no COMMAND_ACK: {other:?}"),
    }
    assert!(
        peer.receive_until(Duration::from_secs(5), |m| matches!(m, MavMessage::HEARTBEAT(h) if h.custom_mode == 4 && h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)))
            .is_some(),
        "the vehicle did not switch to mission mode"
    );
    let mut reached = Vec::new();
    peer.receive_until(Duration::from_secs(120), |m| {
        if let MavMessage::MISSION_ITEM_REACHED(r) = m {
            reached.push(r.seq);
        }
        reached.len() == 2
    });
    assert_eq!(reached, [0, 1], "{}", stack.log());
    let near_last = peer.log.iter().rev().find_map(|(_, _, m)| match m {
        MavMessage::LOCAL_POSITION_NED(p) => Some(p.clone()),
        _ => None,
    });
    let p = near_last.unwrap();

    // MISSION_SET_CURRENT after the end: answered with MISSION_CURRENT, and the vehicle goes
    // on from there, back to waypoint 0 (reported reached again, as seq 0).
    // Deprecated in the dialect for MAV_CMD_DO_SET_MISSION_CURRENT, still what stations send.
    #[allow(deprecated)]
    let set_current = MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
        seq: 0,
        target_system: 1,
        target_component: 1,
    });
    peer.send(&set_current);
    assert!(
        peer.receive_until(Duration::from_secs(3), |m| matches!(
            m,
            MavMessage::MISSION_CURRENT(c) if c.seq == 0
        ))
        .is_some(),
        "no MISSION_CURRENT 0"
    );
    let again = peer.receive_until(Duration::from_secs(90), |m| {
        matches!(m, MavMessage::MISSION_ITEM_REACHED(_))
    });
    assert!(
        matches!(&again, Some(MavMessage::MISSION_ITEM_REACHED(r)) if r.seq == 0),
        "{again:?}\n{}",
        stack.log()
    );
    assert!(
        (p.x - 20.0).abs() < 6.0 && (p.y - 15.0).abs() < 6.0,
        "{p:?}"
    );

    // 5. Manual mode from a joystick: full ahead and full right rudder while the input comes,
    // then, when it stops, control's time-out stops the thruster and centres the rudder.
    peer.send(&command(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ));
    match peer.receive_until(Duration::from_secs(3), |m| {
        matches!(m, MavMessage::COMMAND_ACK(_))
    }) {
        Some(MavMessage::COMMAND_ACK(a)) => assert_eq!(a.result, MavResult::MAV_RESULT_ACCEPTED),
        other => panic!("no COMMAND_ACK: {other:?}"),
    }
    let stick = MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
        x: 1000,
        y: 0,
        z: 0,
        r: 1000,
        buttons: 0,
        target: 1,
        ..Default::default()
    });
    let throttle = |log: &[(Instant, MavHeader, MavMessage)], since: Instant| -> Vec<u16> {
        log.iter()
            .filter(|(t, _, _)| *t >= since)
            .filter_map(|(_, _, m)| match m {
                MavMessage::VFR_HUD(h) => Some(h.throttle),
                _ => None,
            })
            .collect()
    };
    let rudder = |log: &[(Instant, MavHeader, MavMessage)], since: Instant| -> Vec<f32> {
        log.iter()
            .filter(|(t, _, _)| *t >= since)
            .filter_map(|(_, _, m)| match m {
                MavMessage::NAMED_VALUE_FLOAT(v)
                    if v.name.to_str().unwrap_or("").trim_end_matches('\0') == "rudder_deg" =>
                {
                    Some(v.value)
                }
                _ => None,
            })
            .collect()
    };
    // The ground link's loop allocates nothing while the station's input streams in: its
    // health's heap allocations from 1 s into the input to its end.
    let mut healths = Healths::open(&domain);
    let mut allocs_from = None;
    let driving = Instant::now();
    while driving.elapsed() < Duration::from_secs(3) {
        peer.send(&stick);
        peer.receive_until(Duration::from_millis(50), |_| false);
        healths.poll();
        if allocs_from.is_none() && driving.elapsed() > Duration::from_secs(1) {
            allocs_from = healths.of("telemetry");
        }
    }
    let (from, to) = (
        allocs_from.expect("a telemetry health report"),
        healths.of("telemetry").unwrap(),
    );
    let cycles = to.figures.cycles - from.figures.cycles;
    let allocs = to
        .counter_per_cycle_since(&from, "heap_allocs")
        .expect("heap_allocs counted");
    assert!(
        cycles >= 25 && allocs < 0.05,
        "telemetry under joystick input: {allocs:.3} allocations per cycle over {cycles} cycles"
    );
    let late = driving + Duration::from_secs(2);
    assert!(
        throttle(&peer.log, late).iter().all(|&t| t >= 90),
        "throttle under the joystick: {:?}",
        throttle(&peer.log, late)
    );
    assert!(
        rudder(&peer.log, late).iter().all(|&r| r > 20.0),
        "rudder under the joystick: {:?}",
        rudder(&peer.log, late)
    );
    assert!(
        peer.log.iter().any(|(t, _, m)| *t >= driving
            && matches!(m, MavMessage::HEARTBEAT(h) if h.custom_mode == 1))
    );
    let released = Instant::now();
    peer.receive_until(Duration::from_secs(3), |_| false);
    let settled = released + Duration::from_millis(2000);
    assert!(
        !throttle(&peer.log, settled).is_empty()
            && throttle(&peer.log, settled).iter().all(|&t| t == 0),
        "throttle after the joystick stopped: {:?}",
        throttle(&peer.log, released)
    );
    assert!(
        rudder(&peer.log, settled).iter().all(|&r| r.abs() < 5.0),
        "rudder after the joystick stopped: {:?}",
        rudder(&peer.log, released)
    );
    assert!(
        stack.log().contains("manual input timed out"),
        "{}",
        stack.log()
    );

    // 6. An unsupported command is answered, a mode change is acked, an abort surfaces it.
    peer.send(&command(MavCmd::MAV_CMD_DO_SET_SERVO, [0.0; 7]));
    match peer.receive_until(Duration::from_secs(3), |m| {
        matches!(m, MavMessage::COMMAND_ACK(_))
    }) {
        Some(MavMessage::COMMAND_ACK(a)) => assert_eq!(a.result, MavResult::MAV_RESULT_UNSUPPORTED),
        other => panic!("no COMMAND_ACK: {other:?}"),
    }
    peer.send(&command(
        MavCmd::MAV_CMD_DO_FLIGHTTERMINATION,
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ));
    match peer.receive_until(Duration::from_secs(3), |m| {
        matches!(m, MavMessage::COMMAND_ACK(_))
    }) {
        Some(MavMessage::COMMAND_ACK(a)) => assert_eq!(a.result, MavResult::MAV_RESULT_ACCEPTED),
        other => panic!("no COMMAND_ACK: {other:?}"),
    }
    assert!(
        peer.receive_until(Duration::from_secs(5), |m| matches!(m, MavMessage::HEARTBEAT(h) if h.system_status == MavState::MAV_STATE_EMERGENCY))
            .is_some(),
        "the abort did not show in the heartbeat"
    );
    assert_eq!(peer.unsigned, 0, "the vehicle sent unsigned frames");

    // 7. The same link on the RF modem (a pty): telemetry out, a signed command in and acked.
    let heard = parse_stream(&modem.read_for(Duration::from_secs(3)));
    let count = |name: &str| heard.iter().filter(|m| m.message_name() == name).count();
    assert!(
        count("HEARTBEAT") >= 2,
        "{} messages on the modem",
        heard.len()
    );
    assert!(
        count("ATTITUDE") >= 20,
        "{} ATTITUDE on the modem",
        count("ATTITUDE")
    );
    let mut bytes = Vec::new();
    let header = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    mavlink::write_v2_msg_signed(
        &mut bytes,
        header,
        &command(MavCmd::MAV_CMD_DO_SET_SERVO, [0.0; 7]),
        Some(&peer.signing),
    )
    .unwrap();
    modem.write(&bytes);
    let replies = parse_stream(&modem.read_for(Duration::from_secs(2)));
    assert!(
        replies.iter().any(|m| matches!(m, MavMessage::COMMAND_ACK(a)
            if a.command == MavCmd::MAV_CMD_DO_SET_SERVO && a.result == MavResult::MAV_RESULT_UNSUPPORTED)),
        "no COMMAND_ACK on the modem ({} messages)",
        replies.len()
    );
    let refused = stack
        .log()
        .lines()
        .filter(|l| l.contains("refused") && l.contains("telemetry"))
        .count();
    assert!(refused >= 2, "the refusal was not logged:\n{}", stack.log());
}

/// Every PARAM_VALUE in `peer`'s log, by name: (value, index, count).
fn param_values(peer: &Peer) -> BTreeMap<String, (f32, u16, u16)> {
    peer.log
        .iter()
        .filter_map(|(_, _, m)| match m {
            MavMessage::PARAM_VALUE(v) => Some((
                v.param_id
                    .to_str()
                    .unwrap_or("")
                    .trim_end_matches('\0')
                    .to_owned(),
                (v.param_value, v.param_index, v.param_count),
            )),
            _ => None,
        })
        .collect()
}

fn param_set(id: &str, value: f32) -> MavMessage {
    MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: value,
        target_system: 1,
        target_component: 1,
        param_id: id.into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    })
}

/// Sends a PARAM_SET and returns the PARAM_VALUE that answers it, and the STATUSTEXTs
/// received meanwhile.
fn set_param(peer: &mut Peer, id: &str, value: f32) -> (Option<f32>, Vec<String>) {
    peer.log.clear();
    peer.send(&param_set(id, value));
    let answer = peer.receive_until(Duration::from_secs(5), |m| {
        matches!(m, MavMessage::PARAM_VALUE(v) if v.param_id.to_str().unwrap_or("").trim_end_matches('\0') == id)
    });
    // A refusal's STATUSTEXT goes out in the same cycle as the PARAM_VALUE.
    peer.receive_until(Duration::from_millis(300), |_| false);
    let texts = peer
        .log
        .iter()
        .filter_map(|(_, _, m)| match m {
            MavMessage::STATUSTEXT(t) => Some(t.text.to_str().unwrap_or("").to_owned()),
            _ => None,
        })
        .collect();
    let value = match answer {
        Some(MavMessage::PARAM_VALUE(v)) => Some(v.param_value),
        _ => None,
    };
    (value, texts)
}

fn read_param(peer: &mut Peer, id: &str) -> Option<f32> {
    peer.send(&MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: 1,
        target_component: 1,
        param_id: id.into(),
    }));
    match peer.receive_until(Duration::from_secs(5), |m| {
        matches!(m, MavMessage::PARAM_VALUE(v) if v.param_id.to_str().unwrap_or("").trim_end_matches('\0') == id)
    }) {
        Some(MavMessage::PARAM_VALUE(v)) => Some(v.param_value),
        _ => None,
    }
}

#[test]
fn a_ground_station_tunes_parameters_live_and_they_outlive_a_restart() {
    let (mut peer, _modem, stack) = linked_stack("params");
    let domain = stack.domain.clone();
    assert!(
        peer.receive_until(Duration::from_secs(10), |m| matches!(
            m,
            MavMessage::HEARTBEAT(_)
        ))
        .is_some()
    );

    // 1. The whole list: control's and the estimator's parameters, indexed 0..count.
    peer.drain();
    peer.log.clear();
    peer.send(&MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
    }));
    let mut expected = usize::MAX;
    peer.receive_until(Duration::from_secs(10), |m| {
        if let MavMessage::PARAM_VALUE(v) = m {
            expected = v.param_count as usize;
        }
        false
    });
    let list = param_values(&peer);
    assert_eq!(list.len(), expected, "{list:?}");
    assert_eq!(
        expected, 34,
        "26 control + 8 estimator parameters: {list:?}"
    );
    let mut indices: Vec<u16> = list.values().map(|v| v.1).collect();
    indices.sort_unstable();
    assert_eq!(indices, (0..34).collect::<Vec<u16>>());
    assert_eq!(list["STR_ETA"].1, 0, "control's table comes first");
    assert!((list["STR_RUDDER_MAX"].0 - std::f32::consts::FRAC_PI_6).abs() < 1e-6);
    assert_eq!(list["NAV_USE_DVL"].0, 1.0);

    // 2. A change applies at once: heading hold 90° off the current heading saturates the
    // rudder at the new 0.3 rad limit instead of π/6.
    let (value, texts) = set_param(&mut peer, "STR_RUDDER_MAX", 0.3);
    assert_eq!(value, Some(0.3), "{texts:?}\n{}", stack.log());
    let nav = stack.echo("nav/state", 1, 5.0);
    let heading_deg = nav[0]["euler_rad"][2].as_f64().unwrap().to_degrees();
    stack.command(&[
        "mode",
        "heading-hold",
        "--heading-deg",
        &format!("{}", heading_deg + 90.0),
        "--depth-m",
        "0",
        "--speed-mps",
        "1",
    ]);
    let mut rudders = Vec::new();
    let start = Instant::now();
    while rudders.len() < 20 && start.elapsed() < Duration::from_secs(10) {
        for setpoint in stack.echo("control/setpoint", 10, 2.0) {
            if setpoint["mode"] == "HeadingHold" {
                rudders.push(setpoint["rudder_rad"].as_f64().unwrap());
            }
        }
    }
    assert!(
        rudders.len() >= 10,
        "no heading-hold setpoints: {rudders:?}"
    );
    let largest = rudders.iter().fold(0.0f64, |m, r| m.max(r.abs()));
    assert!(
        (largest - 0.3).abs() < 1e-3,
        "the rudder is not held at the new 0.3 rad limit: {rudders:?}"
    );

    // 3. Refused changes come back with the value in force and a STATUSTEXT saying why.
    let (value, texts) = set_param(&mut peer, "STR_RUDDER_MAX", 5.0);
    assert_eq!(value, Some(0.3));
    assert!(
        texts.iter().any(|t| t.contains("STR_RUDDER_MAX: outside")),
        "{texts:?}"
    );
    // In range, but the safe mass position (−0.1 m) would fall outside a 0.05 m stroke.
    let (value, texts) = set_param(&mut peer, "DIV_MASS_MAX", 0.05);
    assert_eq!(value, Some(0.1));
    assert!(
        texts.iter().any(|t| t.contains("config check")),
        "{texts:?}"
    );
    // Not signed, or not from the ground station: not obeyed at all.
    peer.log.clear();
    peer.send_with(255, &param_set("STR_ETA", 1.0), false);
    peer.send_as(42, &param_set("STR_ETA", 1.0));
    peer.receive_until(Duration::from_secs(2), |_| false);
    assert!(!param_values(&peer).contains_key("STR_ETA"));
    assert_eq!(read_param(&mut peer, "STR_ETA"), Some(0.5));

    // 4. Navigation aid selection goes to the estimator.
    let (value, texts) = set_param(&mut peer, "NAV_USE_DVL", 0.0);
    assert_eq!(value, Some(0.0), "{texts:?}");

    // A change from a shell (`auv param set`) reaches the ground station as a PARAM_VALUE; a
    // refused one fails with the reason.
    let auv_param = |args: &[&str]| {
        std::process::Command::new(auv_tests::bin("auv"))
            .arg("param")
            .args(args)
            .args(["--domain", &domain])
            .output()
            .unwrap()
    };
    peer.log.clear();
    let set = auv_param(&["set", "STR_ETA", "0.7"]);
    assert!(set.status.success(), "{set:?}");
    assert!(String::from_utf8_lossy(&set.stdout).contains("STR_ETA = 0.7"));
    let pushed = peer.receive_until(Duration::from_secs(3), |m| {
        matches!(m, MavMessage::PARAM_VALUE(v) if v.param_id.to_str().unwrap_or("").trim_end_matches('\0') == "STR_ETA")
    });
    assert!(
        matches!(&pushed, Some(MavMessage::PARAM_VALUE(v)) if (v.param_value - 0.7).abs() < 1e-6),
        "{pushed:?}"
    );
    let refused = auv_param(&["set", "STR_ETA", "99"]);
    assert!(!refused.status.success());
    assert!(
        String::from_utf8_lossy(&refused.stderr).contains("outside [0, 5]"),
        "{refused:?}"
    );
    let list = auv_param(&["list", "STR_"]);
    let list = String::from_utf8_lossy(&list.stdout);
    assert!(
        list.lines()
            .any(|l| l.contains("STR_ETA") && l.contains("0.7*")),
        "{list}"
    );

    // 5. Saved: the state folder holds the changes, and a restarted control starts with them.
    let state = auv_tests::state_dir(&domain);
    let saved_in = |file: &str, line: &str| {
        auv_tests::wait_until(Duration::from_secs(5), || {
            std::fs::read_to_string(state.join(file)).is_ok_and(|t| t.contains(line))
        })
    };
    assert!(saved_in("control.params.toml", "STR_RUDDER_MAX = 0.3"));
    assert!(saved_in("estimator.params.toml", "NAV_USE_DVL = 0.0"));
    restart_control(&stack);
    let tables = stack.echo("param/table", 4, 5.0);
    let restarted = tables
        .iter()
        .find(|t| t["owner"] == "control")
        .unwrap_or_else(|| panic!("no table from control after the restart: {tables:?}"));
    let rudder = restarted["entries"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["id"] == "STR_RUDDER_MAX")
        .unwrap()
        .clone();
    assert_eq!(rudder["value"].as_f64(), Some(0.3), "{rudder}");
    assert!((rudder["config_value"].as_f64().unwrap() - std::f64::consts::FRAC_PI_6).abs() < 1e-12);
    // A ground station retries a read that went unanswered (MAVLink's parameter protocol does):
    // one full-suite run had the first read after the restart unanswered within its 5 s.
    let mut value = None;
    auv_tests::wait_until(Duration::from_secs(20), || {
        value = read_param(&mut peer, "STR_RUDDER_MAX");
        value.is_some()
    });
    assert_eq!(value, Some(0.3));

    // 6. Latched state reaches a control restarted after it was set. A mission uploaded, then
    // control killed: once the new control is ready, MISSION_START is refused until it holds
    // the plan (never acknowledged for nothing), and then the mission flies.
    peer.drain();
    let mission_id = upload_mission(&mut peer, &[(30.0, 0.0)]);
    restart_control(&stack);
    let started = wait_for_ack(
        &mut peer,
        &command(MavCmd::MAV_CMD_MISSION_START, [0.0; 7]),
        Duration::from_secs(20),
    );
    assert_eq!(
        started.last().copied(),
        Some(MavResult::MAV_RESULT_ACCEPTED),
        "MISSION_START after control's restart: {started:?}\n{}",
        stack.log()
    );
    assert!(
        started[..started.len() - 1]
            .iter()
            .all(|&r| r == MavResult::MAV_RESULT_TEMPORARILY_REJECTED),
        "{started:?}"
    );
    let flying = peer
        .receive_until(
            Duration::from_secs(10),
            |m| matches!(m, MavMessage::VFR_HUD(h) if h.throttle > 0),
        )
        .is_some()
        && peer
            .receive_until(
                Duration::from_secs(5),
                |m| matches!(m, MavMessage::HEARTBEAT(h) if h.custom_mode == 4),
            )
            .is_some();
    let last = |name: &str| {
        peer.log
            .iter()
            .rev()
            .find(|(_, _, m)| m.message_name() == name)
            .map(|(_, _, m)| format!("{m:?}"))
    };
    assert!(
        flying,
        "the mission {mission_id:08x} does not fly after control's restart: {:?} {:?} {:?}",
        last("HEARTBEAT"),
        last("VFR_HUD"),
        stack.echo("control/setpoint", 1, 2.0)
    );

    // Control hung (stopped; the launcher replaces it after its heartbeat time-out): a mode
    // command sent while control is silent cannot be obeyed, so it is refused as
    // TEMPORARILY_REJECTED, not acknowledged; once the new control runs it is accepted.
    let mut stopper = stack.inject_in_background(&["stop", "control", "--for", "2s"]);
    std::thread::sleep(Duration::from_millis(500));
    let depth_hold = command(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, 3.0, 0.0, 1.0, 0.0, 0.0, 0.0],
    );
    // On a loaded machine the tool may stop control later than 500 ms after its start: until
    // then the command is accepted, so it is sent again (for at most 1 s) until it is not.
    let mut while_hung = wait_for_ack(&mut peer, &depth_hold, Duration::from_millis(200));
    let retry_until = std::time::Instant::now() + Duration::from_secs(1);
    while while_hung == [MavResult::MAV_RESULT_ACCEPTED] && std::time::Instant::now() < retry_until
    {
        std::thread::sleep(Duration::from_millis(100));
        while_hung = wait_for_ack(&mut peer, &depth_hold, Duration::from_millis(200));
    }
    assert_eq!(
        while_hung,
        [MavResult::MAV_RESULT_TEMPORARILY_REJECTED],
        "DO_SET_MODE while control is stopped\n{}",
        stack.log()
    );
    assert!(stopper.wait().unwrap().success());
    let back = wait_for_ack(&mut peer, &depth_hold, Duration::from_secs(20));
    assert_eq!(
        back.last().copied(),
        Some(MavResult::MAV_RESULT_ACCEPTED),
        "DO_SET_MODE once control is back: {back:?}\n{}",
        stack.log()
    );

    // Terminated, then control killed: the new control gets the latched abort, and neither
    // the ground station nor the bus can send the vehicle on a mission.
    let terminated = wait_for_ack(
        &mut peer,
        &command(
            MavCmd::MAV_CMD_DO_FLIGHTTERMINATION,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        Duration::from_secs(5),
    );
    assert_eq!(terminated, [MavResult::MAV_RESULT_ACCEPTED]);
    restart_control(&stack);
    let start = wait_for_ack(
        &mut peer,
        &command(MavCmd::MAV_CMD_MISSION_START, [0.0; 7]),
        Duration::from_secs(5),
    );
    assert_eq!(
        start,
        [MavResult::MAV_RESULT_DENIED],
        "MISSION_START after the abort"
    );
    let mission_mode = wait_for_ack(
        &mut peer,
        &command(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        Duration::from_secs(5),
    );
    assert_eq!(
        mission_mode,
        [MavResult::MAV_RESULT_DENIED],
        "DO_SET_MODE mission after the abort"
    );
    stack.command(&["mode", "mission"]);
    let since = Instant::now();
    peer.receive_until(Duration::from_secs(4), |_| false);
    let after: Vec<_> = peer.log.iter().filter(|(t, _, _)| *t >= since).collect();
    assert!(
        after
            .iter()
            .any(|(_, _, m)| matches!(m, MavMessage::HEARTBEAT(_))),
        "no heartbeat after the abort"
    );
    for (_, _, message) in &after {
        match message {
            MavMessage::HEARTBEAT(h) => assert_eq!(
                (h.custom_mode, h.system_status),
                (6, MavState::MAV_STATE_EMERGENCY),
                "the restarted control left the abort:\n{}",
                stack.log()
            ),
            MavMessage::VFR_HUD(h) => assert_eq!(h.throttle, 0, "thrust after the abort"),
            _ => {}
        }
    }

    // 7. A flood from eight other addresses (unsigned heartbeats and garbage as fast as the
    // test can send for 3 s): none of them gets telemetry, and the real ground station keeps
    // its heartbeats and attitude.
    let vehicle = peer.vehicle.expect("heard from the vehicle");
    let fakes: Vec<UdpSocket> = (0..8)
        .map(|_| {
            let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
            socket.set_nonblocking(true).unwrap();
            socket
        })
        .collect();
    let mut unsigned_heartbeat = Vec::new();
    mavlink::write_v2_msg(
        &mut unsigned_heartbeat,
        MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        },
        &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
    )
    .unwrap();
    let garbage = [0xFDu8; 280];
    peer.drain();
    peer.log.clear();
    let flood = std::thread::spawn(move || {
        let start = Instant::now();
        let mut sent = 0u64;
        while start.elapsed() < Duration::from_secs(3) {
            for fake in &fakes {
                sent += u64::from(fake.send_to(&unsigned_heartbeat, vehicle).is_ok());
                sent += u64::from(fake.send_to(&garbage, vehicle).is_ok());
            }
        }
        (fakes, sent)
    });
    peer.receive_until(Duration::from_secs(3), |_| false);
    let (fakes, sent) = flood.join().unwrap();
    peer.receive_until(Duration::from_millis(500), |_| false);
    let heartbeats = peer
        .log
        .iter()
        .filter(|(_, _, m)| matches!(m, MavMessage::HEARTBEAT(_)))
        .count();
    let attitudes = peer
        .log
        .iter()
        .filter(|(_, _, m)| matches!(m, MavMessage::ATTITUDE(_)))
        .count();
    assert!(
        heartbeats >= 2 && attitudes >= 15,
        "under a flood of {sent} datagrams in 3.5 s the station got {heartbeats} heartbeats and {attitudes} ATTITUDE"
    );
    let mut buf = [0u8; 2048];
    let leaked: usize = fakes
        .iter()
        .map(|fake| std::iter::from_fn(|| fake.recv_from(&mut buf).ok()).count())
        .sum();
    assert_eq!(leaked, 0, "unsigned peers were sent telemetry");
}

/// Uploads a mission of waypoints (north, east) at 1 m depth in the global frame; returns its
/// id (the MISSION_ACK's opaque_id).
fn upload_mission(peer: &mut Peer, waypoints: &[(f64, f64)]) -> u32 {
    let origin = ipc_types::geo::Origin {
        latitude_deg: 35.1,
        longitude_deg: 129.1,
        altitude_m: 0.0,
    };
    peer.send(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: waypoints.len() as u16,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    }));
    for (seq, &(north, east)) in waypoints.iter().enumerate() {
        let seq = seq as u16;
        match peer.receive_until(Duration::from_secs(3), |m| {
            matches!(m, MavMessage::MISSION_REQUEST_INT(_))
        }) {
            Some(MavMessage::MISSION_REQUEST_INT(r)) => assert_eq!(r.seq, seq),
            other => panic!("no MISSION_REQUEST_INT {seq}: {other:?}"),
        }
        let (lat, lon) = origin.to_geodetic(north, east);
        // The frame stock ground stations send (deprecated in the dialect, still in use).
        #[allow(deprecated)]
        let frame = MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT;
        peer.send(&MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            param2: 3.0,
            x: (lat * 1e7).round() as i32,
            y: (lon * 1e7).round() as i32,
            z: -1.0,
            seq,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            target_system: 1,
            target_component: 1,
            frame,
            current: u8::from(seq == 0),
            autocontinue: 1,
            ..Default::default()
        }));
    }
    match peer.receive_until(Duration::from_secs(3), |m| {
        matches!(m, MavMessage::MISSION_ACK(_))
    }) {
        Some(MavMessage::MISSION_ACK(a)) => {
            assert_eq!(a.mavtype, MavMissionResult::MAV_MISSION_ACCEPTED);
            assert_ne!(a.opaque_id, 0, "an accepted upload has an id");
            a.opaque_id
        }
        other => panic!("no MISSION_ACK: {other:?}"),
    }
}

/// Sends `message` (a COMMAND_LONG) once a second until it is acknowledged with anything but
/// TEMPORARILY_REJECTED, or `timeout`; returns every result received, in order.
fn wait_for_ack(peer: &mut Peer, message: &MavMessage, timeout: Duration) -> Vec<MavResult> {
    let MavMessage::COMMAND_LONG(sent) = message else {
        panic!("not a COMMAND_LONG: {message:?}")
    };
    let start = Instant::now();
    let mut results = Vec::new();
    while start.elapsed() < timeout {
        peer.send(message);
        if let Some(MavMessage::COMMAND_ACK(a)) = peer.receive_until(
            Duration::from_secs(1),
            |m| matches!(m, MavMessage::COMMAND_ACK(a) if a.command == sent.command),
        ) {
            results.push(a.result);
            if a.result != MavResult::MAV_RESULT_TEMPORARILY_REJECTED {
                break;
            }
            std::thread::sleep(Duration::from_millis(500));
        }
    }
    results
}

/// Kills control and waits until its successor reports ready.
fn restart_control(stack: &Stack) {
    let old_pid = stack.service("control").unwrap()["pid"].as_u64().unwrap();
    stack.inject(&["kill", "control"]);
    assert!(
        auv_tests::wait_until(Duration::from_secs(30), || {
            stack
                .service("control")
                .is_some_and(|row| row["state"] == "ready" && row["pid"].as_u64() != Some(old_pid))
        }),
        "control was not restarted:\n{}",
        stack.log()
    );
}
