//! NMEA 0183 sentences from a GNSS receiver: GGA, RMC and VTG from any talker.
//!
//! # Frame
//!
//! ```text
//! $ <address: talker(2) + type(3)> , field , field … * HH CR LF
//! ```
//!
//! `HH` is the XOR of every byte between `$` and `*`, two hex digits (upper case on the wire;
//! lower case is accepted). NMEA limits a sentence to 82 characters including `$` and CR LF;
//! this decoder accepts up to [`MAX_SENTENCE_LEN`] = 96, because some receivers exceed 82 with
//! high-precision fields. A sentence ends at CR or LF (a lone LF or CR is accepted).
//!
//! # Supported
//!
//! - GGA, RMC, VTG from any talker (`GP`, `GN`, `GL`, `GA`, `GB`, …); empty fields (no fix) are
//!   `None`; the NMEA 2.3 mode field (RMC, VTG) and the NMEA 4.1 navigational status (RMC) are
//!   read when present; extra trailing fields are ignored.
//! - Any other well-formed sentence with a correct checksum is [`Sentence::Other`].
//! - Encoders for GGA, RMC and VTG, with the number formatting chosen by [`NmeaFormat`]
//!   ([`NmeaFormat::REFERENCE`] reproduces the classic example sentences byte for byte).
//!
//! # Not supported
//!
//! Sentences without a checksum (rejected as [`Reject::Framing`]), the pre-NMEA-2 VTG without
//! unit letters ([`Reject::Framing`]), `!` encapsulation (AIS), proprietary field layouts
//! (`$P…` sentences are `Other`).
//!
//! # Units
//!
//! Latitude and longitude in signed decimal degrees (north and east positive), time of day in
//! seconds since midnight UTC, speeds in knots as sent (with `speed_mps()` helpers), courses in
//! degrees true, altitude and geoid separation in metres.

use crate::scan::{Framer, Step, scanner_decoder};
use crate::text::{CheckedLine, LineRules, checked_line, opt_f64, opt_u64, write_fixed, write_fmt};
use crate::{Decoded, Reject};

/// Longest sentence accepted, including `$` and CR LF (NMEA says 82; we are lenient).
pub const MAX_SENTENCE_LEN: usize = 96;
/// Longest sentence text before the line ending.
const MAX_TEXT: usize = MAX_SENTENCE_LEN - 2;

/// `$`, printable text (a `$` in it starts the next sentence), `*HH`, CR or LF.
const LINE: LineRules = LineRules {
    scan_from: 1,
    scan_len: MAX_TEXT,
    too_long: MAX_TEXT + 1,
    restart: Some(b'$'),
    min_star: 1,
};
/// Metres per second in one knot.
pub const MPS_PER_KNOT: f64 = 1852.0 / 3600.0;
/// Longest address (talker + sentence type) kept in [`Address`].
pub const MAX_ADDRESS_LEN: usize = 16;
/// Most fields looked at in one sentence (GGA has 14).
const MAX_FIELDS: usize = 24;

/// The two-letter talker identifier (`GP`, `GN`, …).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Talker(pub [u8; 2]);

impl Talker {
    /// GPS.
    pub const GP: Talker = Talker(*b"GP");
    /// Multi-constellation GNSS.
    pub const GN: Talker = Talker(*b"GN");

    /// The talker as text.
    pub fn as_str(&self) -> &str {
        core::str::from_utf8(&self.0).unwrap_or("??")
    }
}

/// A sentence address (talker and type, or a proprietary `P…` name) as received.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Address {
    bytes: [u8; MAX_ADDRESS_LEN],
    len: u8,
}

impl Address {
    /// Builds an address from its bytes; `None` if longer than [`MAX_ADDRESS_LEN`].
    pub fn new(bytes: &[u8]) -> Option<Self> {
        let mut a = Address {
            bytes: [0; MAX_ADDRESS_LEN],
            len: u8::try_from(bytes.len()).ok()?,
        };
        a.bytes.get_mut(..bytes.len())?.copy_from_slice(bytes);
        Some(a)
    }

    /// The address bytes.
    pub fn as_bytes(&self) -> &[u8] {
        &self.bytes[..usize::from(self.len).min(MAX_ADDRESS_LEN)]
    }

    /// The address as text (always ASCII alphanumerics).
    pub fn as_str(&self) -> &str {
        core::str::from_utf8(self.as_bytes()).unwrap_or("")
    }
}

/// GGA: global positioning system fix data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gga {
    /// Who sent it.
    pub talker: Talker,
    /// UTC time of the fix, seconds since midnight.
    pub time_s: Option<f64>,
    /// Latitude, decimal degrees, north positive.
    pub latitude_deg: Option<f64>,
    /// Longitude, decimal degrees, east positive.
    pub longitude_deg: Option<f64>,
    /// Fix quality: 0 invalid (also when the field is empty), 1 GPS, 2 DGPS, 3 PPS, 4 RTK,
    /// 5 float RTK, 6 dead reckoning, 7 manual, 8 simulation.
    pub fix_quality: u8,
    /// Satellites in use.
    pub satellites: Option<u8>,
    /// Horizontal dilution of precision (dimensionless).
    pub hdop: Option<f64>,
    /// Antenna altitude above mean sea level, m.
    pub altitude_m: Option<f64>,
    /// Geoid separation (geoid above the WGS-84 ellipsoid), m.
    pub geoid_separation_m: Option<f64>,
    /// Age of the differential corrections, s.
    pub dgps_age_s: Option<f64>,
    /// Differential reference station id (0..=1023).
    pub dgps_station: Option<u16>,
}

/// A UTC date as RMC sends it (two-digit year).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct NmeaDate {
    /// Day of month, 1..=31.
    pub day: u8,
    /// Month, 1..=12.
    pub month: u8,
    /// Year modulo 100, as sent.
    pub year_yy: u8,
}

/// RMC: recommended minimum specific GNSS data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rmc {
    /// Who sent it.
    pub talker: Talker,
    /// UTC time of the fix, seconds since midnight.
    pub time_s: Option<f64>,
    /// Status `A` (true) or `V` (void, false; also when empty).
    pub valid: bool,
    /// Latitude, decimal degrees, north positive.
    pub latitude_deg: Option<f64>,
    /// Longitude, decimal degrees, east positive.
    pub longitude_deg: Option<f64>,
    /// Speed over ground, knots.
    pub speed_knots: Option<f64>,
    /// Course over ground, degrees true.
    pub course_true_deg: Option<f64>,
    /// UTC date.
    pub date: Option<NmeaDate>,
    /// Magnetic variation, degrees, east positive (a `W` variation is negative).
    pub magnetic_variation_deg: Option<f64>,
    /// NMEA 2.3 mode indicator (`A` autonomous, `D` differential, `E` estimated, `N` not
    /// valid, …), if the field is present and not empty.
    pub mode: Option<u8>,
    /// NMEA 4.1 navigational status (`S` safe, `C` caution, `U` unsafe, `V` not valid), if
    /// present and not empty.
    pub nav_status: Option<u8>,
}

impl Rmc {
    /// Speed over ground in m/s.
    pub fn speed_mps(&self) -> Option<f64> {
        self.speed_knots.map(|k| k * MPS_PER_KNOT)
    }
}

/// VTG: course over ground and ground speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vtg {
    /// Who sent it.
    pub talker: Talker,
    /// Course over ground, degrees true.
    pub course_true_deg: Option<f64>,
    /// Course over ground, degrees magnetic.
    pub course_magnetic_deg: Option<f64>,
    /// Speed over ground, knots.
    pub speed_knots: Option<f64>,
    /// Speed over ground, km/h.
    pub speed_kmh: Option<f64>,
    /// NMEA 2.3 mode indicator, if present and not empty.
    pub mode: Option<u8>,
}

impl Vtg {
    /// Speed over ground in m/s, from the knots field, else from the km/h field.
    pub fn speed_mps(&self) -> Option<f64> {
        self.speed_knots
            .map(|k| k * MPS_PER_KNOT)
            .or(self.speed_kmh.map(|k| k / 3.6))
    }
}

/// One decoded sentence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sentence {
    /// A GGA sentence.
    Gga(Gga),
    /// An RMC sentence.
    Rmc(Rmc),
    /// A VTG sentence.
    Vtg(Vtg),
    /// A sentence with a correct checksum that this module does not parse.
    Other(Address),
}

/// The NMEA framer.
#[derive(Debug, Clone, Copy, Default)]
struct NmeaFramer;

impl Framer for NmeaFramer {
    type Frame = Sentence;

    fn is_start(&self, byte: u8) -> bool {
        byte == b'$'
    }

    fn step(&self, buf: &[u8]) -> Step<Sentence> {
        let CheckedLine { text, star, sent } = match checked_line(buf, &LINE) {
            Ok(line) => line,
            Err(step) => return step,
        };
        let body = &text[1..star];
        if crate::checksum::xor8(body) != sent {
            return Step::Bad(Reject::Checksum);
        }
        let result = match parse_body(body) {
            Ok(s) => Decoded::Frame(s),
            Err(r) => Decoded::Rejected(r),
        };
        Step::Done(text.len() + 1, result)
    }
}

scanner_decoder!(
    /// Incremental NMEA 0183 decoder (see the module documentation).
    NmeaDecoder,
    NmeaFramer,
    Sentence,
    MAX_SENTENCE_LEN
);

impl NmeaDecoder {
    /// A decoder with an empty buffer.
    pub fn new() -> Self {
        Self {
            inner: crate::scan::Scanner::new(NmeaFramer),
        }
    }
}

impl Default for NmeaDecoder {
    fn default() -> Self {
        Self::new()
    }
}

/// The comma-separated fields after the address, with empty fields for missing ones.
struct Fields<'a> {
    items: [&'a [u8]; MAX_FIELDS],
}

impl<'a> Fields<'a> {
    fn get(&self, i: usize) -> &'a [u8] {
        self.items.get(i).copied().unwrap_or(&[])
    }
}

fn parse_body(body: &[u8]) -> Result<Sentence, Reject> {
    let mut parts = body.split(|&c| c == b',');
    let address = parts.next().unwrap_or(&[]);
    if address.is_empty()
        || address.len() > MAX_ADDRESS_LEN
        || !address.iter().all(u8::is_ascii_alphanumeric)
    {
        return Err(Reject::Framing);
    }
    let mut fields = Fields {
        items: [&[]; MAX_FIELDS],
    };
    for (slot, part) in fields.items.iter_mut().zip(parts) {
        *slot = part;
    }
    let other = || {
        Address::new(address)
            .map(Sentence::Other)
            .ok_or(Reject::Framing)
    };
    if address.len() != 5 || address[0] == b'P' {
        return other();
    }
    let talker = Talker([address[0], address[1]]);
    match &address[2..] {
        b"GGA" => parse_gga(talker, &fields).map(Sentence::Gga),
        b"RMC" => parse_rmc(talker, &fields).map(Sentence::Rmc),
        b"VTG" => parse_vtg(talker, &fields).map(Sentence::Vtg),
        _ => other(),
    }
}

fn two_digits(b: &[u8]) -> Option<u32> {
    match b {
        [h @ b'0'..=b'9', l @ b'0'..=b'9'] => Some(u32::from(h - b'0') * 10 + u32::from(l - b'0')),
        _ => None,
    }
}

/// Whether `b` is empty, `.`, or `.` followed by digits.
fn is_fraction(b: &[u8]) -> bool {
    match b {
        [] => true,
        [b'.', digits @ ..] => digits.iter().all(u8::is_ascii_digit),
        _ => false,
    }
}

/// Parses validated decimal text (digits, at most one `.`), correctly rounded.
fn decimal(b: &[u8]) -> Result<f64, Reject> {
    let b = b.strip_suffix(b".").unwrap_or(b);
    core::str::from_utf8(b)
        .ok()
        .and_then(|s| s.parse().ok())
        .ok_or(Reject::Framing)
}

fn parse_time(f: &[u8]) -> Result<Option<f64>, Reject> {
    if f.is_empty() {
        return Ok(None);
    }
    let (Some(h), Some(m), Some(_)) = (
        f.get(0..2).and_then(two_digits),
        f.get(2..4).and_then(two_digits),
        f.get(4..6).and_then(two_digits),
    ) else {
        return Err(Reject::Framing);
    };
    if !is_fraction(&f[6..]) {
        return Err(Reject::Framing);
    }
    let s = decimal(&f[4..])?;
    // 60 s allows a leap second.
    if h > 23 || m > 59 || s >= 61.0 {
        return Err(Reject::Range);
    }
    Ok(Some(f64::from(h * 3600 + m * 60) + s))
}

/// `ddmm.mmmm` / `dddmm.mmmm` with its hemisphere letter.
fn parse_angle(
    value: &[u8],
    hemi: &[u8],
    pos: u8,
    neg: u8,
    max: f64,
) -> Result<Option<f64>, Reject> {
    if value.is_empty() {
        return Ok(None);
    }
    let dot = value.iter().position(|&c| c == b'.').unwrap_or(value.len());
    let int = &value[..dot];
    if int.len() < 3 || !int.iter().all(u8::is_ascii_digit) || !is_fraction(&value[dot..]) {
        return Err(Reject::Framing);
    }
    let split = int.len() - 2;
    let mut deg = 0.0;
    for &d in &int[..split] {
        deg = deg * 10.0 + f64::from(d - b'0');
    }
    let minutes = decimal(&value[split..])?;
    if minutes >= 60.0 {
        return Err(Reject::Range);
    }
    let v = deg + minutes / 60.0;
    if v > max {
        return Err(Reject::Range);
    }
    match hemi {
        [c] if *c == pos => Ok(Some(v)),
        [c] if *c == neg => Ok(Some(-v)),
        _ => Err(Reject::Framing),
    }
}

fn check_range(v: Option<f64>, lo: f64, hi: f64) -> Result<Option<f64>, Reject> {
    match v {
        Some(x) if !(lo..=hi).contains(&x) => Err(Reject::Range),
        _ => Ok(v),
    }
}

fn unit(f: &[u8], letter: u8) -> Result<(), Reject> {
    match f {
        [] => Ok(()),
        [c] if *c == letter => Ok(()),
        _ => Err(Reject::Framing),
    }
}

fn opt_letter(f: &[u8]) -> Result<Option<u8>, Reject> {
    match f {
        [] => Ok(None),
        [c] if c.is_ascii_uppercase() => Ok(Some(*c)),
        _ => Err(Reject::Framing),
    }
}

fn parse_gga(talker: Talker, f: &Fields<'_>) -> Result<Gga, Reject> {
    let fix_quality = match opt_u64(f.get(5))? {
        None => 0,
        Some(q) if q <= 8 => q as u8,
        Some(_) => return Err(Reject::Range),
    };
    let satellites = match opt_u64(f.get(6))? {
        None => None,
        Some(n) => Some(u8::try_from(n).map_err(|_| Reject::Range)?),
    };
    unit(f.get(9), b'M')?;
    unit(f.get(11), b'M')?;
    let dgps_station = match opt_u64(f.get(13))? {
        None => None,
        Some(n) if n <= 1023 => Some(n as u16),
        Some(_) => return Err(Reject::Range),
    };
    Ok(Gga {
        talker,
        time_s: parse_time(f.get(0))?,
        latitude_deg: parse_angle(f.get(1), f.get(2), b'N', b'S', 90.0)?,
        longitude_deg: parse_angle(f.get(3), f.get(4), b'E', b'W', 180.0)?,
        fix_quality,
        satellites,
        hdop: check_range(opt_f64(f.get(7))?, 0.0, 100.0)?,
        altitude_m: check_range(opt_f64(f.get(8))?, -1.0e4, 1.0e5)?,
        geoid_separation_m: check_range(opt_f64(f.get(10))?, -200.0, 200.0)?,
        dgps_age_s: check_range(opt_f64(f.get(12))?, 0.0, 1.0e6)?,
        dgps_station,
    })
}

fn parse_date(f: &[u8]) -> Result<Option<NmeaDate>, Reject> {
    if f.is_empty() {
        return Ok(None);
    }
    let (Some(d), Some(m), Some(y), 6) = (
        f.get(0..2).and_then(two_digits),
        f.get(2..4).and_then(two_digits),
        f.get(4..6).and_then(two_digits),
        f.len(),
    ) else {
        return Err(Reject::Framing);
    };
    if !(1..=31).contains(&d) || !(1..=12).contains(&m) {
        return Err(Reject::Range);
    }
    Ok(Some(NmeaDate {
        day: d as u8,
        month: m as u8,
        year_yy: y as u8,
    }))
}

fn parse_rmc(talker: Talker, f: &Fields<'_>) -> Result<Rmc, Reject> {
    let valid = match f.get(1) {
        b"A" => true,
        b"V" | b"" => false,
        _ => return Err(Reject::Framing),
    };
    let variation = check_range(opt_f64(f.get(9))?, 0.0, 180.0)?;
    let magnetic_variation_deg = match (variation, f.get(10)) {
        (None, _) => None,
        (Some(v), b"E") => Some(v),
        (Some(v), b"W") => Some(-v),
        (Some(_), _) => return Err(Reject::Framing),
    };
    Ok(Rmc {
        talker,
        time_s: parse_time(f.get(0))?,
        valid,
        latitude_deg: parse_angle(f.get(2), f.get(3), b'N', b'S', 90.0)?,
        longitude_deg: parse_angle(f.get(4), f.get(5), b'E', b'W', 180.0)?,
        speed_knots: check_range(opt_f64(f.get(6))?, 0.0, 2000.0)?,
        course_true_deg: check_range(opt_f64(f.get(7))?, 0.0, 360.0)?,
        date: parse_date(f.get(8))?,
        magnetic_variation_deg,
        mode: opt_letter(f.get(11))?,
        nav_status: opt_letter(f.get(12))?,
    })
}

fn parse_vtg(talker: Talker, f: &Fields<'_>) -> Result<Vtg, Reject> {
    unit(f.get(1), b'T')?;
    unit(f.get(3), b'M')?;
    unit(f.get(5), b'N')?;
    unit(f.get(7), b'K')?;
    Ok(Vtg {
        talker,
        course_true_deg: check_range(opt_f64(f.get(0))?, 0.0, 360.0)?,
        course_magnetic_deg: check_range(opt_f64(f.get(2))?, 0.0, 360.0)?,
        speed_knots: check_range(opt_f64(f.get(4))?, 0.0, 2000.0)?,
        speed_kmh: check_range(opt_f64(f.get(6))?, 0.0, 4000.0)?,
        mode: opt_letter(f.get(8))?,
    })
}

/// Most decimals the encoders write for times and angles (more are clamped to this).
pub const MAX_DECIMALS: u8 = 9;

/// How an encoder writes numbers (NMEA leaves the number of decimals to the sender).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct NmeaFormat {
    /// Decimals of the seconds in `hhmmss.ss` (at most [`MAX_DECIMALS`]).
    pub time_decimals: u8,
    /// Decimals of the minutes in `ddmm.mmm` (at most [`MAX_DECIMALS`]).
    pub minute_decimals: u8,
    /// Zero-padded width of speeds, courses and the magnetic variation (`022.4` is 5).
    pub speed_width: u8,
    /// Decimals of speeds, courses and the magnetic variation.
    pub speed_decimals: u8,
    /// Decimals of the HDOP.
    pub dop_decimals: u8,
    /// Decimals of the altitude, geoid separation and correction age.
    pub altitude_decimals: u8,
}

impl NmeaFormat {
    /// The style of the classic examples (`123519`, `4807.038`, `022.4`, `0.9`, `545.4`).
    pub const REFERENCE: NmeaFormat = NmeaFormat {
        time_decimals: 0,
        minute_decimals: 3,
        speed_width: 5,
        speed_decimals: 1,
        dop_decimals: 1,
        altitude_decimals: 1,
    };
    /// A typical modern receiver (`123519.00`, `4807.03812`, `022.41`, `0.92`, `545.42`):
    /// 1e-5 minutes is about 2 cm of latitude.
    pub const PRECISE: NmeaFormat = NmeaFormat {
        time_decimals: 2,
        minute_decimals: 5,
        speed_width: 5,
        speed_decimals: 2,
        dop_decimals: 2,
        altitude_decimals: 2,
    };
}

impl Default for NmeaFormat {
    fn default() -> Self {
        Self::REFERENCE
    }
}

/// Starts a sentence: `$`, talker, type.
fn begin(out: &mut Vec<u8>, talker: Talker, kind: &[u8]) -> usize {
    let start = out.len();
    out.push(b'$');
    out.extend_from_slice(&talker.0);
    out.extend_from_slice(kind);
    start
}

/// Ends a sentence begun at `start`: `*HH` CR LF.
fn finish(out: &mut Vec<u8>, start: usize) {
    let cs = crate::checksum::xor8(out.get(start + 1..).unwrap_or(&[]));
    write_fmt(out, format_args!("*{cs:02X}\r\n"));
}

fn write_time(out: &mut Vec<u8>, time_s: Option<f64>, decimals: u8) {
    let decimals = decimals.min(MAX_DECIMALS);
    out.push(b',');
    let Some(t) = time_s else { return };
    let Some(total) = crate::text::scaled(t, decimals) else {
        write_fixed(out, t, 0, decimals);
        return;
    };
    let unit = 10i64.pow(u32::from(decimals));
    let (secs, frac) = (total.div_euclid(unit), total.rem_euclid(unit));
    let (h, m, s) = (secs / 3600, secs / 60 % 60, secs % 60);
    write_fmt(out, format_args!("{h:02}{m:02}{s:02}"));
    if decimals > 0 {
        write_fmt(out, format_args!(".{frac:0w$}", w = usize::from(decimals)));
    }
}

fn write_angle(
    out: &mut Vec<u8>,
    v: Option<f64>,
    deg_width: usize,
    pos: u8,
    neg: u8,
    decimals: u8,
) {
    let decimals = decimals.min(MAX_DECIMALS);
    out.push(b',');
    let Some(v) = v else {
        out.push(b',');
        return;
    };
    match crate::text::scaled(v.abs() * 60.0, decimals) {
        Some(total) => {
            let unit = 10i64.pow(u32::from(decimals));
            let per_deg = 60 * unit;
            let (deg, rem) = (total / per_deg, total % per_deg);
            let (min, frac) = (rem / unit, rem % unit);
            write_fmt(out, format_args!("{deg:0deg_width$}{min:02}"));
            if decimals > 0 {
                write_fmt(out, format_args!(".{frac:0w$}", w = usize::from(decimals)));
            }
        }
        None => write_fixed(out, v, 0, decimals),
    }
    out.push(b',');
    out.push(if v < 0.0 { neg } else { pos });
}

fn write_opt(out: &mut Vec<u8>, v: Option<f64>, width: u8, decimals: u8) {
    out.push(b',');
    if let Some(v) = v {
        write_fixed(out, v, width, decimals);
    }
}

fn write_opt_unit(out: &mut Vec<u8>, v: Option<f64>, decimals: u8, unit: u8) {
    write_opt(out, v, 0, decimals);
    out.push(b',');
    if v.is_some() {
        out.push(unit);
    }
}

fn write_letter(out: &mut Vec<u8>, c: Option<u8>) {
    out.push(b',');
    if let Some(c) = c {
        out.push(c);
    }
}

/// Appends a GGA sentence (with CR LF) to `out`.
pub fn encode_gga(out: &mut Vec<u8>, gga: &Gga, format: &NmeaFormat) {
    let start = begin(out, gga.talker, b"GGA");
    write_time(out, gga.time_s, format.time_decimals);
    write_angle(out, gga.latitude_deg, 2, b'N', b'S', format.minute_decimals);
    write_angle(
        out,
        gga.longitude_deg,
        3,
        b'E',
        b'W',
        format.minute_decimals,
    );
    write_fmt(out, format_args!(",{}", gga.fix_quality));
    out.push(b',');
    if let Some(n) = gga.satellites {
        write_fmt(out, format_args!("{n:02}"));
    }
    write_opt(out, gga.hdop, 0, format.dop_decimals);
    write_opt_unit(out, gga.altitude_m, format.altitude_decimals, b'M');
    write_opt_unit(out, gga.geoid_separation_m, format.altitude_decimals, b'M');
    write_opt(out, gga.dgps_age_s, 0, format.altitude_decimals);
    out.push(b',');
    if let Some(id) = gga.dgps_station {
        write_fmt(out, format_args!("{id:04}"));
    }
    finish(out, start);
}

/// Appends an RMC sentence (with CR LF) to `out`. The mode field is written only when `mode`
/// is set, the navigational status only when both are set.
pub fn encode_rmc(out: &mut Vec<u8>, rmc: &Rmc, format: &NmeaFormat) {
    let start = begin(out, rmc.talker, b"RMC");
    write_time(out, rmc.time_s, format.time_decimals);
    out.extend_from_slice(if rmc.valid { b",A" } else { b",V" });
    write_angle(out, rmc.latitude_deg, 2, b'N', b'S', format.minute_decimals);
    write_angle(
        out,
        rmc.longitude_deg,
        3,
        b'E',
        b'W',
        format.minute_decimals,
    );
    write_opt(
        out,
        rmc.speed_knots,
        format.speed_width,
        format.speed_decimals,
    );
    write_opt(
        out,
        rmc.course_true_deg,
        format.speed_width,
        format.speed_decimals,
    );
    out.push(b',');
    if let Some(d) = rmc.date {
        write_fmt(
            out,
            format_args!("{:02}{:02}{:02}", d.day, d.month, d.year_yy),
        );
    }
    let variation = rmc.magnetic_variation_deg;
    write_opt(
        out,
        variation.map(f64::abs),
        format.speed_width,
        format.speed_decimals,
    );
    out.push(b',');
    if let Some(v) = variation {
        out.push(if v < 0.0 { b'W' } else { b'E' });
    }
    if rmc.mode.is_some() {
        write_letter(out, rmc.mode);
        if rmc.nav_status.is_some() {
            write_letter(out, rmc.nav_status);
        }
    }
    finish(out, start);
}

/// Appends a VTG sentence (with CR LF) to `out`. The mode field is written only when set.
pub fn encode_vtg(out: &mut Vec<u8>, vtg: &Vtg, format: &NmeaFormat) {
    let start = begin(out, vtg.talker, b"VTG");
    let (w, d) = (format.speed_width, format.speed_decimals);
    for (v, unit) in [
        (vtg.course_true_deg, b'T'),
        (vtg.course_magnetic_deg, b'M'),
        (vtg.speed_knots, b'N'),
        (vtg.speed_kmh, b'K'),
    ] {
        write_opt(out, v, w, d);
        out.push(b',');
        out.push(unit);
    }
    if vtg.mode.is_some() {
        write_letter(out, vtg.mode);
    }
    finish(out, start);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::DecoderExt;

    fn decode(s: &[u8]) -> Vec<Decoded<Sentence>> {
        let mut d = NmeaDecoder::new();
        let mut v = Vec::new();
        d.feed(s, |r| v.push(r));
        while let Some(r) = d.flush() {
            v.push(r);
        }
        v
    }

    #[test]
    fn no_fix_gga_has_empty_fields() {
        let r = decode(b"$GPGGA,,,,,,0,00,99.99,,,,,,*48\r\n");
        let [Decoded::Frame(Sentence::Gga(g))] = r.as_slice() else {
            panic!("{r:?}")
        };
        assert_eq!(g.time_s, None);
        assert_eq!(g.latitude_deg, None);
        assert_eq!(g.fix_quality, 0);
        assert_eq!(g.satellites, Some(0));
    }

    #[test]
    fn rmc_with_mode_and_nav_status() {
        let mut out = Vec::new();
        let rmc = Rmc {
            talker: Talker::GN,
            time_s: Some(1.5),
            valid: true,
            latitude_deg: Some(-33.5),
            longitude_deg: Some(-70.25),
            speed_knots: Some(0.0),
            course_true_deg: None,
            date: Some(NmeaDate {
                day: 1,
                month: 2,
                year_yy: 25,
            }),
            magnetic_variation_deg: None,
            mode: Some(b'D'),
            nav_status: Some(b'S'),
        };
        encode_rmc(&mut out, &rmc, &NmeaFormat::PRECISE);
        assert_eq!(decode(&out), vec![Decoded::Frame(Sentence::Rmc(rmc))]);
    }

    #[test]
    fn minutes_rounding_carries_into_degrees() {
        let mut out = Vec::new();
        let mut gga = Gga {
            talker: Talker::GP,
            time_s: Some(86399.9999),
            latitude_deg: Some(10.999_999_999),
            longitude_deg: Some(-0.000_000_1),
            fix_quality: 1,
            satellites: None,
            hdop: None,
            altitude_m: None,
            geoid_separation_m: None,
            dgps_age_s: None,
            dgps_station: None,
        };
        encode_gga(&mut out, &gga, &NmeaFormat::REFERENCE);
        let text = core::str::from_utf8(&out).unwrap();
        assert!(
            text.starts_with("$GPGGA,240000,1100.000,N,00000.000,W,1,,,,,,,,*"),
            "{text}"
        );
        gga.time_s = Some(0.0);
        out.clear();
        encode_gga(&mut out, &gga, &NmeaFormat::REFERENCE);
        assert!(matches!(
            decode(&out).as_slice(),
            [Decoded::Frame(Sentence::Gga(_))]
        ));
    }
}
