//! The simulated vehicle with its devices, stepped in simulated time: the plant, the environment,
//! the eight device emulators on their links, and the fault knobs.
//!
//! [`Simulator`] has no clock and no bus: [`crate::realtime`] paces it to wall time and
//! connects it to `sim/truth` and `sim/fault`; tests drive it directly ([`Simulator::advance`],
//! [`Simulator::run_for`]), with ptys or in-memory ports. For a given seed and the same bytes
//! from the drivers at the same simulated instants, a run is the same.
//!
//! # One cycle
//!
//! [`Simulator::advance`]`(n)`: the bytes each driver sent are handed to its emulator (the
//! answers go out at once), then `n` plant steps; after each step the due scheduled faults are
//! applied and the expired ones ended, the true state is computed, every emulator is ticked
//! (sensors send what is due; actuators update their plant input), and `sim/truth` is handed
//! out at its rate. A drop-weight release the hull monitor fired on a command reaches the plant
//! before its next step.

use crate::config::{ConfigError, SimConfig};
use crate::emulators::depth::DepthEmulator;
use crate::emulators::dvl::DvlEmulator;
use crate::emulators::gps::GpsEmulator;
use crate::emulators::hull::HullEmulator;
use crate::emulators::imu::ImuEmulator;
use crate::emulators::mass_shifter::MassShifterEmulator;
use crate::emulators::rudder::RudderEmulator;
use crate::emulators::sonar::SonarEmulator;
use crate::emulators::thruster::ThrusterEmulator;
use crate::emulators::{Context, Emulator, UtcClock};
use crate::faults::{Faults, kind_from_name};
use crate::link::{DevicePorts, Link, LinkStats, Tx};
use crate::plant::{
    ActuatorInputs, DropWeightState, Environment, ParamsError, Plant, PlantState, VehicleParams,
    floating_depth_m,
};
use crate::sensors::Noise;
use crate::sonar::nearest_obstacle_m;
use ipc_types::{Header, SimDevice, SimFault, SimFaultKind, SimTruth, source, status};
use std::path::PathBuf;
use tracing::{info, warn};

/// Why the simulator could not start or run.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Params(#[from] ParamsError),
    #[error("environment: {0}")]
    Environment(String),
    #[error("ptys: {0}")]
    Io(#[from] std::io::Error),
    #[error("bus: {0}")]
    Bus(#[from] auv_runtime::BusError),
    #[error("runtime: {0}")]
    Runtime(#[from] auv_runtime::RuntimeError),
}

/// Noise streams: one per model, so adding a device leaves the others' noise as it was.
mod stream {
    pub const IMU: u64 = 0;
    pub const GPS: u64 = 1;
    pub const DVL: u64 = 2;
    pub const DEPTH: u64 = 3;
    pub const SONAR: u64 = 4;
    pub const IMU_ORIENTATION: u64 = 5;
    pub const DVL_ERROR_VELOCITY: u64 = 6;
    pub const SONAR_VERTICAL: u64 = 7;
    /// Plus the device index: the corruption fault's draws.
    pub const LINK: u64 = 16;
}

struct Slot {
    device: SimDevice,
    link: Link,
    emulator: Box<dyn Emulator>,
}

/// The simulated vehicle and its devices.
pub struct Simulator {
    plant: Plant,
    env: Environment,
    inputs: ActuatorInputs,
    /// The hull monitor fired the drop weight's release ([`Context::release_drop_weight`]).
    release_drop_weight: bool,
    dt_s: f64,
    steps: u64,
    truth: SimTruth,
    truth_every: u64,
    faults: Faults,
    schedule: Vec<(f64, SimFault)>,
    next_scheduled: usize,
    records: Vec<SimFault>,
    slots: Vec<Slot>,
    rx: Box<[u8; 4096]>,
}

/// The emulators' view of `$sim` at `$time_s` with their device's `$faults` (a macro, so that
/// it borrows the fields apart from the device slot the caller holds).
macro_rules! context {
    ($sim:ident, $time_s:expr, $faults:expr) => {
        Context {
            time_s: $time_s,
            dt_s: $sim.dt_s,
            truth: &$sim.truth,
            plant: &$sim.plant,
            env: &$sim.env,
            faults: $faults,
            inputs: &mut $sim.inputs,
            release_drop_weight: &mut $sim.release_drop_weight,
        }
    };
}

impl Simulator {
    /// A simulator for `config` and the vehicle `params`, its devices on `ports`.
    pub fn new(
        config: &SimConfig,
        mut params: VehicleParams,
        ports: DevicePorts,
    ) -> Result<Self, SimError> {
        if let Err((section, field, message)) = config.validate() {
            return Err(ConfigError::Invalid {
                file: "(configuration)".to_owned(),
                line: None,
                section,
                field,
                message,
            }
            .into());
        }
        if let Some(rate) = config.sim.plant_rate_hz {
            params.integration.rate_hz = rate;
        }
        params.validate()?;
        let env = config.environment.to_environment();
        env.validate()
            .map_err(|e| SimError::Environment(e.to_string()))?;
        let i = &config.initial;
        let depth = i
            .depth_m
            .unwrap_or_else(|| floating_depth_m(&params).unwrap_or(0.0));
        let wrap = |deg: f64| {
            let r = deg.to_radians();
            (r + core::f64::consts::PI).rem_euclid(core::f64::consts::TAU) - core::f64::consts::PI
        };
        let initial = PlantState::at_rest(
            [i.position_ne_m[0], i.position_ne_m[1], depth],
            [wrap(i.roll_deg), wrap(i.pitch_deg), wrap(i.heading_deg)],
        );
        let dt_s = params.dt_s();
        let gps_antenna_body_m = params.rigid_body.gps_antenna_body_m;
        let mut plant = Plant::new(params, initial)?;
        plant.set_current_ned_mps(env.current_ned_mps)?;

        let seed = config.sim.seed;
        let noise = |stream: u64| Noise::new(seed, stream);
        let clock = UtcClock::from_date(
            config.gps.spec.date_ddmmyy,
            config.gps.spec.start_time_of_day_s,
        );
        let emulators: Vec<Box<dyn Emulator>> = vec![
            Box::new(ImuEmulator::new(
                config.imu.clone(),
                noise(stream::IMU),
                noise(stream::IMU_ORIENTATION),
            )),
            Box::new(DvlEmulator::new(
                config.dvl.clone(),
                noise(stream::DVL),
                noise(stream::DVL_ERROR_VELOCITY),
                clock,
            )),
            Box::new(GpsEmulator::new(
                config.gps.clone(),
                gps_antenna_body_m,
                noise(stream::GPS),
            )),
            Box::new(DepthEmulator::new(
                config.depth.clone(),
                noise(stream::DEPTH),
            )),
            Box::new(SonarEmulator::new(
                config.sonar.clone(),
                noise(stream::SONAR),
            )),
            Box::new(RudderEmulator::new(config.rudder.clone())),
            Box::new(ThrusterEmulator::new(config.thruster.clone())),
            Box::new(MassShifterEmulator::new(config.mass_shifter.clone())),
            Box::new(SonarEmulator::for_device(
                SimDevice::SonarVertical,
                config.sonar_vertical.clone(),
                noise(stream::SONAR_VERTICAL),
            )),
            Box::new(HullEmulator::new(config.hull.clone())),
        ];
        let slots = emulators
            .into_iter()
            .zip(ports.into_ports())
            .enumerate()
            .map(|(k, (emulator, port))| Slot {
                device: SimDevice::ALL[k],
                link: Link::new(port, noise(stream::LINK + k as u64)),
                emulator,
            })
            .collect::<Vec<_>>();
        debug_assert!(slots.iter().all(|s| s.emulator.device() == s.device));

        let mut schedule: Vec<(f64, SimFault)> = config
            .faults
            .iter()
            .filter_map(|f| f.to_message().ok().map(|m| (f.at_s, m)))
            .collect();
        schedule.sort_by(|a, b| a.0.total_cmp(&b.0));
        let plant_rate = 1.0 / dt_s;
        let truth_every = (plant_rate / config.sim.truth_rate_hz).round().max(1.0) as u64;
        let mut sim = Self {
            plant,
            env,
            inputs: ActuatorInputs::default(),
            release_drop_weight: false,
            dt_s,
            steps: 0,
            truth: SimTruth::default(),
            truth_every,
            faults: Faults::default(),
            schedule,
            next_scheduled: 0,
            records: Vec::with_capacity(64),
            slots,
            rx: Box::new([0; 4096]),
        };
        sim.refresh_truth();
        Ok(sim)
    }

    /// The plant step (s).
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// Simulated time (s): steps × step.
    pub fn time_s(&self) -> f64 {
        self.steps as f64 * self.dt_s
    }

    /// Plant steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The true state after the last step.
    pub fn truth(&self) -> &SimTruth {
        &self.truth
    }

    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    pub fn environment(&self) -> &Environment {
        &self.env
    }

    /// The actuator commands the next step applies.
    pub fn inputs(&self) -> &ActuatorInputs {
        &self.inputs
    }

    pub fn faults(&self) -> &Faults {
        &self.faults
    }

    /// Plant steps per `sim/truth` sample.
    pub fn truth_every_steps(&self) -> u64 {
        self.truth_every
    }

    /// A device's traffic.
    pub fn link_stats(&self, device: SimDevice) -> LinkStats {
        self.slots[device as usize].link.stats()
    }

    /// Where each device's driver connects.
    pub fn port_paths(&self) -> Vec<(SimDevice, Option<PathBuf>)> {
        self.slots
            .iter()
            .map(|s| (s.device, s.link.path().map(Into::into)))
            .collect()
    }

    /// Applies a fault now (from the bus or a test), logs it and keeps a record for
    /// [`Simulator::drain_fault_records`].
    pub fn apply_fault(&mut self, fault: &SimFault) {
        let now = self.time_s();
        let effective = fault.kind.applies_to(fault.device)
            && (fault.kind != SimFaultKind::Corrupt || (0.0..=1.0).contains(&fault.value));
        if effective {
            info!(
                device = fault.device.name(),
                kind = ?fault.kind,
                duration_s = fault.duration_s,
                value = fault.value,
                sim_time_s = now,
                "fault applied"
            );
        } else {
            warn!(
                device = fault.device.name(),
                kind = ?fault.kind,
                value = fault.value,
                "fault has no effect on this device (or its value is out of range); applied anyway"
            );
        }
        let mut applied = *fault;
        if applied.kind == SimFaultKind::Corrupt {
            applied.value = applied.value.clamp(0.0, 1.0);
        }
        self.faults.apply(&applied, now);
        if self.records.len() < self.records.capacity() {
            self.records.push(SimFault {
                header: Header::default(),
                ..applied
            });
        }
    }

    /// Hands out (and forgets) the faults applied since the last call, in order.
    pub fn drain_fault_records(&mut self, mut sink: impl FnMut(&SimFault)) {
        for record in &self.records {
            sink(record);
        }
        self.records.clear();
    }

    /// One runner cycle: the drivers' bytes, then `steps` plant steps; `on_truth` gets each
    /// `sim/truth` sample that falls due.
    pub fn advance(&mut self, steps: u32, mut on_truth: impl FnMut(&SimTruth)) {
        self.service_ports();
        for _ in 0..steps {
            self.step(&mut on_truth);
        }
    }

    /// Runs `seconds` of simulated time as cycles of one millisecond (or one step, if longer),
    /// as fast as it can.
    pub fn run_for(&mut self, seconds: f64, mut on_truth: impl FnMut(&SimTruth)) {
        let per_cycle = (1e-3 / self.dt_s).round().max(1.0) as u32;
        let end = self.steps + (seconds / self.dt_s).round() as u64;
        while self.steps < end {
            let n = per_cycle.min((end - self.steps) as u32);
            self.advance(n, &mut on_truth);
        }
    }

    /// Hands each driver's waiting bytes to its emulator.
    pub fn service_ports(&mut self) {
        let time_s = self.time_s();
        for slot in &mut self.slots {
            let faults = self.faults.device(slot.device);
            loop {
                let n = slot.link.read(&mut self.rx[..]);
                if n == 0 {
                    break;
                }
                if faults.is(SimFaultKind::Dropout) {
                    continue;
                }
                let mut cx = context!(self, time_s, faults);
                let mut tx = Tx::new(&mut slot.link, faults);
                slot.emulator.receive(&self.rx[..n], &mut cx, &mut tx);
            }
        }
    }

    /// One plant step and everything due after it. A drop-weight release fired since the last
    /// step takes effect first.
    pub fn step(&mut self, on_truth: &mut impl FnMut(&SimTruth)) {
        if self.release_drop_weight && self.plant.drop_weight() == DropWeightState::Attached {
            self.plant.release_drop_weight();
            info!(
                sim_time_s = self.time_s(),
                mass_kg = self.plant.params().drop_weight.mass_kg,
                "drop weight released"
            );
        }
        self.plant.step(self.inputs, self.dt_s);
        self.steps += 1;
        let time_s = self.time_s();
        while let Some((at_s, fault)) = self.schedule.get(self.next_scheduled).copied()
            && at_s <= time_s + 1e-9
        {
            self.next_scheduled += 1;
            self.apply_fault(&fault);
        }
        if self.faults.expire(time_s) > 0 {
            info!(sim_time_s = time_s, "fault ended");
        }
        self.refresh_truth();
        for slot in &mut self.slots {
            let faults = self.faults.device(slot.device);
            let mut cx = context!(self, time_s, faults);
            let mut tx = Tx::new(&mut slot.link, faults);
            slot.emulator.tick(&mut cx, &mut tx);
        }
        if self.steps.is_multiple_of(self.truth_every) {
            on_truth(&self.truth);
        }
    }

    fn refresh_truth(&mut self) {
        self.truth = truth_of(&self.plant, &self.env, self.time_s());
    }
}

/// The plant's state as `sim/truth` gives it, at sim time `sim_time_s`: what the device
/// simulator publishes and the in-process scenario stack measures its sensors from.
pub fn truth_of(plant: &Plant, env: &Environment, sim_time_s: f64) -> SimTruth {
    let s = plant.state();
    let k = plant.kinematics();
    let position = [s.eta[0], s.eta[1], s.eta[2]];
    SimTruth {
        header: Header {
            source: source::SIMULATOR,
            status: status::VALID | status::SIMULATED,
            ..Header::default()
        },
        sim_time_s,
        position_ned_m: position,
        euler_rad: [s.eta[3], s.eta[4], s.eta[5]],
        velocity_body_mps: [s.nu[0], s.nu[1], s.nu[2]],
        velocity_ned_mps: k.velocity_ned_mps,
        body_rate_radps: [s.nu[3], s.nu[4], s.nu[5]],
        specific_force_body_mps2: k.specific_force_body_mps2,
        altitude_m: env.altitude_m(position),
        mass_position_m: s.mass_position_m,
        mass_velocity_mps: s.mass_velocity_mps,
        rudder_rad: s.rudder_rad,
        thrust_n: s.thrust_n,
        nearest_obstacle_m: nearest_obstacle_m(env, position),
        gps_antenna_dry: k.gps_antenna_out_of_water,
        drop_weight_released: plant.drop_weight() == DropWeightState::Released,
        reserved: [0; 6],
    }
}

/// A fault by names, for tests and tools: `fault("gps", "glitch", 5.0, 20.0)`.
pub fn fault(device: &str, kind: &str, duration_s: f64, value: f64) -> Option<SimFault> {
    Some(SimFault {
        device: SimDevice::from_name(device)?,
        kind: kind_from_name(kind)?,
        duration_s,
        value,
        ..SimFault::default()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sim(config: &SimConfig) -> (Simulator, Vec<crate::link::MemoryHost>) {
        let (ports, hosts) = DevicePorts::memory();
        (
            Simulator::new(config, VehicleParams::default(), ports).unwrap(),
            hosts,
        )
    }

    #[test]
    fn truth_comes_at_its_rate_and_the_vehicle_floats_at_rest() {
        let (mut sim, _hosts) = sim(&SimConfig::default());
        let mut samples = Vec::new();
        sim.run_for(2.0, |t| samples.push(*t));
        assert_eq!(samples.len(), 200);
        assert!((samples[199].sim_time_s - 2.0).abs() < 1e-9);
        let last = samples[199];
        assert!(last.gps_antenna_dry);
        assert!(
            last.velocity_ned_mps.iter().all(|v| v.abs() < 0.05),
            "{last:?}"
        );
        assert!((last.altitude_m - (50.0 - last.position_ned_m[2])).abs() < 1e-9);
        assert_eq!(last.nearest_obstacle_m, f64::INFINITY);
    }

    #[test]
    fn the_same_seed_gives_the_same_bytes() {
        let run = |seed: u64| {
            let mut config = SimConfig::default();
            config.sim.seed = seed;
            let (mut sim, hosts) = sim(&config);
            sim.run_for(0.5, |_| {});
            hosts.iter().map(|h| h.take()).collect::<Vec<_>>()
        };
        let (a, b, c) = (run(7), run(7), run(8));
        assert!(!a[SimDevice::Imu as usize].is_empty());
        assert_eq!(a, b);
        assert_ne!(a[SimDevice::Imu as usize], c[SimDevice::Imu as usize]);
    }

    #[test]
    fn scheduled_faults_apply_at_their_time_and_are_recorded() {
        let mut config = SimConfig::default();
        config.faults.push(crate::faults::ScheduledFault {
            device: "imu".into(),
            kind: "dropout".into(),
            at_s: 0.2,
            duration_s: 0.3,
            value: 0.0,
        });
        let (mut sim, hosts) = sim(&config);
        let imu = &hosts[SimDevice::Imu as usize];
        sim.run_for(0.19, |_| {});
        assert!(!imu.take().is_empty());
        sim.run_for(0.3, |_| {});
        let mut records = Vec::new();
        sim.drain_fault_records(|r| records.push(*r));
        assert_eq!(records.len(), 1);
        assert_eq!(records[0].kind, SimFaultKind::Dropout);
        let silent = imu.take();
        // Only the frame of 0.19 s .. 0.2 s gets through.
        assert!(
            silent.len() < 200,
            "{} bytes during the dropout",
            silent.len()
        );
        sim.run_for(0.1, |_| {});
        assert!(!imu.take().is_empty(), "the dropout ended");
        assert!(sim.link_stats(SimDevice::Imu).frames_silenced >= 29);
    }
}
