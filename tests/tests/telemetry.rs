//! The ground link against a MAVLink peer in the test (the `mavlink` crate on the other end,
//! over real UDP): telemetry at its rates, a mission upload the vehicle then flies, commands
//! and their acks, and a command from a foreign system refused.

use auv_tests::{Stack, unique_domain, workspace_root};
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
        // SAFETY: ttyname on the slave descriptor just opened; the result is copied at once.
        let path = unsafe { std::ffi::CStr::from_ptr(libc::ttyname(slave)) }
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
    let mut config =
        std::fs::read_to_string(workspace_root().join("configs/telemetry.toml")).unwrap();
    config += &format!(
        "\n[signing]\nkey_file = \"{}\"\n\n[serial]\npath = \"{serial}\"\nbaud = 57600\n",
        key_file.display()
    );
    std::fs::write(&telemetry, config).unwrap();
    let text = std::fs::read_to_string(workspace_root().join("configs/sim.toml")).unwrap();
    let from = r#"args = ["--config", "configs/telemetry.toml"]"#;
    assert!(text.contains(from));
    text.replace(
        from,
        &format!(
            r#"args = ["--config", "{}", "--udp-remote", "127.0.0.1:{port}"]"#,
            telemetry.display()
        ),
    )
}

#[test]
fn a_ground_station_sees_the_vehicle_uploads_a_mission_it_flies_and_commands_it() {
    let mut peer = Peer::new();
    let domain = unique_domain("telemetry");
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
    let driving = Instant::now();
    while driving.elapsed() < Duration::from_secs(3) {
        peer.send(&stick);
        peer.receive_until(Duration::from_millis(50), |_| false);
    }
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
