//! The mass-shifter servo's logic, apart from its I/O: what to tell the motor board next, given
//! what it last said.
//!
//! The board must report its position before anything moves: after the link opens, the servo
//! sends `stop` until a status comes back, `home` until the board says it is homed (the
//! position is referenced), and only then `run` with the servo's force. A status that stops
//! coming, or a board that loses its reference, sends it back a step.

use crate::law::{MassCommand, MassShifterServo};
use auv_wire::auvbus::{ShifterMode, ShifterStatus, shifter_flag};

pub mod config;
pub mod law;
pub mod stage;
pub use config::{Config, ConfigError, ms_to_ns};

/// What the servo makes of the latest setpoint this cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MassTarget {
    /// A fresh setpoint with a usable mass position (m).
    Setpoint(f64),
    /// No setpoint within the time-out, or one stamped in the future: the safe (aft) position.
    Stale,
    /// A fresh setpoint whose mass position is NaN, infinite or beyond the stroke: the safe
    /// (aft) position, as the actuators refuse a bad rudder or thrust.
    Refused,
    /// The supervisor's override is latched: the safe (aft) position, whatever the setpoint.
    Overridden,
}

impl MassTarget {
    /// The target to drive to; `None`: the safe position.
    pub fn position_m(self) -> Option<f64> {
        match self {
            Self::Setpoint(x) => Some(x),
            Self::Stale | Self::Refused | Self::Overridden => None,
        }
    }
}

/// The target for `setpoint` (`None`: none arrived) at `now_ns`: stale when older than
/// `timeout_ns` or stamped ahead of now beyond [`ipc_types::FUTURE_TOLERANCE_NS`]; refused when
/// its mass position is not one `servo` accepts (NaN, infinite, beyond the stroke).
pub fn setpoint_target(
    setpoint: Option<&ipc_types::Setpoint>,
    now_ns: u64,
    timeout_ns: u64,
    servo: &MassShifterServo,
) -> MassTarget {
    match setpoint {
        Some(s) if ipc_types::is_fresh(s.header.stamp_ns, now_ns, timeout_ns) => {
            if servo.accepts_target(s.mass_position_m) {
                MassTarget::Setpoint(s.mass_position_m)
            } else {
                MassTarget::Refused
            }
        }
        _ => MassTarget::Stale,
    }
}

/// The pitch (rad) the gravity term uses: the navigation's when its sample stamped
/// `nav_stamp_ns` is fresh at `now_ns` (not older than `nav_timeout_ns`, not from the future),
/// else 0 (no compensation rather than a wrong one).
pub fn gravity_pitch_rad(
    pitch_rad: f64,
    nav_stamp_ns: u64,
    now_ns: u64,
    nav_timeout_ns: u64,
) -> f64 {
    if ipc_types::is_fresh(nav_stamp_ns, now_ns, nav_timeout_ns) {
        pitch_rad
    } else {
        0.0
    }
}

/// Where the servo is in bringing the board up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// No status from the board yet (or it stopped answering): poll with `stop`.
    WaitingForBoard,
    /// The board answered but its position is not referenced: `home`.
    Homing,
    /// Referenced: the servo drives the mass.
    Running,
}

/// What the servo sends this cycle, and why.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Order {
    pub mode: ShifterMode,
    pub force_n: f64,
    /// The servo's command, when running.
    pub servo: Option<MassCommand>,
}

/// The servo with its bring-up phases.
pub struct Servo {
    servo: MassShifterServo,
    phase: Phase,
    last_status_ns: Option<u64>,
    status_timeout_ns: u64,
}

impl Servo {
    pub fn new(servo: MassShifterServo, status_timeout_ns: u64) -> Self {
        Self {
            servo,
            phase: Phase::WaitingForBoard,
            last_status_ns: None,
            status_timeout_ns,
        }
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The position servo.
    pub fn servo(&self) -> &MassShifterServo {
        &self.servo
    }

    /// The link was (re)opened: start over (the position must be read back first).
    pub fn link_opened(&mut self) {
        self.phase = Phase::WaitingForBoard;
        self.last_status_ns = None;
        self.servo.reset();
    }

    /// A status arrived at `now_ns`.
    pub fn on_status(&mut self, status: &ShifterStatus, now_ns: u64) {
        self.last_status_ns = Some(now_ns);
        let homed = status.flags & shifter_flag::HOMED != 0;
        self.phase = match (self.phase, homed) {
            (_, false) => Phase::Homing,
            (Phase::Running, true) => Phase::Running,
            (_, true) => {
                self.servo.reset();
                Phase::Running
            }
        };
    }

    /// The order for this cycle. `target_m` is `None` when the setpoint is stale: the servo then
    /// drives to the safe (aft) position.
    pub fn order(
        &mut self,
        now_ns: u64,
        status: Option<&ShifterStatus>,
        target_m: Option<f64>,
        pitch_rad: f64,
        dt_s: f64,
    ) -> Order {
        if self
            .last_status_ns
            .is_some_and(|t| now_ns.saturating_sub(t) > self.status_timeout_ns)
        {
            self.phase = Phase::WaitingForBoard;
        }
        match (self.phase, status) {
            (Phase::Running, Some(status)) => {
                let (x, v) = (status.position_m as f64, status.velocity_mps as f64);
                let command = match target_m {
                    Some(target) => self.servo.update(target, x, v, pitch_rad, dt_s),
                    None => self.servo.update_safe(x, v, pitch_rad, dt_s),
                };
                Order {
                    mode: ShifterMode::Run,
                    force_n: command.force_n,
                    servo: Some(command),
                }
            }
            (Phase::Homing, _) => Order {
                mode: ShifterMode::Home,
                force_n: 0.0,
                servo: None,
            },
            _ => Order {
                mode: ShifterMode::Stop,
                force_n: 0.0,
                servo: None,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::law::MassShifterConfig;

    fn status(position_m: f32, flags: u16) -> ShifterStatus {
        ShifterStatus {
            position_m,
            velocity_mps: 0.0,
            current_a: 0.0,
            flags,
            seq: 0,
        }
    }

    fn servo() -> Servo {
        Servo::new(
            MassShifterServo::new(MassShifterConfig::default()).unwrap(),
            50_000_000,
        )
    }

    #[test]
    fn nothing_moves_until_the_board_has_answered_and_is_homed() {
        let mut s = servo();
        let order = s.order(0, None, Some(0.05), 0.0, 0.002);
        assert_eq!((order.mode, order.force_n), (ShifterMode::Stop, 0.0));
        let unhomed = status(0.0, 0);
        s.on_status(&unhomed, 1);
        assert_eq!(s.phase(), Phase::Homing);
        assert_eq!(
            s.order(2, Some(&unhomed), Some(0.05), 0.0, 0.002).mode,
            ShifterMode::Home
        );
        let homed = status(-0.1, shifter_flag::HOMED);
        s.on_status(&homed, 3);
        let order = s.order(4, Some(&homed), Some(0.05), 0.0, 0.002);
        assert_eq!(order.mode, ShifterMode::Run);
        assert!(
            order.force_n > 0.0,
            "the target is forward of the mass: push forward"
        );
    }

    #[test]
    fn a_stale_setpoint_drives_aft_and_a_silent_board_stops_the_motor() {
        let mut s = servo();
        let homed = status(0.05, shifter_flag::HOMED);
        s.on_status(&homed, 0);
        let order = s.order(1, Some(&homed), None, 0.0, 0.002);
        assert_eq!(order.mode, ShifterMode::Run);
        assert!(order.force_n < 0.0, "safe position is aft");
        // No status for longer than the time-out: back to polling with the motor off.
        let order = s.order(100_000_000, Some(&homed), Some(0.0), 0.0, 0.002);
        assert_eq!((order.mode, order.force_n), (ShifterMode::Stop, 0.0));
        // A board that lost its reference is homed again.
        s.on_status(&status(0.0, 0), 100_000_001);
        assert_eq!(s.phase(), Phase::Homing);
    }

    fn mass_setpoint(stamp_ns: u64, mass_position_m: f64) -> ipc_types::Setpoint {
        ipc_types::Setpoint {
            header: ipc_types::Header::stamped(stamp_ns, ipc_types::source::CONTROL),
            mass_position_m,
            ..Default::default()
        }
    }

    /// A setpoint stamped ahead of the clock beyond the tolerance is stale (safe position)
    /// until its stamp is reached; within the tolerance it is fresh.
    #[test]
    fn a_setpoint_stamped_in_the_future_is_stale() {
        let s = servo();
        let ms = 1_000_000;
        let now = 100_000 * ms;
        let timeout = 300 * ms;
        let ahead = mass_setpoint(now + 10_000 * ms, 0.05);
        for at in [now, now + 5_000 * ms, now + 9_980 * ms] {
            assert_eq!(
                setpoint_target(Some(&ahead), at, timeout, s.servo()),
                MassTarget::Stale,
                "{} ms before the stamp",
                (now + 10_000 * ms - at) / ms
            );
        }
        assert_eq!(
            setpoint_target(Some(&ahead), now + 10_000 * ms, timeout, s.servo()),
            MassTarget::Setpoint(0.05)
        );
        let just_ahead = mass_setpoint(now + ipc_types::FUTURE_TOLERANCE_NS, 0.05);
        assert_eq!(
            setpoint_target(Some(&just_ahead), now, timeout, s.servo()),
            MassTarget::Setpoint(0.05)
        );
        let old = mass_setpoint(now - timeout - 1, 0.05);
        assert_eq!(
            setpoint_target(Some(&old), now, timeout, s.servo()),
            MassTarget::Stale
        );
        assert_eq!(
            setpoint_target(None, now, timeout, s.servo()),
            MassTarget::Stale
        );
    }

    /// Navigation stamped ahead of the clock is not used for the gravity term.
    #[test]
    fn navigation_stamped_in_the_future_gives_no_gravity_pitch() {
        let ms = 1_000_000;
        let now = 100_000 * ms;
        assert_eq!(gravity_pitch_rad(0.2, now - 10 * ms, now, 200 * ms), 0.2);
        assert_eq!(gravity_pitch_rad(0.2, now - 201 * ms, now, 200 * ms), 0.0);
        assert_eq!(gravity_pitch_rad(0.2, now + 5_000 * ms, now, 200 * ms), 0.0);
        assert_eq!(
            gravity_pitch_rad(0.2, now + ipc_types::FUTURE_TOLERANCE_NS, now, 200 * ms),
            0.2
        );
    }

    /// A NaN, infinite or beyond-the-stroke mass setpoint is refused: the servo drives the mass
    /// to the safe (aft) position, never to the centre.
    #[test]
    fn a_nan_or_out_of_range_mass_setpoint_drives_aft() {
        let ms = 1_000_000;
        for bad in [
            f64::NAN,
            -f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            0.1001,
            -0.5,
            1e300,
        ] {
            let mut s = servo();
            let safe = s.servo().safe_target_m();
            let target = setpoint_target(
                Some(&mass_setpoint(10 * ms, bad)),
                20 * ms,
                300 * ms,
                s.servo(),
            );
            assert_eq!(target, MassTarget::Refused, "{bad}");
            let homed = status(0.05, shifter_flag::HOMED);
            s.on_status(&homed, 0);
            let order = s.order(1, Some(&homed), target.position_m(), 0.0, 0.002);
            let command = order.servo.expect("running");
            assert_eq!(command.target_m, safe, "{bad}");
            assert!(order.force_n < 0.0, "{bad}: the safe position is aft");
            // Even handed to the servo directly, a bad target means the safe position.
            let mut s = servo();
            s.on_status(&homed, 0);
            let order = s.order(1, Some(&homed), Some(bad), 0.0, 0.002);
            assert_eq!(
                order.servo.expect("running").target_m,
                safe,
                "{bad} given directly"
            );
        }
        let s = servo();
        for good in [0.1, -0.1, 0.0, 0.05] {
            assert_eq!(
                setpoint_target(
                    Some(&mass_setpoint(10 * ms, good)),
                    20 * ms,
                    300 * ms,
                    s.servo()
                ),
                MassTarget::Setpoint(good)
            );
        }
    }
}
