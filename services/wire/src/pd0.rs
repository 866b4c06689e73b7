//! Teledyne RDI PD0 binary ensembles (DVL output): header, leaders and bottom track.
//!
//! # Frame
//!
//! ```text
//! 7F 7F | byte count u16 | spare u8 | number of data types n u8 | n × offset u16 | data types… | checksum u16
//! ```
//!
//! Little-endian throughout. The byte count covers everything except the checksum; the
//! checksum is the sum of all bytes before it, modulo 65536. Each offset (from the first `7F`)
//! points at a data type whose first u16 is its id: `0x0000` fixed leader, `0x0080` variable
//! leader, `0x0100` velocity, `0x0200` correlation, `0x0300` echo intensity, `0x0400` percent
//! good, `0x0600` bottom track.
//!
//! Layouts used (byte offsets within the data type, from the WorkHorse / ExplorerDVL output
//! data format, cross-checked against the ooici `marine-integrations` PD0 parser and sample
//! ensembles; see `docs/protocols.md`):
//!
//! - fixed leader (59 bytes): 8 number of beams, 25 coordinate transform (`EX`: bits 4–3
//!   00 beam, 01 instrument, 10 ship, 11 earth).
//! - variable leader (65 bytes): 2–3 ensemble number, 4–10 RTC (yy, mm, dd, hh, mm, ss, 1/100
//!   s), 11 ensemble-number roll-over (bits 16–23), 57–64 Y2K RTC (century, yy, mm, dd, hh, mm,
//!   ss, 1/100 s).
//! - bottom track (81 bytes; 85 on some instruments): 16–23 range LSBs per beam (u16, cm),
//!   24–31 velocity per beam (i16, mm/s, −32768 invalid), 32–35 correlation, 36–39 evaluation
//!   amplitude, 40–43 percent good, 77–80 range MSBs per beam (bits 16–23 of the range).
//!
//! # Supported
//!
//! [`Pd0Decoder`] checks the header, bounds the byte count (≤ [`MAX_BYTE_COUNT`]), verifies
//! the checksum and every offset, and extracts the bottom track, ensemble number, time,
//! coordinate frame and number of beams. Profile data types (velocity, correlation, …) are
//! checked for position only and not extracted. [`encode_ensemble`] writes an ensemble with a
//! fixed leader, a variable leader and a bottom track.
//!
//! # Not supported
//!
//! Water-profile extraction, PD4/PD5/PD6, ensembles over [`MAX_BYTE_COUNT`] bytes.
//!
//! # Units and frames
//!
//! Ranges in m (from cm; 0 cm means no detection and is `None`), velocities in m/s (from mm/s;
//! −32768 is `None`) in the frame reported by `coordinates`: with [`Coordinates::Ship`] the
//! four values are starboard, forward, up and error velocity; with
//! [`Coordinates::Instrument`] X, Y, Z and error; with [`Coordinates::Earth`] east, north, up
//! and error; with [`Coordinates::Beam`] the four radial beam velocities. This crate does not
//! change signs: what the instrument sends (for RDI bottom track, the motion of the bottom
//! relative to the instrument) is what the frame carries.

use crate::scan::{Framer, Step, scanner_decoder};
use crate::{Decoded, Reject};

/// Largest byte count accepted (the ensemble without its checksum).
pub const MAX_BYTE_COUNT: usize = 4096;
/// Most data types accepted in one ensemble.
const MAX_DATA_TYPES: usize = 32;

/// Data type identifiers.
pub mod id {
    /// Fixed leader.
    pub const FIXED_LEADER: u16 = 0x0000;
    /// Variable leader.
    pub const VARIABLE_LEADER: u16 = 0x0080;
    /// Water-profile velocity.
    pub const VELOCITY: u16 = 0x0100;
    /// Correlation magnitude.
    pub const CORRELATION: u16 = 0x0200;
    /// Echo intensity.
    pub const ECHO_INTENSITY: u16 = 0x0300;
    /// Percent good.
    pub const PERCENT_GOOD: u16 = 0x0400;
    /// Bottom track.
    pub const BOTTOM_TRACK: u16 = 0x0600;
}

const FIXED_LEADER_LEN: usize = 59;
const VARIABLE_LEADER_MIN: usize = 12;
const VARIABLE_LEADER_Y2K: usize = 65;
const BOTTOM_TRACK_LEN: usize = 81;
/// The bottom-track length the encoder writes (81 plus four reserved bytes).
const BOTTOM_TRACK_ENCODED: usize = 85;
/// "No velocity" in a PD0 velocity field.
pub const INVALID_VELOCITY: i16 = -32768;

/// The coordinate frame of the velocities (fixed leader `EX` bits 4–3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Coordinates {
    /// Radial beam velocities.
    Beam,
    /// Instrument X, Y, Z.
    Instrument,
    /// Ship starboard, forward, up (instrument rotated by the heading alignment and, with
    /// tilts, levelled).
    Ship,
    /// East, north, up.
    Earth,
}

impl Coordinates {
    fn from_ex(ex: u8) -> Self {
        match (ex >> 3) & 0b11 {
            0b00 => Coordinates::Beam,
            0b01 => Coordinates::Instrument,
            0b10 => Coordinates::Ship,
            _ => Coordinates::Earth,
        }
    }

    /// The `EX` byte the encoder writes: the frame bits plus "use tilts", "allow 3-beam
    /// solutions" and "bin mapping" (bits 2, 1, 0), as `EX10111` sets for ship coordinates.
    fn ex(self) -> u8 {
        let frame = match self {
            Coordinates::Beam => 0b00,
            Coordinates::Instrument => 0b01,
            Coordinates::Ship => 0b10,
            Coordinates::Earth => 0b11,
        };
        frame << 3 | 0b111
    }
}

/// The instrument's real-time clock at the ensemble.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct RtcTime {
    /// Full year: from the Y2K clock when the variable leader carries it, else 2000 + yy.
    pub year: u16,
    /// Month, 1..=12.
    pub month: u8,
    /// Day, 1..=31.
    pub day: u8,
    /// Hour, 0..=23.
    pub hour: u8,
    /// Minute, 0..=59.
    pub minute: u8,
    /// Second, 0..=59.
    pub second: u8,
    /// Hundredths of a second, 0..=99.
    pub hundredths: u8,
}

impl RtcTime {
    /// The clock at a whole second.
    pub const fn at(year: u16, month: u8, day: u8, hour: u8, minute: u8, second: u8) -> Self {
        Self {
            year,
            month,
            day,
            hour,
            minute,
            second,
            hundredths: 0,
        }
    }

    /// Seconds since midnight.
    pub fn seconds_of_day(&self) -> f64 {
        f64::from(
            u32::from(self.hour) * 3600 + u32::from(self.minute) * 60 + u32::from(self.second),
        ) + f64::from(self.hundredths) / 100.0
    }

    fn is_valid(&self) -> bool {
        (1..=12).contains(&self.month)
            && (1..=31).contains(&self.day)
            && self.hour < 24
            && self.minute < 60
            && self.second < 60
            && self.hundredths < 100
    }
}

/// The bottom-track data type: four beams.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BottomTrack {
    /// Range to the bottom along each beam, m (`None`: no detection, 0 cm on the wire).
    pub range_m: [Option<f32>; 4],
    /// Velocity per beam or axis (see the module documentation), m/s (`None`: invalid).
    pub velocity_mps: [Option<f32>; 4],
    /// Correlation magnitude per beam (0–255 counts).
    pub correlation: [u8; 4],
    /// Evaluation amplitude per beam (counts).
    pub eval_amplitude: [u8; 4],
    /// Percent good per beam, 0..=100.
    pub percent_good: [u8; 4],
}

/// What this crate extracts from an ensemble.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ensemble {
    /// Ensemble number (24 bits with the roll-over byte), if there is a variable leader.
    pub ensemble_number: Option<u32>,
    /// Instrument clock, if there is a variable leader.
    pub time: Option<RtcTime>,
    /// Coordinate frame of the velocities, if there is a fixed leader.
    pub coordinates: Option<Coordinates>,
    /// Number of beams, if there is a fixed leader.
    pub beams: Option<u8>,
    /// Bottom track, if the ensemble has one.
    pub bottom_track: Option<BottomTrack>,
    /// Number of data types in the ensemble.
    pub data_types: u8,
}

fn u16_at(b: &[u8], i: usize) -> Option<u16> {
    Some(u16::from_le_bytes([*b.get(i)?, *b.get(i + 1)?]))
}

#[derive(Debug, Clone, Copy, Default)]
struct Pd0Framer;

impl Framer for Pd0Framer {
    type Frame = Ensemble;

    fn is_start(&self, byte: u8) -> bool {
        byte == 0x7F
    }

    fn step(&self, buf: &[u8]) -> Step<Ensemble> {
        match buf.get(1) {
            None => return Step::NeedMore,
            Some(0x7F) => {}
            Some(_) => return Step::Skip,
        }
        let Some(count) = u16_at(buf, 2) else {
            return Step::NeedMore;
        };
        let count = usize::from(count);
        if !(6..=MAX_BYTE_COUNT).contains(&count) {
            return Step::Bad(Reject::Framing);
        }
        let Some(&n) = buf.get(5) else {
            return Step::NeedMore;
        };
        if usize::from(n) > MAX_DATA_TYPES || 6 + 2 * usize::from(n) > count {
            return Step::Bad(Reject::Framing);
        }
        let Some(frame) = buf.get(..count + 2) else {
            return Step::NeedMore;
        };
        let sent = u16::from_le_bytes([frame[count], frame[count + 1]]);
        if crate::checksum::sum16(&frame[..count]) != sent {
            return Step::Bad(Reject::Checksum);
        }
        let result = match parse(&frame[..count], n) {
            Ok(e) => Decoded::Frame(e),
            Err(r) => Decoded::Rejected(r),
        };
        Step::Done(count + 2, result)
    }
}

/// Parses a checksum-verified ensemble (without its checksum).
fn parse(e: &[u8], n: u8) -> Result<Ensemble, Reject> {
    let mut out = Ensemble {
        ensemble_number: None,
        time: None,
        coordinates: None,
        beams: None,
        bottom_track: None,
        data_types: n,
    };
    let mut offsets = [0usize; MAX_DATA_TYPES];
    for (k, slot) in offsets.iter_mut().enumerate().take(usize::from(n)) {
        let off = usize::from(u16_at(e, 6 + 2 * k).ok_or(Reject::Framing)?);
        // Each data type starts after the offset table and has at least its 2-byte id.
        if off < 6 + 2 * usize::from(n) || off + 2 > e.len() {
            return Err(Reject::Framing);
        }
        *slot = off;
    }
    let offsets = &offsets[..usize::from(n)];
    for (k, &off) in offsets.iter().enumerate() {
        // A data type ends where the next one (in the table's order) starts, or at the end.
        let end = offsets
            .get(k + 1)
            .copied()
            .filter(|&o| o > off)
            .unwrap_or(e.len());
        let block = &e[off..end];
        match u16_at(block, 0) {
            Some(id::FIXED_LEADER) => {
                let b = block.get(..FIXED_LEADER_LEN).ok_or(Reject::Framing)?;
                out.beams = Some(b[8]);
                out.coordinates = Some(Coordinates::from_ex(b[25]));
            }
            Some(id::VARIABLE_LEADER) => {
                let b = block.get(..VARIABLE_LEADER_MIN).ok_or(Reject::Framing)?;
                let number = u32::from(u16::from_le_bytes([b[2], b[3]])) | u32::from(b[11]) << 16;
                out.ensemble_number = Some(number);
                let time = match block.get(57..VARIABLE_LEADER_Y2K) {
                    Some(y2k) => RtcTime {
                        year: u16::from(y2k[0]) * 100 + u16::from(y2k[1]),
                        month: y2k[2],
                        day: y2k[3],
                        hour: y2k[4],
                        minute: y2k[5],
                        second: y2k[6],
                        hundredths: y2k[7],
                    },
                    None => RtcTime {
                        year: 2000 + u16::from(b[4]),
                        month: b[5],
                        day: b[6],
                        hour: b[7],
                        minute: b[8],
                        second: b[9],
                        hundredths: b[10],
                    },
                };
                if !time.is_valid() {
                    return Err(Reject::Range);
                }
                out.time = Some(time);
            }
            Some(id::BOTTOM_TRACK) => {
                let b = block.get(..BOTTOM_TRACK_LEN).ok_or(Reject::Framing)?;
                out.bottom_track = Some(parse_bottom_track(b)?);
            }
            // Profile data types and unknown ids: position checked above, content not read.
            _ => {}
        }
    }
    Ok(out)
}

fn parse_bottom_track(b: &[u8]) -> Result<BottomTrack, Reject> {
    let mut bt = BottomTrack::default();
    for beam in 0..4 {
        let lsb = u32::from(u16::from_le_bytes([b[16 + 2 * beam], b[17 + 2 * beam]]));
        let cm = lsb | u32::from(b[77 + beam]) << 16;
        bt.range_m[beam] = (cm != 0).then(|| cm as f32 / 100.0);
        let v = i16::from_le_bytes([b[24 + 2 * beam], b[25 + 2 * beam]]);
        bt.velocity_mps[beam] = (v != INVALID_VELOCITY).then(|| f32::from(v) / 1000.0);
        bt.correlation[beam] = b[32 + beam];
        bt.eval_amplitude[beam] = b[36 + beam];
        bt.percent_good[beam] = b[40 + beam];
    }
    if bt.percent_good.iter().any(|&p| p > 100) {
        return Err(Reject::Range);
    }
    Ok(bt)
}

scanner_decoder!(
    /// Incremental PD0 decoder (see the module documentation).
    Pd0Decoder,
    Pd0Framer,
    Ensemble,
    MAX_BYTE_COUNT + 2
);

impl Pd0Decoder {
    /// A decoder with an empty buffer.
    pub fn new() -> Self {
        Self {
            inner: crate::scan::Scanner::new(Pd0Framer),
        }
    }
}

impl Default for Pd0Decoder {
    fn default() -> Self {
        Self::new()
    }
}

/// What [`encode_ensemble`] writes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnsembleSpec {
    /// Ensemble number (the low 24 bits are sent).
    pub ensemble_number: u32,
    /// Instrument clock (written to both the 2-digit and the Y2K clock).
    pub time: RtcTime,
    /// The frame the velocities are in; sets the fixed leader's `EX` byte.
    pub coordinates: Coordinates,
    /// Speed of sound the instrument assumed, m/s (variable leader bytes 14–15).
    pub speed_of_sound_mps: u16,
    /// The bottom track. Ranges are rounded to cm (a range that rounds to 0, or `None`, is
    /// sent as 0: no detection); velocities to mm/s (`None` is −32768).
    pub bottom_track: BottomTrack,
}

fn put_u16(out: &mut [u8], i: usize, v: u16) {
    if let Some(d) = out.get_mut(i..i + 2) {
        d.copy_from_slice(&v.to_le_bytes());
    }
}

/// Appends an ensemble: header, fixed leader (59 bytes), variable leader (65 bytes), bottom
/// track (85 bytes), checksum; 223 bytes in all.
pub fn encode_ensemble(out: &mut Vec<u8>, spec: &EnsembleSpec) {
    const N: usize = 3;
    const FIXED: usize = 6 + 2 * N;
    const VARIABLE: usize = FIXED + FIXED_LEADER_LEN;
    const BOTTOM: usize = VARIABLE + VARIABLE_LEADER_Y2K;
    const COUNT: usize = BOTTOM + BOTTOM_TRACK_ENCODED;
    let mut e = [0u8; COUNT];
    e[0] = 0x7F;
    e[1] = 0x7F;
    put_u16(&mut e, 2, COUNT as u16);
    e[5] = N as u8;
    put_u16(&mut e, 6, FIXED as u16);
    put_u16(&mut e, 8, VARIABLE as u16);
    put_u16(&mut e, 10, BOTTOM as u16);

    // Fixed leader: plausible configuration of a 4-beam, 600 kHz, 30° convex unit.
    let f = &mut e[FIXED..VARIABLE];
    put_u16(f, 0, id::FIXED_LEADER);
    f[2] = 51; // CPU firmware version
    f[3] = 0; // firmware revision
    put_u16(f, 4, 0x4A43); // system configuration: 600 kHz, convex, 30°, 4 beams, down
    f[6] = 0; // real data
    f[8] = 4; // number of beams
    f[9] = 0; // depth cells: no water profile
    put_u16(f, 10, 0); // pings per ensemble (water profile)
    put_u16(f, 12, 100); // depth cell length, cm
    f[25] = spec.coordinates.ex();
    f[58] = 30; // beam angle, degrees

    let v = &mut e[VARIABLE..BOTTOM];
    put_u16(v, 0, id::VARIABLE_LEADER);
    let number = spec.ensemble_number & 0x00FF_FFFF;
    put_u16(v, 2, (number & 0xFFFF) as u16);
    let t = spec.time;
    let yy = (t.year % 100) as u8;
    v[4..11].copy_from_slice(&[yy, t.month, t.day, t.hour, t.minute, t.second, t.hundredths]);
    v[11] = (number >> 16) as u8;
    put_u16(v, 14, spec.speed_of_sound_mps);
    v[57..65].copy_from_slice(&[
        (t.year / 100) as u8,
        yy,
        t.month,
        t.day,
        t.hour,
        t.minute,
        t.second,
        t.hundredths,
    ]);

    let b = &mut e[BOTTOM..COUNT];
    put_u16(b, 0, id::BOTTOM_TRACK);
    put_u16(b, 2, 1); // pings per ensemble (BP)
    let bt = &spec.bottom_track;
    for beam in 0..4 {
        let cm = bt.range_m[beam]
            .map(|r| (f64::from(r) * 100.0).round())
            .filter(|c| c.is_finite() && *c >= 0.0)
            .map_or(0, |c| c.min(f64::from(0x00FF_FFFF)) as u32);
        put_u16(b, 16 + 2 * beam, (cm & 0xFFFF) as u16);
        b[77 + beam] = (cm >> 16) as u8;
        let mm = bt.velocity_mps[beam].map_or(INVALID_VELOCITY, |v| {
            let mm = (f64::from(v) * 1000.0).round();
            if mm.is_finite() {
                mm.clamp(-32767.0, 32767.0) as i16
            } else {
                INVALID_VELOCITY
            }
        });
        b[24 + 2 * beam..26 + 2 * beam].copy_from_slice(&mm.to_le_bytes());
        b[32 + beam] = bt.correlation[beam];
        b[36 + beam] = bt.eval_amplitude[beam];
        b[40 + beam] = bt.percent_good[beam];
    }

    out.extend_from_slice(&e);
    out.extend_from_slice(&crate::checksum::sum16(&e).to_le_bytes());
}
