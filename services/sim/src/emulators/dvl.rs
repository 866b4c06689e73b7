//! The DVL: a Teledyne RDI PD0 bottom-tracking DVL, or a Water Linked DVL-A50 (`wrz`), chosen by
//! `protocol`; one report every `1/spec.rate_hz` (5 Hz by default), unprompted.
//!
//! # PD0 (`protocol = "pd0"`, the default)
//!
//! Ensembles of fixed leader, variable leader and bottom track (223 bytes), ensemble numbers
//! from 1, both clocks set from the shared UTC clock, the speed of sound from `spec`.
//! Velocities in the frame `coordinates` names (`EX` in the fixed leader):
//! - `"ship"` (default): starboard, forward, up, levelled with the vehicle's roll and pitch
//!   (`EX10111`: ship coordinates, tilts used), then the error velocity;
//! - `"earth"`: east, north, up, error.
//!
//! With `velocity_sign = "bottom"` (the default, RDI's convention) the velocity is that of the
//! bottom relative to the instrument, the negative of the vehicle's velocity over ground;
//! `"vehicle"` sends the vehicle's own. The error velocity is drawn with the model's σ. Beam
//! ranges are the four slant ranges; correlation 200, evaluation amplitude 120, percent good
//! 100. Without bottom lock (altitude out of range, or the `bottom-lock-loss` fault) the
//! velocities are −32768 (invalid), the ranges 0 (no detection), correlation, amplitude and
//! percent good 0. PD0 has no floats: the `nan` fault sends invalid velocities in a
//! well-formed ensemble.
//!
//! # A50 (`protocol = "a50"`)
//!
//! `wrz` lines: velocity of the vehicle over ground in the DVL's frame (x forward, y starboard,
//! z down: the body axes), `valid` `y`/`n`, altitude (−1 when not valid), figure of merit,
//! covariance diag(σ²), time of validity and transmission (Unix µs from the shared UTC clock),
//! time since the last report (ms), status 0. Commands sent to it are ignored. `nan` writes NaN
//! velocities.
//!
//! Faults common to both: `stuck` repeats the last measurement.

use super::{Context, Emulator, Schedule, UtcClock};
use crate::link::Tx;
use crate::sensors::{DvlModel, DvlReading, DvlSpec, Noise, body_to_ned};
use auv_wire::a50::{self, VelocityReport};
use auv_wire::pd0::{self, BottomTrack, Coordinates, EnsembleSpec};
use ipc_types::{SimDevice, SimFaultKind};
use nalgebra::{Rotation3, Vector3};
use serde::Deserialize;

/// Which device the DVL is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DvlProtocol {
    /// Teledyne RDI PD0 binary ensembles.
    #[default]
    Pd0,
    /// Water Linked DVL-A50 serial `wrz` reports.
    A50,
}

/// The PD0 velocity frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Pd0Coordinates {
    /// Starboard, forward, up, levelled.
    #[default]
    Ship,
    /// East, north, up.
    Earth,
}

/// Whose velocity PD0 reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum VelocitySign {
    /// The bottom's velocity relative to the instrument (RDI's convention).
    #[default]
    Bottom,
    /// The vehicle's velocity over the bottom.
    Vehicle,
}

/// `[dvl]` in the simulator's config.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DvlConfig {
    pub protocol: DvlProtocol,
    pub coordinates: Pd0Coordinates,
    /// PD0 ship coordinates levelled with the vehicle's roll and pitch (RDI's "tilts used").
    /// Off by default: the velocities stay in the vehicle's axes, which is what the DVL driver
    /// (which has no attitude) and the estimator's body-velocity update expect. The encoder's
    /// `EX` byte says "tilts used" either way (a limit of `auv-wire`'s encoder).
    pub levelled: bool,
    pub velocity_sign: VelocitySign,
    /// The sensor model; `spec.rate_hz` is the report rate.
    pub spec: DvlSpec,
}

impl Default for DvlConfig {
    fn default() -> Self {
        Self {
            protocol: DvlProtocol::Pd0,
            coordinates: Pd0Coordinates::Ship,
            levelled: false,
            velocity_sign: VelocitySign::Bottom,
            spec: DvlSpec::default(),
        }
    }
}

/// The emulated DVL.
pub struct DvlEmulator {
    config: DvlConfig,
    model: DvlModel,
    error_noise: Noise,
    clock: UtcClock,
    schedule: Schedule,
    ensemble: u32,
    last_report_s: Option<f64>,
    held: Option<DvlReading>,
}

impl DvlEmulator {
    pub fn new(config: DvlConfig, noise: Noise, error_noise: Noise, clock: UtcClock) -> Self {
        let schedule = Schedule::new(config.spec.rate_hz, 1.0 / config.spec.rate_hz);
        Self {
            model: DvlModel::new(config.spec.clone(), noise),
            config,
            error_noise,
            clock,
            schedule,
            ensemble: 0,
            last_report_s: None,
            held: None,
        }
    }

    fn pd0(&mut self, reading: &DvlReading, cx: &Context<'_>, nan: bool, tx: &mut Tx<'_>) {
        self.ensemble = self.ensemble.wrapping_add(1) & 0x00FF_FFFF;
        let utc = self.clock.utc(cx.time_s);
        let mut bt = BottomTrack::default();
        if reading.bottom_lock {
            let euler = cx.truth.euler_rad;
            let ned = body_to_ned(euler) * Vector3::from(reading.velocity_body_mps);
            let (a, b, c) = match self.config.coordinates {
                Pd0Coordinates::Ship if self.config.levelled => {
                    let level = Rotation3::from_euler_angles(0.0, 0.0, euler[2]).inverse() * ned;
                    (level.y, level.x, -level.z)
                }
                Pd0Coordinates::Ship => {
                    let body = reading.velocity_body_mps;
                    (body[1], body[0], -body[2])
                }
                Pd0Coordinates::Earth => (ned.y, ned.x, -ned.z),
            };
            let sign = match self.config.velocity_sign {
                VelocitySign::Bottom => -1.0,
                VelocitySign::Vehicle => 1.0,
            };
            let error = self.error_noise.gauss(reading.figure_of_merit_mps);
            let v = [a * sign, b * sign, c * sign, error];
            bt.velocity_mps = v.map(|x| (!nan).then_some(x as f32));
            for beam in 0..4 {
                let r = reading.beam_ranges_m[beam];
                bt.range_m[beam] = (r > 0.0).then_some(r as f32);
                bt.correlation[beam] = 200;
                bt.eval_amplitude[beam] = 120;
                bt.percent_good[beam] = 100;
            }
        }
        let spec = EnsembleSpec {
            ensemble_number: self.ensemble,
            time: utc,
            coordinates: match self.config.coordinates {
                Pd0Coordinates::Ship => Coordinates::Ship,
                Pd0Coordinates::Earth => Coordinates::Earth,
            },
            speed_of_sound_mps: self.config.spec.sound_speed_mps.round() as u16,
            bottom_track: bt,
        };
        tx.frame(|out| pd0::encode_ensemble(out, &spec));
    }

    fn a50(&mut self, reading: &DvlReading, cx: &Context<'_>, nan: bool, tx: &mut Tx<'_>) {
        let now_us = (self.clock.unix_s(cx.time_s) * 1e6) as u64;
        let since_ms = self.last_report_s.map_or(0.0, |t| (cx.time_s - t) * 1000.0);
        self.last_report_s = Some(cx.time_s);
        let lock = reading.bottom_lock;
        let v = if nan {
            [f64::NAN; 3]
        } else if lock {
            reading.velocity_body_mps
        } else {
            [0.0; 3]
        };
        let var = reading.figure_of_merit_mps * reading.figure_of_merit_mps;
        let report = VelocityReport {
            vx_mps: v[0],
            vy_mps: v[1],
            vz_mps: v[2],
            valid: lock,
            altitude_m: if lock { reading.altitude_m } else { -1.0 },
            fom_mps: if lock {
                reading.figure_of_merit_mps
            } else {
                0.0
            },
            covariance: [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, var],
            // The ping's centre: half a report period earlier.
            time_of_validity_us: now_us.saturating_sub((self.schedule.period_s() * 0.5e6) as u64),
            time_of_transmission_us: now_us,
            time_since_last_ms: since_ms,
            status: 0,
        };
        tx.frame(|out| a50::encode_velocity_report(out, &report));
    }
}

impl Emulator for DvlEmulator {
    fn device(&self) -> SimDevice {
        SimDevice::Dvl
    }

    fn receive(&mut self, _bytes: &[u8], _cx: &mut Context<'_>, _tx: &mut Tx<'_>) {}

    fn tick(&mut self, cx: &mut Context<'_>, tx: &mut Tx<'_>) {
        if !self.schedule.due(cx.time_s) {
            return;
        }
        self.model.force_no_lock = cx.faults.is(SimFaultKind::BottomLockLoss);
        let mut reading = self.model.measure(cx.truth);
        if cx.faults.is(SimFaultKind::Stuck) {
            reading = *self.held.get_or_insert(reading);
        } else {
            self.held = Some(reading);
        }
        let nan = cx.faults.is(SimFaultKind::Nan);
        match self.config.protocol {
            DvlProtocol::Pd0 => self.pd0(&reading, cx, nan, tx),
            DvlProtocol::A50 => self.a50(&reading, cx, nan, tx),
        }
    }
}
