//! The GNSS receiver on NMEA 0183: GGA, RMC and VTG every epoch (5 Hz by default).
//!
//! A real receiver keeps talking without a fix, and so does this one: while the antenna is under
//! water (and for `spec.reacquire_s` after it comes out) GGA has fix quality 0 with empty
//! position, satellites `00`, empty HDOP and altitude; RMC has status `V` and mode `N` with
//! empty position, speed and course; VTG has empty fields and mode `N`. Time (and RMC's date)
//! is always sent: the receiver's clock keeps running. With a fix: GGA quality 1, RMC `A`/`A`,
//! VTG mode `A`, positions with 5 decimals of minutes (about 2 cm).
//!
//! The receiver ignores what it is sent. Faults: `glitch` adds `value` metres to the north
//! position while it lasts; `stuck` repeats the last fix (time goes on); `nan` writes NaN into
//! the numeric fields of well-formed sentences.

use super::{Context, Emulator, Schedule, UtcClock, wrap_360};
use crate::link::Tx;
use crate::sensors::{GpsModel, GpsReading, GpsSpec, Noise};
use auv_wire::nmea::{self, Gga, NmeaDate, NmeaFormat, Rmc, Talker, Vtg};
use ipc_types::{SimDevice, SimFaultKind};
use serde::Deserialize;

/// `[gps]` in the simulator's config.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GpsConfig {
    /// Talker id: two upper-case letters (`GP`, `GN`, …).
    pub talker: String,
    /// Geoid separation sent in GGA (m).
    pub geoid_separation_m: f64,
    /// The receiver model; `spec.rate_hz` is the epoch rate.
    pub spec: GpsSpec,
}

impl Default for GpsConfig {
    fn default() -> Self {
        Self {
            talker: "GP".to_owned(),
            geoid_separation_m: 0.0,
            spec: GpsSpec::default(),
        }
    }
}

/// The emulated receiver.
pub struct GpsEmulator {
    talker: Talker,
    geoid_separation_m: f64,
    model: GpsModel,
    clock: UtcClock,
    schedule: Schedule,
    held: Option<GpsReading>,
}

impl GpsEmulator {
    /// A receiver of `config` whose antenna sits at `antenna_body_m` (body axes, m).
    pub fn new(config: GpsConfig, antenna_body_m: [f64; 3], noise: Noise) -> Self {
        let bytes = config.talker.as_bytes();
        let talker = match bytes {
            [a, b] => Talker([*a, *b]),
            _ => Talker::GP,
        };
        let clock = UtcClock::from_date(config.spec.date_ddmmyy, config.spec.start_time_of_day_s);
        let schedule = Schedule::new(config.spec.rate_hz, 1.0 / config.spec.rate_hz);
        Self {
            talker,
            geoid_separation_m: config.geoid_separation_m,
            model: GpsModel::new(config.spec, noise).with_antenna(antenna_body_m),
            clock,
            schedule,
            held: None,
        }
    }
}

impl Emulator for GpsEmulator {
    fn device(&self) -> SimDevice {
        SimDevice::Gps
    }

    fn receive(&mut self, _bytes: &[u8], _cx: &mut Context<'_>, _tx: &mut Tx<'_>) {}

    fn tick(&mut self, cx: &mut Context<'_>, tx: &mut Tx<'_>) {
        if !self.schedule.due(cx.time_s) {
            return;
        }
        self.model.glitch_offset_m = [cx.faults.value(SimFaultKind::Glitch).unwrap_or(0.0), 0.0];
        let mut fix = self.model.measure(cx.truth, self.schedule.period_s());
        if cx.faults.is(SimFaultKind::Stuck) {
            if fix.is_some() {
                fix = self.held.or(fix);
            }
        } else {
            self.held = fix;
        }
        if cx.faults.is(SimFaultKind::Nan)
            && let Some(f) = &mut fix
        {
            f.latitude_deg = f64::NAN;
            f.longitude_deg = f64::NAN;
            f.altitude_m = f64::NAN;
            f.velocity_ned_mps = [f64::NAN; 3];
            f.hdop = f64::NAN;
        }
        let utc = self.clock.utc(cx.time_s);
        let time_s = f64::from(utc.hour) * 3600.0
            + f64::from(utc.minute) * 60.0
            + f64::from(utc.second)
            + f64::from(utc.hundredths) / 100.0;
        let date = NmeaDate {
            day: utc.day,
            month: utc.month,
            year_yy: (utc.year % 100) as u8,
        };
        let talker = self.talker;
        let gga = Gga {
            talker,
            time_s: Some(time_s),
            latitude_deg: fix.map(|f| f.latitude_deg),
            longitude_deg: fix.map(|f| f.longitude_deg),
            fix_quality: u8::from(fix.is_some()),
            satellites: Some(fix.map_or(0, |f| f.satellites.min(99) as u8)),
            hdop: fix.map(|f| f.hdop),
            altitude_m: fix.map(|f| f.altitude_m),
            geoid_separation_m: fix.map(|_| self.geoid_separation_m),
            dgps_age_s: None,
            dgps_station: None,
        };
        let ground = fix.map(|f| {
            let [n, e, _] = f.velocity_ned_mps;
            let speed_mps = n.hypot(e);
            let course = if speed_mps.is_nan() {
                f64::NAN
            } else {
                wrap_360(e.atan2(n).to_degrees())
            };
            (speed_mps, course)
        });
        let rmc = Rmc {
            talker,
            time_s: Some(time_s),
            valid: fix.is_some(),
            latitude_deg: gga.latitude_deg,
            longitude_deg: gga.longitude_deg,
            speed_knots: ground.map(|(s, _)| s / nmea::MPS_PER_KNOT),
            course_true_deg: ground.map(|(_, c)| c),
            date: Some(date),
            magnetic_variation_deg: None,
            mode: Some(if fix.is_some() { b'A' } else { b'N' }),
            nav_status: None,
        };
        let vtg = Vtg {
            talker,
            course_true_deg: ground.map(|(_, c)| c),
            course_magnetic_deg: None,
            speed_knots: rmc.speed_knots,
            speed_kmh: ground.map(|(s, _)| s * 3.6),
            mode: Some(if fix.is_some() { b'A' } else { b'N' }),
        };
        let format = NmeaFormat::PRECISE;
        tx.frame(|out| nmea::encode_gga(out, &gga, &format));
        tx.frame(|out| nmea::encode_rmc(out, &rmc, &format));
        tx.frame(|out| nmea::encode_vtg(out, &vtg, &format));
    }
}
