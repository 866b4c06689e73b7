//! Device emulators: each turns the simulated vehicle into the bytes its real device would send,
//! and the bytes its driver sends into actions (an answer, a mode change, an actuator command).
//!
//! An emulator is pure apart from its [`Tx`]: it gets the driver's bytes in
//! [`Emulator::receive`] (once per runner cycle, before the plant steps) and is ticked after every
//! plant step ([`Emulator::tick`]), where it keeps its own schedule in simulated time. Sensor
//! emulators read the true state ([`Context::truth`]); actuator emulators write their part of
//! [`Context::inputs`], which drives the plant's next step; the hull monitor sets
//! [`Context::release_drop_weight`] when its release fires.
//!
//! | device | module | protocol |
//! |---|---|---|
//! | `imu` | [`imu`] | Xsens MTi, MTData2 |
//! | `dvl` | [`dvl`] | Teledyne RDI PD0, or Water Linked A50 `wrz` |
//! | `gps` | [`gps`] | NMEA 0183 GGA, RMC, VTG |
//! | `depth` | [`depth`] | Keller bus (functions 48, 73) |
//! | `sonar` | [`sonar`] | Blue Robotics Ping360 (`transducer` → `device_data`) |
//! | `rudder` | [`rudder`] | Dynamixel protocol 1.0, RX-28 control table |
//! | `thruster` | [`thruster`] | `auvbus` thruster command / status |
//! | `mass-shifter` | [`mass_shifter`] | `auvbus` mass-shifter command / status |
//! | `hull` | [`hull`] | `auvbus` hull command / status |

/// The `auvbus` boards' emulator impl: each is a decoder (`self.decoder`) in front of a core
/// (`self.core`) that handles a decoded frame, drives the plant every cycle and counts CRC errors.
macro_rules! auvbus_board {
    ($emulator:ty, $device:expr) => {
        impl $emulator {
            /// Frames received with a bad CRC.
            pub fn crc_errors(&self) -> u64 {
                self.core.crc_errors
            }
        }

        impl Emulator for $emulator {
            fn device(&self) -> SimDevice {
                $device
            }

            fn receive(&mut self, bytes: &[u8], cx: &mut Context<'_>, tx: &mut Tx<'_>) {
                super::decode_each(&mut self.decoder, bytes, |result| {
                    self.core.handle(result, cx, tx)
                });
                self.core.drive(cx);
            }

            fn tick(&mut self, cx: &mut Context<'_>, _tx: &mut Tx<'_>) {
                self.core.drive(cx);
            }
        }
    };
}

pub mod depth;
pub mod dvl;
pub mod gps;
pub mod hull;
pub mod imu;
pub mod mass_shifter;
pub mod rudder;
pub mod sonar;
pub mod thruster;

use crate::faults::DeviceFaults;
use crate::link::Tx;
use crate::plant::{ActuatorInputs, Environment, Plant};
use auv_wire::{Decoded, DecoderExt};
use ipc_types::{SimDevice, SimTruth};

/// Hands every request decoded from the driver's `bytes` to `handle`, in the order the bytes
/// complete them: the decoder is drained after each byte, so a frame found when a rejected
/// one's bytes are scanned again is answered before the next byte's.
pub fn decode_each<D: DecoderExt>(
    decoder: &mut D,
    bytes: &[u8],
    mut handle: impl FnMut(Decoded<D::Frame>),
) {
    for &byte in bytes {
        let mut next = decoder.push(byte);
        while let Some(result) = next {
            handle(result);
            next = decoder.poll();
        }
    }
}

/// What an emulator sees of the simulation at one instant.
pub struct Context<'a> {
    /// Simulated time (s).
    pub time_s: f64,
    /// The plant step (s).
    pub dt_s: f64,
    /// The true state now.
    pub truth: &'a SimTruth,
    pub plant: &'a Plant,
    pub env: &'a Environment,
    /// This device's faults.
    pub faults: &'a DeviceFaults,
    /// The actuator commands the plant's next step applies.
    pub inputs: &'a mut ActuatorInputs,
    /// Set (never cleared) by the hull monitor when its drop weight's release fires: the plant
    /// lets the weight go before its next step.
    pub release_drop_weight: &'a mut bool,
}

/// One emulated device.
pub trait Emulator {
    fn device(&self) -> SimDevice;
    /// Bytes the driver sent (not called during a dropout: the line is dead both ways).
    fn receive(&mut self, bytes: &[u8], cx: &mut Context<'_>, tx: &mut Tx<'_>);
    /// After every plant step.
    fn tick(&mut self, cx: &mut Context<'_>, tx: &mut Tx<'_>);
}

/// A fixed-rate schedule in simulated time: due every `1/rate_hz` from `first_s`.
#[derive(Debug, Clone, Copy)]
pub struct Schedule {
    period_s: f64,
    next_s: f64,
}

impl Schedule {
    pub fn new(rate_hz: f64, first_s: f64) -> Self {
        Self {
            period_s: 1.0 / rate_hz,
            next_s: first_s,
        }
    }

    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// True (once) when `now_s` has reached the next instant; the one after is then scheduled.
    /// Instants missed entirely are skipped, not made up.
    pub fn due(&mut self, now_s: f64) -> bool {
        // Half a microsecond of slack against the rounding of `steps × dt`.
        if now_s + 5e-7 < self.next_s {
            return false;
        }
        self.next_s += self.period_s;
        if self.next_s + 5e-7 <= now_s {
            let missed = ((now_s - self.next_s) / self.period_s).floor() + 1.0;
            self.next_s += missed * self.period_s;
        }
        true
    }

    /// Restarts the schedule at `now_s` (first instant then).
    pub fn restart(&mut self, now_s: f64) {
        self.next_s = now_s;
    }

    /// Changes the rate, keeping the next instant.
    pub fn set_rate(&mut self, rate_hz: f64) {
        self.period_s = 1.0 / rate_hz;
    }
}

/// The UTC clock the devices share (GPS time, DVL clocks): a date and time of day at simulated
/// time 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UtcClock {
    /// Unix time at simulated time 0 (s).
    pub epoch_unix_s: f64,
}

/// A broken-down UTC time: the fields a PD0 real-time clock carries, which the NMEA devices
/// print too.
pub use auv_wire::pd0::RtcTime as UtcTime;

impl UtcClock {
    /// From a date (`ddmmyy`, 20yy) and a time of day (s since midnight) at simulated time 0.
    pub fn from_date(date_ddmmyy: u32, time_of_day_s: f64) -> Self {
        let day = (date_ddmmyy / 10_000) as i64;
        let month = (date_ddmmyy / 100 % 100) as i64;
        let year = 2000 + (date_ddmmyy % 100) as i64;
        let days = days_from_civil(year, month, day);
        Self {
            epoch_unix_s: days as f64 * 86_400.0 + time_of_day_s,
        }
    }

    /// Unix time at simulated time `t_s` (s).
    pub fn unix_s(&self, t_s: f64) -> f64 {
        self.epoch_unix_s + t_s
    }

    /// Broken-down UTC at simulated time `t_s`.
    pub fn utc(&self, t_s: f64) -> UtcTime {
        let unix = self.unix_s(t_s).max(0.0);
        let centis = (unix * 100.0).floor() as i64;
        let (days, rem) = (centis.div_euclid(8_640_000), centis.rem_euclid(8_640_000));
        let (year, month, day) = civil_from_days(days);
        let secs = rem / 100;
        UtcTime {
            year: year as u16,
            month: month as u8,
            day: day as u8,
            hour: (secs / 3600) as u8,
            minute: (secs / 60 % 60) as u8,
            second: (secs % 60) as u8,
            hundredths: (rem % 100) as u8,
        }
    }
}

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's algorithm).
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// The date of a day number since 1970-01-01.
fn civil_from_days(z: i64) -> (i64, i64, i64) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    (yoe + era * 400 + i64::from(m <= 2), m, d)
}

/// Wraps an angle in degrees into [0, 360).
pub(crate) fn wrap_360(deg: f64) -> f64 {
    let w = deg.rem_euclid(360.0);
    if w >= 360.0 { 0.0 } else { w }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_utc_clock_knows_dates() {
        // 15 June 2026, 03:00:00 UTC.
        let clock = UtcClock::from_date(150_626, 3.0 * 3600.0);
        assert_eq!(clock.epoch_unix_s, 1_781_492_400.0);
        let t = clock.utc(21.0 * 3600.0 + 12.34);
        assert_eq!(
            (
                t.year,
                t.month,
                t.day,
                t.hour,
                t.minute,
                t.second,
                t.hundredths
            ),
            (2026, 6, 16, 0, 0, 12, 34)
        );
        let leap = UtcClock::from_date(290_224, 0.0).utc(0.0);
        assert_eq!((leap.year, leap.month, leap.day), (2024, 2, 29));
    }

    #[test]
    fn schedules_fire_at_their_rate_and_skip_what_they_missed() {
        let mut s = Schedule::new(100.0, 0.0);
        let fired = (0..1000).filter(|k| s.due(f64::from(*k) * 0.001)).count();
        assert_eq!(fired, 100);
        let mut s = Schedule::new(100.0, 0.0);
        assert!(s.due(0.0));
        assert!(s.due(0.5), "late: fires once");
        assert!(!s.due(0.5));
        assert!(s.due(0.51));
    }
}
