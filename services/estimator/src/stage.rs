//! The estimator as a [`Stage`]: one filter step per `sensor/imu` sample (100 Hz, 20 ms
//! deadline), `nav/state` out right after the step carrying the IMU sample's `origin_ns`; the
//! GPS, DVL and depth samples that arrived since the last step are fused after it (into the
//! state at this step's time, as before it was published), so their corrections show in the
//! next step's output and the IMU → actuator chain waits on the IMU step alone. If the IMU goes
//! quiet it keeps publishing a propagated state flagged degraded, and stops claiming validity
//! after the filter's IMU time-out.
//!
//! Once aligned its checkpoint (`auv_estimator::checkpoint`) is written every cycle; a
//! successor started after a crash or a hang resumes from a fresh one (`resume_max_age_s`)
//! instead of aligning again, and reports ready at once.

use crate::bus::{
    aids_for_bus_index, depth_from_bus, dvl_from_bus, gps_from_bus, imu_from_bus, nav_to_bus,
};
use crate::checkpoint::CheckpointRecord;
use crate::params::index_of_aid;
use crate::{Config, Estimator, ImuSample, Mode, NavOutput, UpdateOutcome};
use auv_runtime::stage::{
    BusInbox, NoOptions, NoSideOutput, SideInput, Stage, StageConfig, StageCycle, StageError, Wake,
};
use auv_runtime::{Bus, BusError, Input};
use ipc_types::topics::{COMMAND, DEPTH, DVL, GPS, IMU, NAV_STATE};
use ipc_types::{CommandKind, NavState, ServiceState, source};
use tracing::{info, warn};

auv_runtime::counters! {
    /// The estimator's health counters.
    pub enum EstimatorCounter {
        ImuRejected = "imu_rejected",
        GpsRejected = "gps_rejected",
        DvlRejected = "dvl_rejected",
        DepthRejected = "depth_rejected",
        AidResets = "aid_resets",
        Propagated = "propagated",
        Resumed = "resumed",
        NotValid = "not_valid",
    }
}

/// What the estimator takes besides the IMU: the aids and the operator's aid switches.
#[derive(Debug, Clone, Copy)]
pub enum EstimatorInput {
    Gps(ipc_types::GpsFix),
    Dvl(ipc_types::DvlSample),
    Depth(ipc_types::DepthSample),
    Command(ipc_types::Command),
}

impl EstimatorInput {
    pub const GPS: usize = 0;
    pub const DVL: usize = 1;
    pub const DEPTH: usize = 2;
    pub const COMMAND: usize = 3;
}

impl SideInput for EstimatorInput {
    const PORTS: usize = 4;

    fn port(&self) -> usize {
        match self {
            Self::Gps(_) => Self::GPS,
            Self::Dvl(_) => Self::DVL,
            Self::Depth(_) => Self::DEPTH,
            Self::Command(_) => Self::COMMAND,
        }
    }

    fn subscribe(bus: &Bus) -> Result<BusInbox<Self>, BusError> {
        Ok(BusInbox::new()
            .topic(bus.subscriber(GPS)?, Self::Gps)
            .topic(bus.subscriber(DVL)?, Self::Dvl)
            .topic(bus.subscriber(DEPTH)?, Self::Depth)
            .topic(bus.subscriber(COMMAND)?, Self::Command))
    }
}

impl StageConfig for Config {
    fn parse(text: &str) -> Result<Self, StageError> {
        Config::parse(text).map_err(Into::into)
    }
}

/// The navigation filter between the bus and its own types.
pub struct EstimatorStage {
    filter: Estimator,
    /// The rehearsal's copy of the filter.
    scratch: Estimator,
    /// The next IMU sample as the last one moved on by the last interval (the rehearsal's).
    expected_imu: Option<ImuSample>,
    last_imu_stamp_ns: Option<u64>,
    last_origin_ns: u64,
    /// The output of this cycle's step (before its aids), for its mode and health.
    output: NavOutput,
    was_mode: Mode,
    resumed: bool,
    resume_counted: bool,
    /// Per aid port, a sample taken but stamped after the step being fused: it waits for the
    /// step that reaches its time ([`EstimatorStage::next_aid`]).
    held: [Option<EstimatorInput>; 3],
}

/// How far after the step's IMU sample an aid may be stamped and wait for a later step; one
/// stamped further ahead goes to the filter, which refuses it as from the future.
const HOLD_AHEAD_NS: u64 = 200_000_000;

fn aid_stamp_ns(input: &EstimatorInput) -> u64 {
    match input {
        EstimatorInput::Gps(fix) => fix.header.stamp_ns,
        EstimatorInput::Dvl(sample) => sample.header.stamp_ns,
        EstimatorInput::Depth(sample) => sample.header.stamp_ns,
        EstimatorInput::Command(command) => command.header.stamp_ns,
    }
}

impl EstimatorStage {
    /// The filter from `config`, resumed from `checkpoint` when given and usable.
    pub fn new(
        config: Config,
        checkpoint: Option<(u64, CheckpointRecord)>,
    ) -> Result<Self, StageError> {
        let resumed = checkpoint.and_then(|(stamp_ns, record)| match record.checkpoint(stamp_ns) {
            Ok(saved) => Some(saved),
            Err(why) => {
                info!(%why, "checkpoint not used; aligning");
                None
            }
        });
        let filter = match resumed {
            Some(saved) => {
                info!(position_ned_m = ?saved.state.position_ned_m, "resuming from the predecessor's checkpoint");
                Estimator::resume(config, &saved)
            }
            None => Estimator::new(config),
        }
        .map_err(|e| format!("the filter config: {e}"))?;
        Ok(Self::from_filter(filter))
    }

    /// A stage around `filter` as it is (the scenario runner's start from the true state).
    pub fn from_filter(filter: Estimator) -> Self {
        Self {
            scratch: filter.clone(),
            output: filter.output(),
            resumed: filter.is_aligned(),
            filter,
            expected_imu: None,
            last_imu_stamp_ns: None,
            last_origin_ns: 0,
            was_mode: Mode::Aligning,
            resume_counted: false,
            held: [None, None, None],
        }
    }

    pub fn filter(&self) -> &Estimator {
        &self.filter
    }

    /// The filter's state now, with the aids fused after the last step (the scenario runner's
    /// navigation; the process published the state before them).
    pub fn output_now(&self) -> NavOutput {
        self.filter.output()
    }

    /// The next sample of the aid `port` to fuse at this step: one stamped after the step's IMU
    /// sample (by at most [`HOLD_AHEAD_NS`]) is kept for a later step, so an aid is fused at
    /// the step of its time however early it arrived (the process then fuses what the stage
    /// in process fuses, in the same step).
    fn next_aid(&mut self, cx: &mut StageCycle<'_, Self>, port: usize) -> Option<EstimatorInput> {
        let sample = self.held[port].take().or_else(|| cx.take(port))?;
        let step_ns = self.last_imu_stamp_ns.unwrap_or(0);
        let stamp_ns = aid_stamp_ns(&sample);
        if stamp_ns > step_ns && stamp_ns - step_ns <= HOLD_AHEAD_NS {
            self.held[port] = Some(sample);
            return None;
        }
        Some(sample)
    }

    fn fuse_aids(&mut self, cx: &mut StageCycle<'_, Self>) {
        // `None`: a sample its driver did not mark VALID (stuck readings), not fused.
        fn tally(
            cx: &mut StageCycle<'_, EstimatorStage>,
            outcome: Option<UpdateOutcome>,
            rejected: EstimatorCounter,
        ) {
            match outcome {
                Some(UpdateOutcome::Rejected) => cx.count(rejected),
                Some(UpdateOutcome::Reset) => cx.count(EstimatorCounter::AidResets),
                Some(_) => {}
                None => cx.count(EstimatorCounter::NotValid),
            }
        }
        while let Some(EstimatorInput::Gps(fix)) = self.next_aid(cx, EstimatorInput::GPS) {
            if let Some(fix) = gps_from_bus(&fix) {
                let outcome = self.filter.update_gps(&fix);
                tally(cx, Some(outcome.position), EstimatorCounter::GpsRejected);
            }
        }
        while let Some(EstimatorInput::Dvl(sample)) = self.next_aid(cx, EstimatorInput::DVL) {
            let outcome = dvl_from_bus(&sample).map(|s| self.filter.update_dvl(&s));
            tally(cx, outcome, EstimatorCounter::DvlRejected);
        }
        while let Some(EstimatorInput::Depth(sample)) = self.next_aid(cx, EstimatorInput::DEPTH) {
            let outcome = depth_from_bus(&sample).map(|s| self.filter.update_depth(&s));
            tally(cx, outcome, EstimatorCounter::DepthRejected);
        }
    }

    /// Aid switches, through the parameters so the ground station's table shows them (and
    /// they are saved).
    fn take_commands(&mut self, cx: &mut StageCycle<'_, Self>) {
        while let Some(EstimatorInput::Command(command)) = cx.take(EstimatorInput::COMMAND) {
            let enable = match command.kind {
                CommandKind::EnableAid => true,
                CommandKind::DisableAid => false,
                _ => continue,
            };
            for &aid in aids_for_bus_index(command.arg) {
                match index_of_aid(aid) {
                    Some(index) => {
                        cx.params.set(index, if enable { 1.0 } else { 0.0 });
                        cx.params_changed = true;
                    }
                    None => self.filter.set_aid_enabled(aid, enable),
                }
            }
            if let Err(error) = self.filter.retune(*cx.params.current()) {
                warn!(%error, "aid command not taken by the filter");
            }
            info!(
                aid = command.arg,
                enable, "navigation aid switched by command"
            );
        }
    }
}

impl Stage for EstimatorStage {
    const NAME: &'static str = "auv-estimator";
    const ABOUT: &'static str = "Navigation estimator of the AUV";
    const DEFAULT_CONFIG: &'static str = "configs/estimator.toml";
    const PARAMS_OWNER: &'static str = "estimator";
    const SOURCE: u16 = source::ESTIMATOR;
    const STATE_NAME: Option<&'static str> = Some(crate::checkpoint::STATE_NAME);
    const MANUAL_READINESS: bool = true;
    const WAKE: Wake<ipc_types::ImuSample> = Wake::Sample(IMU);
    const OUTPUT: ipc_types::topics::Topic<NavState> = NAV_STATE;

    type Config = Config;
    type Params = Config;
    type Counters = EstimatorCounter;
    type Trigger = ipc_types::ImuSample;
    type Side = EstimatorInput;
    type SideOut = NoSideOutput;
    type Output = NavState;
    type Checkpoint = CheckpointRecord;
    type Options = NoOptions;

    fn params(config: &Config) -> Config {
        *config
    }

    fn resume_max_age_ns(config: &Config) -> u64 {
        (config.resume_max_age_s * 1e9) as u64
    }

    fn deadline_ns(_config: &Config) -> u64 {
        20_000_000
    }

    fn build(
        _config: Config,
        params: &Config,
        _options: &NoOptions,
        resume: Option<(u64, CheckpointRecord)>,
    ) -> Result<Self, StageError> {
        Self::new(*params, resume)
    }

    fn retune(&mut self, params: &Config) -> Result<(), String> {
        self.filter.retune(*params).map_err(|e| e.to_string())
    }

    fn process(
        &mut self,
        cx: &mut StageCycle<'_, Self>,
        input: Input<'_, ipc_types::ImuSample>,
    ) -> Option<NavState> {
        if self.resumed && !self.resume_counted {
            cx.count(EstimatorCounter::Resumed);
            self.resume_counted = true;
        }
        self.output = match input {
            Input::Sample(sample) => {
                let imu = imu_from_bus(sample);
                if self.filter.process_imu(&imu).is_err() {
                    cx.count(EstimatorCounter::ImuRejected);
                }
                let stamp_ns = imu.stamp_ns;
                self.expected_imu =
                    self.last_imu_stamp_ns
                        .filter(|&last| last < stamp_ns)
                        .map(|last| ImuSample {
                            stamp_ns: stamp_ns + (stamp_ns - last),
                            ..imu
                        });
                self.last_imu_stamp_ns = Some(stamp_ns);
                self.last_origin_ns = sample.header.origin_ns;
                self.filter.output()
            }
            Input::Timeout { .. } | Input::Tick => {
                cx.count(EstimatorCounter::Propagated);
                self.filter.propagate_to(cx.now_ns)
            }
        };
        Some(nav_to_bus(&self.output, self.last_origin_ns))
    }

    fn after_output(&mut self, cx: &mut StageCycle<'_, Self>, stepped: bool) {
        // Aids that arrived since the last IMU step, in arrival order per aid, fused into the
        // state at this step's time: the correction shows in the next step's `nav/state`.
        if stepped {
            self.fuse_aids(cx);
        }
        self.take_commands(cx);
        let mode = self.output.mode;
        if mode != self.was_mode {
            info!(from = ?self.was_mode, to = ?mode, "navigation mode");
            self.was_mode = mode;
        }
        // Starting until the first alignment ends; then ready while aided, degraded otherwise.
        let state = match mode {
            Mode::Aligning if cx.status.state() == ServiceState::Starting => ServiceState::Starting,
            Mode::Navigating if !self.output.propagated => ServiceState::Ready,
            _ => ServiceState::Degraded,
        };
        cx.status.set_state(state);
    }

    fn rehearse(&mut self) {
        if let Some(next) = self.expected_imu {
            self.scratch.clone_from(&self.filter);
            let _ = std::hint::black_box(self.scratch.process_imu(&next));
            std::hint::black_box(nav_to_bus(&self.scratch.output(), 0));
        }
    }

    fn checkpoint(&self, _now_ns: u64) -> Option<(u64, CheckpointRecord)> {
        self.filter
            .checkpoint()
            .map(|c| (c.state.stamp_ns, CheckpointRecord::of(&c)))
    }
}
