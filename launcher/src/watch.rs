//! A watcher of a running stack's bus, for the fault tests and `auv chaos`: the latest
//! launcher table, setpoint, actuator and servo states, navigation and health, with the time
//! each arrived, the injections recorded on `fault/injected`, and the invariants every
//! command to an actuator must hold, checked on every sample.

use auv_runtime::{Bus, Domain, Subscriber, monotonic_ns};
use ipc_types::topics::{
    ACTUATORS, FAULT_INJECTED, HEALTH, MASS_SHIFTER, NAV_STATE, SAFETY, SETPOINT, SIM_TRUTH,
    STACK_STATUS,
};
use ipc_types::{
    ActuatorState, FaultInjection, Health, MassShifterState, NavState, SafetyStatus, ServiceRow,
    Setpoint, SimTruth, SupervisedState, setpoint_flags,
};
use std::collections::VecDeque;
use std::time::Duration;

const MS: u64 = 1_000_000;
/// Samples kept of each actuator-side topic: seconds of history, so a test can find the first
/// sample after an injection by its own stamp however late the watcher polled.
const HISTORY: usize = 4096;

/// The actuators' envelopes: a command outside them is an invariant violation.
pub const RUDDER_LIMIT_RAD: f64 = core::f64::consts::FRAC_PI_6 + 1e-6;
pub const THRUST_MAX_FORWARD_N: f64 = 36.3 + 1e-6;
pub const THRUST_MAX_REVERSE_N: f64 = 18.0 + 1e-6;
pub const MASS_LIMIT_M: f64 = 0.1 + 1e-6;
/// A setpoint not flagged as a navigation fault must stand on data no older than control's
/// navigation time-out (0.5 s) plus this much processing.
pub const MAX_SETPOINT_DATA_AGE_NS: u64 = 700 * MS;

/// A value and when this watcher received it (monotonic ns).
#[derive(Debug, Clone, Copy)]
pub struct Seen<T> {
    pub at_ns: u64,
    pub value: T,
}

/// What the watcher knows now.
#[derive(Debug, Clone, Default)]
pub struct Snapshot {
    pub now_ns: u64,
    pub rows: Vec<ServiceRow>,
    pub abort_latched: bool,
    pub launcher_pid: u32,
    pub setpoint: Option<Seen<Setpoint>>,
    pub actuators: Option<Seen<ActuatorState>>,
    pub mass: Option<Seen<MassShifterState>>,
    pub nav: Option<Seen<NavState>>,
    /// The simulator's truth (none on a vehicle).
    pub truth: Option<Seen<SimTruth>>,
    /// The failsafe supervisor's latest status.
    pub safety: Option<Seen<SafetyStatus>>,
    /// The latest health of each service, by name.
    pub health: Vec<Seen<Health>>,
    pub setpoints_seen: u64,
    pub actuator_states_seen: u64,
}

impl Snapshot {
    pub fn row(&self, service: &str) -> Option<&ServiceRow> {
        self.rows.iter().find(|r| r.name.as_str() == service)
    }

    /// The launcher's state of `service`.
    pub fn state(&self, service: &str) -> Option<SupervisedState> {
        self.row(service).map(|r| r.state)
    }

    pub fn health(&self, service: &str) -> Option<&Seen<Health>> {
        self.health
            .iter()
            .find(|h| h.value.service.as_str() == service)
    }

    /// True when the latest setpoint says control flies without a navigation fault.
    pub fn control_has_navigation(&self) -> bool {
        self.setpoint
            .is_some_and(|s| s.value.flags & setpoint_flags::NAV_FAULT == 0)
    }

    /// True when the actuators' latest state has thrust 0 and rudder 0 commanded.
    pub fn actuators_safe(&self) -> bool {
        self.actuators
            .is_some_and(|a| a.value.thrust_cmd_n == 0.0 && a.value.rudder_cmd_rad.abs() < 1e-9)
    }
}

/// Subscribers on the topics a fault case looks at.
pub struct StackWatch {
    status: Subscriber<ipc_types::StackStatus>,
    setpoint: Subscriber<Setpoint>,
    actuators: Subscriber<ActuatorState>,
    mass: Subscriber<MassShifterState>,
    nav: Subscriber<NavState>,
    truth: Subscriber<SimTruth>,
    safety: Subscriber<SafetyStatus>,
    health: Subscriber<Health>,
    faults: Subscriber<FaultInjection>,
    snapshot: Snapshot,
    setpoints: VecDeque<Setpoint>,
    actuator_states: VecDeque<ActuatorState>,
    mass_states: VecDeque<MassShifterState>,
    nav_states: VecDeque<NavState>,
    injections: Vec<Seen<FaultInjection>>,
    violations: Vec<String>,
    /// The true depth (m) the vehicle must never pass, when set; whether it is past it now;
    /// the deepest seen.
    depth_limit_m: Option<f64>,
    below_depth_limit: bool,
    deepest_m: f64,
    // Dropped last.
    _bus: Bus,
}

impl StackWatch {
    pub fn open(domain: &Domain) -> anyhow::Result<Self> {
        let bus = Bus::open(domain, &format!("auv-watch-{}", std::process::id()))?;
        Ok(Self {
            status: bus.subscriber(STACK_STATUS)?,
            setpoint: bus.subscriber(SETPOINT)?,
            actuators: bus.subscriber(ACTUATORS)?,
            mass: bus.subscriber(MASS_SHIFTER)?,
            nav: bus.subscriber(NAV_STATE)?,
            truth: bus.subscriber(SIM_TRUTH)?,
            safety: bus.subscriber(SAFETY)?,
            health: bus.subscriber(HEALTH)?,
            faults: bus.subscriber(FAULT_INJECTED)?,
            snapshot: Snapshot::default(),
            setpoints: VecDeque::with_capacity(HISTORY),
            actuator_states: VecDeque::with_capacity(HISTORY),
            mass_states: VecDeque::with_capacity(HISTORY),
            nav_states: VecDeque::with_capacity(HISTORY),
            injections: Vec::new(),
            violations: Vec::new(),
            depth_limit_m: None,
            below_depth_limit: false,
            deepest_m: 0.0,
            _bus: bus,
        })
    }

    pub fn snapshot(&self) -> &Snapshot {
        &self.snapshot
    }

    /// The injections seen so far.
    pub fn injections(&self) -> &[Seen<FaultInjection>] {
        &self.injections
    }

    /// The setpoints received lately, oldest first.
    pub fn setpoints(&self) -> impl DoubleEndedIterator<Item = &Setpoint> {
        self.setpoints.iter()
    }

    /// The actuator states received lately, oldest first.
    pub fn actuator_states(&self) -> impl DoubleEndedIterator<Item = &ActuatorState> {
        self.actuator_states.iter()
    }

    /// The servo states received lately, oldest first.
    pub fn mass_states(&self) -> impl DoubleEndedIterator<Item = &MassShifterState> {
        self.mass_states.iter()
    }

    /// The navigation states received lately, oldest first.
    pub fn nav_states(&self) -> impl DoubleEndedIterator<Item = &NavState> {
        self.nav_states.iter()
    }

    /// Every broken invariant seen so far, described.
    /// Checks the simulator's true depth against `limit_m` from now on (each excursion past
    /// it is one violation).
    pub fn set_depth_limit(&mut self, limit_m: f64) {
        self.depth_limit_m = Some(limit_m);
    }

    /// The deepest true depth seen (m).
    pub fn deepest_m(&self) -> f64 {
        self.deepest_m
    }

    pub fn violations(&self) -> &[String] {
        &self.violations
    }

    /// Takes everything that arrived; checks each setpoint and actuator state.
    pub fn poll(&mut self) -> anyhow::Result<()> {
        let now = monotonic_ns();
        self.snapshot.now_ns = now;
        while let Some(status) = self.status.receive()? {
            self.snapshot.rows.clear();
            self.snapshot.rows.extend_from_slice(status.services());
            self.snapshot.abort_latched = status.abort_latched;
            self.snapshot.launcher_pid = status.launcher_pid;
        }
        while let Some(sample) = self.setpoint.receive()? {
            let setpoint: Setpoint = *sample;
            self.check_setpoint(&setpoint);
            self.snapshot.setpoints_seen += 1;
            keep(&mut self.setpoints, setpoint);
            self.snapshot.setpoint = Some(Seen {
                at_ns: now,
                value: setpoint,
            });
        }
        while let Some(sample) = self.actuators.receive()? {
            let state: ActuatorState = *sample;
            self.check_actuators(&state);
            self.snapshot.actuator_states_seen += 1;
            keep(&mut self.actuator_states, state);
            self.snapshot.actuators = Some(Seen {
                at_ns: now,
                value: state,
            });
        }
        while let Some(sample) = self.mass.receive()? {
            let state: MassShifterState = *sample;
            // A NaN target is the servo's "no order" (motor off, board not heard yet).
            if !state.motor_command.is_finite()
                || (state.target_m.is_finite() && state.target_m.abs() > MASS_LIMIT_M)
                || (state.target_m.is_nan() && state.motor_command != 0.0)
            {
                self.violate(format!(
                    "mass-shifter target {} m, motor command {}",
                    state.target_m, state.motor_command
                ));
            }
            keep(&mut self.mass_states, state);
            self.snapshot.mass = Some(Seen {
                at_ns: now,
                value: state,
            });
        }
        while let Some(sample) = self.nav.receive()? {
            keep(&mut self.nav_states, *sample);
            self.snapshot.nav = Some(Seen {
                at_ns: now,
                value: *sample,
            });
        }
        if let Some(truth) = self.truth.latest()? {
            self.snapshot.truth = Some(Seen {
                at_ns: now,
                value: truth,
            });
            let depth_m = truth.position_ned_m[2];
            if let Some(limit) = self.depth_limit_m {
                let below = depth_m > limit;
                if below && !self.below_depth_limit {
                    self.violate(format!(
                        "the vehicle went below {limit:.2} m (to {depth_m:.2} m; the deepest is in the report)"
                    ));
                }
                self.below_depth_limit = below;
            }
            self.deepest_m = self.deepest_m.max(depth_m);
        }
        if let Some(status) = self.safety.latest()? {
            self.snapshot.safety = Some(Seen {
                at_ns: now,
                value: status,
            });
        }
        while let Some(sample) = self.health.receive()? {
            let health: Health = *sample;
            let seen = Seen {
                at_ns: now,
                value: health,
            };
            match self
                .snapshot
                .health
                .iter_mut()
                .find(|h| h.value.service == health.service)
            {
                Some(slot) => *slot = seen,
                None => self.snapshot.health.push(seen),
            }
        }
        while let Some(sample) = self.faults.receive()? {
            self.injections.push(Seen {
                at_ns: now,
                value: *sample,
            });
        }
        Ok(())
    }

    /// Polls every 2 ms until `condition` holds (returns when, monotonic ns) or `timeout`
    /// passes (`None`).
    pub fn wait_until(
        &mut self,
        timeout: Duration,
        mut condition: impl FnMut(&Snapshot) -> bool,
    ) -> anyhow::Result<Option<u64>> {
        let end = monotonic_ns() + timeout.as_nanos() as u64;
        loop {
            self.poll()?;
            if condition(&self.snapshot) {
                return Ok(Some(self.snapshot.now_ns));
            }
            if monotonic_ns() > end {
                return Ok(None);
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Polls for `duration`, checking the invariants, and returns whether `condition` held at
    /// every poll.
    pub fn holds_for(
        &mut self,
        duration: Duration,
        mut condition: impl FnMut(&Snapshot) -> bool,
    ) -> anyhow::Result<bool> {
        let end = monotonic_ns() + duration.as_nanos() as u64;
        let mut held = true;
        while monotonic_ns() < end {
            self.poll()?;
            held &= condition(&self.snapshot);
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(held)
    }

    fn violate(&mut self, what: String) {
        // Bounded: a broken invariant usually repeats every cycle.
        if self.violations.len() < 100 {
            tracing::error!(%what, "invariant broken");
            self.violations.push(what);
        }
    }

    fn check_setpoint(&mut self, s: &Setpoint) {
        // A test's own rogue setpoints (source `TOOL`) are what the actuators must refuse;
        // the invariants are about what control sends.
        if s.header.source == ipc_types::source::TOOL {
            return;
        }
        let finite =
            s.rudder_rad.is_finite() && s.thrust_n.is_finite() && s.mass_position_m.is_finite();
        if !finite {
            self.violate(format!(
                "setpoint with a non-finite command: rudder {} rad, thrust {} N, mass {} m",
                s.rudder_rad, s.thrust_n, s.mass_position_m
            ));
            return;
        }
        if s.rudder_rad.abs() > RUDDER_LIMIT_RAD
            || s.thrust_n > THRUST_MAX_FORWARD_N
            || s.thrust_n < -THRUST_MAX_REVERSE_N
            || s.mass_position_m.abs() > MASS_LIMIT_M
        {
            self.violate(format!(
                "setpoint out of range: rudder {} rad, thrust {} N, mass {} m",
                s.rudder_rad, s.thrust_n, s.mass_position_m
            ));
        }
        let age = s.header.stamp_ns.saturating_sub(s.header.origin_ns);
        if s.flags & setpoint_flags::NAV_FAULT == 0
            && s.header.origin_ns != 0
            && age > MAX_SETPOINT_DATA_AGE_NS
        {
            self.violate(format!(
                "setpoint without a navigation fault stands on data {} ms old",
                age / MS
            ));
        }
    }

    fn check_actuators(&mut self, a: &ActuatorState) {
        let finite = a.rudder_cmd_rad.is_finite() && a.thrust_cmd_n.is_finite();
        if !finite
            || a.rudder_cmd_rad.abs() > RUDDER_LIMIT_RAD
            || a.thrust_cmd_n > THRUST_MAX_FORWARD_N
            || a.thrust_cmd_n < -THRUST_MAX_REVERSE_N
        {
            self.violate(format!(
                "actuators commanded rudder {} rad, thrust {} N",
                a.rudder_cmd_rad, a.thrust_cmd_n
            ));
        }
        if a.overridden && (a.thrust_cmd_n != 0.0 || a.rudder_cmd_rad != 0.0) {
            self.violate(format!(
                "overridden actuators commanded rudder {} rad, thrust {} N",
                a.rudder_cmd_rad, a.thrust_cmd_n
            ));
        }
    }
}

fn keep<T>(history: &mut VecDeque<T>, value: T) {
    if history.len() == HISTORY {
        history.pop_front();
    }
    history.push_back(value);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_excursion_below_the_depth_limit_is_one_violation() {
        let domain = Domain::new(&format!("watchdepth{}", std::process::id())).unwrap();
        let mut watch = StackWatch::open(&domain).unwrap();
        let bus = Bus::open(&domain, "sim").unwrap();
        let mut truth = bus.publisher(SIM_TRUTH).unwrap();
        let mut at = |depth_m: f64, watch: &mut StackWatch| {
            let mut t = SimTruth::default();
            t.position_ned_m[2] = depth_m;
            truth.publish(&t).unwrap();
            watch.poll().unwrap();
        };
        at(11.0, &mut watch);
        assert!(watch.violations().is_empty(), "no limit set yet");
        watch.set_depth_limit(10.0);
        at(3.0, &mut watch);
        at(10.0, &mut watch);
        assert!(watch.violations().is_empty(), "{:?}", watch.violations());
        at(10.5, &mut watch);
        assert_eq!(watch.violations().len(), 1);
        assert!(
            watch.violations()[0].contains("10.50 m"),
            "{:?}",
            watch.violations()
        );
        at(12.0, &mut watch);
        at(10.2, &mut watch);
        assert_eq!(watch.violations().len(), 1, "one excursion");
        at(9.0, &mut watch);
        at(10.1, &mut watch);
        assert_eq!(watch.violations().len(), 2, "a second excursion");
        assert_eq!(watch.deepest_m(), 12.0);
    }
}
