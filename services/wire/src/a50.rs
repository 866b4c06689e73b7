//! Water Linked DVL-A50 serial protocol (ASCII): velocity, transducer and dead-reckoning
//! reports.
//!
//! # Frame
//!
//! ```text
//! w <direction: c | r> <command letter> [, field]… * xx <LF | CR LF | CR>
//! ```
//!
//! `xx` is the CRC-8 (polynomial 0x07, init 0, not reflected, no final XOR; check value of
//! `123456789` 0xF4) of every byte before `*`, starting with `w`, as two lower-case hex digits
//! (upper case is accepted). Lines longer than [`MAX_LINE_LEN`] are [`Reject::Framing`].
//!
//! # Supported
//!
//! - `wrz` velocity report: `vx,vy,vz,valid,altitude,fom,covariance(9, ';'),
//!   time_of_validity,time_of_transmission,time,status`; fields after the eleventh (later
//!   protocol versions) are ignored.
//! - `wru` transducer report: `id,velocity,distance,rssi,nsd`.
//! - `wrp` dead-reckoning report: `time_stamp,x,y,z,pos_std,roll,pitch,yaw,status`.
//! - Any other line with a correct checksum is [`Report::Other`] (acks `wra`, naks `wrn`,
//!   `wr?`, `wr!`, version, configuration, the deprecated `wrx`/`wrt`, command echoes).
//! - Encoders for `wrz`, `wru` and `wrp`.
//!
//! # Not supported
//!
//! Typed parsing of the configuration, version and deprecated reports; lines without a
//! checksum (the DVL always sends one; only commands to it may omit it).
//!
//! # Units
//!
//! Velocities m/s in the DVL's body (or vehicle, with a mounting rotation) frame; distances
//! and altitude m; covariance (m/s)²; timestamps µs (Unix) for `wrz`, s (Unix) for `wrp`;
//! time since the last report ms; RSSI and noise dBm; roll, pitch, yaw in degrees as sent.

use crate::scan::{Framer, Step, scanner_decoder};
use crate::text::{CheckedLine, LineRules, checked_line, req_f64, req_u64, write_fixed, write_fmt};
use crate::{Decoded, Reject};

/// Longest line accepted, line ending included.
pub const MAX_LINE_LEN: usize = 256;

/// `w` then `r` or `c`, printable text, `*HH`, CR or LF.
const LINE: LineRules = LineRules {
    scan_from: 2,
    scan_len: MAX_LINE_LEN - 1,
    too_long: MAX_LINE_LEN,
    restart: None,
    min_star: 3,
};
/// Largest velocity magnitude accepted, m/s (the A50 measures up to a few m/s).
pub const MAX_VELOCITY_MPS: f64 = 20.0;
/// Largest altitude or distance accepted, m.
pub const MAX_DISTANCE_M: f64 = 1000.0;

/// `wrz`: one velocity calculation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityReport {
    /// Velocity along X, m/s.
    pub vx_mps: f64,
    /// Velocity along Y, m/s.
    pub vy_mps: f64,
    /// Velocity along Z, m/s.
    pub vz_mps: f64,
    /// `y`: the DVL has bottom lock and the velocities and altitude are valid.
    pub valid: bool,
    /// Altitude above the bottom, m (−1 when not valid).
    pub altitude_m: f64,
    /// Figure of merit, m/s.
    pub fom_mps: f64,
    /// Velocity covariance, row-major 3×3, (m/s)².
    pub covariance: [f64; 9],
    /// Time of the surface reflection (centre of ping), Unix µs.
    pub time_of_validity_us: u64,
    /// Time just before the report was sent, Unix µs.
    pub time_of_transmission_us: u64,
    /// Time since the previous velocity report, ms.
    pub time_since_last_ms: f64,
    /// Status bits (bit 0: high temperature, thermal shutdown soon).
    pub status: u8,
}

impl VelocityReport {
    /// A report with bottom lock at 5 Hz: `velocity_mps` (X, Y, Z) and `altitude_m`, figure of
    /// merit 2 mm/s, no covariance, no times, status clear.
    pub fn locked(velocity_mps: [f64; 3], altitude_m: f64) -> Self {
        Self {
            vx_mps: velocity_mps[0],
            vy_mps: velocity_mps[1],
            vz_mps: velocity_mps[2],
            valid: true,
            altitude_m,
            fom_mps: 0.002,
            covariance: [0.0; 9],
            time_of_validity_us: 0,
            time_of_transmission_us: 0,
            time_since_last_ms: 200.0,
            status: 0,
        }
    }
}

/// `wru`: one transducer's measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TransducerReport {
    /// Transducer id, 0..=3.
    pub id: u8,
    /// Velocity along the beam, m/s.
    pub velocity_mps: f64,
    /// Distance along the beam to the reflecting surface, m (−1: no valid return).
    pub distance_m: f64,
    /// Received signal strength, dBm.
    pub rssi_dbm: f64,
    /// Noise spectral density, dBm.
    pub nsd_dbm: f64,
}

/// `wrp`: dead-reckoning estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeadReckoningReport {
    /// Time of the estimate, Unix s.
    pub time_stamp_s: f64,
    /// Distance along X since the reset, m.
    pub x_m: f64,
    /// Distance along Y since the reset, m.
    pub y_m: f64,
    /// Distance downwards since the reset, m.
    pub z_m: f64,
    /// Standard deviation of the position, m.
    pub pos_std_m: f64,
    /// Roll, degrees.
    pub roll_deg: f64,
    /// Pitch, degrees.
    pub pitch_deg: f64,
    /// Yaw (heading), degrees.
    pub yaw_deg: f64,
    /// 0 if no errors, 1 otherwise.
    pub status: u8,
}

/// One decoded line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Report {
    /// `wrz`.
    Velocity(VelocityReport),
    /// `wru`.
    Transducer(TransducerReport),
    /// `wrp`.
    DeadReckoning(DeadReckoningReport),
    /// Any other line with a correct checksum: its direction (`r` or `c`) and command letter.
    Other {
        /// `r` (from the DVL) or `c` (to the DVL).
        direction: u8,
        /// The command letter (`a`, `n`, `?`, `!`, `v`, `x`, …).
        command: u8,
    },
}

#[derive(Debug, Clone, Copy, Default)]
struct A50Framer;

impl Framer for A50Framer {
    type Frame = Report;

    fn is_start(&self, byte: u8) -> bool {
        byte == b'w'
    }

    fn step(&self, buf: &[u8]) -> Step<Report> {
        match buf.get(1) {
            None => return Step::NeedMore,
            Some(b'r' | b'c') => {}
            Some(_) => return Step::Skip,
        }
        let CheckedLine { text, star, sent } = match checked_line(buf, &LINE) {
            Ok(line) => line,
            Err(step) => return step,
        };
        if crate::checksum::crc8(&text[..star]) != sent {
            return Step::Bad(Reject::Checksum);
        }
        let result = match parse(&text[..star]) {
            Ok(r) => Decoded::Frame(r),
            Err(r) => Decoded::Rejected(r),
        };
        Step::Done(text.len() + 1, result)
    }
}

scanner_decoder!(
    /// Incremental DVL-A50 decoder (see the module documentation).
    A50Decoder,
    A50Framer,
    Report,
    MAX_LINE_LEN
);

impl A50Decoder {
    /// A decoder with an empty buffer.
    pub fn new() -> Self {
        Self {
            inner: crate::scan::Scanner::new(A50Framer),
        }
    }
}

impl Default for A50Decoder {
    fn default() -> Self {
        Self::new()
    }
}

/// `text` is `w`, direction, command, then `,field`s (checksum removed).
fn parse(text: &[u8]) -> Result<Report, Reject> {
    let [b'w', direction, command, rest @ ..] = text else {
        return Err(Reject::Framing);
    };
    let fields = match rest {
        [] => &[][..],
        [b',', f @ ..] => f,
        _ => return Err(Reject::Framing),
    };
    match (direction, command) {
        (b'r', b'z') => parse_wrz(fields).map(Report::Velocity),
        (b'r', b'u') => parse_wru(fields).map(Report::Transducer),
        (b'r', b'p') => parse_wrp(fields).map(Report::DeadReckoning),
        _ => Ok(Report::Other {
            direction: *direction,
            command: *command,
        }),
    }
}

/// The first `N` comma-separated fields; more are ignored, fewer are [`Reject::Framing`].
fn split<const N: usize>(fields: &[u8], allow_extra: bool) -> Result<[&[u8]; N], Reject> {
    let mut out: [&[u8]; N] = [&[]; N];
    let mut it = fields.split(|&c| c == b',');
    for slot in out.iter_mut() {
        *slot = it.next().ok_or(Reject::Framing)?;
    }
    if !allow_extra && it.next().is_some() {
        return Err(Reject::Framing);
    }
    Ok(out)
}

fn within(v: f64, limit: f64) -> Result<f64, Reject> {
    if v.abs() <= limit {
        Ok(v)
    } else {
        Err(Reject::Range)
    }
}

fn small(f: &[u8]) -> Result<u8, Reject> {
    u8::try_from(req_u64(f)?).map_err(|_| Reject::Range)
}

fn parse_wrz(fields: &[u8]) -> Result<VelocityReport, Reject> {
    let f = split::<11>(fields, true)?;
    let valid = match f[3] {
        b"y" => true,
        b"n" => false,
        _ => return Err(Reject::Framing),
    };
    let mut covariance = [0f64; 9];
    let mut entries = f[6].split(|&c| c == b';');
    for slot in covariance.iter_mut() {
        *slot = req_f64(entries.next().ok_or(Reject::Framing)?)?;
    }
    if entries.next().is_some() {
        return Err(Reject::Framing);
    }
    let altitude_m = req_f64(f[4])?;
    if !(-1.0..=MAX_DISTANCE_M).contains(&altitude_m) {
        return Err(Reject::Range);
    }
    let fom_mps = req_f64(f[5])?;
    if !(-1.0..=1.0e3).contains(&fom_mps) {
        return Err(Reject::Range);
    }
    let time_since_last_ms = req_f64(f[9])?;
    if time_since_last_ms < 0.0 {
        return Err(Reject::Range);
    }
    Ok(VelocityReport {
        vx_mps: within(req_f64(f[0])?, MAX_VELOCITY_MPS)?,
        vy_mps: within(req_f64(f[1])?, MAX_VELOCITY_MPS)?,
        vz_mps: within(req_f64(f[2])?, MAX_VELOCITY_MPS)?,
        valid,
        altitude_m,
        fom_mps,
        covariance,
        time_of_validity_us: req_u64(f[7])?,
        time_of_transmission_us: req_u64(f[8])?,
        time_since_last_ms,
        status: small(f[10])?,
    })
}

fn parse_wru(fields: &[u8]) -> Result<TransducerReport, Reject> {
    let f = split::<5>(fields, true)?;
    let id = small(f[0])?;
    if id > 3 {
        return Err(Reject::Range);
    }
    let distance_m = req_f64(f[2])?;
    if !(-1.0..=MAX_DISTANCE_M).contains(&distance_m) {
        return Err(Reject::Range);
    }
    Ok(TransducerReport {
        id,
        velocity_mps: within(req_f64(f[1])?, MAX_VELOCITY_MPS)?,
        distance_m,
        rssi_dbm: within(req_f64(f[3])?, 300.0)?,
        nsd_dbm: within(req_f64(f[4])?, 300.0)?,
    })
}

fn parse_wrp(fields: &[u8]) -> Result<DeadReckoningReport, Reject> {
    let f = split::<9>(fields, true)?;
    let pos_std_m = req_f64(f[4])?;
    if !(-1.0..=1.0e6).contains(&pos_std_m) {
        return Err(Reject::Range);
    }
    Ok(DeadReckoningReport {
        time_stamp_s: within(req_f64(f[0])?, 1.0e11)?,
        x_m: within(req_f64(f[1])?, 1.0e7)?,
        y_m: within(req_f64(f[2])?, 1.0e7)?,
        z_m: within(req_f64(f[3])?, 1.0e5)?,
        pos_std_m,
        roll_deg: within(req_f64(f[5])?, 360.0)?,
        pitch_deg: within(req_f64(f[6])?, 360.0)?,
        yaw_deg: within(req_f64(f[7])?, 360.0)?,
        status: small(f[8])?,
    })
}

/// Appends `*xx` CR LF to the line begun at `start`.
fn finish(out: &mut Vec<u8>, start: usize) {
    let crc = crate::checksum::crc8(out.get(start..).unwrap_or(&[]));
    write_fmt(out, format_args!("*{crc:02x}\r\n"));
}

/// Appends a `wrz` line: velocities with 3 decimals, altitude 2, figure of merit 3,
/// covariance entries in shortest round-trip exponent form (`1e-7`, `1.4e-6`, `0e0`), time since last report 2.
pub fn encode_velocity_report(out: &mut Vec<u8>, r: &VelocityReport) {
    let start = out.len();
    out.extend_from_slice(b"wrz");
    for v in [r.vx_mps, r.vy_mps, r.vz_mps] {
        out.push(b',');
        write_fixed(out, v, 0, 3);
    }
    out.extend_from_slice(if r.valid { b",y," } else { b",n," });
    write_fixed(out, r.altitude_m, 0, 2);
    out.push(b',');
    write_fixed(out, r.fom_mps, 0, 3);
    out.push(b',');
    for (i, c) in r.covariance.iter().enumerate() {
        if i > 0 {
            out.push(b';');
        }
        if c.is_finite() {
            write_fmt(out, format_args!("{c:e}"));
        } else {
            write_fixed(out, *c, 0, 0);
        }
    }
    write_fmt(
        out,
        format_args!(",{},{},", r.time_of_validity_us, r.time_of_transmission_us),
    );
    write_fixed(out, r.time_since_last_ms, 0, 2);
    write_fmt(out, format_args!(",{}", r.status));
    finish(out, start);
}

/// Appends a `wru` line: velocity with 3 decimals, distance 2, RSSI and noise 0
/// (`wru,0,0.070,1.10,-40,-95*9c`).
pub fn encode_transducer_report(out: &mut Vec<u8>, r: &TransducerReport) {
    let start = out.len();
    write_fmt(out, format_args!("wru,{},", r.id));
    write_fixed(out, r.velocity_mps, 0, 3);
    out.push(b',');
    write_fixed(out, r.distance_m, 0, 2);
    out.push(b',');
    write_fixed(out, r.rssi_dbm, 0, 0);
    out.push(b',');
    write_fixed(out, r.nsd_dbm, 0, 0);
    finish(out, start);
}

/// Appends a `wrp` line: time with 3 decimals, position 2, standard deviation and angles 1
/// (`wrp,49056.809,0.41,0.15,1.23,0.4,53.9,13.0,19.3,0*de`).
pub fn encode_dead_reckoning_report(out: &mut Vec<u8>, r: &DeadReckoningReport) {
    let start = out.len();
    out.extend_from_slice(b"wrp,");
    write_fixed(out, r.time_stamp_s, 0, 3);
    for v in [r.x_m, r.y_m, r.z_m] {
        out.push(b',');
        write_fixed(out, v, 0, 2);
    }
    for v in [r.pos_std_m, r.roll_deg, r.pitch_deg, r.yaw_deg] {
        out.push(b',');
        write_fixed(out, v, 0, 1);
    }
    write_fmt(out, format_args!(",{}", r.status));
    finish(out, start);
}
