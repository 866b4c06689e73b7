//! The ground link as a periodic [`Stage`] (50 Hz): each cycle the bus's state goes into the
//! vehicle's view, what the ground station sent over UDP and the RF modem is read, checked
//! (the signature, the sender, the limits) and turned into commands, missions, aborts and
//! parameter changes on the bus, and the telemetry streams that are due go out.

use crate::action::Action;
use crate::config::TelemetryConfig;
use crate::frames::{self, FrameReader, Received};
use crate::inbound::{CONTROL_SILENCE_NS, GroundLink, message_name};
use crate::link::UdpLink;
use crate::outbound::{self, VehicleView};
use crate::signing::{ReplayState, SignatureCheck, StateFile, Verdict};
use auv_runtime::params::NoParams;
use auv_runtime::stage::{
    BusInbox, BusOutbox, SideInput, SideOutput, Stage, StageConfig, StageCycle, StageError, Wake,
};
use auv_runtime::{Bus, BusError, Input};
use auv_serial::{ReadOutcome, SerialLink, WriteOutcome};
use ipc_types::geo::Origin;
use ipc_types::topics::{
    ABORT, ACTUATORS, COMMAND, FAULT_INJECTED, MASS_SHIFTER, MISSION_PLAN, NAV_STATE, PARAM_SET,
    PARAM_TABLE, SETPOINT, STACK_STATUS, Topic,
};
use ipc_types::{
    Abort, ActuatorState, Command, CommandKind, FaultInjection, MassShifterState, MissionPlan,
    NavState, ParamSet, ParamTable, Setpoint, StackStatus, Tick, source,
};
use mavlink::dialects::common::{MISSION_ITEM_REACHED_DATA, MavMessage, MavSeverity};
use mavlink::{MavHeader, SigningConfig, SigningData};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use tracing::{info, warn};

/// Datagrams read in one cycle at most (and frames handled): a flood waits in the socket's
/// buffer, and the cycle still sends its telemetry and heartbeat on time.
const DATAGRAMS_PER_CYCLE: usize = 64;
const FRAMES_PER_CYCLE: usize = 256;
/// Serial reads of at most what a frame reader takes in one push, so none is cut.
const SERIAL_READ_BYTES: usize = 1024;
const _: () = assert!(SERIAL_READ_BYTES <= frames::FEED_BYTES);

auv_runtime::counters! {
    /// The ground link's health counters.
    pub enum LinkCounter {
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

/// The link's own command-line options.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct LinkOptions {
    /// Overrides `udp.bind`.
    #[arg(long)]
    pub udp_bind: Option<SocketAddr>,
    /// Overrides `udp.remote`.
    #[arg(long)]
    pub udp_remote: Option<SocketAddr>,
    /// Where the signing replay state is kept across restarts (the launcher passes the
    /// domain's state folder); without it the state lives in memory only.
    #[arg(long)]
    pub state_dir: Option<PathBuf>,
    /// The operating limits every command and mission is checked against.
    #[arg(long, default_value = auv_runtime::limits::DEFAULT_LIMITS_FILE)]
    pub limits: PathBuf,
}

/// What the link reads from the bus each cycle: the newest state of each stream it reports,
/// and every abort, plan, fault record and parameter table.
#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)]
pub enum LinkInput {
    Nav(NavState),
    Setpoint(Setpoint),
    Actuators(ActuatorState),
    Mass(MassShifterState),
    Status(StackStatus),
    Abort(Abort),
    Plan(MissionPlan),
    Fault(FaultInjection),
    ParamTable(ParamTable),
}

impl LinkInput {
    pub const NAV: usize = 0;
    pub const SETPOINT: usize = 1;
    pub const ACTUATORS: usize = 2;
    pub const MASS: usize = 3;
    pub const STATUS: usize = 4;
    pub const ABORT: usize = 5;
    pub const PLAN: usize = 6;
    pub const FAULT: usize = 7;
    pub const PARAM_TABLE: usize = 8;
}

impl SideInput for LinkInput {
    const PORTS: usize = 9;

    fn port(&self) -> usize {
        match self {
            Self::Nav(_) => Self::NAV,
            Self::Setpoint(_) => Self::SETPOINT,
            Self::Actuators(_) => Self::ACTUATORS,
            Self::Mass(_) => Self::MASS,
            Self::Status(_) => Self::STATUS,
            Self::Abort(_) => Self::ABORT,
            Self::Plan(_) => Self::PLAN,
            Self::Fault(_) => Self::FAULT,
            Self::ParamTable(_) => Self::PARAM_TABLE,
        }
    }

    fn subscribe(bus: &Bus) -> Result<BusInbox<Self>, BusError> {
        let navs = bus.subscriber(NAV_STATE)?;
        let setpoints = bus.subscriber(SETPOINT)?;
        let actuators = bus.subscriber(ACTUATORS)?;
        let masses = bus.subscriber(MASS_SHIFTER)?;
        let statuses = bus.subscriber(STACK_STATUS)?;
        Ok(BusInbox::new()
            .source(move || navs.latest().ok().flatten().map(Self::Nav))
            .source(move || setpoints.latest().ok().flatten().map(Self::Setpoint))
            .source(move || actuators.latest().ok().flatten().map(Self::Actuators))
            .source(move || masses.latest().ok().flatten().map(Self::Mass))
            .source(move || statuses.latest().ok().flatten().map(Self::Status))
            .topic(bus.subscriber(ABORT)?, Self::Abort)
            .topic(bus.subscriber(MISSION_PLAN)?, Self::Plan)
            .topic(bus.subscriber(FAULT_INJECTED)?, Self::Fault)
            .topic(bus.subscriber(PARAM_TABLE)?, Self::ParamTable))
    }
}

/// What the link publishes besides its commands (on `command`, its output).
#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)]
pub enum LinkOutput {
    Abort(Abort),
    Plan(MissionPlan),
    ParamSet(ParamSet),
}

impl SideOutput for LinkOutput {
    fn port(&self) -> usize {
        match self {
            Self::Abort(_) => 0,
            Self::Plan(_) => 1,
            Self::ParamSet(_) => 2,
        }
    }

    fn advertise(bus: &Bus) -> Result<BusOutbox<Self>, BusError> {
        // The plan and the abort are latched: a control restarted after an upload finds them.
        Ok(BusOutbox::new()
            .latched_topic(bus.publisher(ABORT)?, |o| match o {
                Self::Abort(a) => Some(a),
                _ => None,
            })
            .latched_topic(bus.publisher(MISSION_PLAN)?, |o| match o {
                Self::Plan(p) => Some(p),
                _ => None,
            })
            .topic(bus.publisher(PARAM_SET)?, |o| match o {
                Self::ParamSet(p) => Some(p),
                _ => None,
            }))
    }
}

impl StageConfig for TelemetryConfig {
    fn parse(text: &str) -> Result<Self, StageError> {
        TelemetryConfig::parse(text)
            .map_err(|(field, message)| format!("{field}: {message}").into())
    }
}

/// When each stream is next due; the first is due at the first cycle.
struct Schedule {
    period_ns: u64,
    next_ns: u64,
}

impl Schedule {
    fn new(rate_hz: f64) -> Self {
        let period_ns = if rate_hz > 0.0 {
            (1e9 / rate_hz) as u64
        } else {
            u64::MAX
        };
        Self {
            period_ns,
            next_ns: 0,
        }
    }

    fn due(&mut self, now_ns: u64) -> bool {
        if self.period_ns == u64::MAX || now_ns < self.next_ns {
            return false;
        }
        self.next_ns = self.next_ns.max(now_ns) + self.period_ns;
        true
    }
}

/// The telemetry streams and their schedules.
struct Streams {
    heartbeat: Schedule,
    sys_status: Schedule,
    attitude: Schedule,
    position: Schedule,
    vfr_hud: Schedule,
    named_values: Schedule,
    mission_current: Schedule,
}

/// Both links out: every message goes to the UDP peers and, when configured, the RF modem.
struct Sender {
    link: UdpLink,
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

/// The signature check, with its replay state loaded from `state_dir` (a state file that
/// cannot be read is moved aside, kept for a look, and the check starts empty: degraded, with
/// `note` saying so).
fn signature_check(
    key: [u8; 32],
    new_stream_window_s: f64,
    state_dir: Option<&Path>,
    note: &mut Option<String>,
) -> Result<SignatureCheck, StageError> {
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
        .map_err(|e| format!("cannot create the state folder {}: {e}", dir.display()))?;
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

/// The ground link: its sockets, the protocol state, and what it last saw of the vehicle.
pub struct GroundLinkStage {
    sender: Sender,
    ground: GroundLink,
    check: Option<SignatureCheck>,
    origin: Origin,
    max_thrust_n: f64,
    /// What `auv status` shows beside the state: the standing warning of an unsigned link, or
    /// what went wrong with the signing state.
    standing_note: Option<String>,
    streams: Streams,
    view: VehicleView,
    last_reached: u32,
    last_index: u32,
    last_setpoint_ns: Option<u64>,
    // The link's frames, and the cycle's frames and actions: kept, so that the loop allocates
    // nothing while a ground station sends its heartbeat and joystick input.
    udp_frames: FrameReader,
    serial_frames: FrameReader,
    arrived: Vec<Received>,
    handled: Vec<Action>,
    actions: Vec<(&'static str, Action)>,
    datagram: Vec<u8>,
    serial_bytes: Vec<u8>,
}

impl GroundLinkStage {
    /// The link of `config` with the command line's overrides: its socket bound, its signing
    /// key and replay state read.
    pub fn new(config: TelemetryConfig, options: &LinkOptions) -> Result<Self, StageError> {
        // A config built from the defaults (no file) has not been through `parse`.
        TelemetryConfig::validate(&config)
            .map_err(|(field, message)| format!("{field}: {message}"))?;
        let key = match &config.signing {
            Some(settings) => Some(settings.key().map_err(|e| {
                format!(
                    "signing.key_file: {e} (make one with `auv keygen {}`)",
                    settings.key_file.display()
                )
            })?),
            None => None,
        };
        let limits = auv_runtime::limits::load(&options.limits)?;
        let bind = options.udp_bind.unwrap_or(config.udp.bind);
        let remote = options.udp_remote.unwrap_or(config.udp.remote);
        let link = UdpLink::open(bind, remote)
            .map_err(|e| format!("cannot open the UDP link on {bind}: {e}"))?;
        let local = link
            .local_addr()
            .map_err(|e| format!("the UDP link on {bind}: {e}"))?;
        info!(bind = %local, %remote, system_id = config.system_id, "ground link up");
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
        let mut standing_note = None;
        let (signing, check) = match (&config.signing, key) {
            (Some(settings), Some(key)) => {
                ground.require_signature = true;
                info!(
                    link_id = settings.link_id,
                    "MAVLink 2 signing: telemetry signed, only signed commands and requests obeyed"
                );
                let check = signature_check(
                    key,
                    settings.new_stream_window_s,
                    options.state_dir.as_deref(),
                    &mut standing_note,
                )?;
                let signing = SigningData::from_config(SigningConfig::new(
                    key,
                    settings.link_id,
                    true,
                    false,
                ));
                (Some(signing), Some(check))
            }
            _ => {
                warn!("{}", TelemetryConfig::INSECURE_NOTE);
                standing_note = Some(TelemetryConfig::INSECURE_NOTE.to_owned());
                (None, None)
            }
        };
        if let Some(serial) = &config.serial {
            info!(port = %serial.path, baud = serial.baud, "serial link configured");
        }
        let rates = &config.rates_hz;
        Ok(Self {
            sender: Sender {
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
            },
            ground,
            check,
            origin,
            max_thrust_n: config.max_thrust_n,
            standing_note,
            streams: Streams {
                heartbeat: Schedule::new(rates.heartbeat),
                sys_status: Schedule::new(rates.sys_status),
                attitude: Schedule::new(rates.attitude),
                position: Schedule::new(rates.position),
                vfr_hud: Schedule::new(rates.vfr_hud),
                named_values: Schedule::new(rates.named_values),
                mission_current: Schedule::new(rates.mission_current),
            },
            view: VehicleView::default(),
            last_reached: 0,
            last_index: 0,
            last_setpoint_ns: None,
            udp_frames: FrameReader::default(),
            serial_frames: FrameReader::default(),
            arrived: Vec::with_capacity(64),
            handled: Vec::with_capacity(16),
            actions: Vec::with_capacity(64),
            datagram: vec![0u8; frames::FEED_BYTES],
            serial_bytes: vec![0u8; SERIAL_READ_BYTES],
        })
    }

    /// The bus's state into the view; what the vehicle's own state says goes to the ground
    /// station (waypoints reached, the stack's events, an abort, a fault injected).
    fn read_bus(&mut self, cx: &mut StageCycle<'_, Self>) {
        let now = cx.now_ns;
        if let Some(LinkInput::Nav(nav)) = cx.take(LinkInput::NAV) {
            self.view.nav = Some(nav);
        }
        if let Some(LinkInput::Setpoint(setpoint)) = cx.take(LinkInput::SETPOINT) {
            if setpoint.waypoints_reached > self.last_reached && setpoint.waypoints_total > 0 {
                // The waypoints reached are the ones from the previous current one on (not
                // the count: MISSION_SET_CURRENT may have skipped some).
                let newly = setpoint.waypoints_reached - self.last_reached;
                for seq in self.last_index..self.last_index + newly {
                    let reached = MISSION_ITEM_REACHED_DATA { seq: seq as u16 };
                    self.sender
                        .send(&MavMessage::MISSION_ITEM_REACHED(reached), now);
                }
            }
            self.last_reached = setpoint.waypoints_reached;
            self.last_index = setpoint.waypoint_index;
            self.ground.control_mission_id = Some(setpoint.mission_id);
            self.view.setpoint = Some(setpoint);
            self.last_setpoint_ns = Some(now);
        }
        self.ground.control_running = self
            .last_setpoint_ns
            .is_some_and(|t| now.saturating_sub(t) <= CONTROL_SILENCE_NS);
        if let Some(LinkInput::Actuators(state)) = cx.take(LinkInput::ACTUATORS) {
            self.view.actuators = Some(state);
        }
        if let Some(LinkInput::Mass(state)) = cx.take(LinkInput::MASS) {
            self.view.mass = Some(state);
        }
        if let Some(LinkInput::Status(status)) = cx.take(LinkInput::STATUS) {
            if let Some(before) = &self.view.status {
                for text in outbound::stack_events(before, &status) {
                    self.sender.send(&text, now);
                }
            }
            self.view.status = Some(status);
        }
        while let Some(LinkInput::Abort(abort)) = cx.take(LinkInput::ABORT) {
            if abort.active && !self.view.abort_latched {
                let text = format!("ABORT: {}", abort.reason.as_str());
                let message = outbound::status_text(MavSeverity::MAV_SEVERITY_EMERGENCY, &text);
                self.sender.send(&message, now);
            }
            self.view.abort_latched = abort.active;
            self.ground.abort_latched = abort.active;
        }
        while let Some(LinkInput::Plan(plan)) = cx.take(LinkInput::PLAN) {
            self.ground.plan_seen(&plan);
        }
        while let Some(LinkInput::Fault(fault)) = cx.take(LinkInput::FAULT) {
            let text = format!(
                "fault injected: {} {}",
                fault.kind.name(),
                fault.target.as_str()
            );
            let message = outbound::status_text(MavSeverity::MAV_SEVERITY_WARNING, &text);
            self.sender.send(&message, now);
        }
    }

    /// Frames from both links, handled alike, up to the cycle's budget. A source becomes a peer
    /// (gets the telemetry) only with a frame that passed the signature check, where the link
    /// signs.
    fn read_ground(&mut self, cx: &mut StageCycle<'_, Self>) {
        let now = cx.now_ns;
        let mut undecodable = 0;
        let mut datagrams = 0;
        while datagrams < DATAGRAMS_PER_CYCLE
            && self.arrived.len() < FRAMES_PER_CYCLE
            && let Some((n, from)) = self.sender.link.receive(&mut self.datagram)
        {
            datagrams += 1;
            let cut = self.udp_frames.push(&self.datagram[..n]);
            debug_assert_eq!(cut, 0, "a datagram is at most FEED_BYTES");
            let before = self.arrived.len();
            undecodable += self.udp_frames.read_into(
                self.check.as_mut(),
                &mut self.arrived,
                FRAMES_PER_CYCLE - before,
            );
            let trusted = self.check.is_none()
                || self.arrived[before..]
                    .iter()
                    .any(|f| f.verdict == Verdict::Valid);
            if trusted && self.arrived.len() > before {
                self.sender.link.note_peer(from, now);
            }
        }
        if let Some(serial) = &mut self.sender.serial {
            serial.try_open(now);
            while self.arrived.len() < FRAMES_PER_CYCLE
                && let ReadOutcome::Data(n) = serial.read(&mut self.serial_bytes, now)
            {
                let cut = self.serial_frames.push(&self.serial_bytes[..n]);
                debug_assert_eq!(cut, 0, "a serial read is at most FEED_BYTES");
                let room = FRAMES_PER_CYCLE - self.arrived.len();
                undecodable +=
                    self.serial_frames
                        .read_into(self.check.as_mut(), &mut self.arrived, room);
            }
        }
        cx.status
            .add(cx.counters[LinkCounter::RxUnknown], u64::from(undecodable));
        for frame in &self.arrived {
            match frame.verdict {
                Verdict::BadSignature => cx.count(LinkCounter::RxBadSignature),
                Verdict::Replayed => cx.count(LinkCounter::RxReplayed),
                Verdict::Unsigned | Verdict::Valid => {}
            }
        }
        while let Some(LinkInput::ParamTable(table)) = cx.take(LinkInput::PARAM_TABLE) {
            let seen = self.ground.params.table_seen(&table);
            self.actions
                .extend(seen.into_iter().map(|a| ("param/table", a)));
        }
        let mut commanded = false;
        for frame in self.arrived.drain(..) {
            cx.count(LinkCounter::RxFrames);
            let from = message_name(&frame.message);
            self.ground.handle(
                &frame.header,
                &frame.message,
                frame.signed,
                now,
                &mut self.handled,
            );
            commanded |= frame.signed && !self.handled.is_empty();
            self.actions
                .extend(self.handled.drain(..).map(|a| (from, a)));
        }
        // The replay state on disk before what a signed frame asked is done: a capture of it
        // must not replay after a crash. Else once a second while signed frames come.
        if let Some(check) = &mut self.check {
            let saved = if commanded {
                check.save_now(now)
            } else {
                check.save_if_due(now)
            };
            if let Err(error) = saved {
                warn!(%error, "cannot save the signing replay state");
            }
            cx.status
                .set(cx.counters[LinkCounter::StateSaveErr], check.save_errors);
        }
        let ticked = self.ground.tick(now);
        self.actions.extend(ticked.into_iter().map(|a| ("tick", a)));
        let depth_m = self.view.nav.map(|n| n.position_ned_m[2]);
        let link_checked = self.ground.check_gcs_link(now, depth_m);
        self.actions
            .extend(link_checked.into_iter().map(|a| ("gcs link", a)));
    }

    /// What the cycle's frames and the protocol's timers asked: on the bus, or to the ground.
    fn act(&mut self, cx: &mut StageCycle<'_, Self>) {
        let now = cx.now_ns;
        for (from, action) in self.actions.drain(..) {
            match action {
                Action::Reply(reply) => self.sender.send(&reply, now),
                Action::Command(command) => {
                    cx.count(LinkCounter::Commands);
                    // Joystick input comes at 10-50 Hz: not logged one by one.
                    if command.kind != CommandKind::ManualInput {
                        info!(message = from, kind = ?command.kind, mode = ?command.mode, "command from the ground station");
                    }
                    if !cx.emit(command) {
                        warn!("cannot publish the command");
                    }
                }
                Action::Abort(abort) => {
                    cx.count(LinkCounter::Commands);
                    warn!("abort from the ground station");
                    if !cx.publish(LinkOutput::Abort(abort)) {
                        warn!("cannot publish the abort");
                    }
                }
                Action::Plan(plan) => {
                    cx.count(LinkCounter::Missions);
                    info!(
                        items = plan.count,
                        mission_id = plan.mission_id,
                        "mission from the ground station"
                    );
                    if !cx.publish(LinkOutput::Plan(*plan)) {
                        warn!("cannot publish the mission");
                    }
                }
                Action::ParamSet(request) => {
                    cx.count(LinkCounter::ParamSets);
                    info!(id = %request.id, value = request.value, "parameter change from the ground station");
                    if !cx.publish(LinkOutput::ParamSet(request)) {
                        warn!("cannot publish the parameter change");
                    }
                }
                Action::Notice(text) => {
                    warn!(%text, "ground link");
                    let message = outbound::status_text(MavSeverity::MAV_SEVERITY_NOTICE, &text);
                    self.sender.send(&message, now);
                }
                Action::Refused(why) => {
                    cx.count(LinkCounter::Refused);
                    warn!(message = from, %why, "refused");
                    let text = format!("refused: {why}");
                    let message = outbound::status_text(MavSeverity::MAV_SEVERITY_WARNING, &text);
                    self.sender.send(&message, now);
                }
            }
        }
    }

    /// The telemetry streams that are due.
    fn send_telemetry(&mut self, now: u64) {
        let (view, sender, streams) = (&self.view, &mut self.sender, &mut self.streams);
        if streams.heartbeat.due(now) {
            sender.send(&view.heartbeat(), now);
        }
        if streams.sys_status.due(now) {
            let status = view.status;
            let message = view.sys_status(|name| {
                status
                    .as_ref()
                    .and_then(|s| outbound::service_state(s, name))
            });
            sender.send(&message, now);
        }
        if streams.attitude.due(now)
            && let Some(message) = view.attitude()
        {
            sender.send(&message, now);
        }
        if streams.position.due(now) {
            if let Some(message) = view.local_position() {
                sender.send(&message, now);
            }
            if let Some(message) = view.global_position(&self.origin) {
                sender.send(&message, now);
            }
        }
        if streams.vfr_hud.due(now)
            && let Some(message) = view.vfr_hud(self.max_thrust_n)
        {
            sender.send(&message, now);
        }
        if streams.named_values.due(now) {
            for message in view.named_values().into_iter().flatten() {
                sender.send(&message, now);
            }
        }
        if streams.mission_current.due(now)
            && let Some(message) = view.mission_current()
        {
            sender.send(&message, now);
        }
    }
}

impl Stage for GroundLinkStage {
    const NAME: &'static str = "auv-telemetry";
    const ABOUT: &'static str = "MAVLink 2 ground link of the AUV";
    const DEFAULT_CONFIG: &'static str = "configs/telemetry.toml";
    const PARAMS_OWNER: &'static str = "telemetry";
    const SOURCE: u16 = source::TOOL;
    const WAKE: Wake<Tick> = Wake::Periodic;
    const OUTPUT: Topic<Command> = COMMAND;

    type Config = TelemetryConfig;
    type Params = NoParams;
    type Counters = LinkCounter;
    type Trigger = Tick;
    type Side = LinkInput;
    type Output = Command;
    type SideOut = LinkOutput;
    type Checkpoint = ();
    type Options = LinkOptions;

    fn params(_config: &TelemetryConfig) -> NoParams {
        NoParams
    }

    /// A loose loop: telemetry late by a cycle or two is no fault.
    fn deadline_ns(_config: &TelemetryConfig) -> u64 {
        100_000_000
    }

    fn period_ns(_config: &TelemetryConfig) -> u64 {
        20_000_000
    }

    fn build(
        config: TelemetryConfig,
        _params: &NoParams,
        options: &LinkOptions,
        _resume: Option<(u64, ())>,
    ) -> Result<Self, StageError> {
        Self::new(config, options)
    }

    fn retune(&mut self, _params: &NoParams) -> Result<(), String> {
        Ok(())
    }

    fn process(
        &mut self,
        cx: &mut StageCycle<'_, Self>,
        _input: Input<'_, Tick>,
    ) -> Option<Command> {
        self.read_bus(cx);
        self.read_ground(cx);
        self.act(cx);
        self.send_telemetry(cx.now_ns);
        let link = &self.sender.link;
        cx.status
            .set(cx.counters[LinkCounter::TxDatagrams], link.sent);
        cx.status
            .set(cx.counters[LinkCounter::TxErr], link.send_errors);
        cx.status.set(
            cx.counters[LinkCounter::SerialDrop],
            self.sender.serial_dropped,
        );
        match &self.standing_note {
            Some(note) => cx.status.set_note(note),
            None => cx.status.clear_note(),
        }
        None
    }

    fn finish(&mut self, now_ns: u64) {
        if let Some(check) = &mut self.check
            && let Err(error) = check.save_now(now_ns)
        {
            warn!(%error, "cannot save the signing replay state at exit");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_config_or_key_file_stops_the_link_naming_the_field() {
        // No config file: the defaults have no key, and the link refuses to run unsigned.
        let error = GroundLinkStage::new(TelemetryConfig::default(), &LinkOptions::default())
            .err()
            .expect("the defaults have no signing key")
            .to_string();
        assert!(error.starts_with("signing.key_file: "), "{error}");
        // A key file that cannot be read: named, with how to make one.
        let config = TelemetryConfig::parse(
            "[udp]\nbind = \"127.0.0.1:0\"\nremote = \"127.0.0.1:14550\"\n[origin]\nlatitude_deg = 0.0\nlongitude_deg = 0.0\n[signing]\nkey_file = \"/nonexistent/key\"\n",
        )
        .unwrap();
        let error = GroundLinkStage::new(config, &LinkOptions::default())
            .err()
            .expect("the key file does not exist")
            .to_string();
        assert!(
            error.starts_with("signing.key_file: cannot read"),
            "{error}"
        );
        assert!(error.contains("auv keygen /nonexistent/key"), "{error}");
    }
}
