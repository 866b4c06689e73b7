//! Independent reference decoders, one per protocol, written from the specifications in
//! `../shared/reference/wire-protocols.md` and `docs/protocols.md` without `auv-wire`: the
//! emulators' frames must pass these as well as the wire crate's decoders.
//!
//! Each scanner returns the frames whose checksum is right and counts the candidates whose
//! checksum is wrong; it resynchronises one byte after a bad candidate.

#![allow(dead_code)]

/// The checksums, from their definitions: one CRC in the Rocksoft model (width, polynomial,
/// initial value, reflection; no final XOR in any of these), unlike `auv-wire`'s one function
/// per CRC.
pub mod sums {
    /// A `width`-bit CRC over `data`, one bit at a time, most significant bit first; a reflected
    /// CRC reverses each input byte and the result.
    fn crc(width: u32, poly: u32, init: u32, reflected: bool, data: &[u8]) -> u32 {
        let top = 1u32 << (width - 1);
        let mask = if width == 32 {
            u32::MAX
        } else {
            (1 << width) - 1
        };
        let mut crc = init;
        for &byte in data {
            let byte = if reflected { byte.reverse_bits() } else { byte };
            for bit in (0..8).rev() {
                let feed = (u32::from(byte) >> bit) & 1 != 0;
                let high = crc & top != 0;
                crc = (crc << 1) & mask;
                if feed != high {
                    crc ^= poly;
                }
            }
        }
        if reflected {
            crc.reverse_bits() >> (32 - width)
        } else {
            crc
        }
    }

    /// CRC-8 (polynomial 0x07, init 0).
    pub fn crc8_07(data: &[u8]) -> u8 {
        crc(8, 0x07, 0, false, data) as u8
    }

    /// CRC-16/MODBUS (polynomial 0x8005, init 0xFFFF, reflected).
    pub fn crc16_modbus(data: &[u8]) -> u16 {
        crc(16, 0x8005, 0xFFFF, true, data) as u16
    }

    /// CRC-16/CCITT-FALSE (polynomial 0x1021, init 0xFFFF).
    pub fn crc16_ccitt_false(data: &[u8]) -> u16 {
        crc(16, 0x1021, 0xFFFF, false, data) as u16
    }

    pub fn sum(data: &[u8]) -> u32 {
        data.iter().map(|&b| u32::from(b)).sum()
    }
}

/// Scan results: good frames and the count of bad candidates.
#[derive(Debug)]
pub struct Scan<F> {
    pub frames: Vec<F>,
    pub bad: usize,
}

impl<F> Default for Scan<F> {
    fn default() -> Self {
        Self {
            frames: Vec::new(),
            bad: 0,
        }
    }
}

fn be_f32(b: &[u8]) -> f32 {
    f32::from_be_bytes([b[0], b[1], b[2], b[3]])
}

fn le_u16(b: &[u8]) -> u16 {
    u16::from_le_bytes([b[0], b[1]])
}

fn le_i16(b: &[u8]) -> i16 {
    i16::from_le_bytes([b[0], b[1]])
}

// ------------------------------------------------------------------------------- Xsens MTi

/// One Xbus message.
#[derive(Debug, Clone, PartialEq)]
pub struct XbusMessage {
    pub mid: u8,
    pub payload: Vec<u8>,
}

/// `FA FF MID LEN [EXT] DATA CS`, the sum of FF..CS ≡ 0 (mod 256).
pub fn xbus(bytes: &[u8]) -> Scan<XbusMessage> {
    let mut scan = Scan::default();
    let mut i = 0;
    while i + 5 <= bytes.len() {
        if bytes[i] != 0xFA || bytes[i + 1] != 0xFF {
            i += 1;
            continue;
        }
        let (header, len) = if bytes[i + 3] == 0xFF {
            if i + 6 > bytes.len() {
                break;
            }
            (
                6,
                usize::from(u16::from_be_bytes([bytes[i + 4], bytes[i + 5]])),
            )
        } else {
            (4, usize::from(bytes[i + 3]))
        };
        let total = header + len + 1;
        if i + total > bytes.len() {
            break;
        }
        let frame = &bytes[i..i + total];
        if sums::sum(&frame[1..]).is_multiple_of(256) {
            scan.frames.push(XbusMessage {
                mid: frame[2],
                payload: frame[header..total - 1].to_vec(),
            });
            i += total;
        } else {
            scan.bad += 1;
            i += 1;
        }
    }
    scan
}

/// The MTData2 items, `[id u16 BE][size u8][data]…`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MtItems {
    pub counter: Option<u16>,
    pub time_fine: Option<u32>,
    pub quaternion: Option<(u16, [f32; 4])>,
    pub euler: Option<(u16, [f32; 3])>,
    pub acceleration: Option<[f32; 3]>,
    pub rate_of_turn: Option<[f32; 3]>,
    pub magnetic: Option<[f32; 3]>,
    pub status: Option<u32>,
    pub ids: Vec<u16>,
}

pub fn mtdata2(payload: &[u8]) -> Option<MtItems> {
    let mut items = MtItems::default();
    let mut p = payload;
    while !p.is_empty() {
        if p.len() < 3 {
            return None;
        }
        let id = u16::from_be_bytes([p[0], p[1]]);
        let size = usize::from(p[2]);
        let data = p.get(3..3 + size)?;
        items.ids.push(id);
        let v3 = || [be_f32(&data[0..]), be_f32(&data[4..]), be_f32(&data[8..])];
        match id & 0xFFF0 {
            0x1020 => items.counter = Some(u16::from_be_bytes([data[0], data[1]])),
            0x1060 => items.time_fine = Some(u32::from_be_bytes(data.try_into().ok()?)),
            0x2010 => {
                items.quaternion = Some((
                    id,
                    [
                        be_f32(&data[0..]),
                        be_f32(&data[4..]),
                        be_f32(&data[8..]),
                        be_f32(&data[12..]),
                    ],
                ))
            }
            0x2030 => items.euler = Some((id, v3())),
            0x4020 => items.acceleration = Some(v3()),
            0x8020 => items.rate_of_turn = Some(v3()),
            0xC020 => items.magnetic = Some(v3()),
            0xE020 => items.status = Some(u32::from_be_bytes(data.try_into().ok()?)),
            _ => {}
        }
        p = &p[3 + size..];
    }
    Some(items)
}

/// An Xbus frame, for requests the test sends.
pub fn xbus_frame(mid: u8, payload: &[u8]) -> Vec<u8> {
    let mut f = vec![0xFA, 0xFF, mid, payload.len() as u8];
    f.extend_from_slice(payload);
    let sum = sums::sum(&f[1..]);
    f.push(((256 - sum % 256) % 256) as u8);
    f
}

// ------------------------------------------------------------------------------- NMEA 0183

/// One sentence: its address and fields (without `$`, checksum and line end).
#[derive(Debug, Clone, PartialEq)]
pub struct Sentence {
    pub address: String,
    pub fields: Vec<String>,
}

/// `$…*HH\r\n`, HH = XOR of the bytes between `$` and `*`.
pub fn nmea(bytes: &[u8]) -> Scan<Sentence> {
    let mut scan = Scan::default();
    for line in bytes.split(|&b| b == b'\n') {
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        let Some(start) = line.iter().position(|&b| b == b'$') else {
            if !line.is_empty() {
                scan.bad += 1;
            }
            continue;
        };
        let line = &line[start..];
        let ok = (|| {
            let star = line.iter().rposition(|&b| b == b'*')?;
            let hex = std::str::from_utf8(line.get(star + 1..star + 3)?).ok()?;
            let sent = u8::from_str_radix(hex, 16).ok()?;
            let body = &line[1..star];
            let xor = body.iter().fold(0u8, |a, &b| a ^ b);
            if xor != sent || star + 3 != line.len() {
                return None;
            }
            let text = std::str::from_utf8(body).ok()?;
            let mut parts = text.split(',');
            let address = parts.next()?.to_owned();
            Some(Sentence {
                address,
                fields: parts.map(str::to_owned).collect(),
            })
        })();
        match ok {
            Some(s) => scan.frames.push(s),
            None => scan.bad += 1,
        }
    }
    scan
}

/// `ddmm.mmmm` + hemisphere to signed degrees.
pub fn nmea_angle(value: &str, hemisphere: &str, degree_digits: usize) -> Option<f64> {
    let deg: f64 = value.get(..degree_digits)?.parse().ok()?;
    let min: f64 = value.get(degree_digits..)?.parse().ok()?;
    let v = deg + min / 60.0;
    Some(if hemisphere == "S" || hemisphere == "W" {
        -v
    } else {
        v
    })
}

// ------------------------------------------------------------------------------- PD0

/// What the test reads of an ensemble.
#[derive(Debug, Clone, PartialEq)]
pub struct Pd0 {
    pub ids: Vec<u16>,
    pub beams: u8,
    pub ex: u8,
    pub ensemble: u32,
    pub bt_range_cm: [u32; 4],
    pub bt_velocity_mmps: [i16; 4],
    pub bt_percent_good: [u8; 4],
}

/// `7F 7F`, byte count u16 LE, spare, n, offsets…; checksum u16 LE = sum of the byte count's
/// bytes, mod 65536.
pub fn pd0(bytes: &[u8]) -> Scan<Pd0> {
    let mut scan = Scan::default();
    let mut i = 0;
    while i + 6 <= bytes.len() {
        if bytes[i] != 0x7F || bytes[i + 1] != 0x7F {
            i += 1;
            continue;
        }
        let count = usize::from(le_u16(&bytes[i + 2..]));
        if count < 6 || i + count + 2 > bytes.len() {
            if i + count + 2 > bytes.len() && count < 4096 {
                break;
            }
            scan.bad += 1;
            i += 1;
            continue;
        }
        let e = &bytes[i..i + count + 2];
        if sums::sum(&e[..count]) % 65536 != u32::from(le_u16(&e[count..])) {
            scan.bad += 1;
            i += 1;
            continue;
        }
        let n = usize::from(e[5]);
        let offsets: Vec<usize> = (0..n)
            .map(|k| usize::from(le_u16(&e[6 + 2 * k..])))
            .collect();
        let mut out = Pd0 {
            ids: offsets.iter().map(|&o| le_u16(&e[o..])).collect(),
            beams: 0,
            ex: 0,
            ensemble: 0,
            bt_range_cm: [0; 4],
            bt_velocity_mmps: [0; 4],
            bt_percent_good: [0; 4],
        };
        for (&o, &id) in offsets.iter().zip(&out.ids.clone()) {
            match id {
                0x0000 => {
                    out.beams = e[o + 8];
                    out.ex = e[o + 25];
                }
                0x0080 => {
                    out.ensemble = u32::from(le_u16(&e[o + 2..])) | u32::from(e[o + 11]) << 16
                }
                0x0600 => {
                    for b in 0..4 {
                        out.bt_range_cm[b] = u32::from(le_u16(&e[o + 16 + 2 * b..]))
                            | u32::from(e[o + 77 + b]) << 16;
                        out.bt_velocity_mmps[b] = le_i16(&e[o + 24 + 2 * b..]);
                        out.bt_percent_good[b] = e[o + 40 + b];
                    }
                }
                _ => {}
            }
        }
        scan.frames.push(out);
        i += count + 2;
    }
    scan
}

// ------------------------------------------------------------------------------- A50

/// `w…*xx`, xx = CRC-8 (poly 0x07) of every byte before `*`, lower-case hex.
pub fn a50(bytes: &[u8]) -> Scan<Vec<String>> {
    let mut scan = Scan::default();
    for line in bytes.split(|&b| b == b'\n') {
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        if line.is_empty() {
            continue;
        }
        let ok = (|| {
            let star = line.iter().rposition(|&b| b == b'*')?;
            let sent =
                u8::from_str_radix(std::str::from_utf8(line.get(star + 1..)?).ok()?, 16).ok()?;
            if line[0] != b'w' || sums::crc8_07(&line[..star]) != sent {
                return None;
            }
            let text = std::str::from_utf8(&line[..star]).ok()?;
            Some(text.split(',').map(str::to_owned).collect::<Vec<_>>())
        })();
        match ok {
            Some(f) => scan.frames.push(f),
            None => scan.bad += 1,
        }
    }
    scan
}

// ------------------------------------------------------------------------------- Keller

/// A reply: address, function (0x80 set for an exception), data bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct KellerReply {
    pub address: u8,
    pub function: u8,
    pub data: Vec<u8>,
}

impl KellerReply {
    pub fn value(&self) -> f32 {
        be_f32(&self.data)
    }
}

/// Replies as a driver that knows their lengths reads them: 48 → 10 bytes, 73 → 9, exception
/// → 5; CRC-16/MODBUS of the rest, high byte first.
pub fn keller_replies(bytes: &[u8]) -> Scan<KellerReply> {
    let mut scan = Scan::default();
    let mut i = 0;
    while i + 2 <= bytes.len() {
        let function = bytes[i + 1];
        let len = match function {
            48 => 10,
            73 => 9,
            f if f & 0x80 != 0 => 5,
            _ => {
                i += 1;
                continue;
            }
        };
        if i + len > bytes.len() {
            break;
        }
        let f = &bytes[i..i + len];
        let crc = u16::from_be_bytes([f[len - 2], f[len - 1]]);
        if sums::crc16_modbus(&f[..len - 2]) == crc {
            scan.frames.push(KellerReply {
                address: f[0],
                function,
                data: f[2..len - 2].to_vec(),
            });
            i += len;
        } else {
            scan.bad += 1;
            i += 1;
        }
    }
    scan
}

/// A request with its CRC, high byte first.
pub fn keller_request(body: &[u8]) -> Vec<u8> {
    let mut f = body.to_vec();
    f.extend_from_slice(&sums::crc16_modbus(body).to_be_bytes());
    f
}

// ------------------------------------------------------------------------------- Ping

/// A Ping protocol message.
#[derive(Debug, Clone, PartialEq)]
pub struct PingMessage {
    pub id: u16,
    pub src: u8,
    pub dst: u8,
    pub payload: Vec<u8>,
}

/// `B R`, payload length u16 LE, id u16 LE, src, dst, payload, checksum u16 LE = sum of all
/// bytes before it.
pub fn ping(bytes: &[u8]) -> Scan<PingMessage> {
    let mut scan = Scan::default();
    let mut i = 0;
    while i + 10 <= bytes.len() {
        if bytes[i] != b'B' || bytes[i + 1] != b'R' {
            i += 1;
            continue;
        }
        let plen = usize::from(le_u16(&bytes[i + 2..]));
        let total = 8 + plen + 2;
        if i + total > bytes.len() {
            break;
        }
        let f = &bytes[i..i + total];
        if sums::sum(&f[..total - 2]) % 65536 == u32::from(le_u16(&f[total - 2..])) {
            scan.frames.push(PingMessage {
                id: le_u16(&f[4..]),
                src: f[6],
                dst: f[7],
                payload: f[8..8 + plen].to_vec(),
            });
            i += total;
        } else {
            scan.bad += 1;
            i += 1;
        }
    }
    scan
}

/// A Ping frame for requests the test sends.
pub fn ping_frame(id: u16, src: u8, dst: u8, payload: &[u8]) -> Vec<u8> {
    let mut f = vec![b'B', b'R'];
    f.extend_from_slice(&(payload.len() as u16).to_le_bytes());
    f.extend_from_slice(&id.to_le_bytes());
    f.extend_from_slice(&[src, dst]);
    f.extend_from_slice(payload);
    let sum = (sums::sum(&f) % 65536) as u16;
    f.extend_from_slice(&sum.to_le_bytes());
    f
}

/// device_data (2300): settings and samples.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceData {
    pub mode: u8,
    pub gain: u8,
    pub angle: u16,
    pub transmit_duration: u16,
    pub sample_period: u16,
    pub transmit_frequency: u16,
    pub number_of_samples: u16,
    pub data: Vec<u8>,
}

pub fn device_data(payload: &[u8]) -> Option<DeviceData> {
    // mode u8, gain u8, angle, transmit_duration, sample_period, transmit_frequency,
    // number_of_samples (u16 each), then the data with its u16 length.
    let data_len = usize::from(le_u16(payload.get(12..14)?));
    Some(DeviceData {
        mode: payload[0],
        gain: payload[1],
        angle: le_u16(&payload[2..]),
        transmit_duration: le_u16(&payload[4..]),
        sample_period: le_u16(&payload[6..]),
        transmit_frequency: le_u16(&payload[8..]),
        number_of_samples: le_u16(&payload[10..]),
        data: payload.get(14..14 + data_len)?.to_vec(),
    })
}

/// A transducer (2601) request payload.
pub fn transducer_payload(
    angle: u16,
    transmit_duration_us: u16,
    sample_period: u16,
    samples: u16,
) -> Vec<u8> {
    let mut p = vec![1u8, 1];
    for v in [angle, transmit_duration_us, sample_period, 750, samples] {
        p.extend_from_slice(&v.to_le_bytes());
    }
    p.extend_from_slice(&[1, 0]);
    p
}

// ------------------------------------------------------------------------------- Dynamixel

/// A status packet.
#[derive(Debug, Clone, PartialEq)]
pub struct DxlStatus {
    pub id: u8,
    pub error: u8,
    pub params: Vec<u8>,
}

/// `FF FF id len error params… cs`, cs = !(id + len + error + params).
pub fn dynamixel(bytes: &[u8]) -> Scan<DxlStatus> {
    let mut scan = Scan::default();
    let mut i = 0;
    while i + 6 <= bytes.len() {
        if bytes[i] != 0xFF || bytes[i + 1] != 0xFF || bytes[i + 2] == 0xFF {
            i += 1;
            continue;
        }
        let len = usize::from(bytes[i + 3]);
        let total = 4 + len;
        if len < 2 || i + total > bytes.len() {
            if i + total > bytes.len() {
                break;
            }
            i += 1;
            continue;
        }
        let f = &bytes[i..i + total];
        if !(sums::sum(&f[2..total - 1]) as u8) == f[total - 1] {
            scan.frames.push(DxlStatus {
                id: f[2],
                error: f[4],
                params: f[5..total - 1].to_vec(),
            });
            i += total;
        } else {
            scan.bad += 1;
            i += 1;
        }
    }
    scan
}

/// An instruction packet.
pub fn dxl_instruction(id: u8, instruction: u8, params: &[u8]) -> Vec<u8> {
    let mut f = vec![0xFF, 0xFF, id, (params.len() + 2) as u8, instruction];
    f.extend_from_slice(params);
    f.push(!(sums::sum(&f[2..]) as u8));
    f
}

// ------------------------------------------------------------------------------- auvbus

/// One auvbus frame: id and payload.
#[derive(Debug, Clone, PartialEq)]
pub struct AuvbusFrame {
    pub id: u8,
    pub payload: Vec<u8>,
}

impl AuvbusFrame {
    pub fn f32_at(&self, i: usize) -> f32 {
        f32::from_le_bytes(self.payload[i..i + 4].try_into().unwrap())
    }

    pub fn u16_at(&self, i: usize) -> u16 {
        le_u16(&self.payload[i..])
    }
}

/// `A5 5A LEN ID PAYLOAD CRC(lo, hi)`, CRC-16/CCITT-FALSE over LEN, ID, PAYLOAD.
pub fn auvbus(bytes: &[u8]) -> Scan<AuvbusFrame> {
    let mut scan = Scan::default();
    let mut i = 0;
    while i + 6 <= bytes.len() {
        if bytes[i] != 0xA5 || bytes[i + 1] != 0x5A {
            i += 1;
            continue;
        }
        let len = usize::from(bytes[i + 2]);
        let total = 4 + len + 2;
        if len > 64 {
            scan.bad += 1;
            i += 1;
            continue;
        }
        if i + total > bytes.len() {
            break;
        }
        let f = &bytes[i..i + total];
        if sums::crc16_ccitt_false(&f[2..total - 2]) == le_u16(&f[total - 2..]) {
            scan.frames.push(AuvbusFrame {
                id: f[3],
                payload: f[4..4 + len].to_vec(),
            });
            i += total;
        } else {
            scan.bad += 1;
            i += 1;
        }
    }
    scan
}

/// An auvbus frame for commands the test sends.
pub fn auvbus_frame(id: u8, payload: &[u8]) -> Vec<u8> {
    let mut f = vec![0xA5, 0x5A, payload.len() as u8, id];
    f.extend_from_slice(payload);
    let crc = sums::crc16_ccitt_false(&f[2..]);
    f.extend_from_slice(&crc.to_le_bytes());
    f
}

/// A thruster command (0x10): thrust N, seq.
pub fn thruster_command(thrust_n: f32, seq: u16) -> Vec<u8> {
    let mut p = thrust_n.to_le_bytes().to_vec();
    p.extend_from_slice(&seq.to_le_bytes());
    auvbus_frame(0x10, &p)
}

/// A hull command (0x30): actions, seq.
pub fn hull_command(actions: u8, seq: u16) -> Vec<u8> {
    let mut p = vec![actions];
    p.extend_from_slice(&seq.to_le_bytes());
    auvbus_frame(0x30, &p)
}

/// A mass-shifter command (0x20): mode, force N, seq.
pub fn shifter_command(mode: u8, force_n: f32, seq: u16) -> Vec<u8> {
    let mut p = vec![mode];
    p.extend_from_slice(&force_n.to_le_bytes());
    p.extend_from_slice(&seq.to_le_bytes());
    auvbus_frame(0x20, &p)
}
