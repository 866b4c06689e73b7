//! MAVLink from the ground station → bus commands, missions and replies: COMMAND_LONG (arm,
//! disarm, mode changes, mission start, abort) answered with COMMAND_ACK, SET_MODE, and the
//! mission protocol (upload, download, clear) for waypoints with depth.
//!
//! Pure logic: [`GroundLink::handle`] takes a message and appends what to do; the process shell
//! sends the replies and publishes the bus messages.

// SET_MODE, MISSION_REQUEST and MISSION_ITEM are deprecated in the dialect, but ground stations
// in the field still send them.
#![allow(deprecated)]

use crate::config::{GcsLinkSettings, ManualSettings, MissionDefaults, TimeoutAction};
use crate::outbound::control_mode;
use ipc_types::geo::Origin;
use ipc_types::limits::{LimitError, OperatingLimits};
use ipc_types::{
    Abort, Command, CommandKind, ControlMode, Header, MissionItem, MissionItemKind, MissionPlan,
    Name32, Text96, source,
};
use mavlink::MavHeader;
use mavlink::dialects::common::*;

pub use crate::action::Action;

/// A mission upload in progress.
#[derive(Debug, Clone)]
struct Upload {
    count: u16,
    items: Vec<MISSION_ITEM_INT_DATA>,
    requested_ns: u64,
    retries: u32,
}

/// Answer PARAM_REQUEST_LIST at most this often (each costs a datagram per parameter).
const PARAM_LIST_INTERVAL_NS: u64 = 2_000_000_000;

/// Re-request a missing item after this long, this many times.
const UPLOAD_RETRY_NS: u64 = 1_500_000_000;
/// Control is taken as running while its setpoints (100 Hz) come at least this often.
pub const CONTROL_SILENCE_NS: u64 = 200_000_000;
const UPLOAD_RETRIES: u32 = 5;

pub struct GroundLink {
    pub system_id: u8,
    pub component_id: u8,
    pub gcs_system_id: u8,
    pub origin: Origin,
    pub defaults: MissionDefaults,
    /// Obey only messages signed with the vehicle's key (MAVLink 2 message signing).
    pub require_signature: bool,
    pub manual: ManualSettings,
    pub max_thrust_n: f64,
    pub gcs_link: GcsLinkSettings,
    /// What any command or mission may ask for (`configs/limits.toml`).
    pub limits: OperatingLimits,
    /// The mission control flies or holds (`mission_id` of its latest setpoint), set by the
    /// shell: MISSION_START is refused until control holds the plan the ground station sent.
    pub control_mission_id: Option<u32>,
    /// An abort is latched on the bus (set by the shell): mode and mission commands are refused.
    pub abort_latched: bool,
    /// Control's setpoints are arriving (set by the shell, [`CONTROL_SILENCE_NS`]): while they
    /// are not, a command that moves the vehicle cannot be obeyed (a restarting control does
    /// not get it) and is refused as TEMPORARILY_REJECTED.
    pub control_running: bool,
    last_param_list_ns: Option<u64>,
    /// When the ground station's last HEARTBEAT came; None: never heard.
    last_gcs_heartbeat_ns: Option<u64>,
    gcs_timed_out: bool,
    upload: Option<Upload>,
    /// The plan the vehicle holds (for downloads).
    plan: MissionPlan,
    /// The services' parameter tables (the PARAM protocol).
    pub params: crate::params::ParamMirror,
}

impl GroundLink {
    pub fn new(
        system_id: u8,
        component_id: u8,
        gcs_system_id: u8,
        origin: Origin,
        defaults: MissionDefaults,
    ) -> Self {
        Self {
            system_id,
            component_id,
            gcs_system_id,
            origin,
            defaults,
            require_signature: false,
            manual: ManualSettings::default(),
            max_thrust_n: 36.3,
            gcs_link: GcsLinkSettings::default(),
            limits: OperatingLimits::default(),
            control_mission_id: None,
            abort_latched: false,
            control_running: false,
            last_param_list_ns: None,
            last_gcs_heartbeat_ns: None,
            gcs_timed_out: false,
            upload: None,
            plan: MissionPlan::default(),
            params: crate::params::ParamMirror::new(),
        }
    }

    /// The plan on the bus changed (from `auv run` or a tool): downloads return it.
    pub fn plan_seen(&mut self, plan: &MissionPlan) {
        self.plan = *plan;
    }

    fn for_us(&self, target_system: u8) -> bool {
        target_system == 0 || target_system == self.system_id
    }

    /// Handles one message from `header.system_id` at `now_ns`, appending what to do to `out`;
    /// `signed`: it carries a valid signature with the vehicle's key. A connected ground
    /// station's steady traffic, its heartbeat (1 Hz) and joystick input (10-50 Hz), allocates
    /// nothing here.
    pub fn handle(
        &mut self,
        header: &MavHeader,
        message: &MavMessage,
        signed: bool,
        now_ns: u64,
        out: &mut Vec<Action>,
    ) {
        if let Some(why) = self.refusal(header, message, signed) {
            out.push(Action::Refused(why));
            return;
        }
        match message {
            // With signing, only a signed heartbeat is the ground station's: an unsigned one
            // (anyone's) must not hold off the link-loss failsafe.
            MavMessage::HEARTBEAT(_)
                if header.system_id == u32::from(self.gcs_system_id)
                    && (signed || !self.require_signature) =>
            {
                self.last_gcs_heartbeat_ns = Some(now_ns);
                if std::mem::take(&mut self.gcs_timed_out) {
                    out.push(Action::Notice("ground station heard again".into()));
                }
            }
            MavMessage::MANUAL_CONTROL(input) => {
                if self.for_us(input.target) {
                    out.push(Action::Command(self.manual_input(input, now_ns)));
                }
            }
            other => out.extend(self.respond(header, other, now_ns)),
        }
    }

    /// Why `message` is not obeyed, if it is not: what changes the vehicle must come from the
    /// ground station (signed, where signing is required); heartbeats and telemetry from
    /// anyone are fine.
    fn refusal(&self, header: &MavHeader, message: &MavMessage, signed: bool) -> Option<String> {
        let commanding = matches!(
            message,
            MavMessage::COMMAND_LONG(_)
                | MavMessage::COMMAND_INT(_)
                | MavMessage::SET_MODE(_)
                | MavMessage::MISSION_COUNT(_)
                | MavMessage::MISSION_ITEM_INT(_)
                | MavMessage::MISSION_ITEM(_)
                | MavMessage::MISSION_CLEAR_ALL(_)
                | MavMessage::MISSION_SET_CURRENT(_)
                | MavMessage::MANUAL_CONTROL(_)
                | MavMessage::PARAM_SET(_)
        );
        if commanding && header.system_id != u32::from(self.gcs_system_id) {
            // Short: the ground station sees it as a STATUSTEXT (50 characters).
            return Some(format!(
                "{} from system {}, not {}",
                message_name(message),
                header.system_id,
                self.gcs_system_id
            ));
        }
        // Requests are answered with many messages (the parameter table, the plan): with
        // signing, only a signed request is answered, so a spoofed one amplifies nothing.
        let requesting = matches!(
            message,
            MavMessage::PARAM_REQUEST_LIST(_)
                | MavMessage::PARAM_REQUEST_READ(_)
                | MavMessage::MISSION_REQUEST_LIST(_)
                | MavMessage::MISSION_REQUEST_INT(_)
                | MavMessage::MISSION_REQUEST(_)
        );
        if (commanding || requesting) && self.require_signature && !signed {
            return Some(format!(
                "unsigned {} from system {}",
                message_name(message),
                header.system_id
            ));
        }
        None
    }

    /// What an obeyed message other than a heartbeat or joystick input asks for.
    fn respond(&mut self, header: &MavHeader, message: &MavMessage, now_ns: u64) -> Vec<Action> {
        match message {
            MavMessage::COMMAND_LONG(command) => {
                if !self.for_us(command.target_system) {
                    return Vec::new();
                }
                self.command_long(command, now_ns)
            }
            // The same commands in COMMAND_INT's shape (no command here uses its frame or
            // position; param5 of DO_SET_MODE, the speed, is x).
            MavMessage::COMMAND_INT(command) => {
                if !self.for_us(command.target_system) {
                    return Vec::new();
                }
                let long = COMMAND_LONG_DATA {
                    param1: command.param1,
                    param2: command.param2,
                    param3: command.param3,
                    param4: command.param4,
                    param5: command.x as f32,
                    param6: command.y as f32,
                    param7: command.z,
                    command: command.command,
                    target_system: command.target_system,
                    target_component: command.target_component,
                    confirmation: 0,
                };
                self.command_long(&long, now_ns)
            }
            MavMessage::SET_MODE(set) => {
                if !self.for_us(set.target_system) {
                    return Vec::new();
                }
                if let Some(why) = self.aborted().or_else(|| self.control_down()) {
                    return vec![Action::Refused(why)];
                }
                match control_mode(set.custom_mode) {
                    Some(mode) => vec![Action::Command(self.set_mode(
                        mode,
                        f64::NAN,
                        f64::NAN,
                        f64::NAN,
                        now_ns,
                    ))],
                    None => vec![Action::Refused(format!(
                        "SET_MODE to unknown custom mode {}",
                        set.custom_mode
                    ))],
                }
            }
            // Geofence and rally points share the mission messages, told apart by
            // `mission_type`: the vehicle holds neither, and says so without touching the
            // mission.
            MavMessage::MISSION_COUNT(count)
                if self.for_us(count.target_system) && !is_mission(count.mission_type) =>
            {
                vec![self.unsupported_type(count.mission_type)]
            }
            MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
                target_system,
                mission_type,
                ..
            })
            | MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
                target_system,
                mission_type,
                ..
            })
            | MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
                target_system,
                mission_type,
                ..
            })
            | MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                target_system,
                mission_type,
                ..
            })
            | MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
                target_system,
                mission_type,
                ..
            }) if self.for_us(*target_system) && !is_mission(*mission_type) => {
                vec![self.unsupported_type(*mission_type)]
            }
            MavMessage::MISSION_CLEAR_ALL(clear)
                if self.for_us(clear.target_system)
                    && !is_mission(clear.mission_type)
                    && clear.mission_type != MavMissionType::MAV_MISSION_TYPE_ALL =>
            {
                vec![self.unsupported_type(clear.mission_type)]
            }
            MavMessage::MISSION_COUNT(count) if self.for_us(count.target_system) => {
                self.mission_count(count.count, now_ns)
            }
            MavMessage::MISSION_ITEM_INT(item) if self.for_us(item.target_system) => {
                self.mission_item(item, now_ns)
            }
            MavMessage::MISSION_ITEM(item) if self.for_us(item.target_system) => {
                match int_form(item) {
                    Ok(item) => self.mission_item(&item, now_ns),
                    Err((result, why)) => {
                        self.upload = None;
                        vec![self.mission_ack(result), Action::Refused(why)]
                    }
                }
            }
            MavMessage::MISSION_CLEAR_ALL(clear) if self.for_us(clear.target_system) => {
                self.upload = None;
                let plan = self.make_plan(&[], now_ns);
                vec![
                    Action::Plan(Box::new(plan)),
                    self.mission_ack(MavMissionResult::MAV_MISSION_ACCEPTED),
                ]
            }
            MavMessage::MISSION_SET_CURRENT(set) if self.for_us(set.target_system) => {
                match self.set_current(set.seq, now_ns) {
                    Ok(command) => vec![
                        Action::Command(command),
                        self.reply(MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
                            seq: set.seq,
                            total: self.plan.count as u16,
                            mission_id: self.plan.mission_id,
                            ..Default::default()
                        })),
                    ],
                    Err(why) => vec![Action::Refused(why)],
                }
            }
            MavMessage::MISSION_REQUEST_LIST(list) if self.for_us(list.target_system) => {
                vec![self.reply(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                    count: self.plan.items().len() as u16,
                    target_system: header.system_id as u8,
                    target_component: header.component_id,
                    opaque_id: self.plan.mission_id,
                    ..Default::default()
                }))]
            }
            MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq,
                target_system,
                ..
            })
            | MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
                seq, target_system, ..
            }) if self.for_us(*target_system) => match self.plan.items().get(*seq as usize) {
                Some(item) => vec![self.reply(self.item_to_mavlink(*seq, item, header))],
                None => vec![self.mission_ack(MavMissionResult::MAV_MISSION_INVALID_SEQUENCE)],
            },
            MavMessage::PARAM_REQUEST_LIST(list) if self.for_us(list.target_system) => {
                // A datagram per parameter: at most one list per interval, whoever asks.
                if self
                    .last_param_list_ns
                    .is_some_and(|last| now_ns.saturating_sub(last) < PARAM_LIST_INTERVAL_NS)
                {
                    return Vec::new();
                }
                self.last_param_list_ns = Some(now_ns);
                self.params.request_list()
            }
            MavMessage::PARAM_REQUEST_READ(read) if self.for_us(read.target_system) => {
                self.params.request_read(read)
            }
            MavMessage::PARAM_SET(set) if self.for_us(set.target_system) => {
                self.params.set(set, now_ns)
            }
            _ => Vec::new(),
        }
    }

    /// The ground station's heartbeat time-out: once a HEARTBEAT was heard, none for
    /// `gcs_link.timeout_s` while the vehicle is at the surface (`depth_m` below
    /// `surfaced_depth_m`) takes `gcs_link.action`, once per silence.
    pub fn check_gcs_link(&mut self, now_ns: u64, depth_m: Option<f64>) -> Vec<Action> {
        let Some(last) = self.last_gcs_heartbeat_ns else {
            return Vec::new();
        };
        let silent_ns = now_ns.saturating_sub(last);
        let surfaced = depth_m.is_some_and(|d| d < self.gcs_link.surfaced_depth_m);
        if self.gcs_timed_out || !surfaced || (silent_ns as f64) < self.gcs_link.timeout_s * 1e9 {
            return Vec::new();
        }
        self.gcs_timed_out = true;
        let why = format!("ground station silent {:.0} s", silent_ns as f64 / 1e9);
        let mode = match self.gcs_link.action {
            TimeoutAction::None => return vec![Action::Notice(why)],
            TimeoutAction::Idle => ControlMode::Idle,
            TimeoutAction::Surface => ControlMode::Surface,
        };
        vec![
            Action::Notice(format!("{why}: {mode:?}")),
            Action::Command(self.set_mode(mode, f64::NAN, f64::NAN, f64::NAN, now_ns)),
        ]
    }

    fn manual_input(&self, input: &MANUAL_CONTROL_DATA, now_ns: u64) -> Command {
        // INT16_MAX: the axis is not given.
        let axis = |v: i16| {
            if v == i16::MAX {
                0.0
            } else {
                f64::from(v.clamp(-1000, 1000)) / 1000.0
            }
        };
        Command {
            kind: CommandKind::ManualInput,
            rudder_rad: axis(input.r) * self.manual.rudder_limit_deg.to_radians(),
            thrust_n: axis(input.x) * self.max_thrust_n,
            mass_position_m: -axis(input.z) * self.manual.mass_limit_m,
            ..self.plain(CommandKind::ManualInput, now_ns)
        }
    }

    /// Re-requests a missing upload item, or gives the upload up.
    pub fn tick(&mut self, now_ns: u64) -> Vec<Action> {
        let mut actions = self.params.tick(now_ns);
        actions.extend(self.tick_upload(now_ns));
        actions
    }

    fn tick_upload(&mut self, now_ns: u64) -> Vec<Action> {
        let Some(upload) = &mut self.upload else {
            return Vec::new();
        };
        if now_ns.saturating_sub(upload.requested_ns) < UPLOAD_RETRY_NS {
            return Vec::new();
        }
        if upload.retries >= UPLOAD_RETRIES {
            self.upload = None;
            return vec![
                self.mission_ack(MavMissionResult::MAV_MISSION_OPERATION_CANCELLED),
                Action::Refused(
                    "mission upload timed out: the ground station stopped sending items".into(),
                ),
            ];
        }
        upload.retries += 1;
        upload.requested_ns = now_ns;
        let next = upload.items.len() as u16;
        vec![self.request_item(next)]
    }

    fn reply(&self, message: MavMessage) -> Action {
        Action::Reply(message)
    }

    fn mission_ack(&self, result: MavMissionResult) -> Action {
        Action::Reply(MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: self.gcs_system_id,
            target_component: 0,
            mavtype: result,
            opaque_id: if result == MavMissionResult::MAV_MISSION_ACCEPTED {
                self.plan.mission_id
            } else {
                0
            },
            ..Default::default()
        }))
    }

    /// MAV_MISSION_UNSUPPORTED for a plan type the vehicle does not hold (fence, rally).
    fn unsupported_type(&self, mission_type: MavMissionType) -> Action {
        Action::Reply(MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: self.gcs_system_id,
            target_component: 0,
            mavtype: MavMissionResult::MAV_MISSION_UNSUPPORTED,
            mission_type,
            opaque_id: 0,
        }))
    }

    /// Why mode and mission commands are refused now: an abort is latched.
    fn control_down(&self) -> Option<String> {
        (!self.control_running).then(|| {
            "control is not running (no setpoint for 200 ms): the command cannot be obeyed now"
                .to_owned()
        })
    }

    fn aborted(&self) -> Option<String> {
        self.abort_latched
            .then(|| "aborted: the abort is latched until it is reset".to_owned())
    }

    fn request_item(&self, seq: u16) -> Action {
        Action::Reply(MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: self.gcs_system_id,
            target_component: 0,
            ..Default::default()
        }))
    }

    fn command_ack(&self, command: MavCmd, result: MavResult) -> Action {
        Action::Reply(MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command,
            result,
            target_system: self.gcs_system_id,
            ..Default::default()
        }))
    }

    /// A command refused: its COMMAND_ACK with `result`, and why (a STATUSTEXT).
    fn command_refused(&self, command: MavCmd, result: MavResult, why: String) -> Vec<Action> {
        vec![self.command_ack(command, result), Action::Refused(why)]
    }

    fn set_mode(
        &self,
        mode: ControlMode,
        heading_deg: f64,
        depth_m: f64,
        speed_mps: f64,
        now_ns: u64,
    ) -> Command {
        Command {
            header: Header::stamped(now_ns, source::TOOL),
            kind: CommandKind::SetMode,
            mode,
            heading_rad: heading_deg.to_radians(),
            depth_m,
            speed_mps,
            issuer: Name32::new("auv-telemetry"),
            ..Command::default()
        }
    }

    fn plain(&self, kind: CommandKind, now_ns: u64) -> Command {
        Command {
            header: Header::stamped(now_ns, source::TOOL),
            kind,
            heading_rad: f64::NAN,
            depth_m: f64::NAN,
            speed_mps: f64::NAN,
            issuer: Name32::new("auv-telemetry"),
            ..Command::default()
        }
    }

    /// The command that makes waypoint `seq` the current one, if the plan has it (items after
    /// a surface item are not flown).
    fn set_current(&self, seq: u16, now_ns: u64) -> Result<Command, String> {
        let flown = self
            .plan
            .items()
            .iter()
            .take_while(|i| i.kind != MissionItemKind::Surface)
            .count();
        if usize::from(seq) >= flown {
            return Err(format!("no waypoint {seq} (the plan flies {flown})"));
        }
        Ok(Command {
            arg: u32::from(seq),
            ..self.plain(CommandKind::SetWaypoint, now_ns)
        })
    }

    fn command_long(&mut self, command: &COMMAND_LONG_DATA, now_ns: u64) -> Vec<Action> {
        let nan_if_zero = |v: f32| {
            if v.is_finite() && v != 0.0 {
                f64::from(v)
            } else {
                f64::NAN
            }
        };
        let accepted = |s: &Self, action: Action| {
            vec![
                action,
                s.command_ack(command.command, MavResult::MAV_RESULT_ACCEPTED),
            ]
        };
        let moves_the_vehicle = matches!(
            command.command,
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM
                | MavCmd::MAV_CMD_DO_SET_MODE
                | MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT
                | MavCmd::MAV_CMD_MISSION_START
        );
        // Disarming is idle, which an abort allows; everything else waits for the reset.
        let disarm =
            command.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM && command.param1 < 0.5;
        if moves_the_vehicle
            && !disarm
            && let Some(why) = self.aborted()
        {
            return self.command_refused(command.command, MavResult::MAV_RESULT_DENIED, why);
        }
        if moves_the_vehicle
            && !disarm
            && let Some(why) = self.control_down()
        {
            return self.command_refused(
                command.command,
                MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
                why,
            );
        }
        match command.command {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                if command.param1 >= 0.5 {
                    accepted(self, Action::Command(self.plain(CommandKind::Arm, now_ns)))
                } else {
                    // Disarmed is idle: no thrust, rudder centred, mass aft.
                    accepted(
                        self,
                        Action::Command(self.set_mode(
                            ControlMode::Idle,
                            f64::NAN,
                            f64::NAN,
                            f64::NAN,
                            now_ns,
                        )),
                    )
                }
            }
            MavCmd::MAV_CMD_DO_SET_MODE => {
                let custom = command.param2 as u32;
                let custom_flag = (command.param1 as u32)
                    & u32::from(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits())
                    != 0;
                // 0 or NaN keeps the current one; an infinity is refused by the limits.
                let keep_if_zero = |v: f32| {
                    if v == 0.0 { f64::NAN } else { f64::from(v) }
                };
                let (depth_m, speed_mps) =
                    (keep_if_zero(command.param4), keep_if_zero(command.param5));
                if let Err(error) = self.check_hold(depth_m, speed_mps) {
                    return self.command_refused(
                        command.command,
                        MavResult::MAV_RESULT_DENIED,
                        format!("DO_SET_MODE: {error}"),
                    );
                }
                match control_mode(custom).filter(|_| custom_flag) {
                    // param3: heading to hold (deg), param4: depth (m), param5: speed (m/s);
                    // 0 or NaN: keep the current one.
                    Some(mode) => accepted(
                        self,
                        Action::Command(self.set_mode(
                            mode,
                            nan_if_zero(command.param3),
                            depth_m,
                            speed_mps,
                            now_ns,
                        )),
                    ),
                    None => vec![self.command_ack(command.command, MavResult::MAV_RESULT_DENIED)],
                }
            }
            MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT => {
                let seq = command.param1;
                let valid = seq.is_finite() && seq >= 0.0 && seq < f32::from(u16::MAX);
                match valid.then(|| self.set_current(seq as u16, now_ns)) {
                    Some(Ok(set)) => accepted(self, Action::Command(set)),
                    _ => vec![self.command_ack(command.command, MavResult::MAV_RESULT_DENIED)],
                }
            }
            MavCmd::MAV_CMD_MISSION_START => {
                if self.plan.items().is_empty() {
                    self.command_refused(
                        command.command,
                        MavResult::MAV_RESULT_DENIED,
                        "mission start: no mission loaded".into(),
                    )
                } else if self.control_mission_id != Some(self.plan.mission_id) {
                    // Control (restarted, or not yet running) does not hold the plan: starting
                    // now would fly nothing, or an older plan.
                    self.command_refused(
                        command.command,
                        MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
                        format!(
                            "mission start: control holds no plan {:08x} yet",
                            self.plan.mission_id
                        ),
                    )
                } else {
                    accepted(
                        self,
                        Action::Command(self.set_mode(
                            ControlMode::Mission,
                            f64::NAN,
                            f64::NAN,
                            f64::NAN,
                            now_ns,
                        )),
                    )
                }
            }
            MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH | MavCmd::MAV_CMD_NAV_LAND => accepted(
                self,
                Action::Command(self.set_mode(
                    ControlMode::Surface,
                    f64::NAN,
                    f64::NAN,
                    f64::NAN,
                    now_ns,
                )),
            ),
            MavCmd::MAV_CMD_DO_FLIGHTTERMINATION if command.param1 >= 0.5 => accepted(
                self,
                Action::Abort(Abort {
                    header: Header::stamped(now_ns, source::TOOL),
                    active: true,
                    issuer: Name32::new("auv-telemetry"),
                    reason: Text96::new(
                        "abort from the ground station (MAV_CMD_DO_FLIGHTTERMINATION)",
                    ),
                    ..Abort::default()
                }),
            ),
            _ => vec![self.command_ack(command.command, MavResult::MAV_RESULT_UNSUPPORTED)],
        }
    }

    fn mission_count(&mut self, count: u16, now_ns: u64) -> Vec<Action> {
        if count == 0 {
            self.upload = None;
            let plan = self.make_plan(&[], now_ns);
            return vec![
                Action::Plan(Box::new(plan)),
                self.mission_ack(MavMissionResult::MAV_MISSION_ACCEPTED),
            ];
        }
        if count as usize > MissionPlan::CAPACITY * 2 {
            return vec![self.mission_ack(MavMissionResult::MAV_MISSION_NO_SPACE)];
        }
        self.upload = Some(Upload {
            count,
            items: Vec::with_capacity(count as usize),
            requested_ns: now_ns,
            retries: 0,
        });
        vec![self.request_item(0)]
    }

    fn mission_item(&mut self, item: &MISSION_ITEM_INT_DATA, now_ns: u64) -> Vec<Action> {
        let Some(upload) = &mut self.upload else {
            return vec![self.mission_ack(MavMissionResult::MAV_MISSION_DENIED)];
        };
        let next = upload.items.len() as u16;
        if item.seq != next {
            // A duplicate or one ahead: ask again for the one we need.
            upload.requested_ns = now_ns;
            return vec![self.request_item(next)];
        }
        upload.items.push(item.clone());
        upload.requested_ns = now_ns;
        upload.retries = 0;
        if upload.items.len() < upload.count as usize {
            return vec![self.request_item(next + 1)];
        }
        let items = std::mem::take(&mut upload.items);
        self.upload = None;
        match self.convert(&items) {
            Ok(converted) => {
                let plan = self.make_plan(&converted, now_ns);
                vec![
                    Action::Plan(Box::new(plan)),
                    self.mission_ack(MavMissionResult::MAV_MISSION_ACCEPTED),
                ]
            }
            Err((result, why)) => vec![self.mission_ack(result), Action::Refused(why)],
        }
    }

    fn make_plan(&mut self, items: &[MissionItem], now_ns: u64) -> MissionPlan {
        let mut plan = MissionPlan {
            header: Header::stamped(now_ns, source::TOOL),
            // Random: a restarted ground link (or vehicle) never reuses a predecessor's id.
            mission_id: auv_runtime::random::nonzero_u32(),
            ..MissionPlan::default()
        };
        for (slot, item) in plan.items.iter_mut().zip(items) {
            *slot = *item;
        }
        plan.count = items.len().min(MissionPlan::CAPACITY) as u32;
        self.plan = plan;
        plan
    }

    /// MISSION_ITEM_INTs → mission items: NAV_WAYPOINT in a global frame (altitude below the
    /// surface is depth) or LOCAL_NED (z is depth), DO_CHANGE_SPEED for the legs after it,
    /// NAV_LAND or NAV_RETURN_TO_LAUNCH as a surface item.
    fn convert(
        &self,
        items: &[MISSION_ITEM_INT_DATA],
    ) -> Result<Vec<MissionItem>, (MavMissionResult, String)> {
        let mut speed = self.defaults.speed_mps;
        let mut out = Vec::with_capacity(items.len());
        for item in items {
            match item.command {
                MavCmd::MAV_CMD_NAV_WAYPOINT => {
                    let (north_m, east_m, depth_m) = match item.frame {
                        MavFrame::MAV_FRAME_GLOBAL
                        | MavFrame::MAV_FRAME_GLOBAL_INT
                        | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
                        | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT => {
                            let ned = self.origin.to_ned(
                                f64::from(item.x) / 1e7,
                                f64::from(item.y) / 1e7,
                                self.origin.altitude_m,
                            );
                            (ned[0], ned[1], -f64::from(item.z))
                        }
                        MavFrame::MAV_FRAME_LOCAL_NED => (
                            f64::from(item.x) / 1e4,
                            f64::from(item.y) / 1e4,
                            f64::from(item.z),
                        ),
                        other => {
                            return Err((
                                MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME,
                                format!("item {}: frame {other:?} is not supported", item.seq),
                            ));
                        }
                    };
                    if !(depth_m.is_finite() && depth_m >= 0.0) {
                        return Err((
                            MavMissionResult::MAV_MISSION_INVALID_PARAM7,
                            format!(
                                "item {}: {depth_m} m is not a depth (altitude must be ≤ 0)",
                                item.seq
                            ),
                        ));
                    }
                    let acceptance = if item.param2 > 0.0 {
                        f64::from(item.param2)
                    } else {
                        self.defaults.acceptance_radius_m
                    };
                    let waypoint = MissionItem {
                        kind: MissionItemKind::Waypoint,
                        north_m,
                        east_m,
                        depth_m,
                        altitude_m: f64::NAN,
                        speed_mps: speed,
                        segment_time_s: 0.0,
                        acceptance_radius_m: acceptance,
                        ..MissionItem::default()
                    };
                    self.within_limits(item.seq, &waypoint)?;
                    out.push(waypoint);
                }
                MavCmd::MAV_CMD_DO_CHANGE_SPEED => {
                    // param2 -1 (or 0): no change.
                    if item.param2 > 0.0 || item.param2.is_nan() {
                        speed = f64::from(item.param2);
                        if let Err(error) = self.limits.check_speed_mps(speed) {
                            return Err((
                                MavMissionResult::MAV_MISSION_INVALID_PARAM2,
                                format!("item {}: {error}", item.seq),
                            ));
                        }
                    }
                }
                MavCmd::MAV_CMD_NAV_LAND | MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => {
                    out.push(MissionItem {
                        kind: MissionItemKind::Surface,
                        depth_m: 0.0,
                        altitude_m: f64::NAN,
                        speed_mps: speed,
                        acceptance_radius_m: self.defaults.acceptance_radius_m,
                        ..MissionItem::default()
                    });
                }
                other => {
                    return Err((
                        MavMissionResult::MAV_MISSION_UNSUPPORTED,
                        format!("item {}: {other:?} is not supported", item.seq),
                    ));
                }
            }
        }
        if out.len() > MissionPlan::CAPACITY {
            return Err((
                MavMissionResult::MAV_MISSION_NO_SPACE,
                format!(
                    "{} items; the vehicle holds {}",
                    out.len(),
                    MissionPlan::CAPACITY
                ),
            ));
        }
        Ok(out)
    }

    /// A depth or speed to hold (NaN: keep the current one) within the operating limits.
    fn check_hold(&self, depth_m: f64, speed_mps: f64) -> Result<(), LimitError> {
        if !depth_m.is_nan() {
            self.limits.check_depth_m(depth_m)?;
        }
        if !speed_mps.is_nan() {
            self.limits.check_speed_mps(speed_mps)?;
        }
        Ok(())
    }

    /// `converted` (from upload item `seq`) within the operating limits, or the MISSION_ACK
    /// result naming the parameter that is not.
    fn within_limits(
        &self,
        seq: u16,
        converted: &MissionItem,
    ) -> Result<(), (MavMissionResult, String)> {
        self.limits.check_item(converted).map_err(|error| {
            let result = match error.field {
                "acceptance_radius_m" => MavMissionResult::MAV_MISSION_INVALID_PARAM2,
                "north_m" | "range_m" => MavMissionResult::MAV_MISSION_INVALID_PARAM5_X,
                "east_m" => MavMissionResult::MAV_MISSION_INVALID_PARAM6_Y,
                "depth_m" | "altitude_m" => MavMissionResult::MAV_MISSION_INVALID_PARAM7,
                _ => MavMissionResult::MAV_MISSION_INVALID,
            };
            (result, format!("item {seq}: {error}"))
        })
    }

    /// A held item as the ground station reads it back: global frame, altitude = -depth.
    fn item_to_mavlink(&self, seq: u16, item: &MissionItem, to: &MavHeader) -> MavMessage {
        let (command, x, y, z) = match item.kind {
            MissionItemKind::Waypoint => {
                let (lat, lon) = self.origin.to_geodetic(item.north_m, item.east_m);
                let depth = if item.depth_m.is_finite() {
                    item.depth_m
                } else {
                    0.0
                };
                (
                    MavCmd::MAV_CMD_NAV_WAYPOINT,
                    (lat * 1e7).round() as i32,
                    (lon * 1e7).round() as i32,
                    -depth as f32,
                )
            }
            MissionItemKind::Surface => (MavCmd::MAV_CMD_NAV_LAND, 0, 0, 0.0),
        };
        MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            param1: 0.0,
            param2: item.acceptance_radius_m as f32,
            param3: 0.0,
            param4: f32::NAN,
            x,
            y,
            z,
            seq,
            command,
            target_system: to.system_id as u8,
            target_component: to.component_id,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            current: u8::from(seq == 0),
            autocontinue: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        })
    }
}

fn is_mission(mission_type: MavMissionType) -> bool {
    mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION
}

/// MISSION_ITEM (the float form, still sent by older ground stations) as MISSION_ITEM_INT:
/// a global frame's degrees → degrees × 1e7, a local frame's metres → metres × 1e4; a
/// coordinate that is not a number, or off the globe, is refused naming its parameter.
fn int_form(item: &MISSION_ITEM_DATA) -> Result<MISSION_ITEM_INT_DATA, (MavMissionResult, String)> {
    let global = matches!(
        item.frame,
        MavFrame::MAV_FRAME_GLOBAL
            | MavFrame::MAV_FRAME_GLOBAL_INT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    );
    let positional = item.command == MavCmd::MAV_CMD_NAV_WAYPOINT;
    let (scale, x_max, y_max) = if global {
        (1e7, 90.0, 180.0)
    } else {
        (1e4, 2e5, 2e5)
    };
    let scaled = |value: f32, max: f64, result, name| {
        let value = f64::from(value);
        if !positional {
            return Ok(0);
        }
        if value.is_finite() && value.abs() <= max {
            Ok((value * scale).round() as i32)
        } else {
            Err((
                result,
                format!("item {}: {name} {value} is not a position", item.seq),
            ))
        }
    };
    let x = scaled(
        item.x,
        x_max,
        MavMissionResult::MAV_MISSION_INVALID_PARAM5_X,
        "x",
    )?;
    let y = scaled(
        item.y,
        y_max,
        MavMissionResult::MAV_MISSION_INVALID_PARAM6_Y,
        "y",
    )?;
    let frame = match item.frame {
        MavFrame::MAV_FRAME_GLOBAL => MavFrame::MAV_FRAME_GLOBAL_INT,
        MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT => MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        other => other,
    };
    Ok(MISSION_ITEM_INT_DATA {
        param1: item.param1,
        param2: item.param2,
        param3: item.param3,
        param4: item.param4,
        x,
        y,
        z: item.z,
        seq: item.seq,
        command: item.command,
        target_system: item.target_system,
        target_component: item.target_component,
        frame,
        current: item.current,
        autocontinue: item.autocontinue,
        mission_type: item.mission_type,
    })
}

/// The message's MAVLink name, for logs.
pub fn message_name(message: &MavMessage) -> &'static str {
    use mavlink::Message;
    message.message_name()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn handle(
        link: &mut GroundLink,
        header: &MavHeader,
        message: &MavMessage,
        now_ns: u64,
    ) -> Vec<Action> {
        handled(link, header, message, false, now_ns)
    }

    fn handled(
        link: &mut GroundLink,
        header: &MavHeader,
        message: &MavMessage,
        signed: bool,
        now_ns: u64,
    ) -> Vec<Action> {
        let mut actions = Vec::new();
        link.handle(header, message, signed, now_ns, &mut actions);
        actions
    }

    fn link() -> GroundLink {
        let mut link = GroundLink::new(
            1,
            1,
            255,
            Origin {
                latitude_deg: 35.1,
                longitude_deg: 129.1,
                altitude_m: 0.0,
            },
            MissionDefaults::default(),
        );
        link.control_running = true;
        link
    }

    fn from(system_id: u32) -> MavHeader {
        MavHeader {
            system_id,
            component_id: 190,
            sequence: 0,
        }
    }

    fn item(seq: u16, command: MavCmd, frame: MavFrame, x: i32, y: i32, z: f32) -> MavMessage {
        MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            param1: 0.0,
            param2: 0.0,
            param3: 0.0,
            param4: 0.0,
            x,
            y,
            z,
            seq,
            command,
            target_system: 1,
            target_component: 1,
            frame,
            current: 0,
            autocontinue: 1,
            ..Default::default()
        })
    }

    fn count(n: u16) -> MavMessage {
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: n,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        })
    }

    /// What `actions` are, in a line (a plan's Debug form is 64 items long).
    fn brief(actions: &[Action]) -> String {
        use mavlink::Message;
        let names: Vec<String> = actions
            .iter()
            .map(|a| match a {
                Action::Reply(MavMessage::MISSION_ACK(ack)) => {
                    format!("MISSION_ACK {:?}", ack.mavtype)
                }
                Action::Reply(MavMessage::COMMAND_ACK(ack)) => {
                    format!("COMMAND_ACK {:?}", ack.result)
                }
                Action::Reply(m) => m.message_name().to_owned(),
                Action::Plan(p) => format!("Plan({} items)", p.count),
                Action::Refused(why) => format!("Refused({why})"),
                Action::Notice(text) => format!("Notice({text})"),
                Action::Command(c) => format!("Command({:?} {:?})", c.kind, c.mode),
                Action::Abort(_) => "Abort".to_owned(),
                Action::ParamSet(p) => format!("ParamSet({})", p.id),
            })
            .collect();
        names.join(", ")
    }

    fn requested(actions: &[Action]) -> Option<u16> {
        actions.iter().find_map(|a| match a {
            Action::Reply(MavMessage::MISSION_REQUEST_INT(r)) => Some(r.seq),
            _ => None,
        })
    }

    fn acked(actions: &[Action]) -> Option<MavMissionResult> {
        actions.iter().find_map(|a| match a {
            Action::Reply(MavMessage::MISSION_ACK(a)) => Some(a.mavtype),
            _ => None,
        })
    }

    /// A MAVLink 2 frame of message `id` with `payload` as a ground station sends it, extension
    /// fields included (whatever this build of the dialect knows of them).
    fn raw_frame(id: u32, payload: &[u8]) -> Vec<u8> {
        use mavlink::Message;
        let mut frame = vec![0xfd, payload.len() as u8, 0, 0, 0, 255, 190];
        frame.extend_from_slice(&id.to_le_bytes()[..3]);
        frame.extend_from_slice(payload);
        let crc = mavlink::calculate_crc(&frame[1..], MavMessage::extra_crc(id));
        frame.extend_from_slice(&crc.to_le_bytes());
        frame
    }

    /// The frames of `bytes` handled by `link`, as the ground link's loop does.
    fn handle_bytes(link: &mut GroundLink, bytes: &[u8], now_ns: u64) -> Vec<Action> {
        let mut reader = crate::frames::FrameReader::default();
        assert_eq!(reader.push(bytes), 0);
        let mut frames = Vec::new();
        assert_eq!(reader.read_into(None, &mut frames, usize::MAX), 0);
        assert_eq!(frames.len(), 1, "one frame in {bytes:02x?}");
        handled(link, &frames[0].header, &frames[0].message, false, now_ns)
    }

    fn held_plan(link: &mut GroundLink) -> MissionPlan {
        let mut plan = MissionPlan {
            mission_id: 77,
            count: 2,
            ..MissionPlan::default()
        };
        plan.items[0].kind = MissionItemKind::Waypoint;
        plan.items[1].kind = MissionItemKind::Waypoint;
        link.plan_seen(&plan);
        plan
    }

    /// QGroundControl clears and uploads the geofence and the rally points with the same
    /// messages as the mission, told apart by the `mission_type` extension field.
    #[test]
    fn fence_and_rally_plans_never_touch_the_mission() {
        const MISSION_TYPE_FENCE: u8 = 1;
        const MISSION_TYPE_RALLY: u8 = 2;
        const MAV_MISSION_UNSUPPORTED: u8 = 3;
        let mut link = link();
        let plan = held_plan(&mut link);
        let unsupported = |actions: &[Action]| {
            assert!(
                !actions.iter().any(|a| matches!(a, Action::Plan(_))),
                "the mission was touched: {}",
                brief(actions)
            );
            assert!(
                actions
                    .iter()
                    .any(|a| matches!(a, Action::Reply(MavMessage::MISSION_ACK(ack))
                    if ack.mavtype as u8 == MAV_MISSION_UNSUPPORTED)),
                "not answered MAV_MISSION_UNSUPPORTED: {}",
                brief(actions)
            );
        };
        // MISSION_CLEAR_ALL (45): target system, target component, mission_type.
        let clear_fence = raw_frame(45, &[1, 1, MISSION_TYPE_FENCE]);
        unsupported(&handle_bytes(&mut link, &clear_fence, 1));
        // MISSION_COUNT (44): count (u16), target system, target component, mission_type.
        let rally_upload = raw_frame(44, &[3, 0, 1, 1, MISSION_TYPE_RALLY]);
        let actions = handle_bytes(&mut link, &rally_upload, 2);
        assert_eq!(requested(&actions), None, "a rally upload was started");
        unsupported(&actions);
        // MISSION_REQUEST_LIST (43): target system, target component, mission_type.
        let fence_download = raw_frame(43, &[1, 1, MISSION_TYPE_FENCE]);
        let actions = handle_bytes(&mut link, &fence_download, 3);
        assert!(
            !actions
                .iter()
                .any(|a| matches!(a, Action::Reply(MavMessage::MISSION_COUNT(c)) if c.count == 2)),
            "the mission was offered as the fence: {}",
            brief(&actions)
        );
        // The mission is still there to download, and a plain clear still clears it.
        let back = handle(
            &mut link,
            &from(255),
            &MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
                target_system: 1,
                target_component: 1,
                ..Default::default()
            }),
            4,
        );
        assert!(
            matches!(&back[0], Action::Reply(MavMessage::MISSION_COUNT(c)) if c.count == plan.count as u16)
        );
        let clear_mission = raw_frame(45, &[1, 1, 0]);
        let actions = handle_bytes(&mut link, &clear_mission, 5);
        assert!(
            actions
                .iter()
                .any(|a| matches!(a, Action::Plan(p) if p.count == 0))
        );
    }

    /// MISSION_ITEM, the float form of MISSION_ITEM_INT, which older stations upload with.
    #[test]
    fn an_upload_in_the_float_form_becomes_the_same_plan() {
        let mut link = link();
        let gcs = from(255);
        assert_eq!(requested(&handle(&mut link, &gcs, &count(2), 0)), Some(0));
        let (lat, lon) = link.origin.to_geodetic(30.0, 40.0);
        let float_item = |seq: u16, frame, x: f32, y: f32, z: f32| {
            MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
                param2: 4.0,
                x,
                y,
                z,
                seq,
                command: MavCmd::MAV_CMD_NAV_WAYPOINT,
                target_system: 1,
                target_component: 1,
                frame,
                autocontinue: 1,
                ..Default::default()
            })
        };
        let actions = handle(
            &mut link,
            &gcs,
            &float_item(0, MavFrame::MAV_FRAME_LOCAL_NED, 25.0, -10.0, 2.0),
            1,
        );
        assert_eq!(requested(&actions), Some(1), "{}", brief(&actions));
        let actions = handle(
            &mut link,
            &gcs,
            &float_item(
                1,
                MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                lat as f32,
                lon as f32,
                -3.0,
            ),
            2,
        );
        assert_eq!(
            acked(&actions),
            Some(MavMissionResult::MAV_MISSION_ACCEPTED),
            "{}",
            brief(&actions)
        );
        let plan = actions
            .iter()
            .find_map(|a| match a {
                Action::Plan(p) => Some(**p),
                _ => None,
            })
            .unwrap();
        let items = plan.items();
        assert_eq!(
            (items[0].north_m, items[0].east_m, items[0].depth_m),
            (25.0, -10.0, 2.0)
        );
        assert_eq!(items[0].acceptance_radius_m, 4.0);
        // f32 degrees: about 0.5 m at this latitude.
        assert!(
            (items[1].north_m - 30.0).abs() < 2.0 && (items[1].east_m - 40.0).abs() < 2.0,
            "{:?}",
            &items[..2]
        );
        assert_eq!(items[1].depth_m, 3.0);
    }

    #[test]
    fn an_upload_in_local_and_global_frames_becomes_a_plan_with_depths_and_speeds() {
        let mut link = link();
        let gcs = from(255);
        assert_eq!(requested(&handle(&mut link, &gcs, &count(4), 0)), Some(0));
        let actions = handle(
            &mut link,
            &gcs,
            &item(
                0,
                MavCmd::MAV_CMD_NAV_WAYPOINT,
                MavFrame::MAV_FRAME_LOCAL_NED,
                250_000,
                -100_000,
                2.0,
            ),
            1,
        );
        assert_eq!(requested(&actions), Some(1));
        // DO_CHANGE_SPEED: 0.8 m/s for the legs after it.
        let mut speed = item(
            1,
            MavCmd::MAV_CMD_DO_CHANGE_SPEED,
            MavFrame::MAV_FRAME_MISSION,
            0,
            0,
            0.0,
        );
        if let MavMessage::MISSION_ITEM_INT(i) = &mut speed {
            i.param2 = 0.8;
        }
        assert_eq!(requested(&handle(&mut link, &gcs, &speed, 2)), Some(2));
        let (lat, lon) = link.origin.to_geodetic(30.0, 40.0);
        let global = item(
            2,
            MavCmd::MAV_CMD_NAV_WAYPOINT,
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            (lat * 1e7).round() as i32,
            (lon * 1e7).round() as i32,
            -3.5,
        );
        assert_eq!(requested(&handle(&mut link, &gcs, &global, 3)), Some(3));
        let actions = handle(
            &mut link,
            &gcs,
            &item(
                3,
                MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
                MavFrame::MAV_FRAME_MISSION,
                0,
                0,
                0.0,
            ),
            4,
        );
        assert_eq!(
            acked(&actions),
            Some(MavMissionResult::MAV_MISSION_ACCEPTED)
        );
        let plan = actions
            .iter()
            .find_map(|a| match a {
                Action::Plan(p) => Some(**p),
                _ => None,
            })
            .unwrap();
        let items = plan.items();
        assert_eq!(items.len(), 3);
        assert_eq!(
            (items[0].north_m, items[0].east_m, items[0].depth_m),
            (25.0, -10.0, 2.0)
        );
        assert_eq!(items[0].speed_mps, 1.5);
        assert!((items[1].north_m - 30.0).abs() < 0.02 && (items[1].east_m - 40.0).abs() < 0.02);
        assert_eq!(items[1].depth_m, 3.5);
        assert!((items[1].speed_mps - 0.8).abs() < 1e-6);
        assert_eq!(items[1].acceptance_radius_m, 3.0);
        assert_eq!(items[2].kind, MissionItemKind::Surface);
        // Read back: the count, then items in the global frame.
        let back = handle(
            &mut link,
            &gcs,
            &MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
                target_system: 1,
                target_component: 1,
                ..Default::default()
            }),
            5,
        );
        assert!(matches!(&back[0], Action::Reply(MavMessage::MISSION_COUNT(c)) if c.count == 3));
    }

    #[test]
    fn foreign_systems_are_refused_and_bad_items_reject_the_upload() {
        let mut link = link();
        let set_mode = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: 1.0,
            param2: 4.0,
            param3: 0.0,
            param4: 0.0,
            param5: 0.0,
            param6: 0.0,
            param7: 0.0,
            command: MavCmd::MAV_CMD_DO_SET_MODE,
            target_system: 1,
            target_component: 1,
            confirmation: 0,
        });
        let actions = handle(&mut link, &from(42), &set_mode, 0);
        assert!(matches!(&actions[..], [Action::Refused(why)] if why.contains("system 42")));
        assert!(matches!(
            handle(&mut link, &from(42), &count(2), 0)[..],
            [Action::Refused(_)]
        ));
        // The ground station's is obeyed and acked.
        let actions = handle(&mut link, &from(255), &set_mode, 0);
        assert!(matches!(&actions[0], Action::Command(c) if c.mode == ControlMode::Mission));
        assert!(
            matches!(&actions[1], Action::Reply(MavMessage::COMMAND_ACK(a)) if a.result == MavResult::MAV_RESULT_ACCEPTED)
        );
        // A positive altitude is not a depth; an unknown frame is refused.
        handle(&mut link, &from(255), &count(1), 0);
        let actions = handle(
            &mut link,
            &from(255),
            &item(
                0,
                MavCmd::MAV_CMD_NAV_WAYPOINT,
                MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                351_000_000,
                1_291_000_000,
                5.0,
            ),
            1,
        );
        assert_eq!(
            acked(&actions),
            Some(MavMissionResult::MAV_MISSION_INVALID_PARAM7)
        );
        handle(&mut link, &from(255), &count(1), 0);
        let actions = handle(
            &mut link,
            &from(255),
            &item(
                0,
                MavCmd::MAV_CMD_NAV_WAYPOINT,
                MavFrame::MAV_FRAME_BODY_FRD,
                0,
                0,
                1.0,
            ),
            1,
        );
        assert_eq!(
            acked(&actions),
            Some(MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME)
        );
        // MISSION_START with nothing loaded is denied.
        let mut start = set_mode.clone();
        if let MavMessage::COMMAND_LONG(c) = &mut start {
            c.command = MavCmd::MAV_CMD_MISSION_START;
        }
        let actions = handle(&mut link, &from(255), &start, 2);
        assert!(
            matches!(&actions[..], [Action::Reply(MavMessage::COMMAND_ACK(a)), Action::Refused(why)]
                if a.result == MavResult::MAV_RESULT_DENIED && why.contains("no mission loaded")),
            "{}",
            brief(&actions)
        );
    }

    #[test]
    fn with_signing_required_only_signed_commands_are_obeyed() {
        let mut link = link();
        link.require_signature = true;
        let arm = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: 1.0,
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            target_system: 1,
            ..COMMAND_LONG_DATA::default()
        });
        let actions = handled(&mut link, &from(255), &arm, false, 0);
        assert!(matches!(&actions[..], [Action::Refused(why)] if why.starts_with("unsigned")));
        let actions = handled(&mut link, &from(255), &arm, true, 0);
        assert!(matches!(&actions[0], Action::Command(c) if c.kind == CommandKind::Arm));
        // Heartbeats and requests for telemetry need no signature.
        let heartbeat = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
        assert!(handled(&mut link, &from(255), &heartbeat, false, 0).is_empty());
    }

    #[test]
    fn command_int_is_obeyed_as_command_long() {
        let mut link = link();
        let surface = MavMessage::COMMAND_INT(COMMAND_INT_DATA {
            command: MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
            target_system: 1,
            ..COMMAND_INT_DATA::default()
        });
        let actions = handle(&mut link, &from(255), &surface, 0);
        assert!(matches!(&actions[0], Action::Command(c) if c.mode == ControlMode::Surface));
        assert!(
            matches!(&actions[1], Action::Reply(MavMessage::COMMAND_ACK(a))
            if a.command == MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH && a.result == MavResult::MAV_RESULT_ACCEPTED)
        );
        assert!(matches!(
            handle(&mut link, &from(3), &surface, 0)[..],
            [Action::Refused(_)]
        ));
    }

    fn do_set_mode(custom_mode: f32, depth_m: f32, speed_mps: f32) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: 1.0,
            param2: custom_mode,
            param4: depth_m,
            param5: speed_mps,
            command: MavCmd::MAV_CMD_DO_SET_MODE,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        })
    }

    fn command_result(actions: &[Action]) -> Option<MavResult> {
        actions.iter().find_map(|a| match a {
            Action::Reply(MavMessage::COMMAND_ACK(ack)) => Some(ack.result),
            _ => None,
        })
    }

    /// A one-waypoint upload at `depth_m` with acceptance radius `radius_m`; the last reply.
    fn upload(link: &mut GroundLink, depth_m: f32, radius_m: f32) -> Vec<Action> {
        let gcs = from(255);
        assert_eq!(requested(&handle(link, &gcs, &count(1), 0)), Some(0));
        let mut waypoint = item(
            0,
            MavCmd::MAV_CMD_NAV_WAYPOINT,
            MavFrame::MAV_FRAME_LOCAL_NED,
            100_000,
            0,
            depth_m,
        );
        if let MavMessage::MISSION_ITEM_INT(i) = &mut waypoint {
            i.param2 = radius_m;
        }
        handle(link, &gcs, &waypoint, 1)
    }

    #[test]
    fn commands_and_uploads_outside_the_operating_limits_are_refused_saying_why() {
        let mut link = link();
        let gcs = from(255);
        // A depth hold of 5000 m, or at an infinite speed: denied, with the reason.
        for (depth, speed, field) in [
            (5000.0, 0.0, "depth_m"),
            (f32::INFINITY, 0.0, "depth_m"),
            (2.0, f32::INFINITY, "speed_mps"),
            (2.0, 9.0, "speed_mps"),
        ] {
            let actions = handle(&mut link, &gcs, &do_set_mode(3.0, depth, speed), 0);
            assert_eq!(
                command_result(&actions),
                Some(MavResult::MAV_RESULT_DENIED),
                "{depth} m at {speed} m/s: {}",
                brief(&actions)
            );
            assert!(
                actions
                    .iter()
                    .any(|a| matches!(a, Action::Refused(why) if why.contains(field))),
                "{}",
                brief(&actions)
            );
            assert!(!actions.iter().any(|a| matches!(a, Action::Command(_))));
        }
        // Within the limits, and 0 (keep the current one): obeyed.
        for (depth, speed) in [(20.0, 1.5), (0.0, 0.0)] {
            let actions = handle(&mut link, &gcs, &do_set_mode(3.0, depth, speed), 0);
            assert_eq!(
                command_result(&actions),
                Some(MavResult::MAV_RESULT_ACCEPTED)
            );
        }
        // An upload whose waypoint is too deep, or whose radius is infinite: rejected whole,
        // with the result naming the parameter, and nothing reaches control.
        for (depth, radius, result) in [
            (5000.0, 3.0, MavMissionResult::MAV_MISSION_INVALID_PARAM7),
            (
                2.0,
                f32::INFINITY,
                MavMissionResult::MAV_MISSION_INVALID_PARAM2,
            ),
        ] {
            let mut link = self::link();
            let actions = upload(&mut link, depth, radius);
            assert_eq!(acked(&actions), Some(result), "{}", brief(&actions));
            assert!(actions.iter().any(|a| matches!(a, Action::Refused(_))));
            assert!(!actions.iter().any(|a| matches!(a, Action::Plan(_))));
        }
        let actions = upload(&mut link, 2.0, 3.0);
        assert_eq!(
            acked(&actions),
            Some(MavMissionResult::MAV_MISSION_ACCEPTED)
        );
    }

    #[test]
    fn a_command_that_moves_the_vehicle_waits_for_a_running_control() {
        let mut link = link();
        link.control_running = false;
        let gcs = from(255);
        let mut arm = do_set_mode(0.0, 0.0, 0.0);
        if let MavMessage::COMMAND_LONG(c) = &mut arm {
            c.command = MavCmd::MAV_CMD_COMPONENT_ARM_DISARM;
            c.param1 = 1.0;
        }
        for message in [do_set_mode(3.0, 2.0, 1.0), arm.clone()] {
            let actions = handle(&mut link, &gcs, &message, 0);
            assert_eq!(
                command_result(&actions),
                Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED),
                "{}",
                brief(&actions)
            );
            assert!(actions.iter().any(|a| matches!(a, Action::Refused(_))));
            assert!(!actions.iter().any(|a| matches!(a, Action::Command(_))));
        }
        let set_mode = MavMessage::SET_MODE(SET_MODE_DATA {
            custom_mode: 3,
            target_system: 1,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        });
        let actions = handle(&mut link, &gcs, &set_mode, 0);
        assert!(!actions.iter().any(|a| matches!(a, Action::Command(_))));
        assert!(actions.iter().any(|a| matches!(a, Action::Refused(_))));
        // Disarming (idle) needs no control to be safe: it is passed on.
        if let MavMessage::COMMAND_LONG(c) = &mut arm {
            c.param1 = 0.0;
        }
        let actions = handle(&mut link, &gcs, &arm, 0);
        assert_eq!(
            command_result(&actions),
            Some(MavResult::MAV_RESULT_ACCEPTED)
        );
        link.control_running = true;
        let actions = handle(&mut link, &gcs, &do_set_mode(3.0, 2.0, 1.0), 0);
        assert_eq!(
            command_result(&actions),
            Some(MavResult::MAV_RESULT_ACCEPTED)
        );
    }

    #[test]
    fn a_mission_starts_only_once_control_holds_it_and_never_after_an_abort() {
        let mut link = link();
        let gcs = from(255);
        let actions = upload(&mut link, 2.0, 3.0);
        let Some(Action::Plan(plan)) = actions.iter().find(|a| matches!(a, Action::Plan(_))) else {
            panic!("{}", brief(&actions))
        };
        let mission_id = plan.mission_id;
        assert_ne!(mission_id, 0);
        let mut start = do_set_mode(0.0, 0.0, 0.0);
        if let MavMessage::COMMAND_LONG(c) = &mut start {
            c.command = MavCmd::MAV_CMD_MISSION_START;
        }
        // Control holds another plan (restarted after the upload, it has not got this one).
        link.control_mission_id = Some(mission_id ^ 1);
        let actions = handle(&mut link, &gcs, &start, 2);
        assert_eq!(
            command_result(&actions),
            Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED),
            "{}",
            brief(&actions)
        );
        assert!(!actions.iter().any(|a| matches!(a, Action::Command(_))));
        link.control_mission_id = Some(mission_id);
        let actions = handle(&mut link, &gcs, &start, 3);
        assert_eq!(
            command_result(&actions),
            Some(MavResult::MAV_RESULT_ACCEPTED)
        );
        // After an abort: mode and mission commands are denied, disarming (idle) is not.
        link.abort_latched = true;
        for message in [&start, &do_set_mode(4.0, 0.0, 0.0)] {
            let actions = handle(&mut link, &gcs, message, 4);
            assert_eq!(
                command_result(&actions),
                Some(MavResult::MAV_RESULT_DENIED),
                "{}",
                brief(&actions)
            );
            assert!(!actions.iter().any(|a| matches!(a, Action::Command(_))));
        }
        let mut disarm = do_set_mode(0.0, 0.0, 0.0);
        if let MavMessage::COMMAND_LONG(c) = &mut disarm {
            c.command = MavCmd::MAV_CMD_COMPONENT_ARM_DISARM;
            c.param1 = 0.0;
        }
        let actions = handle(&mut link, &gcs, &disarm, 5);
        assert_eq!(
            command_result(&actions),
            Some(MavResult::MAV_RESULT_ACCEPTED)
        );
    }

    #[test]
    fn upload_ids_are_random_and_never_repeat_across_links() {
        // Two links, as a ground link and its restarted successor: their first uploads differ.
        let ids: Vec<u32> = (0..8)
            .map(|_| {
                let mut link = link();
                let actions = upload(&mut link, 2.0, 3.0);
                actions
                    .iter()
                    .find_map(|a| match a {
                        Action::Plan(p) => Some(p.mission_id),
                        _ => None,
                    })
                    .unwrap()
            })
            .collect();
        let mut unique = ids.clone();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(unique.len(), ids.len(), "{ids:?}");
        assert!(!ids.contains(&0));
    }

    #[test]
    fn a_parameter_list_is_sent_at_most_once_every_two_seconds() {
        let mut link = link();
        let mut table = ipc_types::ParamTable {
            owner: ipc_types::Name16::new("control"),
            count: 1,
            ..ipc_types::ParamTable::default()
        };
        table.entries[0].id = ipc_types::Name16::new("STR_ETA");
        link.params.table_seen(&table);
        let list = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
        });
        let s = 1_000_000_000;
        let answered =
            |link: &mut GroundLink, now: u64| !handle(link, &from(255), &list, now).is_empty();
        assert!(answered(&mut link, 10 * s));
        assert!(!answered(&mut link, 11 * s), "a second list within 2 s");
        assert!(answered(&mut link, 12 * s + 1));
    }

    #[test]
    fn joystick_input_becomes_manual_commands_in_si_units() {
        let mut link = link();
        let stick = MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
            x: 500,
            y: 0,
            z: -1000,
            r: i16::MAX,
            buttons: 0,
            target: 1,
            ..Default::default()
        });
        let actions = handle(&mut link, &from(255), &stick, 7);
        let [Action::Command(c)] = &actions[..] else {
            panic!("{}", brief(&actions))
        };
        assert_eq!(c.kind, CommandKind::ManualInput);
        assert!((c.thrust_n - 0.5 * 36.3).abs() < 1e-9);
        assert_eq!(c.rudder_rad, 0.0); // INT16_MAX: axis not given
        assert!((c.mass_position_m - 0.1).abs() < 1e-9); // slider down: mass forward, dive
        assert_eq!(c.header.stamp_ns, 7);
        assert!(matches!(
            handle(&mut link, &from(9), &stick, 7)[..],
            [Action::Refused(_)]
        ));
    }

    #[test]
    fn a_silent_ground_station_at_the_surface_idles_the_vehicle_once() {
        let mut link = link();
        let s = 1_000_000_000u64;
        // Never heard: nothing to time out.
        assert!(link.check_gcs_link(100 * s, Some(0.0)).is_empty());
        let heartbeat = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
        handle(&mut link, &from(255), &heartbeat, 100 * s);
        assert!(link.check_gcs_link(109 * s, Some(0.0)).is_empty());
        // Silent past 10 s, but diving: no radio is expected down there.
        assert!(link.check_gcs_link(111 * s, Some(2.0)).is_empty());
        let actions = link.check_gcs_link(112 * s, Some(0.1));
        assert!(matches!(&actions[0], Action::Notice(n) if n.contains("silent")));
        assert!(matches!(&actions[1], Action::Command(c) if c.mode == ControlMode::Idle));
        assert!(link.check_gcs_link(130 * s, Some(0.1)).is_empty());
        // Heard again: a notice, and the next silence counts anew.
        let back = handle(&mut link, &from(255), &heartbeat, 131 * s);
        assert!(matches!(&back[..], [Action::Notice(_)]));
        assert_eq!(link.check_gcs_link(142 * s, Some(0.0)).len(), 2);
    }

    #[test]
    fn a_stalled_upload_is_re_requested_then_cancelled() {
        let mut link = link();
        assert_eq!(
            requested(&handle(&mut link, &from(255), &count(2), 0)),
            Some(0)
        );
        assert!(link.tick(1_000_000_000).is_empty());
        let mut now = 0;
        for _ in 0..UPLOAD_RETRIES {
            now += UPLOAD_RETRY_NS;
            assert_eq!(requested(&link.tick(now)), Some(0));
        }
        now += UPLOAD_RETRY_NS;
        let actions = link.tick(now);
        assert_eq!(
            acked(&actions),
            Some(MavMissionResult::MAV_MISSION_OPERATION_CANCELLED)
        );
        assert!(link.tick(now + 10 * UPLOAD_RETRY_NS).is_empty());
        // An item after the cancel is denied.
        let actions = handle(
            &mut link,
            &from(255),
            &item(
                0,
                MavCmd::MAV_CMD_NAV_WAYPOINT,
                MavFrame::MAV_FRAME_LOCAL_NED,
                0,
                0,
                1.0,
            ),
            now,
        );
        assert_eq!(acked(&actions), Some(MavMissionResult::MAV_MISSION_DENIED));
    }

    #[test]
    fn the_current_waypoint_is_set_by_message_and_by_command_within_the_flown_plan() {
        let mut link = link();
        let mut plan = MissionPlan {
            count: 3,
            ..MissionPlan::default()
        };
        plan.items[0].kind = MissionItemKind::Waypoint;
        plan.items[1].kind = MissionItemKind::Waypoint;
        plan.items[2].kind = MissionItemKind::Surface;
        link.plan_seen(&plan);
        let gcs = from(255);
        let set = |seq| {
            MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
                seq,
                target_system: 1,
                target_component: 1,
            })
        };
        let actions = handled(&mut link, &gcs, &set(1), false, 5);
        assert!(
            matches!(&actions[..], [Action::Command(c), Action::Reply(MavMessage::MISSION_CURRENT(m))]
                if c.kind == CommandKind::SetWaypoint && c.arg == 1 && m.seq == 1),
            "{}",
            brief(&actions)
        );
        // The surface item is not a waypoint to fly to.
        assert!(matches!(
            &handled(&mut link, &gcs, &set(2), false, 6)[..],
            [Action::Refused(_)]
        ));
        let command = |seq: f32| {
            MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                param1: seq,
                command: MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT,
                target_system: 1,
                target_component: 1,
                ..COMMAND_LONG_DATA::default()
            })
        };
        let actions = handled(&mut link, &gcs, &command(0.0), false, 7);
        assert!(
            matches!(&actions[..], [Action::Command(c), Action::Reply(MavMessage::COMMAND_ACK(a))]
                if c.arg == 0 && a.result == MavResult::MAV_RESULT_ACCEPTED),
            "{}",
            brief(&actions)
        );
        let actions = handled(&mut link, &gcs, &command(5.0), false, 8);
        assert!(
            matches!(&actions[..], [Action::Reply(MavMessage::COMMAND_ACK(a))] if a.result == MavResult::MAV_RESULT_DENIED),
            "{}",
            brief(&actions)
        );
        // From another system: refused like every command.
        let foreign = from(42);
        assert!(matches!(
            &handled(&mut link, &foreign, &set(0), false, 9)[..],
            [Action::Refused(_)]
        ));
    }
}
