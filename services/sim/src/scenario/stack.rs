//! The whole onboard stack in one process, stepped in simulated time: the plant at 1 kHz, the
//! sensor models, the estimator's stage (`auv-estimator`, on every 100 Hz IMU sample), the
//! sonar chain (the Ping360 model answering the driver's sweep, the driver's profile → contacts
//! logic from `auv-sensors`), control's stage (`auv-control`, 100 Hz, right after each
//! navigation step, as the data-triggered processes run, the sonars' contacts and the
//! operator's commands as its side inputs), the actuators' command logic and the mass-shifter
//! servo's stage (`auv-mass-shifter`, 500 Hz, with the plant's mass as its motor board and
//! control's setpoints and the navigation as its side inputs). Nothing here touches a clock, a
//! pty or the bus, so a
//! run is deterministic per seed and runs much faster than real time.
//!
//! What the in-process chain leaves out of the process stack: the wire encodings (every value
//! crosses as the drivers would decode it, the rudder through the RX-28's position
//! quantisation, the mass's position and force as the board's f32 fields), the bus latencies (a
//! few ms), and the simulated devices' fault knobs.

use crate::plant::{ActuatorInputs, Environment, Plant, PlantState, VehicleParams};
use crate::sensors::{
    DepthModel, DepthSpec, DvlModel, DvlSpec, GRAVITY_MPS2, GpsModel, GpsSpec, ImuModel, ImuSpec,
    Noise,
};
use crate::sonar::{PingRequest, Pose, SonarModel, SonarSpec, nearest_obstacle_m};
use auv_control::stage::{ControlInput, ControlStage};
use auv_control::{Autopilot, AutopilotConfig, Command, ControlOutput, NavState, SonarContact};
use auv_estimator::stage::{EstimatorInput, EstimatorStage};
use auv_estimator::{Estimator, InitialState, Mode as NavMode, NavOutput};
use auv_mass_shifter::law::MassShifterConfig;
use auv_mass_shifter::stage::{Board, MassShifterStage, ServoInput};
use auv_runtime::Input;
use auv_runtime::stage::InProcess;
use auv_wire::auvbus::{ShifterCommand, ShifterMode, ShifterStatus, shifter_flag};
use auv_wire::ping360::PingSettings;
use ipc_types::{GpsFixQuality, Header, SimTruth, status};

/// Noise streams (the same numbering as the device simulator's, so a seed means the same
/// noise for the same device in both).
mod stream {
    pub const IMU: u64 = 0;
    pub const GPS: u64 = 1;
    pub const DVL: u64 = 2;
    pub const DEPTH: u64 = 3;
    pub const SONAR: u64 = 4;
    pub const VERTICAL_SONAR: u64 = 7;
}

const MS_NS: u64 = 1_000_000;

/// Where the autopilot's navigation comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NavSource {
    /// The filter, from the sensor models.
    Estimator,
    /// The plant's true state (`--truth-nav`); the filter still runs, for the record.
    Truth,
}

/// How the filter starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FilterStart {
    /// Its own alignment at rest (10 s by default), as the process does.
    Align,
    /// From the true state with the configured initial uncertainty (runs that start under
    /// way, as the dissertation's simulations do).
    FromTruth,
}

/// The sensors' figures.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorSpecs {
    pub imu: ImuSpec,
    pub gps: GpsSpec,
    pub dvl: DvlSpec,
    pub depth: DepthSpec,
    pub sonar: SonarSpec,
    /// The sonar driver's sweep and detection settings (`[sonar]` of the drivers' config).
    pub sonar_driver: auv_sensors::sonar::SonarConfig,
    /// Whether the sonar runs at all.
    pub sonar_enabled: bool,
    /// The second sonar, its head rolled to scan the vertical plane ahead.
    pub vertical_sonar: SonarSpec,
    /// Its driver's settings (`[sonar-vertical]` of the drivers' config).
    pub vertical_sonar_driver: auv_sensors::sonar::SonarConfig,
    pub vertical_sonar_enabled: bool,
}

/// The vertical-plane head: the simulator's `[sonar-vertical]` and the driver's defaults.
pub fn vertical_sonar_defaults() -> (SonarSpec, auv_sensors::sonar::SonarConfig) {
    (
        crate::emulators::sonar::SonarConfig::vertical().spec,
        auv_sensors::sonar::VerticalSonarConfig::default().0,
    )
}

impl Default for SensorSpecs {
    fn default() -> Self {
        Self {
            imu: ImuSpec::default(),
            gps: GpsSpec::default(),
            dvl: DvlSpec::default(),
            depth: DepthSpec::default(),
            sonar: SonarSpec::default(),
            sonar_driver: auv_sensors::sonar::SonarConfig::default(),
            sonar_enabled: true,
            vertical_sonar: vertical_sonar_defaults().0,
            vertical_sonar_driver: vertical_sonar_defaults().1,
            vertical_sonar_enabled: true,
        }
    }
}

/// Everything a run is built from.
#[derive(Debug, Clone)]
pub struct StackSetup {
    pub vehicle: VehicleParams,
    pub environment: Environment,
    pub initial: PlantState,
    pub autopilot: auv_control::file::ControlFile,
    /// The rudder linkage and thrust limits (`configs/actuators.toml`).
    pub actuators: auv_actuators::ActuatorsConfig,
    pub servo: MassShifterConfig,
    pub estimator: auv_estimator::Config,
    pub sensors: SensorSpecs,
    pub nav: NavSource,
    pub filter_start: FilterStart,
    pub seed: u64,
    /// Intervals of sim time `[from, to)` (s) in which the IMU gives nothing, as a corrupted or
    /// silent line does: the estimator gets no sample (its aids queue), and control runs on
    /// its deadline without navigation, as their processes do.
    pub imu_outages_s: Vec<(f64, f64)>,
}

impl StackSetup {
    /// The setup every closed-loop scenario starts from: the stack's configs, the given world
    /// and initial state, navigation from the filter started on the true state (the
    /// dissertation's runs start under way) unless `--truth-nav`.
    pub fn scenario(
        options: &super::Options,
        environment: Environment,
        initial: PlantState,
    ) -> Self {
        let c = &options.configs;
        Self {
            vehicle: c.vehicle.clone(),
            environment,
            initial,
            autopilot: c.control,
            actuators: c.actuators.clone(),
            servo: c.servo,
            estimator: c.estimator,
            sensors: SensorSpecs::default(),
            nav: if options.truth_nav {
                NavSource::Truth
            } else {
                NavSource::Estimator
            },
            filter_start: FilterStart::FromTruth,
            seed: options.seed,
            imu_outages_s: Vec::new(),
        }
    }

    /// The autopilot configuration (for scenarios that adjust it).
    pub fn autopilot_mut(&mut self) -> &mut AutopilotConfig {
        &mut self.autopilot.autopilot
    }
}

/// Why a stack could not be built.
#[derive(Debug, thiserror::Error)]
pub enum StackError {
    #[error("vehicle parameters: {0}")]
    Vehicle(#[from] crate::plant::ParamsError),
    #[error("environment: {0}")]
    Environment(String),
    #[error("autopilot: {0}")]
    Control(#[from] auv_control::ControlError),
    #[error("mass-shifter servo: {0}")]
    Servo(#[from] auv_mass_shifter::law::InvalidSetting),
    #[error("estimator: {0}")]
    Estimator(#[from] auv_estimator::ConfigError),
    #[error("control: {0}")]
    ControlStage(String),
    #[error("mass-shifter servo: {0}")]
    ServoStage(String),
    #[error("estimator's parameters: {0}")]
    EstimatorParams(#[from] auv_runtime::params::ParamFileError),
}

/// The sonar: the driver's sweep, one ping at a time, answered after the two-way travel time.
struct SonarChain {
    model: SonarModel,
    settings: PingSettings,
    sweep: auv_sensors::sonar::Sweep,
    mounting: auv_sensors::sonar::HeadMounting,
    params: auv_sensors::sonar::ContactParams,
    profile: Vec<u8>,
    /// The ping in flight: when its answer is due (ns) and its head angle.
    pending: Option<(u64, u16)>,
    pings: u64,
}

impl SonarChain {
    fn new(spec: &SonarSpec, driver: &auv_sensors::sonar::SonarConfig, noise: Noise) -> Self {
        let settings = driver.ping_settings();
        Self {
            model: SonarModel::new(spec.clone(), noise),
            profile: vec![0; usize::from(settings.number_of_samples)],
            settings,
            sweep: driver.sweep(),
            mounting: driver.mounting(),
            params: driver.contact_params(),
            pending: None,
            pings: 0,
        }
    }

    fn request(&mut self, now_ns: u64, env: &Environment, truth: &SimTruth) {
        let angle = self.sweep.angle_grad();
        let request = PingRequest {
            angle_grad: angle,
            gain_setting: self.settings.gain_setting,
            transmit_duration_us: self.settings.transmit_duration_us,
            sample_period_ticks: self.settings.sample_period_ticks,
            number_of_samples: self.settings.number_of_samples,
        };
        let pose = Pose {
            position_ned_m: truth.position_ned_m,
            euler_rad: truth.euler_rad,
        };
        self.model.ping(env, &pose, &request, &mut self.profile);
        let due = now_ns + (request.duration_s() * 1e9).round() as u64;
        self.pending = Some((due, angle));
        self.pings += 1;
    }

    /// A due answer's contacts, as the driver publishes them; asks for the next angle.
    fn service(
        &mut self,
        now_ns: u64,
        env: &Environment,
        truth: &SimTruth,
    ) -> Option<ipc_types::SonarContacts> {
        match self.pending {
            None => {
                self.request(now_ns, env, truth);
                None
            }
            Some((due, angle)) if now_ns >= due => {
                let settings = PingSettings {
                    angle_grad: angle,
                    ..self.settings
                };
                let ping = auv_sensors::sonar::contacts_from_profile(
                    &settings,
                    &self.profile,
                    &self.mounting,
                    &self.params,
                    now_ns,
                );
                self.sweep.advance();
                self.request(now_ns, env, truth);
                ping
            }
            Some(_) => None,
        }
    }
}

/// The stack.
pub struct Stack {
    plant: Plant,
    env: Environment,
    imu: ImuModel,
    gps: GpsModel,
    dvl: DvlModel,
    depth: DepthModel,
    depth_spec: DepthSpec,
    gps_origin: ipc_types::geo::Origin,
    sonar: Option<SonarChain>,
    vertical_sonar: Option<SonarChain>,
    /// The estimator's stage, as its process runs it.
    filter: InProcess<EstimatorStage>,
    /// Control's stage, as its process runs it.
    control: InProcess<ControlStage>,
    /// The command last given to control.
    command_given: Option<Command>,
    actuators: auv_actuators::ActuatorsConfig,
    /// Control's last setpoint.
    setpoint: ipc_types::Setpoint,
    /// The mass-shifter servo's stage, as its process runs it, on the plant's mass.
    servo: InProcess<MassShifterStage<PlantBoard>>,
    nav_source: NavSource,
    truth: SimTruth,
    nav: NavState,
    nav_output: NavOutput,
    output: ControlOutput,
    mass_force_n: f64,
    steps: u64,
    last_imu_ns: Option<u64>,
    last_nav_ns: u64,
    imu_outages_s: Vec<(f64, f64)>,
}

impl Stack {
    pub fn new(setup: StackSetup) -> Result<Self, StackError> {
        setup
            .environment
            .validate()
            .map_err(|e| StackError::Environment(e.to_string()))?;
        let mut vehicle = setup.vehicle.clone();
        vehicle.integration.rate_hz = 1000.0;
        let mut plant = Plant::new(vehicle, setup.initial)?;
        plant.set_current_ned_mps(setup.environment.current_ned_mps)?;
        let noise = |s| Noise::new(setup.seed, s);
        let control = ControlStage::new(
            &setup.autopilot,
            ipc_types::limits::OperatingLimits::default(),
            None,
        )
        .map_err(|e| StackError::ControlStage(e.to_string()))?;
        let (control_params, _) =
            auv_runtime::params::Params::load("control", setup.autopilot.autopilot, None)?;
        let servo_config = auv_mass_shifter::Config {
            servo: setup.servo,
            ..auv_mass_shifter::Config::default()
        };
        let servo = InProcess::new(servo_config, &no_port())
            .map_err(|e| StackError::ServoStage(e.to_string()))?;
        let sensors = &setup.sensors;
        let mut stack = Self {
            imu: ImuModel::new(sensors.imu.clone(), noise(stream::IMU)),
            gps: GpsModel::new(sensors.gps.clone(), noise(stream::GPS))
                .with_antenna(setup.vehicle.rigid_body.gps_antenna_body_m),
            dvl: DvlModel::new(sensors.dvl.clone(), noise(stream::DVL)),
            depth: DepthModel::new(sensors.depth.clone(), noise(stream::DEPTH)),
            depth_spec: sensors.depth.clone(),
            gps_origin: sensors.gps.origin(),
            sonar: sensors.sonar_enabled.then(|| {
                SonarChain::new(&sensors.sonar, &sensors.sonar_driver, noise(stream::SONAR))
            }),
            vertical_sonar: sensors.vertical_sonar_enabled.then(|| {
                SonarChain::new(
                    &sensors.vertical_sonar,
                    &sensors.vertical_sonar_driver,
                    noise(stream::VERTICAL_SONAR),
                )
            }),
            plant,
            env: setup.environment.clone(),
            filter: estimator_stage(Estimator::new(setup.estimator)?)?,
            control: InProcess::from_stage(control, control_params),
            command_given: None,
            actuators: setup.actuators.clone(),
            setpoint: ipc_types::Setpoint::default(),
            servo,
            nav_source: setup.nav,
            truth: SimTruth::default(),
            nav: NavState::default(),
            nav_output: Estimator::new(setup.estimator)?.output(),
            output: ControlOutput::default(),
            mass_force_n: 0.0,
            steps: 0,
            last_imu_ns: None,
            last_nav_ns: 0,
            imu_outages_s: setup.imu_outages_s.clone(),
        };
        stack.refresh_truth();
        if setup.filter_start == FilterStart::FromTruth {
            let t = &stack.truth;
            let q = nalgebra::UnitQuaternion::from_euler_angles(
                t.euler_rad[0],
                t.euler_rad[1],
                t.euler_rad[2],
            );
            let initial = InitialState {
                stamp_ns: 0,
                position_ned_m: t.position_ned_m,
                velocity_ned_mps: t.velocity_ned_mps,
                attitude_wxyz: [q.w, q.i, q.j, q.k],
                gyro_bias_radps: [0.0; 3],
                accel_bias_mps2: [0.0; 3],
            };
            stack.filter =
                estimator_stage(Estimator::with_initial_state(setup.estimator, initial)?)?;
        }
        stack.nav_output = stack.filter.stage().output_now();
        Ok(stack)
    }

    /// Simulated time (s).
    pub fn time_s(&self) -> f64 {
        self.plant.time_s()
    }

    pub fn truth(&self) -> &SimTruth {
        &self.truth
    }

    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    pub fn environment(&self) -> &Environment {
        &self.env
    }

    /// What the autopilot was given at the last control step.
    pub fn nav(&self) -> &NavState {
        &self.nav
    }

    /// The filter's output at the last IMU step.
    pub fn nav_output(&self) -> &NavOutput {
        &self.nav_output
    }

    /// The last control output.
    pub fn output(&self) -> &ControlOutput {
        &self.output
    }

    pub fn autopilot(&self) -> &Autopilot {
        self.control.stage().autopilot()
    }

    pub fn autopilot_mut(&mut self) -> &mut Autopilot {
        self.control.stage_mut().autopilot_mut()
    }

    /// The sonar picture handed to the autopilot at the last control step.
    pub fn contacts(&self) -> &[SonarContact] {
        self.control.stage().contacts().0
    }

    /// The vertical-plane sonar's picture handed to the autopilot at the last control step.
    pub fn vertical_contacts(&self) -> &[SonarContact] {
        self.control.stage().contacts().1
    }

    /// Pings answered so far.
    pub fn sonar_pings(&self) -> u64 {
        self.sonar.as_ref().map_or(0, |s| s.pings)
    }

    /// Pings of the vertical-plane sonar answered so far.
    pub fn vertical_sonar_pings(&self) -> u64 {
        self.vertical_sonar.as_ref().map_or(0, |s| s.pings)
    }

    /// The motor force the servo commands now (N).
    pub fn mass_force_n(&self) -> f64 {
        self.mass_force_n
    }

    /// The filter navigates (aligned, aided or dead reckoning): what the process's readiness
    /// means.
    pub fn filter_ready(&self) -> bool {
        self.nav_output.mode == NavMode::Navigating
    }

    /// One 1 ms step with `command` in force.
    pub fn step(&mut self, command: &Command) {
        let k = self.steps;
        let now_ns = k * MS_NS;
        self.service_sonars(now_ns);
        if k.is_multiple_of(10) {
            let nav = self.navigate(now_ns);
            if self.command_given != Some(*command) {
                self.control
                    .push(ControlInput::Command(command_to_bus(command, now_ns)));
                self.command_given = Some(*command);
            }
            let input = match &nav {
                Some(nav) => {
                    self.last_nav_ns = now_ns;
                    Input::Sample(nav)
                }
                None => Input::Timeout {
                    quiet_ns: now_ns - self.last_nav_ns,
                },
            };
            if let Some(nav) = &nav {
                self.servo.push(ServoInput::Nav(*nav));
            }
            if let Some(setpoint) = self.control.cycle(now_ns, input) {
                self.setpoint = setpoint;
                self.servo.push(ServoInput::Setpoint(setpoint));
            }
            self.output = *self.control.stage().output();
        }
        if k.is_multiple_of(2) {
            let s = self.plant.state();
            let board = self.servo.stage_mut().board_mut();
            board.status = Some(ShifterStatus {
                position_m: s.mass_position_m as f32,
                velocity_mps: s.mass_velocity_mps as f32,
                current_a: 0.0,
                flags: shifter_flag::HOMED,
                seq: 0,
            });
            let _ = self.servo.cycle(now_ns, Input::Tick);
            self.mass_force_n = self.servo.stage_mut().board_mut().force_n;
        }
        // What the actuators process commands for the setpoint: the rudder through its linkage
        // to the RX-28's goal position (whose angle the plant takes as δr, the REMUS sign),
        // quantised as the servo is; the thrust within its limits.
        let a = &self.actuators;
        let commanded = auv_actuators::command_for(
            Some(&self.setpoint),
            now_ns,
            a.setpoint_timeout_ns(),
            &a.rudder,
            &a.thrust,
        );
        let goal = a.rudder.goal_position(commanded.rudder_rad);
        let inputs = ActuatorInputs {
            rudder_cmd_rad: auv_wire::dynamixel::position_to_rad(goal),
            thrust_cmd_n: commanded.thrust_n,
            mass_motor_force_n: self.mass_force_n,
        };
        self.plant.step(inputs, 0.001);
        self.steps += 1;
        self.refresh_truth();
    }

    /// Answers due pings; their contacts go to control as the drivers publish them.
    fn service_sonars(&mut self, now_ns: u64) {
        if let Some(sonar) = &mut self.sonar
            && let Some(ping) = sonar.service(now_ns, &self.env, &self.truth)
        {
            self.control.push(ControlInput::Sonar(ping));
        }
        if let Some(sonar) = &mut self.vertical_sonar
            && let Some(ping) = sonar.service(now_ns, &self.env, &self.truth)
        {
            self.control.push(ControlInput::VerticalSonar(ping));
        }
    }

    /// True while one of the setup's IMU outages covers sim time `t_s`.
    pub fn imu_silent_at(&self, t_s: f64) -> bool {
        self.imu_outages_s
            .iter()
            .any(|&(from, to)| (from..to).contains(&t_s))
    }

    /// The IMU sample of this instant, the aids due at it, and the navigation the autopilot
    /// gets, as `nav/state` stamped now; `None` while the IMU is silent (the estimator, woken
    /// by the IMU, publishes nothing).
    fn navigate(&mut self, now_ns: u64) -> Option<ipc_types::NavState> {
        let k = self.steps;
        let dt = self
            .last_imu_ns
            .map_or(0.01, |t| (now_ns - t) as f64 * 1e-9);
        self.last_imu_ns = Some(now_ns);
        let reading = self.imu.measure(&self.truth, dt);
        let header = Header {
            stamp_ns: now_ns,
            status: status::VALID,
            ..Header::default()
        };
        // The aids due at this instant, queued for the estimator's stage as their drivers
        // publish them.
        if k.is_multiple_of(200)
            && let Some(fix) = self.gps.measure(&self.truth, 0.2)
        {
            let ned = self
                .gps_origin
                .to_ned(fix.latitude_deg, fix.longitude_deg, fix.altitude_m);
            self.filter.push(EstimatorInput::Gps(ipc_types::GpsFix {
                header,
                position_ned_m: ned,
                // As the NMEA driver publishes it: no vertical velocity.
                velocity_ned_mps: [fix.velocity_ned_mps[0], fix.velocity_ned_mps[1], f64::NAN],
                fix_quality: GpsFixQuality::Gps,
                ..ipc_types::GpsFix::default()
            }));
        } else if k.is_multiple_of(200) {
            // The receiver's slow error evolves whether or not it has a fix.
            let _ = self.gps.measure(&self.truth, 0.2);
        }
        if k % 200 == 100 {
            let r = self.dvl.measure(&self.truth);
            self.filter.push(EstimatorInput::Dvl(ipc_types::DvlSample {
                header,
                velocity_body_mps: r.velocity_body_mps,
                altitude_m: r.altitude_m,
                velocity_valid: r.bottom_lock,
                altitude_valid: r.bottom_lock,
                ..ipc_types::DvlSample::default()
            }));
        }
        if k.is_multiple_of(50) {
            let r = self.depth.measure(&self.truth);
            let d = &self.depth_spec;
            let depth_m =
                (r.pressure_pa - d.atmospheric_pa) / (d.water_density_kgpm3 * GRAVITY_MPS2);
            self.filter
                .push(EstimatorInput::Depth(ipc_types::DepthSample {
                    header,
                    depth_m,
                    ..ipc_types::DepthSample::default()
                }));
        }
        if self.imu_silent_at(now_ns as f64 * 1e-9) {
            return None;
        }
        let sample = ipc_types::ImuSample {
            header,
            angular_rate_radps: reading.angular_rate_radps,
            specific_force_mps2: reading.specific_force_mps2,
            magnetic_field_ut: reading.magnetic_field_ut,
            ..ipc_types::ImuSample::default()
        };
        // The process publishes the state before the aids queued since the last step are
        // fused (10 ms sooner); the runner's autopilot gets the state with them.
        let _ = self.filter.cycle(now_ns, Input::Sample(&sample));
        self.nav_output = self.filter.stage().output_now();
        let mut nav = match self.nav_source {
            NavSource::Estimator => auv_estimator::bus::nav_to_bus(&self.nav_output, now_ns),
            NavSource::Truth => {
                let t = &self.truth;
                // Over-ground velocity in body axes (what a DVL-aided filter estimates).
                let r = crate::sensors::body_to_ned(t.euler_rad);
                let v = r.inverse() * nalgebra::Vector3::from(t.velocity_ned_mps);
                ipc_types::NavState {
                    header: Header {
                        status: status::VALID,
                        ..Header::default()
                    },
                    position_ned_m: t.position_ned_m,
                    euler_rad: t.euler_rad,
                    velocity_body_mps: [v.x, v.y, v.z],
                    body_rate_radps: t.body_rate_radps,
                    altitude_m: t.altitude_m,
                    mode: ipc_types::NavMode::Navigating,
                    ..ipc_types::NavState::default()
                }
            }
        };
        nav.header.stamp_ns = now_ns;
        nav.header.origin_ns = now_ns;
        self.nav = auv_control::bus::nav_from_bus(&nav, 0.0);
        Some(nav)
    }

    fn refresh_truth(&mut self) {
        self.truth = crate::sim::truth_of(&self.plant, &self.env, self.plant.time_s());
    }

    /// The smallest distance from the hull (a 1.67 m × 0.18 m cylinder about the CB, sampled
    /// along its axis) to an obstacle surface (m); negative inside.
    pub fn hull_clearance_m(&self) -> f64 {
        let p = self.plant.params();
        let (half, radius) = (0.5 * p.rigid_body.length_m, 0.5 * p.rigid_body.diameter_m);
        let rot = crate::sensors::body_to_ned(self.truth.euler_rad);
        let c = nalgebra::Vector3::from(self.truth.position_ned_m);
        let mut best = f64::INFINITY;
        for i in 0..=8 {
            let x = -half + 2.0 * half * f64::from(i) / 8.0;
            let q = c + rot * nalgebra::Vector3::new(x, 0.0, 0.0);
            best = best.min(nearest_obstacle_m(&self.env, [q.x, q.y, q.z]) - radius);
        }
        best
    }

    /// The hull's height above whatever is straight below it, the seafloor or an obstacle's
    /// top (m): the least over the nose, the CB and the tail, less the hull's radius.
    pub fn hull_altitude_m(&self) -> f64 {
        let p = self.plant.params();
        let (half, radius) = (0.5 * p.rigid_body.length_m, 0.5 * p.rigid_body.diameter_m);
        let rot = crate::sensors::body_to_ned(self.truth.euler_rad);
        let c = nalgebra::Vector3::from(self.truth.position_ned_m);
        [-half, 0.0, half]
            .iter()
            .map(|&x| {
                let q = c + rot * nalgebra::Vector3::new(x, 0.0, 0.0);
                let below = self
                    .env
                    .raycast([q.x, q.y, q.z], [0.0, 0.0, 1.0], 1000.0)
                    .map_or(f64::INFINITY, |(range, _)| range);
                below - radius
            })
            .fold(f64::INFINITY, f64::min)
    }
}

/// An operator's command as the ground link puts it on the bus.
fn command_to_bus(command: &Command, now_ns: u64) -> ipc_types::Command {
    ipc_types::Command {
        header: Header {
            stamp_ns: now_ns,
            status: status::VALID,
            ..Header::default()
        },
        kind: ipc_types::CommandKind::SetMode,
        mode: auv_control::bus::mode_to_bus(command.mode),
        heading_rad: command.heading_rad.unwrap_or(f64::NAN),
        depth_m: command.depth_m.unwrap_or(f64::NAN),
        speed_mps: command.speed_mps,
        ..ipc_types::Command::default()
    }
}

/// The estimator's stage around `filter`, as its process would run it without a parameter
/// file.
fn estimator_stage(filter: Estimator) -> Result<InProcess<EstimatorStage>, StackError> {
    let config = *filter.config();
    let (params, _) = auv_runtime::params::Params::load("estimator", config, None)?;
    Ok(InProcess::from_stage(
        EstimatorStage::from_filter(filter),
        params,
    ))
}

/// The steady thrust for surge speed `u_mps` (N): `−X_u|u| u|u|` (Eq. 57 at equilibrium).
pub fn cruise_thrust_n(params: &VehicleParams, u_mps: f64) -> f64 {
    -params.hydrodynamics.x_uu * u_mps * u_mps.abs()
}

/// At `position`, under way at `speed_mps` along `heading_rad`, roll `roll_rad`, level, the
/// thruster already delivering the cruise thrust: how the dissertation's runs start.
pub fn under_way(
    params: &VehicleParams,
    position_ned_m: [f64; 3],
    heading_rad: f64,
    roll_rad: f64,
    speed_mps: f64,
) -> PlantState {
    let mut s = PlantState::at_rest(position_ned_m, [roll_rad, 0.0, heading_rad]);
    s.nu[0] = speed_mps;
    s.thrust_n = cruise_thrust_n(params, speed_mps);
    s
}

/// The mass shifter's motor board as the plant answers it: each cycle the plant's mass
/// position and velocity, homed; the force of a `run` order drives the plant's motor (a `stop`
/// or `home` order: none).
pub struct PlantBoard {
    opened: bool,
    /// The status the next cycle reads.
    pub status: Option<ShifterStatus>,
    /// The motor force last ordered (N).
    pub force_n: f64,
}

impl Board for PlantBoard {
    const NEEDS_PORT: bool = false;

    fn from_config(
        _config: &auv_mass_shifter::Config,
    ) -> Result<Self, auv_runtime::stage::StageError> {
        Ok(Self {
            opened: false,
            status: None,
            force_n: 0.0,
        })
    }

    fn open(&mut self, _now_ns: u64) -> Option<bool> {
        (!self.opened).then(|| {
            self.opened = true;
            false
        })
    }

    fn read(
        &mut self,
        _now_ns: u64,
        mut on_status: impl FnMut(ShifterStatus),
        _on_rejected: impl FnMut(),
    ) {
        if let Some(status) = self.status.take() {
            on_status(status);
        }
    }

    fn send(&mut self, command: &ShifterCommand, _now_ns: u64) {
        self.force_n = match command.mode {
            ShifterMode::Run => f64::from(command.force_n),
            _ => 0.0,
        };
    }
}

/// The servo's options without a port: the plant is its board.
fn no_port() -> auv_mass_shifter::stage::ServoOptions {
    auv_mass_shifter::stage::ServoOptions {
        port: None,
        baud: None,
    }
}
