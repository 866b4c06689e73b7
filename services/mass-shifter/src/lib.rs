//! The mass-shifter servo's logic, apart from its I/O: what to tell the motor board next, given
//! what it last said.
//!
//! The board must report its position before anything moves: after the link opens, the servo
//! sends `stop` until a status comes back, `home` until the board says it is homed (the
//! position is referenced), and only then `run` with the servo's force. A status that stops
//! coming, or a board that loses its reference, sends it back a step.

use auv_control::mass_shifter::{MassCommand, MassShifterServo};
use auv_wire::auvbus::{ShifterMode, ShifterStatus, shifter_flag};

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
    use auv_control::mass_shifter::MassShifterConfig;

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
}
