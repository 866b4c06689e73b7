//! `auv-gps`: a GNSS receiver speaking NMEA 0183: GGA (position, fix quality, satellites,
//! HDOP, altitude), RMC and VTG (speed and course over ground), from any talker (GP, GN, GL,
//! GA, GB, …).
//!
//! One `GpsFix` is published per epoch: the GGA's position with the velocity of the same
//! epoch's RMC or VTG, stamped with the GGA's arrival. A receiver sends an epoch's sentences
//! together, in its own order: a GGA whose epoch's velocity has not come yet waits for the next
//! RMC of the same UTC time or the next VTG, and is published without a velocity at the next
//! GGA or after `epoch_wait_ms`; an RMC before its GGA (same UTC time) goes with it at once. A
//! VTG carries no time, so it only completes a waiting GGA. The velocity is north =
//! s·cos(course), east = s·sin(course), down not measured (NaN). The NED position
//! is relative to the configured origin through `ipc_types::geo::Origin`, the convention the
//! simulator and the ground link share. The antenna lever arm (`lever_arm_m`) is not removed:
//! that needs the attitude, which the estimator has.

use crate::app::Driver;
use crate::config::{FieldError, Validate, check_all, check_duration_ms, check_range};
use crate::driver::{Device, DeviceIo, FrameOutcome, HealthLimits, Refusal, RefusalReason};
use crate::geometry::{fingerprint, norm};
use crate::serial::PortSettings;
use auv_wire::nmea::{self, Gga, NmeaDecoder, Sentence};
use ipc_types::geo::Origin;
use ipc_types::{GpsFix, GpsFixQuality, Header, Topic, source, status};
use serde::Deserialize;

const MS: u64 = 1_000_000;

/// The `[gps]` section.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GpsConfig {
    #[serde(deserialize_with = "patched_serial")]
    pub serial: PortSettings,
    #[serde(deserialize_with = "patched_health")]
    pub health: HealthLimits,
    /// The navigation origin, NED (0, 0, 0): WGS-84 latitude and longitude (degrees) and
    /// height above mean sea level (m).
    pub origin_latitude_deg: f64,
    pub origin_longitude_deg: f64,
    pub origin_altitude_m: f64,
    /// The antenna's position in the body frame (m). Not applied here (see the module docs).
    pub lever_arm_m: [f64; 3],
    /// How long a GGA waits for its epoch's RMC or VTG before it is published without a
    /// velocity (ms): longer than the receiver takes to send the rest of its epoch.
    pub epoch_wait_ms: u64,
    /// A speed over ground above this is rejected as out of range (m/s).
    pub max_speed_mps: f64,
    /// A position farther than this from the origin is rejected as out of range (m): a
    /// glitch, or an origin set for another area.
    pub max_distance_from_origin_m: f64,
}

crate::driver::patched_tables!(GpsConfig);

impl Default for GpsConfig {
    fn default() -> Self {
        Self {
            serial: PortSettings::with_baud(9600),
            health: HealthLimits::with(2000, 10),
            origin_latitude_deg: 35.1,
            origin_longitude_deg: 129.1,
            origin_altitude_m: 0.0,
            lever_arm_m: [0.25, 0.0, -0.14],
            epoch_wait_ms: 250,
            max_speed_mps: 15.0,
            max_distance_from_origin_m: 200_000.0,
        }
    }
}

impl Validate for GpsConfig {
    fn validate(&self) -> Result<(), FieldError> {
        self.serial
            .validate(false)
            .map_err(|e| e.within("serial"))?;
        self.health.validate().map_err(|e| e.within("health"))?;
        check_duration_ms("epoch_wait_ms", self.epoch_wait_ms, 1)?;
        check_range(
            "origin_latitude_deg",
            self.origin_latitude_deg,
            -89.0..=89.0,
            "°",
        )?;
        check_range(
            "origin_longitude_deg",
            self.origin_longitude_deg,
            -180.0..=180.0,
            "°",
        )?;
        check_range(
            "origin_altitude_m",
            self.origin_altitude_m,
            -500.0..=9000.0,
            "m",
        )?;
        check_all("lever_arm_m", &self.lever_arm_m, -10.0..=10.0, "m")?;
        check_range("max_speed_mps", self.max_speed_mps, 0.1..=1000.0, "m/s")?;
        check_range(
            "max_distance_from_origin_m",
            self.max_distance_from_origin_m,
            1.0..=2.0e7,
            "m",
        )?;
        Ok(())
    }
}

/// The GGA fix quality on the bus: 3 (PPS) counts as a GPS fix; 7 (manual input) and 8
/// (simulation) are no fix.
pub fn fix_quality(gga_quality: u8) -> GpsFixQuality {
    match gga_quality {
        1 | 3 => GpsFixQuality::Gps,
        2 => GpsFixQuality::Dgps,
        4 => GpsFixQuality::Rtk,
        5 => GpsFixQuality::FloatRtk,
        6 => GpsFixQuality::DeadReckoning,
        _ => GpsFixQuality::NoFix,
    }
}

/// Velocity over ground in NED from speed (m/s) and course over ground (degrees true); NMEA
/// gives no vertical velocity, so down is NaN (not measured).
pub fn velocity_ned(speed_mps: f64, course_deg: f64) -> [f64; 3] {
    let (s, c) = course_deg.to_radians().sin_cos();
    [speed_mps * c, speed_mps * s, f64::NAN]
}

/// A fix from a GGA and the latest velocity. Fields the receiver left empty are NaN (0
/// satellites); `status::VALID` is set for a GPS, DGPS or RTK fix with a position.
pub fn fix_from_gga(
    gga: &Gga,
    origin: &Origin,
    velocity_ned_mps: Option<[f64; 3]>,
    stamp_ns: u64,
) -> GpsFix {
    let quality = fix_quality(gga.fix_quality);
    let position = gga.latitude_deg.zip(gga.longitude_deg);
    let valid = position.is_some()
        && matches!(
            quality,
            GpsFixQuality::Gps | GpsFixQuality::Dgps | GpsFixQuality::Rtk | GpsFixQuality::FloatRtk
        );
    let mut header = Header::stamped(stamp_ns, source::GPS);
    if valid {
        header.status = status::VALID;
    }
    let position_ned_m = match position {
        Some((lat, lon)) => {
            let mut ned = origin.to_ned(lat, lon, gga.altitude_m.unwrap_or(f64::NAN));
            if gga.altitude_m.is_none() {
                ned[2] = f64::NAN;
            }
            ned
        }
        None => [f64::NAN; 3],
    };
    GpsFix {
        header,
        latitude_deg: gga.latitude_deg.unwrap_or(f64::NAN),
        longitude_deg: gga.longitude_deg.unwrap_or(f64::NAN),
        altitude_m: gga.altitude_m.unwrap_or(f64::NAN),
        position_ned_m,
        velocity_ned_mps: velocity_ned_mps.unwrap_or([f64::NAN; 3]),
        hdop: gga.hdop.unwrap_or(f64::NAN),
        fix_quality: quality,
        satellites: gga.satellites.map_or(0, u32::from),
    }
}

/// Refusal reason: a fix farther from the origin than `max_distance_from_origin_m` (km).
pub const R_FAR_FROM_ORIGIN: usize = 0;
/// Refusal reason: a speed over ground above `max_speed_mps` (m/s).
pub const R_TOO_FAST: usize = 1;

/// A GGA waiting for its epoch's velocity.
#[derive(Debug, Clone, Copy)]
struct WaitingGga {
    gga: Gga,
    stamp_ns: u64,
    since_ns: u64,
    fingerprint: u64,
}

/// The GPS device logic.
pub struct GpsDevice {
    decoder: NmeaDecoder,
    origin: Origin,
    /// The GGA of the epoch under way, until its velocity comes.
    waiting: Option<WaitingGga>,
    /// A GGA whose epoch ended without a velocity, published as it is at the next chance.
    released: Option<WaitingGga>,
    /// The latest RMC velocity and its UTC time, for a GGA of the same time that follows it.
    rmc_velocity: Option<([f64; 3], f64)>,
    epoch_wait_ns: u64,
    max_speed_mps: f64,
    max_distance_m: f64,
}

impl GpsDevice {
    pub fn new(config: &GpsConfig) -> Self {
        Self {
            decoder: NmeaDecoder::new(),
            origin: Origin {
                latitude_deg: config.origin_latitude_deg,
                longitude_deg: config.origin_longitude_deg,
                altitude_m: config.origin_altitude_m,
            },
            waiting: None,
            released: None,
            rmc_velocity: None,
            epoch_wait_ns: config.epoch_wait_ms * MS,
            max_speed_mps: config.max_speed_mps,
            max_distance_m: config.max_distance_from_origin_m,
        }
    }

    /// A speed and course: the velocity, `Ok(None)` when there is none usable, or a refusal.
    fn velocity(
        &self,
        speed: Option<f64>,
        course: Option<f64>,
    ) -> Result<Option<[f64; 3]>, Refusal> {
        match (speed, course) {
            (Some(s), _) if s > self.max_speed_mps => {
                Err(Refusal::new(R_TOO_FAST, s, self.max_speed_mps))
            }
            (Some(s), Some(c)) => Ok(Some(velocity_ned(s, c))),
            // Receivers leave the course empty when not moving.
            (Some(0.0), None) => Ok(Some([0.0, 0.0, f64::NAN])),
            _ => Ok(None),
        }
    }

    fn publish(&self, waiting: &WaitingGga, velocity: Option<[f64; 3]>) -> FrameOutcome<GpsFix> {
        FrameOutcome::Publish {
            message: fix_from_gga(&waiting.gga, &self.origin, velocity, waiting.stamp_ns),
            fingerprint: Some(waiting.fingerprint),
        }
    }

    /// An epoch's velocity (from an RMC of UTC time `time_s`, or a VTG: `None`): it completes
    /// the waiting GGA of its epoch.
    fn on_velocity(
        &mut self,
        speed: Option<f64>,
        course: Option<f64>,
        time_s: Option<f64>,
    ) -> FrameOutcome<GpsFix> {
        let velocity = match self.velocity(speed, course) {
            Ok(Some(v)) => v,
            Ok(None) => return FrameOutcome::Used,
            Err(refusal) => return FrameOutcome::Refuse(refusal),
        };
        let of_waiting = self
            .waiting
            .is_some_and(|w| time_s.is_none() || w.gga.time_s == time_s);
        if of_waiting && let Some(waiting) = self.waiting.take() {
            return self.publish(&waiting, Some(velocity));
        }
        if let Some(t) = time_s {
            self.rmc_velocity = Some((velocity, t));
        }
        FrameOutcome::Used
    }
}

impl Device for GpsDevice {
    type Decoder = NmeaDecoder;
    type Message = GpsFix;
    const NAME: &'static str = "gps";
    const REFUSALS: &'static [RefusalReason] = &[
        RefusalReason {
            counter: "far_origin",
            describe: |w, km, limit_km| {
                write!(w, "fix {km:.0} km from the origin (limit {limit_km:.0} km)")
            },
        },
        RefusalReason {
            counter: "too_fast",
            describe: |w, mps, limit_mps| {
                write!(
                    w,
                    "speed {mps:.1} m/s over ground (limit {limit_mps:.1} m/s)"
                )
            },
        },
    ];

    fn decoder(&mut self) -> &mut NmeaDecoder {
        &mut self.decoder
    }

    fn is_frame_start(&self, byte: u8) -> bool {
        byte == b'$'
    }

    fn max_frame_bytes(&self) -> usize {
        nmea::MAX_SENTENCE_LEN
    }

    fn on_open(&mut self, _now_ns: u64, _io: &mut DeviceIo<'_>) {
        self.waiting = None;
        self.released = None;
        self.rmc_velocity = None;
    }

    fn on_frame(
        &mut self,
        sentence: Sentence,
        stamp_ns: u64,
        now_ns: u64,
        _io: &mut DeviceIo<'_>,
    ) -> FrameOutcome<GpsFix> {
        match sentence {
            Sentence::Gga(gga) => {
                // A new epoch: the one before it had no velocity.
                if let Some(previous) = self.waiting.take() {
                    self.released = Some(previous);
                }
                let [n, e, _] = self.origin.to_ned(
                    gga.latitude_deg.unwrap_or(f64::NAN),
                    gga.longitude_deg.unwrap_or(f64::NAN),
                    0.0,
                );
                let distance_m = norm([n, e, 0.0]);
                if n.is_finite() && distance_m > self.max_distance_m {
                    return FrameOutcome::Refuse(Refusal::new(
                        R_FAR_FROM_ORIGIN,
                        distance_m / 1000.0,
                        self.max_distance_m / 1000.0,
                    ));
                }
                // The readings, not the time: a stuck receiver may keep its clock running.
                let bits = [gga.latitude_deg, gga.longitude_deg, gga.altitude_m]
                    .map(|x| x.map_or(u64::MAX, f64::to_bits));
                let waiting = WaitingGga {
                    gga,
                    stamp_ns,
                    since_ns: now_ns,
                    fingerprint: fingerprint(bits),
                };
                // Without a fix there is no velocity to wait for.
                let has_fix = gga.latitude_deg.is_some()
                    && fix_quality(gga.fix_quality) != GpsFixQuality::NoFix;
                match self.rmc_velocity.take() {
                    Some((v, t)) if gga.time_s == Some(t) => self.publish(&waiting, Some(v)),
                    _ if !has_fix => self.publish(&waiting, None),
                    _ => {
                        self.waiting = Some(waiting);
                        FrameOutcome::Used
                    }
                }
            }
            Sentence::Rmc(rmc) if rmc.valid => {
                self.on_velocity(rmc.speed_mps(), rmc.course_true_deg, rmc.time_s)
            }
            // A VTG whose mode says "not valid".
            Sentence::Vtg(vtg) if vtg.mode == Some(b'N') => FrameOutcome::Used,
            Sentence::Vtg(vtg) => self.on_velocity(vtg.speed_mps(), vtg.course_true_deg, None),
            Sentence::Rmc(_) => FrameOutcome::Used,
            Sentence::Other(_) => FrameOutcome::Ignore,
        }
    }

    fn take_held(&mut self, now_ns: u64) -> Option<(GpsFix, Option<u64>)> {
        let expired = self
            .waiting
            .is_some_and(|w| now_ns.saturating_sub(w.since_ns) >= self.epoch_wait_ns);
        let held = self
            .released
            .take()
            .or_else(|| expired.then(|| self.waiting.take()).flatten())?;
        Some((
            fix_from_gga(&held.gga, &self.origin, None, held.stamp_ns),
            Some(held.fingerprint),
        ))
    }
}

/// The `auv-gps` driver.
pub struct GpsDriver;

impl Driver for GpsDriver {
    const NAME: &'static str = "auv-gps";
    const ABOUT: &'static str =
        "GPS driver: NMEA 0183 GGA/RMC/VTG on a serial port, samples on the bus";
    const SECTION: &'static str = "gps";
    const TOPIC: Topic<GpsFix> = ipc_types::topics::GPS;
    type Config = GpsConfig;
    type Device = GpsDevice;

    fn device(config: &GpsConfig) -> GpsDevice {
        GpsDevice::new(config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use auv_wire::nmea::{Rmc, Talker, Vtg};

    fn gga(quality: u8, lat: Option<f64>, lon: Option<f64>) -> Gga {
        Gga {
            talker: Talker::GN,
            time_s: Some(3600.0),
            latitude_deg: lat,
            longitude_deg: lon,
            fix_quality: quality,
            satellites: Some(9),
            hdop: Some(0.9),
            altitude_m: Some(-1.5),
            geoid_separation_m: Some(25.0),
            dgps_age_s: None,
            dgps_station: None,
        }
    }

    fn origin() -> Origin {
        Origin {
            latitude_deg: 35.1,
            longitude_deg: 129.1,
            altitude_m: 0.0,
        }
    }

    #[test]
    fn ned_position_from_latitude_and_longitude_matches_the_shared_origin() {
        let o = origin();
        let (lat, lon) = o.to_geodetic(1234.5, -678.9);
        let fix = fix_from_gga(&gga(1, Some(lat), Some(lon)), &o, Some([1.0, 0.0, 0.0]), 9);
        assert!((fix.position_ned_m[0] - 1234.5).abs() < 1e-6);
        assert!((fix.position_ned_m[1] + 678.9).abs() < 1e-6);
        assert!(
            (fix.position_ned_m[2] - 1.5).abs() < 1e-9,
            "1.5 m below MSL is 1.5 m down"
        );
        assert_eq!(fix.fix_quality, GpsFixQuality::Gps);
        assert_eq!((fix.satellites, fix.hdop), (9, 0.9));
        assert!(fix.header.has(status::VALID));
        assert_eq!(
            (fix.header.stamp_ns, fix.header.origin_ns, fix.header.source),
            (9, 9, source::GPS)
        );
        // An independent check: 0.01° of latitude is about 1110.9 m at 35°.
        let north = fix_from_gga(&gga(2, Some(35.11), Some(129.1)), &o, None, 0).position_ned_m[0];
        assert!((north - 1109.4).abs() < 2.0, "{north}");
    }

    #[test]
    fn no_fix_is_published_invalid_with_nan_for_what_is_missing() {
        let fix = fix_from_gga(&gga(0, None, None), &origin(), None, 1);
        assert!(!fix.header.has(status::VALID));
        assert_eq!(fix.fix_quality, GpsFixQuality::NoFix);
        assert!(
            fix.latitude_deg.is_nan()
                && fix.position_ned_m[0].is_nan()
                && fix.velocity_ned_mps[0].is_nan()
        );
        for (q, valid) in [
            (1, true),
            (2, true),
            (3, true),
            (4, true),
            (5, true),
            (6, false),
            (7, false),
            (8, false),
        ] {
            let fix = fix_from_gga(&gga(q, Some(35.1), Some(129.1)), &origin(), None, 1);
            assert_eq!(fix.header.has(status::VALID), valid, "quality {q}");
        }
    }

    #[test]
    fn velocity_from_speed_and_course_has_no_vertical_part() {
        // NMEA gives none: the down velocity is not measured (NaN), not zero.
        let v = velocity_ned(2.0, 90.0);
        assert!(v[0].abs() < 1e-12 && (v[1] - 2.0).abs() < 1e-12 && v[2].is_nan());
        let v = velocity_ned(1.0, 225.0);
        assert!((v[0] + 0.5f64.sqrt()).abs() < 1e-12 && (v[1] + 0.5f64.sqrt()).abs() < 1e-12);
    }

    fn rmc(time_s: f64, speed_knots: f64) -> Rmc {
        Rmc {
            talker: Talker::GN,
            time_s: Some(time_s),
            valid: true,
            latitude_deg: Some(35.1),
            longitude_deg: Some(129.1),
            speed_knots: Some(speed_knots),
            course_true_deg: Some(0.0),
            date: None,
            magnetic_variation_deg: None,
            mode: Some(b'A'),
            nav_status: None,
        }
    }

    fn vtg(speed_knots: f64) -> Vtg {
        Vtg {
            talker: Talker::GN,
            course_true_deg: Some(0.0),
            course_magnetic_deg: None,
            speed_knots: Some(speed_knots),
            speed_kmh: None,
            mode: Some(b'A'),
        }
    }

    fn gga_at(time_s: f64) -> Gga {
        Gga {
            time_s: Some(time_s),
            ..gga(1, Some(35.1), Some(129.1))
        }
    }

    /// The fixes `d` publishes for `sentences` (each at its stamp, ms), with their velocity
    /// north in knots.
    fn fixes(d: &mut GpsDevice, sentences: &[(Sentence, u64)]) -> Vec<(u64, f64)> {
        let mut requests = Vec::new();
        let mut io = DeviceIo::new(&mut requests);
        let mut out = Vec::new();
        for (sentence, ms) in sentences {
            if let FrameOutcome::Publish { message, .. } =
                d.on_frame(*sentence, ms * MS, ms * MS, &mut io)
            {
                out.push((
                    message.header.stamp_ns / MS,
                    message.velocity_ned_mps[0] / nmea::MPS_PER_KNOT,
                ));
            }
        }
        out
    }

    #[test]
    fn a_fix_carries_the_velocity_of_its_own_epoch() {
        // GGA, RMC, VTG every 200 ms, as the simulator's receiver sends them: the GGA comes
        // first, so its epoch's velocity comes after it. Each fix must carry its own epoch's
        // velocity (1, then 2 knots), stamped with its GGA, not the epoch before's.
        let mut d = GpsDevice::new(&GpsConfig::default());
        let epochs = [
            (Sentence::Gga(gga_at(10.0)), 0),
            (Sentence::Rmc(rmc(10.0, 1.0)), 80),
            (Sentence::Vtg(vtg(1.0)), 120),
            (Sentence::Gga(gga_at(10.2)), 200),
            (Sentence::Rmc(rmc(10.2, 2.0)), 280),
            (Sentence::Vtg(vtg(2.0)), 320),
        ];
        let out = fixes(&mut d, &epochs);
        assert_eq!(out.len(), 2, "{out:?}");
        for ((stamp_ms, knots), want) in out.iter().zip([(0, 1.0), (200, 2.0)]) {
            assert_eq!(*stamp_ms, want.0, "{out:?}");
            assert!((knots - want.1).abs() < 1e-9, "{out:?}");
        }
        // RMC first, then GGA, then VTG: the GGA completes its epoch at once.
        let mut d = GpsDevice::new(&GpsConfig::default());
        let out = fixes(
            &mut d,
            &[
                (Sentence::Rmc(rmc(10.0, 3.0)), 0),
                (Sentence::Gga(gga_at(10.0)), 70),
                (Sentence::Vtg(vtg(3.0)), 140),
            ],
        );
        assert_eq!(out.len(), 1, "{out:?}");
        assert!((out[0].1 - 3.0).abs() < 1e-9, "{out:?}");
        // GGA then VTG only (no RMC): the VTG completes it.
        let mut d = GpsDevice::new(&GpsConfig::default());
        let out = fixes(
            &mut d,
            &[
                (Sentence::Gga(gga_at(10.0)), 0),
                (Sentence::Vtg(vtg(4.0)), 80),
            ],
        );
        assert_eq!(out.len(), 1, "{out:?}");
        assert!((out[0].1 - 4.0).abs() < 1e-9, "{out:?}");
    }

    #[test]
    fn a_gga_whose_epoch_brings_no_velocity_is_published_without_one() {
        let mut d = GpsDevice::new(&GpsConfig::default());
        let mut requests = Vec::new();
        let mut io = DeviceIo::new(&mut requests);
        let vtg = vtg(2.0);
        // A VTG before its GGA carries no time: it is not taken for the GGA after it.
        assert_eq!(
            d.on_frame(Sentence::Vtg(vtg), 0, 0, &mut io),
            FrameOutcome::Used
        );
        assert_eq!(
            d.on_frame(Sentence::Gga(gga_at(10.0)), 5 * MS, 5 * MS, &mut io),
            FrameOutcome::Used
        );
        // It waits for its velocity `epoch_wait_ms` (250 ms), then goes without.
        assert!(d.take_held(200 * MS).is_none());
        let (fix, fingerprint) = d.take_held(255 * MS).expect("released after the wait");
        assert!(fingerprint.is_some());
        assert_eq!(fix.header.stamp_ns, 5 * MS);
        assert!(fix.header.has(status::VALID) && fix.velocity_ned_mps[0].is_nan());
        assert!(d.take_held(300 * MS).is_none(), "released once");
        // A GGA-only receiver: each GGA releases the one before.
        assert_eq!(
            d.on_frame(Sentence::Gga(gga_at(10.2)), 400 * MS, 400 * MS, &mut io),
            FrameOutcome::Used
        );
        assert_eq!(
            d.on_frame(Sentence::Gga(gga_at(10.4)), 600 * MS, 600 * MS, &mut io),
            FrameOutcome::Used
        );
        let (fix, _) = d.take_held(600 * MS).expect("the GGA before");
        assert_eq!(fix.header.stamp_ns, 400 * MS);
        // Without a fix there is nothing to wait for.
        assert!(matches!(
            d.on_frame(
                Sentence::Gga(gga(0, None, None)),
                700 * MS,
                700 * MS,
                &mut io
            ),
            FrameOutcome::Publish { .. }
        ));
        let (fix, _) = d.take_held(700 * MS).expect("the GGA before");
        assert_eq!(fix.header.stamp_ns, 600 * MS);
        let fast = Vtg {
            speed_knots: Some(40.0),
            ..vtg
        };
        assert!(matches!(
            d.on_frame(Sentence::Vtg(fast), 0, 0, &mut io),
            FrameOutcome::Refuse(Refusal { reason: R_TOO_FAST, value, limit: 15.0 })
                if (value - 40.0 * nmea::MPS_PER_KNOT).abs() < 1e-9
        ));
        // Far from the origin: a glitch, or the wrong origin (4.9° of latitude: 544 km).
        let far = d.on_frame(
            Sentence::Gga(gga(1, Some(40.0), Some(129.1))),
            5,
            0,
            &mut io,
        );
        assert!(
            matches!(far, FrameOutcome::Refuse(Refusal { reason: R_FAR_FROM_ORIGIN, value, limit: 200.0 })
                if (540.0..550.0).contains(&value)),
            "{far:?}"
        );
    }
}
