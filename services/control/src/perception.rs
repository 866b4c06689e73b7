//! Perception: what the sonars saw, kept as a picture of the vehicle's surroundings for the
//! avoidance laws ([`SonarPicture`]).

use crate::autopilot::NavState;
use crate::avoidance::SonarContact;

/// A contact remembered in the navigation frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Remembered {
    north_m: f64,
    east_m: f64,
    down_m: f64,
    strength: f64,
    seen_ns: u64,
}

/// The sonar picture: a scanning sonar sees one bearing per ping, so the contacts of recent
/// pings are kept, fixed in the NED frame where they were seen, and each step re-expressed
/// relative to the vehicle (range, bearing, elevation) as the avoidance laws expect. Contacts
/// older than `memory_ns` are forgotten; a new ping along a bearing replaces what was remembered
/// along that bearing.
#[derive(Debug, Clone)]
pub struct SonarPicture {
    contacts: [Remembered; 64],
    len: usize,
    memory_ns: u64,
    level_beam: bool,
    vertical_scan: bool,
}

impl SonarPicture {
    pub fn new(memory_ns: u64) -> Self {
        Self {
            contacts: [Remembered::default(); 64],
            len: 0,
            memory_ns,
            level_beam: false,
            vertical_scan: false,
        }
    }

    /// For a head scanning the vehicle's vertical plane (its pings step in elevation, each
    /// with its `beam_elevation_rad`): a new ping replaces what was remembered along its
    /// elevation instead of its bearing. Such a head measures elevation, so this also turns
    /// the level beam off.
    pub fn with_vertical_scan(mut self, vertical: bool) -> Self {
        self.vertical_scan = vertical;
        if vertical {
            self.level_beam = false;
        }
        self
    }

    /// For a sonar that measures no elevation (a single-beam scanner such as the Ping360,
    /// whose 25-40° fan beam cannot tell where in it an echo came from; its driver reports
    /// elevation 0): every echo is put at the vehicle's depth, at its range horizontally,
    /// whatever the pitch. Taking elevation 0 along the tilted beam axis instead puts an echo
    /// 30 m ahead 2.6 m above or below the vehicle at 5° of pitch, and the horizontal
    /// avoidance's depth band then dropped obstacles the vehicle was about to hit.
    pub fn with_level_beam(mut self, level: bool) -> Self {
        self.level_beam = level;
        self
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    fn forget(&mut self, keep: impl Fn(&Remembered) -> bool) {
        let mut write = 0;
        for read in 0..self.len {
            if keep(&self.contacts[read]) {
                self.contacts[write] = self.contacts[read];
                write += 1;
            }
        }
        self.len = write;
    }

    /// Takes one ping's contacts, seen from `nav` at `now_ns`.
    pub fn add_ping(&mut self, ping: &ipc_types::SonarContacts, nav: &NavState, now_ns: u64) {
        let memory = self.memory_ns;
        self.forget(|c| now_ns.saturating_sub(c.seen_ns) <= memory);
        let [_, pitch, yaw] = nav.euler_rad;
        // Replace what was remembered along this ping's bearing, or elevation for a vertical
        // scan (within half a beam width).
        let beam_bearing = ping.beam_bearing_rad as f64;
        let beam_elevation = ping.beam_elevation_rad as f64;
        let here = nav.position_ned_m;
        let half_beam = 1.5_f64.to_radians();
        if self.vertical_scan {
            self.forget(|c| {
                let (dn, de, dd) = (c.north_m - here[0], c.east_m - here[1], c.down_m - here[2]);
                let elevation = dd.atan2(dn.hypot(de)) + pitch;
                (elevation - beam_elevation).abs() > half_beam
            });
        } else {
            self.forget(|c| {
                let bearing = (c.east_m - here[1]).atan2(c.north_m - here[0]) - yaw;
                crate::angle::wrap_pi(bearing - beam_bearing).abs() > half_beam
            });
        }
        for contact in ping.contacts() {
            if self.len == self.contacts.len() || !contact.range_m.is_finite() {
                break;
            }
            let range = contact.range_m as f64;
            let bearing = yaw + contact.bearing_rad as f64;
            // Elevation is in body axes (positive down); below the horizon by elevation − θ.
            let depression = if self.level_beam {
                0.0
            } else {
                contact.elevation_rad as f64 - pitch
            };
            let horizontal = range * depression.cos();
            self.contacts[self.len] = Remembered {
                north_m: here[0] + horizontal * bearing.cos(),
                east_m: here[1] + horizontal * bearing.sin(),
                down_m: here[2] + range * depression.sin(),
                strength: contact.strength as f64,
                seen_ns: now_ns,
            };
            self.len += 1;
        }
    }

    /// The remembered contacts relative to `nav`, written into `out`; returns how many.
    pub fn relative_to(&self, nav: &NavState, out: &mut [SonarContact]) -> usize {
        let here = nav.position_ned_m;
        let [_, pitch, yaw] = nav.euler_rad;
        let mut n = 0;
        for c in &self.contacts[..self.len] {
            if n == out.len() {
                break;
            }
            let (dn, de, dd) = (c.north_m - here[0], c.east_m - here[1], c.down_m - here[2]);
            let horizontal = (dn * dn + de * de).sqrt();
            out[n] = SonarContact {
                range_m: (horizontal * horizontal + dd * dd).sqrt(),
                bearing_rad: crate::angle::wrap_pi(de.atan2(dn) - yaw),
                elevation_rad: dd.atan2(horizontal) + pitch,
                strength: c.strength,
            };
            n += 1;
        }
        n
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::SonarContacts;

    fn nav_at(north: f64, east: f64, yaw: f64) -> NavState {
        NavState {
            position_ned_m: [north, east, 2.0],
            euler_rad: [0.0, 0.0, yaw],
            velocity_body_mps: [1.5, 0.0, 0.0],
            body_rate_radps: [0.0; 3],
            altitude_m: 10.0,
            valid: true,
            age_s: 0.0,
            position_sigma_m: 0.5,
        }
    }

    #[test]
    fn a_contact_stays_put_in_the_world_as_the_vehicle_moves_and_turns() {
        let mut picture = SonarPicture::new(2_000_000_000);
        let mut ping = SonarContacts {
            beam_bearing_rad: 0.3,
            ..SonarContacts::default()
        };
        ping.push(ipc_types::SonarContact {
            range_m: 20.0,
            bearing_rad: 0.3,
            elevation_rad: 0.0,
            strength: 0.9,
        });
        picture.add_ping(&ping, &nav_at(0.0, 0.0, 0.0), 0);
        // Obstacle at (20 cos 0.3, 20 sin 0.3). Move 5 m north and turn 90° to starboard.
        let mut out = [SonarContact::default(); 8];
        let n = picture.relative_to(&nav_at(5.0, 0.0, core::f64::consts::FRAC_PI_2), &mut out);
        assert_eq!(n, 1);
        let (dn, de) = (20.0 * 0.3f64.cos() - 5.0, 20.0 * 0.3f64.sin());
        assert!((out[0].range_m - (dn * dn + de * de).sqrt()).abs() < 1e-4);
        let expected = crate::angle::wrap_pi(de.atan2(dn) - core::f64::consts::FRAC_PI_2);
        assert!(
            (out[0].bearing_rad - expected).abs() < 1e-6,
            "{}",
            out[0].bearing_rad
        );
        // Forgotten after the memory.
        picture.add_ping(
            &SonarContacts::default(),
            &nav_at(5.0, 0.0, 0.0),
            3_000_000_000,
        );
        assert!(picture.is_empty());
    }

    #[test]
    fn a_level_beam_puts_echoes_at_the_vehicle_depth_whatever_the_pitch() {
        let mut ping = SonarContacts::default();
        ping.push(ipc_types::SonarContact {
            range_m: 30.0,
            ..ipc_types::SonarContact::EMPTY
        });
        let mut nav = nav_at(0.0, 0.0, 0.0);
        nav.euler_rad[1] = 5f64.to_radians();
        let mut out = [SonarContact::default(); 4];
        let mut tilted = SonarPicture::new(10_000_000_000);
        tilted.add_ping(&ping, &nav, 0);
        tilted.relative_to(&nav_at(0.0, 0.0, 0.0), &mut out);
        let (_, down) = out[0].horizontal_and_down_m(0.0);
        assert!(
            (down + 30.0 * 5f64.to_radians().sin()).abs() < 1e-3,
            "{down}"
        );
        let mut level = SonarPicture::new(10_000_000_000).with_level_beam(true);
        level.add_ping(&ping, &nav, 0);
        level.relative_to(&nav_at(0.0, 0.0, 0.0), &mut out);
        let (h, down) = out[0].horizontal_and_down_m(0.0);
        assert!(down.abs() < 1e-9 && (h - 30.0).abs() < 1e-6);
    }

    #[test]
    fn a_new_ping_along_a_bearing_replaces_what_was_seen_there() {
        let mut picture = SonarPicture::new(10_000_000_000);
        let mut ping = SonarContacts::default();
        ping.push(ipc_types::SonarContact {
            range_m: 20.0,
            ..ipc_types::SonarContact::EMPTY
        });
        picture.add_ping(&ping, &nav_at(0.0, 0.0, 0.0), 0);
        // The same bearing, now clear: the old contact goes.
        picture.add_ping(&SonarContacts::default(), &nav_at(0.0, 0.0, 0.0), 1);
        assert!(picture.is_empty());
    }
}
