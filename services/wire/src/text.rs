//! Helpers shared by the ASCII protocols (NMEA 0183, Water Linked DVL-A50).

use crate::Reject;
use core::fmt::Write;

/// `core::fmt::Write` into a `Vec<u8>` (never fails).
pub(crate) struct VecWriter<'a>(pub(crate) &'a mut Vec<u8>);

impl Write for VecWriter<'_> {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        self.0.extend_from_slice(s.as_bytes());
        Ok(())
    }
}

/// Writes formatted text into `out`.
pub(crate) fn write_fmt(out: &mut Vec<u8>, args: core::fmt::Arguments<'_>) {
    // Writing into a Vec cannot fail; a `Display` impl that errors would only truncate.
    let _ = VecWriter(out).write_fmt(args);
}

/// The value of an ASCII hex digit, either case.
pub(crate) fn hex_value(c: u8) -> Option<u8> {
    match c {
        b'0'..=b'9' => Some(c - b'0'),
        b'a'..=b'f' => Some(c - b'a' + 10),
        b'A'..=b'F' => Some(c - b'A' + 10),
        _ => None,
    }
}

/// Two hex digits as a byte.
pub(crate) fn hex_byte(hi: u8, lo: u8) -> Option<u8> {
    Some(hex_value(hi)? << 4 | hex_value(lo)?)
}

/// How an ASCII protocol frames its lines: printable text from a start marker to CR or LF,
/// ending in a `*HH` checksum.
pub(crate) struct LineRules {
    /// The index the scan for the end starts from (after the start marker).
    pub(crate) scan_from: usize,
    /// How many bytes the scan looks at.
    pub(crate) scan_len: usize,
    /// A buffer this long with no end in it holds an overlong line.
    pub(crate) too_long: usize,
    /// A byte that starts a new line: seen before the end, the line was cut short.
    pub(crate) restart: Option<u8>,
    /// The `*` may stand no earlier than this index.
    pub(crate) min_star: usize,
}

/// A whole line whose checksum digits are well formed (not yet compared).
pub(crate) struct CheckedLine<'a> {
    /// The line without its CR or LF.
    pub(crate) text: &'a [u8],
    /// The index of the `*`.
    pub(crate) star: usize,
    /// The checksum the line carries.
    pub(crate) sent: u8,
}

/// Finds the line at the start of `buf` under `rules`: the line, or what the scanner does
/// instead (wait for more bytes, or drop a byte as [`Reject::Framing`]).
pub(crate) fn checked_line<'a, F>(
    buf: &'a [u8],
    rules: &LineRules,
) -> Result<CheckedLine<'a>, crate::scan::Step<F>> {
    use crate::scan::Step;
    let mut end = None;
    for (i, &c) in buf
        .iter()
        .enumerate()
        .skip(rules.scan_from)
        .take(rules.scan_len)
    {
        match c {
            b'\r' | b'\n' => {
                end = Some(i);
                break;
            }
            c if Some(c) == rules.restart => return Err(Step::Bad(Reject::Framing)),
            0x20..=0x7E => {}
            _ => return Err(Step::Bad(Reject::Framing)),
        }
    }
    let Some(end) = end else {
        return Err(if buf.len() >= rules.too_long {
            Step::Bad(Reject::Framing)
        } else {
            Step::NeedMore
        });
    };
    let text = &buf[..end];
    // The checksum is the last three characters: `* H H`.
    let star = end
        .checked_sub(3)
        .filter(|&star| star >= rules.min_star && text[star] == b'*')
        .ok_or(Step::Bad(Reject::Framing))?;
    let sent = hex_byte(text[star + 1], text[star + 2]).ok_or(Step::Bad(Reject::Framing))?;
    Ok(CheckedLine { text, star, sent })
}

/// Parses a decimal number (`f64::from_str` syntax). Empty is `None`; text that is not a
/// number is [`Reject::Framing`]; NaN or an infinity (spelled out, or by overflow) is
/// [`Reject::Range`].
pub(crate) fn opt_f64(field: &[u8]) -> Result<Option<f64>, Reject> {
    if field.is_empty() {
        return Ok(None);
    }
    let s = core::str::from_utf8(field).map_err(|_| Reject::Framing)?;
    let v: f64 = s.parse().map_err(|_| Reject::Framing)?;
    if !v.is_finite() {
        return Err(Reject::Range);
    }
    Ok(Some(v))
}

/// Like [`opt_f64`], but the field must be present.
pub(crate) fn req_f64(field: &[u8]) -> Result<f64, Reject> {
    opt_f64(field)?.ok_or(Reject::Framing)
}

/// Parses an unsigned decimal integer of digits only. Empty is `None`.
pub(crate) fn opt_u64(field: &[u8]) -> Result<Option<u64>, Reject> {
    if field.is_empty() {
        return Ok(None);
    }
    if field.len() > 19 || !field.iter().all(u8::is_ascii_digit) {
        return Err(Reject::Framing);
    }
    let mut v = 0u64;
    for &c in field {
        v = v * 10 + u64::from(c - b'0');
    }
    Ok(Some(v))
}

/// Like [`opt_u64`], but the field must be present.
pub(crate) fn req_u64(field: &[u8]) -> Result<u64, Reject> {
    opt_u64(field)?.ok_or(Reject::Framing)
}

/// `value` rounded to `decimals` places as a scaled integer, if it fits in an i64.
pub(crate) fn scaled(value: f64, decimals: u8) -> Option<i64> {
    let scale = 10f64.powi(i32::from(decimals));
    let v = (value * scale).round();
    if v.is_finite() && v.abs() < 9.0e15 {
        Some(v as i64)
    } else {
        None
    }
}

/// Formats `value` with `decimals` places, zero-padded to at least `width` characters, the
/// way C's `%0*.*f` does. Non-finite values are written as `nan`, `inf` or `-inf`, so that a
/// test can put them on the wire.
pub(crate) fn write_fixed(out: &mut Vec<u8>, value: f64, width: u8, decimals: u8) {
    if value.is_finite() {
        write_fmt(
            out,
            format_args!(
                "{:0w$.d$}",
                value,
                w = usize::from(width),
                d = usize::from(decimals)
            ),
        );
    } else if value.is_nan() {
        out.extend_from_slice(b"nan");
    } else if value > 0.0 {
        out.extend_from_slice(b"inf");
    } else {
        out.extend_from_slice(b"-inf");
    }
}
