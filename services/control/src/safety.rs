//! What control flies for the failsafe supervisor's action (`safety/status`): hold keeps the
//! heading and a depth (the supervisor's, or the one at the trip) at the supervisor's speed;
//! return steers for the return point at the depth of the trip and surfaces within
//! [`ARRIVED_M`] of it; surface and above surface. Below hold, the operator's command stands.

use crate::autopilot::{Command, Mode, NavState};
use ipc_types::{SafetyAction, SafetyStatus};

/// Within this of the return point the vehicle has arrived, and surfaces (m).
pub const ARRIVED_M: f64 = 10.0;

/// The heading and depth the supervisor's action began at.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SafetyOrders {
    since_ns: u64,
    heading_rad: f64,
    depth_m: f64,
}

impl SafetyOrders {
    /// The command for `status` with the vehicle at `nav`; `None`: the operator's stands.
    pub fn command(&mut self, status: &SafetyStatus, nav: &NavState) -> Option<Command> {
        if !status.action.takes_control() {
            self.since_ns = 0;
            return None;
        }
        if status.action_since_ns != self.since_ns {
            self.since_ns = status.action_since_ns;
            self.heading_rad = nav.euler_rad[2];
            self.depth_m = nav.position_ned_m[2];
        }
        let speed_mps = if status.speed_mps.is_finite() {
            status.speed_mps.max(0.0)
        } else {
            0.0
        };
        let finite_or = |v: f64, or: f64| if v.is_finite() { Some(v) } else { Some(or) };
        let surface = Command {
            mode: Mode::Surface,
            ..Command::default()
        };
        match status.action {
            SafetyAction::Hold => Some(Command {
                mode: Mode::HeadingHold,
                heading_rad: finite_or(self.heading_rad, 0.0),
                depth_m: finite_or(status.hold_depth_m, self.depth_m.max(0.0)),
                speed_mps,
                ..Command::default()
            }),
            SafetyAction::Return => {
                let [north, east, _] = nav.position_ned_m;
                let [to_north, to_east] = status.return_ne_m;
                let (dn, de) = (to_north - north, to_east - east);
                if !(dn.is_finite() && de.is_finite()) || dn.hypot(de) <= ARRIVED_M {
                    return Some(surface);
                }
                Some(Command {
                    mode: Mode::HeadingHold,
                    heading_rad: Some(de.atan2(dn)),
                    depth_m: finite_or(self.depth_m.max(0.0), 0.0),
                    speed_mps,
                    ..Command::default()
                })
            }
            _ => Some(surface),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn status(action: SafetyAction, since_ns: u64) -> SafetyStatus {
        SafetyStatus {
            action,
            action_since_ns: since_ns,
            hold_depth_m: f64::NAN,
            return_ne_m: [0.0, 0.0],
            speed_mps: 1.0,
            ..SafetyStatus::default()
        }
    }

    fn at(north: f64, east: f64, depth: f64, heading: f64) -> NavState {
        NavState {
            position_ned_m: [north, east, depth],
            euler_rad: [0.0, 0.0, heading],
            valid: true,
            ..NavState::default()
        }
    }

    #[test]
    fn each_action_gives_its_command() {
        let mut orders = SafetyOrders::default();
        assert_eq!(
            orders.command(&status(SafetyAction::Warn, 1), &at(0.0, 0.0, 3.0, 0.0)),
            None
        );
        let hold = orders
            .command(&status(SafetyAction::Hold, 5), &at(50.0, 0.0, 3.0, 1.0))
            .unwrap();
        assert_eq!(hold.mode, Mode::HeadingHold);
        assert_eq!((hold.heading_rad, hold.depth_m), (Some(1.0), Some(3.0)));
        // The vehicle moves on: the hold stays where the action began.
        let later = orders
            .command(&status(SafetyAction::Hold, 5), &at(60.0, 0.0, 4.0, 1.2))
            .unwrap();
        assert_eq!(later.depth_m, Some(3.0));
        let shallower = orders
            .command(
                &SafetyStatus {
                    hold_depth_m: 2.0,
                    ..status(SafetyAction::Hold, 5)
                },
                &at(60.0, 0.0, 4.0, 1.2),
            )
            .unwrap();
        assert_eq!(shallower.depth_m, Some(2.0));
        // Return: steer for the origin from 100 m east, at the depth of the trip.
        let home = orders
            .command(&status(SafetyAction::Return, 9), &at(0.0, 100.0, 6.0, 0.0))
            .unwrap();
        assert_eq!(home.mode, Mode::HeadingHold);
        assert!((home.heading_rad.unwrap() + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert_eq!(home.depth_m, Some(6.0));
        let arrived = orders
            .command(&status(SafetyAction::Return, 9), &at(0.0, 5.0, 6.0, 0.0))
            .unwrap();
        assert_eq!(arrived.mode, Mode::Surface);
        for action in [
            SafetyAction::Surface,
            SafetyAction::Override,
            SafetyAction::DropWeight,
        ] {
            let c = orders.command(&status(action, 12), &at(0.0, 0.0, 6.0, 0.0));
            assert_eq!(c.map(|c| c.mode), Some(Mode::Surface), "{action:?}");
        }
    }
}
