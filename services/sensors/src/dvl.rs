//! `auv-dvl`: a Doppler velocity log, Teledyne RDI PD0 (binary ensembles, bottom track) by
//! default, or Water Linked DVL-A50 `wrz` velocity reports (`protocol = "a50"`).
//!
//! Conversion into the body frame: the velocity is taken into the DVL's own axes (PD0: ship
//! coordinates are starboard, forward, up and become forward, starboard, down; instrument
//! coordinates X, Y, Z are kept; beam coordinates go through the Janus transform with
//! `pd0_beam_angle_deg`; earth coordinates cannot be turned without the heading and give no
//! velocity. A50: X forward, Y right, Z down as sent), then rotated by the mounting. RDI bottom
//! track reports the bottom's motion relative to the instrument, so the vehicle's velocity is
//! its negative (`pd0_velocity_is_bottom_motion`).
//!
//! The lever-arm term `v_body = v_dvl − ω × r` needs the body rate, which this process does
//! not have: the velocity is published rotated but not lever-arm corrected, and `lever_arm_m`
//! (the DVL's position in the body frame) is for the estimator, which has ω.

use crate::app::Driver;
use crate::config::{FieldError, Validate, check_all, check_range};
use crate::driver::{
    Device, DeviceIo, FrameOutcome, HealthLimits, Refusal, RefusalReason, Unusable,
};
use crate::geometry::{Mounting, fingerprint, norm};
use crate::serial::PortSettings;
use auv_wire::a50::{self, A50Decoder, Report};
use auv_wire::pd0::{self, Coordinates, Ensemble, Pd0Decoder};
use auv_wire::{Decoded, Decoder, DecoderExt, Reject};
use ipc_types::{DvlSample, Header, Topic, source, status};
use serde::Deserialize;
use tracing::warn;

/// 20 knots, m/s.
pub const TWENTY_KNOTS_MPS: f64 = 20.0 * 1852.0 / 3600.0;

/// Which protocol the DVL speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DvlProtocol {
    /// Teledyne RDI PD0 binary ensembles.
    Pd0,
    /// Water Linked DVL-A50 serial protocol (`wrz` reports).
    A50,
}

/// The `[dvl]` section.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DvlConfig {
    #[serde(deserialize_with = "patched_serial")]
    pub serial: PortSettings,
    #[serde(deserialize_with = "patched_health")]
    pub health: HealthLimits,
    pub protocol: DvlProtocol,
    /// DVL axes in the body frame: roll, pitch, yaw (degrees, ZYX).
    pub mounting_rpy_deg: [f64; 3],
    /// The DVL's position in the body frame (m). Not applied here (see the module docs).
    pub lever_arm_m: [f64; 3],
    /// A speed above this is rejected as out of range (m/s; default 20 kn).
    pub max_speed_mps: f64,
    /// PD0: beam angle from the vertical (degrees), for beam coordinates and slant ranges.
    pub pd0_beam_angle_deg: f64,
    /// PD0: the transducer head is convex (RDI's usual); false: concave.
    pub pd0_convex: bool,
    /// PD0: the bottom-track velocity is the bottom's motion relative to the DVL (RDI), so
    /// the vehicle's velocity is its negative.
    pub pd0_velocity_is_bottom_motion: bool,
    /// PD0: the bottom-track ranges are slant ranges along the beams (false: vertical ranges,
    /// as RDI documents them).
    pub pd0_range_is_slant: bool,
}

crate::driver::patched_tables!(DvlConfig);

impl Default for DvlConfig {
    fn default() -> Self {
        Self {
            serial: PortSettings::with_baud(115_200),
            health: HealthLimits::with(1500, 25),
            protocol: DvlProtocol::Pd0,
            mounting_rpy_deg: [0.0; 3],
            lever_arm_m: [0.0; 3],
            max_speed_mps: TWENTY_KNOTS_MPS,
            pd0_beam_angle_deg: 30.0,
            pd0_convex: true,
            pd0_velocity_is_bottom_motion: true,
            pd0_range_is_slant: false,
        }
    }
}

impl Validate for DvlConfig {
    fn validate(&self) -> Result<(), FieldError> {
        self.serial
            .validate(false)
            .map_err(|e| e.within("serial"))?;
        self.health.validate().map_err(|e| e.within("health"))?;
        check_all(
            "mounting_rpy_deg",
            &self.mounting_rpy_deg,
            -360.0..=360.0,
            "°",
        )?;
        check_all("lever_arm_m", &self.lever_arm_m, -10.0..=10.0, "m")?;
        check_range("max_speed_mps", self.max_speed_mps, 0.1..=50.0, "m/s")?;
        check_range(
            "pd0_beam_angle_deg",
            self.pd0_beam_angle_deg,
            1.0..=60.0,
            "°",
        )?;
        Ok(())
    }
}

/// One ensemble's content in the DVL's axes (x forward, y starboard, z down when mounted
/// straight), before the mounting rotation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DvlReading {
    /// Vehicle velocity over the bottom (m/s), when the device has one.
    pub velocity_mps: Option<[f64; 3]>,
    /// Altitude above the bottom (m), when at least three beams see it.
    pub altitude_m: Option<f64>,
    /// The device's own error estimate (m/s); NaN when it gives none.
    pub figure_of_merit_mps: f64,
    /// Beams with a bottom detection.
    pub beams_valid: u8,
    pub fingerprint: u64,
}

/// PD0 conversion parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pd0Params {
    pub beam_angle_rad: f64,
    pub convex: bool,
    pub velocity_is_bottom_motion: bool,
    pub range_is_slant: bool,
    pub max_speed_mps: f64,
}

impl Pd0Params {
    fn from_config(c: &DvlConfig) -> Self {
        Self {
            beam_angle_rad: c.pd0_beam_angle_deg.to_radians(),
            convex: c.pd0_convex,
            velocity_is_bottom_motion: c.pd0_velocity_is_bottom_motion,
            range_is_slant: c.pd0_range_is_slant,
            max_speed_mps: c.max_speed_mps,
        }
    }
}

/// RDI's beam → instrument transform (4-beam Janus): X, Y, Z and error velocity.
pub fn beam_to_instrument(beams: [f64; 4], beam_angle_rad: f64, convex: bool) -> [f64; 4] {
    let a = 1.0 / (2.0 * beam_angle_rad.sin());
    let b = 1.0 / (4.0 * beam_angle_rad.cos());
    let c = if convex { 1.0 } else { -1.0 };
    let d = a / core::f64::consts::SQRT_2;
    let [b1, b2, b3, b4] = beams;
    [
        c * a * (b1 - b2),
        c * a * (b4 - b3),
        b * (b1 + b2 + b3 + b4),
        d * (b1 + b2 - b3 - b4),
    ]
}

/// Reads a PD0 ensemble. `Ok(None)`: no bottom track in it (nothing to publish).
pub fn read_pd0(e: &Ensemble, p: &Pd0Params) -> Result<Option<DvlReading>, Unusable> {
    let Some(bt) = &e.bottom_track else {
        return Ok(None);
    };
    let Some(coordinates) = e.coordinates else {
        // Without the fixed leader the frame of the velocities is unknown.
        return Err(Reject::Framing.into());
    };
    let v = bt.velocity_mps.map(|v| v.map(f64::from));
    let sign = if p.velocity_is_bottom_motion {
        -1.0
    } else {
        1.0
    };
    let instrument = |xyz_err: [Option<f64>; 4]| -> (Option<[f64; 3]>, Option<f64>) {
        match xyz_err {
            [Some(x), Some(y), Some(z), err] => (Some([x, y, z]), err),
            [.., err] => (None, err),
        }
    };
    let (velocity, error) = match coordinates {
        Coordinates::Ship => match v {
            [Some(starboard), Some(forward), Some(up), err] => {
                (Some([forward, starboard, -up]), err)
            }
            [.., err] => (None, err),
        },
        Coordinates::Instrument => instrument(v),
        Coordinates::Beam => match v {
            [Some(b1), Some(b2), Some(b3), Some(b4)] => {
                let [x, y, z, err] =
                    beam_to_instrument([b1, b2, b3, b4], p.beam_angle_rad, p.convex);
                (Some([x, y, z]), Some(err))
            }
            _ => (None, None),
        },
        // East, north, up: turning it into the vehicle's axes needs the heading.
        Coordinates::Earth => (None, None),
    };
    let velocity = velocity.map(|v| v.map(|c| sign * c));
    if let Some(v) = velocity {
        if v.iter().any(|c| !c.is_finite()) {
            return Err(Reject::Range.into());
        }
        if norm(v) > p.max_speed_mps {
            return Err(Refusal::new(R_TOO_FAST, norm(v), p.max_speed_mps).into());
        }
    }
    let ranges: [Option<f64>; 4] = bt.range_m.map(|r| r.map(f64::from));
    let beams_valid = ranges.iter().flatten().count() as u8;
    let slant = if p.range_is_slant {
        p.beam_angle_rad.cos()
    } else {
        1.0
    };
    let altitude_m = (beams_valid >= 3)
        .then(|| ranges.iter().flatten().sum::<f64>() / f64::from(beams_valid) * slant);
    let bits = bt
        .velocity_mps
        .iter()
        .chain(&bt.range_m)
        .map(|x| x.map_or(u64::MAX, |v| u64::from(v.to_bits())));
    Ok(Some(DvlReading {
        velocity_mps: velocity,
        altitude_m,
        figure_of_merit_mps: error.map_or(f64::NAN, f64::abs),
        beams_valid,
        fingerprint: fingerprint(bits),
    }))
}

/// Reads an A50 velocity report; `beams` is the number of transducers that reported a bottom
/// distance since the previous report, if transducer reports are enabled.
pub fn read_a50(
    r: &a50::VelocityReport,
    beams: Option<u8>,
    max_speed_mps: f64,
) -> Result<DvlReading, Unusable> {
    let v = [r.vx_mps, r.vy_mps, r.vz_mps];
    if r.valid && norm(v) > max_speed_mps {
        return Err(Refusal::new(R_TOO_FAST, norm(v), max_speed_mps).into());
    }
    let bits = v.iter().chain([&r.altitude_m]).map(|x| x.to_bits());
    Ok(DvlReading {
        velocity_mps: r.valid.then_some(v),
        altitude_m: (r.valid && r.altitude_m >= 0.0).then_some(r.altitude_m),
        figure_of_merit_mps: if r.fom_mps >= 0.0 {
            r.fom_mps
        } else {
            f64::NAN
        },
        // Without transducer reports, a valid report means a bottom lock on its beams.
        beams_valid: beams.unwrap_or(if r.valid { 4 } else { 0 }),
        fingerprint: fingerprint(bits),
    })
}

/// A DvlSample from a reading, rotated into the body frame. Values not provided are NaN.
pub fn sample(reading: &DvlReading, mounting: &Mounting, stamp_ns: u64) -> DvlSample {
    let mut header = Header::stamped(stamp_ns, source::DVL);
    if reading.velocity_mps.is_some() {
        header.status = status::VALID;
    }
    DvlSample {
        header,
        velocity_body_mps: reading
            .velocity_mps
            .map_or([f64::NAN; 3], |v| mounting.to_body(v)),
        altitude_m: reading.altitude_m.unwrap_or(f64::NAN),
        figure_of_merit_mps: reading.figure_of_merit_mps,
        velocity_valid: reading.velocity_mps.is_some(),
        altitude_valid: reading.altitude_m.is_some(),
        beams_valid: reading.beams_valid,
        reserved: [0; 5],
    }
}

/// What either decoder yields.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DvlFrame {
    Pd0(Ensemble),
    A50(Report),
}

/// The decoder of the configured protocol.
#[derive(Debug, Clone)]
pub enum DvlDecoder {
    Pd0(Box<Pd0Decoder>),
    A50(Box<A50Decoder>),
}

fn map<F>(r: Option<Decoded<F>>, f: impl FnOnce(F) -> DvlFrame) -> Option<Decoded<DvlFrame>> {
    r.map(|r| match r {
        Decoded::Frame(x) => Decoded::Frame(f(x)),
        Decoded::Rejected(reason) => Decoded::Rejected(reason),
    })
}

impl Decoder for DvlDecoder {
    type Frame = DvlFrame;

    fn push(&mut self, byte: u8) -> Option<Decoded<DvlFrame>> {
        match self {
            DvlDecoder::Pd0(d) => map(d.push(byte), DvlFrame::Pd0),
            DvlDecoder::A50(d) => map(d.push(byte), DvlFrame::A50),
        }
    }

    fn reset(&mut self) {
        match self {
            DvlDecoder::Pd0(d) => d.reset(),
            DvlDecoder::A50(d) => d.reset(),
        }
    }
}

impl DecoderExt for DvlDecoder {
    fn poll(&mut self) -> Option<Decoded<DvlFrame>> {
        match self {
            DvlDecoder::Pd0(d) => map(d.poll(), DvlFrame::Pd0),
            DvlDecoder::A50(d) => map(d.poll(), DvlFrame::A50),
        }
    }

    fn flush(&mut self) -> Option<Decoded<DvlFrame>> {
        match self {
            DvlDecoder::Pd0(d) => map(d.flush(), DvlFrame::Pd0),
            DvlDecoder::A50(d) => map(d.flush(), DvlFrame::A50),
        }
    }
}

/// The DVL device logic.
pub struct DvlDevice {
    decoder: DvlDecoder,
    mounting: Mounting,
    pd0: Pd0Params,
    max_speed_mps: f64,
    /// A50 transducer reports since the last velocity report: a bit per transducer with a
    /// bottom distance, and whether any came.
    a50_beams: u8,
    a50_transducer_reports: bool,
    warned_earth: bool,
}

impl DvlDevice {
    pub fn new(config: &DvlConfig) -> Self {
        Self {
            decoder: match config.protocol {
                DvlProtocol::Pd0 => DvlDecoder::Pd0(Box::default()),
                DvlProtocol::A50 => DvlDecoder::A50(Box::default()),
            },
            mounting: Mounting::from_rpy_deg(config.mounting_rpy_deg),
            pd0: Pd0Params::from_config(config),
            max_speed_mps: config.max_speed_mps,
            a50_beams: 0,
            a50_transducer_reports: false,
            warned_earth: false,
        }
    }

    fn publish(&self, reading: DvlReading, stamp_ns: u64) -> FrameOutcome<DvlSample> {
        let message = sample(&reading, &self.mounting, stamp_ns);
        FrameOutcome::Publish {
            message,
            fingerprint: Some(reading.fingerprint),
        }
    }
}

/// Refusal reason: a bottom velocity faster than `max_speed_mps` (m/s).
pub const R_TOO_FAST: usize = 0;

impl Device for DvlDevice {
    type Decoder = DvlDecoder;
    type Message = DvlSample;
    const NAME: &'static str = "dvl";
    const REFUSALS: &'static [RefusalReason] = &[RefusalReason {
        counter: "too_fast",
        describe: |w, mps, limit_mps| {
            write!(
                w,
                "velocity {mps:.1} m/s over the bottom (limit {limit_mps:.1} m/s)"
            )
        },
    }];

    fn decoder(&mut self) -> &mut DvlDecoder {
        &mut self.decoder
    }

    fn is_frame_start(&self, byte: u8) -> bool {
        match self.decoder {
            DvlDecoder::Pd0(_) => byte == 0x7F,
            DvlDecoder::A50(_) => byte == b'w',
        }
    }

    fn max_frame_bytes(&self) -> usize {
        match self.decoder {
            DvlDecoder::Pd0(_) => pd0::MAX_BYTE_COUNT + 2,
            DvlDecoder::A50(_) => a50::MAX_LINE_LEN,
        }
    }

    fn on_open(&mut self, _now_ns: u64, _io: &mut DeviceIo<'_>) {
        self.a50_beams = 0;
        self.a50_transducer_reports = false;
    }

    fn on_frame(
        &mut self,
        frame: DvlFrame,
        stamp_ns: u64,
        _now_ns: u64,
        _io: &mut DeviceIo<'_>,
    ) -> FrameOutcome<DvlSample> {
        match frame {
            DvlFrame::Pd0(e) => {
                if e.coordinates == Some(Coordinates::Earth) && !self.warned_earth {
                    self.warned_earth = true;
                    warn!(
                        "the DVL sends earth coordinates, which need the heading: no velocity is published; set it to ship or instrument coordinates (EX)"
                    );
                }
                match read_pd0(&e, &self.pd0) {
                    Ok(Some(reading)) => self.publish(reading, stamp_ns),
                    Ok(None) => FrameOutcome::Ignore,
                    Err(why) => why.into(),
                }
            }
            DvlFrame::A50(Report::Velocity(r)) => {
                // Transducer reports (when enabled) come before their velocity report.
                let beams = self
                    .a50_transducer_reports
                    .then(|| self.a50_beams.count_ones() as u8);
                self.a50_beams = 0;
                self.a50_transducer_reports = false;
                match read_a50(&r, beams, self.max_speed_mps) {
                    Ok(reading) => self.publish(reading, stamp_ns),
                    Err(why) => why.into(),
                }
            }
            DvlFrame::A50(Report::Transducer(t)) => {
                self.a50_transducer_reports = true;
                if t.distance_m >= 0.0 {
                    self.a50_beams |= 1 << (t.id & 3);
                }
                FrameOutcome::Used
            }
            DvlFrame::A50(_) => FrameOutcome::Ignore,
        }
    }
}

/// The `auv-dvl` driver.
pub struct DvlDriver;

impl Driver for DvlDriver {
    const NAME: &'static str = "auv-dvl";
    const ABOUT: &'static str =
        "DVL driver: Teledyne PD0 or Water Linked A50 on a serial port, samples on the bus";
    const SECTION: &'static str = "dvl";
    const TOPIC: Topic<DvlSample> = ipc_types::topics::DVL;
    type Config = DvlConfig;
    type Device = DvlDevice;

    fn device(config: &DvlConfig) -> DvlDevice {
        DvlDevice::new(config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use auv_wire::pd0::{BottomTrack, EnsembleSpec, RtcTime};

    fn params() -> Pd0Params {
        Pd0Params::from_config(&DvlConfig::default())
    }

    fn ensemble(coordinates: Coordinates, v: [Option<f32>; 4], r: [Option<f32>; 4]) -> Ensemble {
        let mut bytes = Vec::new();
        pd0::encode_ensemble(
            &mut bytes,
            &EnsembleSpec {
                ensemble_number: 1,
                time: RtcTime::at(2026, 6, 15, 3, 0, 0),
                coordinates,
                speed_of_sound_mps: 1500,
                bottom_track: BottomTrack {
                    range_m: r,
                    velocity_mps: v,
                    correlation: [100; 4],
                    eval_amplitude: [80; 4],
                    percent_good: [100; 4],
                },
            },
        );
        let mut d = Pd0Decoder::new();
        let mut out = None;
        auv_wire::DecoderExt::feed(&mut d, &bytes, |r| {
            if let Decoded::Frame(e) = r {
                out = Some(e)
            }
        });
        out.expect("the ensemble decodes")
    }

    fn close(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < tol)
    }

    #[test]
    fn ship_coordinates_become_forward_starboard_down_and_the_bottom_motion_is_negated() {
        // Vehicle moving 1.5 m/s ahead, 0.2 m/s to starboard, 0.05 m/s down: the bottom moves
        // −1.5 forward, −0.2 starboard, +0.05 up relative to the DVL.
        let e = ensemble(
            Coordinates::Ship,
            [Some(-0.2), Some(-1.5), Some(0.05), Some(0.004)],
            [Some(10.0), Some(10.2), Some(9.8), Some(10.0)],
        );
        let r = read_pd0(&e, &params()).unwrap().unwrap();
        assert!(
            close(r.velocity_mps.unwrap(), [1.5, 0.2, 0.05], 1e-6),
            "{:?}",
            r.velocity_mps
        );
        assert!((r.altitude_m.unwrap() - 10.0).abs() < 1e-6);
        assert!((r.figure_of_merit_mps - 0.004).abs() < 1e-6);
        assert_eq!(r.beams_valid, 4);
        let s = sample(&r, &Mounting::from_rpy_deg([0.0; 3]), 77);
        assert!(s.velocity_valid && s.altitude_valid && s.header.has(status::VALID));
        assert_eq!(
            (s.header.stamp_ns, s.header.origin_ns, s.header.source),
            (77, 77, source::DVL)
        );
    }

    #[test]
    fn slant_ranges_and_missing_beams() {
        let p = Pd0Params {
            range_is_slant: true,
            ..params()
        };
        let e = ensemble(
            Coordinates::Ship,
            [Some(0.0), Some(-1.0), Some(0.0), None],
            [Some(11.547), Some(11.547), Some(11.547), None],
        );
        let r = read_pd0(&e, &p).unwrap().unwrap();
        // Ranges travel in whole centimetres.
        assert!(
            (r.altitude_m.unwrap() - 10.0).abs() < 5e-3,
            "{:?}",
            r.altitude_m
        );
        assert_eq!(r.beams_valid, 3);
        assert!(
            r.figure_of_merit_mps.is_nan(),
            "a 3-beam solution has no error velocity"
        );
        // Two beams: no altitude, no velocity from the DVL (it sends none).
        let e = ensemble(
            Coordinates::Ship,
            [None; 4],
            [Some(5.0), Some(5.0), None, None],
        );
        let r = read_pd0(&e, &params()).unwrap().unwrap();
        assert_eq!(
            (r.velocity_mps, r.altitude_m, r.beams_valid),
            (None, None, 2)
        );
        let s = sample(&r, &Mounting::from_rpy_deg([0.0; 3]), 1);
        assert!(!s.velocity_valid && !s.altitude_valid && !s.header.has(status::VALID));
        assert!(s.velocity_body_mps[0].is_nan());
    }

    #[test]
    fn beam_coordinates_go_through_the_janus_transform() {
        // A pure forward motion along instrument X at 1 m/s: beams 1 and 2 (±X) see ±sin θ.
        let theta = 30f64.to_radians();
        let s = theta.sin() as f32;
        let e = ensemble(
            Coordinates::Beam,
            [Some(s), Some(-s), Some(0.0), Some(0.0)],
            [Some(10.0); 4],
        );
        let p = Pd0Params {
            velocity_is_bottom_motion: false,
            ..params()
        };
        let r = read_pd0(&e, &p).unwrap().unwrap();
        assert!(
            close(r.velocity_mps.unwrap(), [1.0, 0.0, 0.0], 2e-3),
            "{:?}",
            r.velocity_mps
        );
        // The transform itself, exactly: a vertical motion shows equally on every beam.
        let c = theta.cos();
        let xyz = beam_to_instrument([c, c, c, c], theta, true);
        assert!(close([xyz[0], xyz[1], xyz[2]], [0.0, 0.0, 1.0], 1e-12));
        assert!(xyz[3].abs() < 1e-12);
    }

    #[test]
    fn instrument_coordinates_and_the_mounting_rotation() {
        // An RDI unit looking down with beam 3 forward: X starboard, Y forward, Z up. Its
        // axes are turned into the body's by roll 180° then yaw 90°.
        let e = ensemble(
            Coordinates::Instrument,
            [Some(-0.3), Some(-2.0), Some(0.1), Some(0.0)],
            [Some(4.0); 4],
        );
        let r = read_pd0(&e, &params()).unwrap().unwrap();
        assert!(close(r.velocity_mps.unwrap(), [0.3, 2.0, -0.1], 1e-6));
        let s = sample(&r, &Mounting::from_rpy_deg([180.0, 0.0, 90.0]), 1);
        assert!(
            close(s.velocity_body_mps, [2.0, 0.3, 0.1], 1e-6),
            "{:?}",
            s.velocity_body_mps
        );
    }

    #[test]
    fn earth_coordinates_give_no_velocity_and_over_20_knots_is_out_of_range() {
        let e = ensemble(
            Coordinates::Earth,
            [Some(1.0), Some(0.0), Some(0.0), Some(0.0)],
            [Some(4.0); 4],
        );
        let r = read_pd0(&e, &params()).unwrap().unwrap();
        assert_eq!(r.velocity_mps, None);
        assert!(r.altitude_m.is_some());
        let e = ensemble(
            Coordinates::Ship,
            [Some(0.0), Some(-10.5), Some(0.0), Some(0.0)],
            [Some(4.0); 4],
        );
        assert!(matches!(
            read_pd0(&e, &params()),
            Err(Unusable::Refuse(Refusal { reason: R_TOO_FAST, value, limit }))
                if value == 10.5 && limit == params().max_speed_mps
        ));
        let e = ensemble(
            Coordinates::Ship,
            [Some(0.0), Some(-10.0), Some(0.0), Some(0.0)],
            [Some(4.0); 4],
        );
        assert!(read_pd0(&e, &params()).is_ok(), "just under 20 kn");
    }

    fn wrz(vx: f64, valid: bool, altitude: f64) -> a50::VelocityReport {
        a50::VelocityReport {
            valid,
            ..a50::VelocityReport::locked([vx, -0.4, 0.1], altitude)
        }
    }

    #[test]
    fn a50_reports_are_forward_right_down_already() {
        let r = read_a50(&wrz(1.2, true, 3.5), None, TWENTY_KNOTS_MPS).unwrap();
        assert_eq!(r.velocity_mps, Some([1.2, -0.4, 0.1]));
        assert_eq!((r.altitude_m, r.beams_valid), (Some(3.5), 4));
        assert_eq!(r.figure_of_merit_mps, 0.002);
        let r = read_a50(&wrz(1.2, false, -1.0), Some(1), TWENTY_KNOTS_MPS).unwrap();
        assert_eq!(
            (r.velocity_mps, r.altitude_m, r.beams_valid),
            (None, None, 1)
        );
        assert!(matches!(
            read_a50(&wrz(12.0, true, 3.5), None, TWENTY_KNOTS_MPS),
            Err(Unusable::Refuse(Refusal { reason: R_TOO_FAST, value, limit }))
                if value > 12.0 && limit == TWENTY_KNOTS_MPS
        ));
        // Mounted turned 180° in yaw (pointing aft): forward becomes aft.
        let s = sample(
            &read_a50(&wrz(1.0, true, 2.0), None, 10.0).unwrap(),
            &Mounting::from_rpy_deg([0.0, 0.0, 180.0]),
            5,
        );
        assert!(close(s.velocity_body_mps, [-1.0, 0.4, 0.1], 1e-12));
    }

    #[test]
    fn config_checks_name_the_field() {
        assert!(DvlConfig::default().validate().is_ok());
        let bad = DvlConfig {
            pd0_beam_angle_deg: 0.0,
            ..DvlConfig::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "pd0_beam_angle_deg");
        let c: DvlConfig = crate::config::parse_section(
            std::path::Path::new("f"),
            "[dvl]\nprotocol = \"a50\"\n",
            "dvl",
        )
        .unwrap();
        assert_eq!(c.protocol, DvlProtocol::A50);
        let e = crate::config::parse_section::<DvlConfig>(
            std::path::Path::new("f"),
            "[dvl]\nprotocol = \"pd6\"\n",
            "dvl",
        )
        .unwrap_err();
        assert_eq!(e.field.as_deref(), Some("protocol"), "{e}");
    }
}
