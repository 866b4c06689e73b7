//! `auv-telemetry`: the vehicle's MAVLink 2 ground link over UDP. See `auv_telemetry` and
//! docs/telemetry.md.

use anyhow::Context;
use auv_runtime::{CommonArgs, Service, monotonic_ns};
use auv_serial::{ReadOutcome, SerialLink, WriteOutcome};
use auv_telemetry::config::TelemetryConfig;
use auv_telemetry::frames::{self, FrameReader};
use auv_telemetry::inbound::{Action, CONTROL_SILENCE_NS, GroundLink, message_name};
use auv_telemetry::link::UdpLink;
use auv_telemetry::outbound::{self, VehicleView};
use auv_telemetry::signing::{ReplayState, SignatureCheck, StateFile, Verdict};
use clap::Parser;
use ipc_types::geo::Origin;
use ipc_types::topics::{
    ABORT, ACTUATORS, COMMAND, FAULT_INJECTED, MASS_SHIFTER, MISSION_PLAN, NAV_STATE, PARAM_SET,
    PARAM_TABLE, SETPOINT, STACK_STATUS,
};
use mavlink::dialects::common::{MavMessage, MavSeverity};
use mavlink::{MavHeader, SigningConfig, SigningData};
use std::net::SocketAddr;
use std::path::PathBuf;
use tracing::{info, warn};

/// Counts heap allocations: `heap_allocs` in this service's health (`auv-bench e2e`).
#[global_allocator]
static ALLOCATOR: auv_runtime::alloc::CountingAllocator = auv_runtime::alloc::CountingAllocator;

#[derive(Debug, Parser)]
#[command(version, about = "MAVLink 2 ground link of the AUV")]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    #[arg(long, default_value = "configs/telemetry.toml")]
    config: PathBuf,
    /// Overrides `udp.bind`.
    #[arg(long)]
    udp_bind: Option<SocketAddr>,
    /// Overrides `udp.remote`.
    #[arg(long)]
    udp_remote: Option<SocketAddr>,
    /// Where the signing replay state is kept across restarts (the launcher passes the
    /// domain's state folder); without it the state lives in memory only.
    #[arg(long)]
    state_dir: Option<PathBuf>,
    /// The operating limits every command and mission is checked against.
    #[arg(long, default_value = auv_runtime::limits::DEFAULT_LIMITS_FILE)]
    limits: PathBuf,
}

/// Datagrams read in one cycle at most (and frames handled): a flood waits in the socket's
/// buffer, and the cycle still sends its telemetry and heartbeat on time.
const DATAGRAMS_PER_CYCLE: usize = 64;
const FRAMES_PER_CYCLE: usize = 256;

/// The signature check, with its replay state loaded from `state_dir` (a state file that
/// cannot be read is moved aside, kept for a look, and the check starts empty: degraded, with
/// `note` saying so).
fn signature_check(
    key: [u8; 32],
    new_stream_window_s: f64,
    state_dir: Option<&std::path::Path>,
    note: &mut Option<String>,
) -> anyhow::Result<SignatureCheck> {
    let Some(dir) = state_dir else {
        warn!(
            "no --state-dir: the signing replay state lives in memory only (captures replay after a restart)"
        );
        *note = Some("signing replay state in memory only (no --state-dir)".into());
        return Ok(SignatureCheck::new(
            key,
            ReplayState::default(),
            new_stream_window_s,
            None,
        ));
    };
    let file = StateFile::in_dir(dir)
        .with_context(|| format!("cannot create the state folder {}", dir.display()))?;
    let state = match file.load() {
        Ok(state) => {
            info!(path = %file.path().display(), streams = state.streams().len(), "signing replay state loaded");
            state
        }
        Err(error) => {
            let aside = file.path().with_extension(format!(
                "signing-state.corrupt-{}",
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.as_secs())
            ));
            let moved = std::fs::rename(file.path(), &aside).is_ok();
            warn!(%error, moved_to = %aside.display(), moved, "signing replay state unreadable: starting empty");
            *note = Some(format!(
                "signing replay state unreadable ({}): started empty",
                if moved { "moved aside" } else { "kept" }
            ));
            ReplayState::default()
        }
    };
    Ok(SignatureCheck::new(
        key,
        state,
        new_stream_window_s,
        Some(file),
    ))
}

/// When each stream is next due.
struct Schedule {
    period_ns: u64,
    next_ns: u64,
}

impl Schedule {
    fn new(rate_hz: f64, now_ns: u64) -> Self {
        let period_ns = if rate_hz > 0.0 {
            (1e9 / rate_hz) as u64
        } else {
            u64::MAX
        };
        Self {
            period_ns,
            next_ns: now_ns,
        }
    }

    fn due(&mut self, now_ns: u64) -> bool {
        if self.period_ns == u64::MAX || now_ns < self.next_ns {
            return false;
        }
        self.next_ns = (self.next_ns + self.period_ns).max(now_ns);
        true
    }
}

struct Sender {
    link: UdpLink,
    /// The RF modem, when configured.
    serial: Option<SerialLink>,
    header: MavHeader,
    buffer: Vec<u8>,
    signing: Option<SigningData>,
    serial_dropped: u64,
}

impl Sender {
    fn send(&mut self, message: &MavMessage, now_ns: u64) {
        self.buffer.clear();
        if frames::encode(
            &mut self.buffer,
            self.header,
            message,
            self.signing.as_ref(),
        ) {
            self.link.send(&self.buffer, now_ns);
            if let Some(serial) = &mut self.serial
                && serial.is_open()
                && let WriteOutcome::Dropped(n) = serial.write(&self.buffer, now_ns)
            {
                // A modem that cannot keep up drops whole messages' worth, not the link.
                self.serial_dropped += n as u64;
            }
        }
        self.header.sequence = self.header.sequence.wrapping_add(1);
    }
}

auv_runtime::counters! {
    /// The ground link's health counters.
    enum LinkCounter {
        RxFrames = "rx_frames",
        RxUnknown = "rx_unknown",
        Refused = "refused",
        Commands = "commands",
        Missions = "missions",
        ParamSets = "param_sets",
        TxDatagrams = "tx_datagrams",
        TxErr = "tx_err",
        SerialDrop = "serial_drop",
        RxBadSignature = "rx_bad_signature",
        RxReplayed = "rx_replayed",
        StateSaveErr = "state_save_err",
    }
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    Service::start("auv-telemetry", &args.common)?.run_main(|service| run(service, &args))
}

fn run(service: &mut Service, args: &Args) -> anyhow::Result<()> {
    let config = TelemetryConfig::load(&args.config)?;
    let limits = auv_runtime::limits::load(&args.limits)?;
    let bind = args.udp_bind.unwrap_or(config.udp.bind);
    let remote = args.udp_remote.unwrap_or(config.udp.remote);
    let link = UdpLink::open(bind, remote)
        .with_context(|| format!("cannot open the UDP link on {bind}"))?;
    info!(bind = %link.local_addr()?, %remote, system_id = config.system_id, "ground link up");
    let origin = Origin {
        latitude_deg: config.origin.latitude_deg,
        longitude_deg: config.origin.longitude_deg,
        altitude_m: config.origin.altitude_m,
    };
    let mut ground = GroundLink::new(
        config.system_id,
        config.component_id,
        config.gcs_system_id,
        origin,
        config.mission,
    );
    ground.manual = config.manual;
    ground.max_thrust_n = config.max_thrust_n;
    ground.gcs_link = config.gcs_link;
    ground.limits = limits;
    // What `auv status` shows beside the state: the standing warning of an unsigned link, or
    // what went wrong with the signing state.
    let mut standing_note: Option<String> = None;
    let (signing, mut check) = match &config.signing {
        Some(settings) => {
            let key = settings
                .key()
                .map_err(|e| anyhow::anyhow!("{}: signing.key_file: {e}", args.config.display()))?;
            ground.require_signature = true;
            info!(
                link_id = settings.link_id,
                "MAVLink 2 signing: telemetry signed, only signed commands and requests obeyed"
            );
            let check = signature_check(
                key,
                settings.new_stream_window_s,
                args.state_dir.as_deref(),
                &mut standing_note,
            )?;
            (
                Some(SigningData::from_config(SigningConfig::new(
                    key,
                    settings.link_id,
                    true,
                    false,
                ))),
                Some(check),
            )
        }
        None => {
            warn!("{}", TelemetryConfig::INSECURE_NOTE);
            standing_note = Some(TelemetryConfig::INSECURE_NOTE.to_owned());
            (None, None)
        }
    };
    let mut sender = Sender {
        link,
        header: MavHeader {
            system_id: u32::from(config.system_id),
            component_id: config.component_id,
            sequence: 0,
        },
        buffer: Vec::with_capacity(300),
        signing,
        serial: config.serial.clone().map(SerialLink::new),
        serial_dropped: 0,
    };
    if let Some(serial) = &config.serial {
        info!(port = %serial.path, baud = serial.baud, "serial link configured");
    }
    // The link's frames, and the cycle's frames and actions: kept, so that the loop allocates
    // nothing while a ground station sends its heartbeat and joystick input.
    let mut udp_frames = FrameReader::default();
    let mut serial_frames = FrameReader::default();
    let mut arrived = Vec::with_capacity(64);
    let mut handled = Vec::with_capacity(16);
    let mut actions = Vec::with_capacity(64);
    // Reads and datagrams of at most what a frame reader takes in one push, so none is cut.
    const SERIAL_READ_BYTES: usize = 1024;
    const _: () = assert!(SERIAL_READ_BYTES <= frames::FEED_BYTES);
    let mut serial_bytes = vec![0u8; SERIAL_READ_BYTES];

    let bus = service.bus();
    let navs = bus.subscriber(NAV_STATE)?;
    let setpoints = bus.subscriber(SETPOINT)?;
    let actuators = bus.subscriber(ACTUATORS)?;
    let masses = bus.subscriber(MASS_SHIFTER)?;
    let statuses = bus.subscriber(STACK_STATUS)?;
    let aborts = bus.subscriber(ABORT)?;
    let plans = bus.subscriber(MISSION_PLAN)?;
    let faults = bus.subscriber(FAULT_INJECTED)?;
    let mut commands_out = bus.publisher(COMMAND)?;
    let mut aborts_out = bus.publisher(ABORT)?;
    let mut plans_out = bus.publisher(MISSION_PLAN)?;
    let param_tables = bus.subscriber(PARAM_TABLE)?;
    let mut param_sets_out = bus.publisher(PARAM_SET)?;

    let counters = service.counters::<LinkCounter>();
    let received = counters[LinkCounter::RxFrames];
    let unknown = counters[LinkCounter::RxUnknown];
    let refused = counters[LinkCounter::Refused];
    let commands = counters[LinkCounter::Commands];
    let missions = counters[LinkCounter::Missions];
    let param_sets = counters[LinkCounter::ParamSets];
    let sent = counters[LinkCounter::TxDatagrams];
    let send_errors = counters[LinkCounter::TxErr];
    let serial_dropped = counters[LinkCounter::SerialDrop];
    let bad_signatures = counters[LinkCounter::RxBadSignature];
    let replayed = counters[LinkCounter::RxReplayed];
    let state_save_errors = counters[LinkCounter::StateSaveErr];
    let rates = config.rates_hz.clone();
    let now = monotonic_ns();
    let mut heartbeat = Schedule::new(rates.heartbeat, now);
    let mut sys_status = Schedule::new(rates.sys_status, now);
    let mut attitude = Schedule::new(rates.attitude, now);
    let mut position = Schedule::new(rates.position, now);
    let mut vfr_hud = Schedule::new(rates.vfr_hud, now);
    let mut named_values = Schedule::new(rates.named_values, now);
    let mut mission_current = Schedule::new(rates.mission_current, now);
    let mut view = VehicleView::default();
    let mut datagram = vec![0u8; frames::FEED_BYTES];
    let mut last_reached = 0u32;
    let mut last_index = 0u32;
    let mut last_setpoint_ns: Option<u64> = None;
    let max_thrust_n = config.max_thrust_n;
    let period_ns = service.period_ns(20_000_000);
    let deadline_ns = service.deadline_ns(100_000_000);

    service.run_periodic(period_ns, deadline_ns, |cycle| {
        let now = cycle.now_ns;
        // 0. The latched topics this link sets (the plan, the abort) reach a subscriber that
        // connected after they were published (control restarted after an upload) only when
        // the publisher looks for new connections.
        let _ = plans_out.update_connections();
        let _ = aborts_out.update_connections();
        // 1. The bus.
        if let Ok(Some(nav)) = navs.latest() {
            view.nav = Some(nav);
        }
        if let Ok(Some(setpoint)) = setpoints.latest() {
            if setpoint.waypoints_reached > last_reached && setpoint.waypoints_total > 0 {
                // The waypoints reached are the ones from the previous current one on (not
                // the count: MISSION_SET_CURRENT may have skipped some).
                let newly = setpoint.waypoints_reached - last_reached;
                for seq in last_index..last_index + newly {
                    sender.send(
                        &MavMessage::MISSION_ITEM_REACHED(
                            mavlink::dialects::common::MISSION_ITEM_REACHED_DATA { seq: seq as u16 },
                        ),
                        now,
                    );
                }
            }
            last_reached = setpoint.waypoints_reached;
            last_index = setpoint.waypoint_index;
            ground.control_mission_id = Some(setpoint.mission_id);
            view.setpoint = Some(setpoint);
            last_setpoint_ns = Some(now);
        }
        ground.control_running =
            last_setpoint_ns.is_some_and(|t| now.saturating_sub(t) <= CONTROL_SILENCE_NS);
        if let Ok(Some(state)) = actuators.latest() {
            view.actuators = Some(state);
        }
        if let Ok(Some(state)) = masses.latest() {
            view.mass = Some(state);
        }
        if let Ok(Some(status)) = statuses.latest() {
            if let Some(before) = &view.status {
                for text in outbound::stack_events(before, &status) {
                    sender.send(&text, now);
                }
            }
            view.status = Some(status);
        }
        while let Ok(Some(abort)) = aborts.receive() {
            if abort.active && !view.abort_latched {
                let text = format!("ABORT: {}", abort.reason.as_str());
                sender.send(&outbound::status_text(MavSeverity::MAV_SEVERITY_EMERGENCY, &text), now);
            }
            view.abort_latched = abort.active;
            ground.abort_latched = abort.active;
        }
        while let Ok(Some(plan)) = plans.receive() {
            ground.plan_seen(&plan);
        }
        while let Ok(Some(fault)) = faults.receive() {
            let text = format!("fault injected: {} {}", fault.kind.name(), fault.target.as_str());
            sender.send(&outbound::status_text(MavSeverity::MAV_SEVERITY_WARNING, &text), now);
        }

        // 2. The ground station.
        // Frames from both links, handled alike, up to the cycle's budget. A source becomes a
        // peer (gets the telemetry) only with a frame that passed the signature check, where
        // the link signs.
        let mut undecodable = 0;
        let mut datagrams = 0;
        while datagrams < DATAGRAMS_PER_CYCLE
            && arrived.len() < FRAMES_PER_CYCLE
            && let Some((n, from)) = sender.link.receive(&mut datagram)
        {
            datagrams += 1;
            let cut = udp_frames.push(&datagram[..n]);
            debug_assert_eq!(cut, 0, "a datagram is at most FEED_BYTES");
            let before = arrived.len();
            undecodable += udp_frames.read_into(check.as_mut(), &mut arrived, FRAMES_PER_CYCLE - before);
            let trusted = check.is_none() || arrived[before..].iter().any(|f| f.verdict == Verdict::Valid);
            if trusted && arrived.len() > before {
                sender.link.note_peer(from, now);
            }
        }
        if let Some(serial) = &mut sender.serial {
            serial.try_open(now);
            while arrived.len() < FRAMES_PER_CYCLE
                && let ReadOutcome::Data(n) = serial.read(&mut serial_bytes, now)
            {
                let cut = serial_frames.push(&serial_bytes[..n]);
                debug_assert_eq!(cut, 0, "a serial read is at most FEED_BYTES");
                let room = FRAMES_PER_CYCLE - arrived.len();
                undecodable += serial_frames.read_into(check.as_mut(), &mut arrived, room);
            }
        }
        cycle.status.add(unknown, u64::from(undecodable));
        for frame in &arrived {
            match frame.verdict {
                Verdict::BadSignature => cycle.status.count(bad_signatures),
                Verdict::Replayed => cycle.status.count(replayed),
                Verdict::Unsigned | Verdict::Valid => {}
            }
        }
        while let Ok(Some(table)) = param_tables.receive() {
            actions.extend(ground.params.table_seen(&table).into_iter().map(|a| ("param/table", a)));
        }
        let mut commanded = false;
        for frame in arrived.drain(..) {
            cycle.status.count(received);
            let from = message_name(&frame.message);
            ground.handle(&frame.header, &frame.message, frame.signed, now, &mut handled);
            commanded |= frame.signed && !handled.is_empty();
            actions.extend(handled.drain(..).map(|a| (from, a)));
        }
        // The replay state on disk before what a signed frame asked is done: a capture of it
        // must not replay after a crash. Else once a second while signed frames come.
        if let Some(check) = &mut check {
            let saved = if commanded { check.save_now(now) } else { check.save_if_due(now) };
            if let Err(error) = saved {
                warn!(%error, "cannot save the signing replay state");
            }
            cycle.status.set(state_save_errors, check.save_errors);
        }
        actions.extend(ground.tick(now).into_iter().map(|a| ("tick", a)));
        let depth_m = view.nav.map(|n| n.position_ned_m[2]);
        actions.extend(ground.check_gcs_link(now, depth_m).into_iter().map(|a| ("gcs link", a)));
        for (from, action) in actions.drain(..) {
            match action {
                Action::Reply(reply) => sender.send(&reply, now),
                Action::Command(command) => {
                    cycle.status.count(commands);
                    // Joystick input comes at 10-50 Hz: not logged one by one.
                    if command.kind != ipc_types::CommandKind::ManualInput {
                        info!(message = from, kind = ?command.kind, mode = ?command.mode, "command from the ground station");
                    }
                    if let Err(error) = commands_out.publish(&command) {
                        warn!(%error, "cannot publish the command");
                    }
                }
                Action::Abort(abort) => {
                    cycle.status.count(commands);
                    warn!("abort from the ground station");
                    if let Err(error) = aborts_out.publish(&abort) {
                        warn!(%error, "cannot publish the abort");
                    }
                }
                Action::Plan(plan) => {
                    cycle.status.count(missions);
                    info!(items = plan.count, mission_id = plan.mission_id, "mission from the ground station");
                    if let Err(error) = plans_out.publish(&plan) {
                        warn!(%error, "cannot publish the mission");
                    }
                }
                Action::ParamSet(request) => {
                    cycle.status.count(param_sets);
                    info!(id = %request.id, value = request.value, "parameter change from the ground station");
                    if let Err(error) = param_sets_out.publish(&request) {
                        warn!(%error, "cannot publish the parameter change");
                    }
                }
                Action::Notice(text) => {
                    warn!(%text, "ground link");
                    sender.send(&outbound::status_text(MavSeverity::MAV_SEVERITY_NOTICE, &text), now);
                }
                Action::Refused(why) => {
                    cycle.status.count(refused);
                    warn!(message = from, %why, "refused");
                    sender.send(&outbound::status_text(MavSeverity::MAV_SEVERITY_WARNING, &format!("refused: {why}")), now);
                }
            }
        }

        // 3. Telemetry.
        if heartbeat.due(now) {
            sender.send(&view.heartbeat(), now);
        }
        if sys_status.due(now) {
            let status = view.status;
            let message = view.sys_status(|name| status.as_ref().and_then(|s| outbound::service_state(s, name)));
            sender.send(&message, now);
        }
        if attitude.due(now)
            && let Some(message) = view.attitude()
        {
            sender.send(&message, now);
        }
        if position.due(now) {
            if let Some(message) = view.local_position() {
                sender.send(&message, now);
            }
            if let Some(message) = view.global_position(&origin) {
                sender.send(&message, now);
            }
        }
        if vfr_hud.due(now)
            && let Some(message) = view.vfr_hud(max_thrust_n)
        {
            sender.send(&message, now);
        }
        if named_values.due(now) {
            for message in view.named_values().into_iter().flatten() {
                sender.send(&message, now);
            }
        }
        if mission_current.due(now)
            && let Some(message) = view.mission_current()
        {
            sender.send(&message, now);
        }
        cycle.status.set(sent, sender.link.sent);
        cycle.status.set(send_errors, sender.link.send_errors);
        cycle.status.set(serial_dropped, sender.serial_dropped);
        match &standing_note {
            Some(note) => cycle.status.set_note(note),
            None => cycle.status.clear_note(),
        }
    })?;
    if let Some(check) = &mut check
        && let Err(error) = check.save_now(monotonic_ns())
    {
        warn!(%error, "cannot save the signing replay state at exit");
    }
    Ok(())
}
