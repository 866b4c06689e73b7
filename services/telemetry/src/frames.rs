//! MAVLink frames in and out of datagrams, with MAVLink 2 message signing.

use mavlink::dialects::common::MavMessage;
use mavlink::{MAVLinkMessageRaw, MavHeader, MavlinkReader, MavlinkVersion, Message, SigningData};

/// One message of a datagram.
#[derive(Debug, Clone)]
pub struct Received {
    pub header: MavHeader,
    pub message: MavMessage,
    /// It carries a valid signature with the vehicle's key (and a fresh timestamp).
    pub signed: bool,
}

/// Every CRC-valid frame of `datagram`, and how many valid frames did not decode (a message
/// this dialect lacks).
pub fn decode(datagram: &[u8], signing: Option<&SigningData>) -> (Vec<Received>, u32) {
    let mut reader = MavlinkReader::new(datagram);
    let mut out = Vec::new();
    let mut undecodable = 0;
    while let Ok(raw) = reader.read_any_raw_message::<MavMessage>() {
        let (version, signed) = match &raw {
            MAVLinkMessageRaw::V1(_) => (MavlinkVersion::V1, false),
            MAVLinkMessageRaw::V2(v2) => (
                MavlinkVersion::V2,
                signing.is_some_and(|s| s.verify_signature(v2)),
            ),
        };
        match MavMessage::parse(version, raw.message_id(), raw.payload()) {
            Ok(message) => out.push(Received {
                header: MavHeader {
                    system_id: raw.system_id(),
                    component_id: raw.component_id(),
                    sequence: raw.sequence(),
                },
                message,
                signed,
            }),
            Err(_) => undecodable += 1,
        }
    }
    (out, undecodable)
}

/// `message` as a MAVLink 2 frame, signed when `signing` says so, appended to `buf`.
pub fn encode(
    buf: &mut Vec<u8>,
    header: MavHeader,
    message: &MavMessage,
    signing: Option<&SigningData>,
) -> bool {
    mavlink::write_v2_msg_signed(buf, header, message, signing).is_ok()
}

/// Cuts a serial byte stream into MAVLink frames: bytes in, whole frames out, a torn or
/// corrupt frame skipped a byte at a time until the next start marker.
#[derive(Debug, Default)]
pub struct StreamFramer {
    buffer: Vec<u8>,
    /// Bytes thrown away while looking for a frame.
    pub skipped: u64,
}

/// Longest MAVLink 2 frame: header 10 + payload 255 + CRC 2 + signature 13.
const MAX_FRAME: usize = 280;

impl StreamFramer {
    pub fn push(&mut self, bytes: &[u8]) {
        self.buffer.extend_from_slice(bytes);
        if self.buffer.len() > 16 * MAX_FRAME {
            let excess = self.buffer.len() - 16 * MAX_FRAME;
            self.buffer.drain(..excess);
            self.skipped += excess as u64;
        }
    }

    /// Every whole frame now in the buffer.
    pub fn frames(&mut self, signing: Option<&SigningData>) -> (Vec<Received>, u32) {
        let mut out = Vec::new();
        let mut undecodable = 0;
        loop {
            let Some(start) = self.buffer.iter().position(|&b| b == 0xFD || b == 0xFE) else {
                self.skipped += self.buffer.len() as u64;
                self.buffer.clear();
                break;
            };
            if start > 0 {
                self.buffer.drain(..start);
                self.skipped += start as u64;
            }
            let Some(length) = frame_length(&self.buffer) else {
                break; // the header is not all here yet
            };
            if self.buffer.len() < length {
                break;
            }
            let (frames, bad) = decode(&self.buffer[..length], signing);
            if frames.is_empty() && bad == 0 {
                // Not a frame at this marker: look for the next one.
                self.buffer.drain(..1);
                self.skipped += 1;
                continue;
            }
            undecodable += bad;
            out.extend(frames);
            self.buffer.drain(..length);
        }
        (out, undecodable)
    }
}

/// The whole length of the frame `bytes` starts with, once its header is there.
fn frame_length(bytes: &[u8]) -> Option<usize> {
    match bytes.first()? {
        0xFE => Some(6 + usize::from(*bytes.get(1)?) + 2),
        _ => {
            let payload = usize::from(*bytes.get(1)?);
            let signed = bytes.get(2)? & 0x01 != 0;
            Some(10 + payload + 2 + if signed { 13 } else { 0 })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::SigningConfig;
    use mavlink::dialects::common::*;

    fn heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())
    }

    fn header() -> MavHeader {
        MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 7,
        }
    }

    #[test]
    fn signed_frames_verify_with_the_key_only() {
        let key = [7u8; 32];
        let gcs = SigningData::from_config(SigningConfig::new(key, 1, true, false));
        let vehicle = SigningData::from_config(SigningConfig::new(key, 0, true, false));
        let stranger = SigningData::from_config(SigningConfig::new([9u8; 32], 1, true, false));

        let mut datagram = Vec::new();
        assert!(encode(&mut datagram, header(), &heartbeat(), Some(&gcs)));
        assert!(encode(&mut datagram, header(), &heartbeat(), None));
        assert!(encode(
            &mut datagram,
            header(),
            &heartbeat(),
            Some(&stranger)
        ));
        let (frames, undecodable) = decode(&datagram, Some(&vehicle));
        assert_eq!(undecodable, 0);
        let signed: Vec<bool> = frames.iter().map(|f| f.signed).collect();
        assert_eq!(signed, [true, false, false]);
        assert_eq!(frames[0].header.system_id, 255);
        assert_eq!(frames[0].header.sequence, 7);
        // The same signed frame again is a replay: its timestamp is not newer.
        let mut replay = Vec::new();
        encode(&mut replay, header(), &heartbeat(), Some(&gcs));
        let (first, _) = decode(&replay, Some(&vehicle));
        let (again, _) = decode(&replay, Some(&vehicle));
        assert!(first[0].signed && !again[0].signed);
        // Without a key nothing is signed, and every frame still decodes.
        let (frames, _) = decode(&datagram, None);
        assert_eq!(frames.len(), 3);
        assert!(frames.iter().all(|f| !f.signed));
    }

    #[test]
    fn a_byte_stream_in_pieces_yields_its_frames_and_skips_the_noise() {
        let key = [3u8; 32];
        let gcs = SigningData::from_config(SigningConfig::new(key, 1, true, false));
        let vehicle = SigningData::from_config(SigningConfig::new(key, 0, true, false));
        let mut stream = b"\xfe\x00noise".to_vec();
        for n in 0..5u8 {
            let mut h = header();
            h.sequence = n;
            encode(&mut stream, h, &heartbeat(), (n % 2 == 0).then_some(&gcs));
            if n == 2 {
                stream.extend_from_slice(&[0xfd, 0x09, 0x00]); // a torn frame
            }
        }
        let mut framer = StreamFramer::default();
        let mut got = Vec::new();
        for chunk in stream.chunks(7) {
            framer.push(chunk);
            got.extend(framer.frames(Some(&vehicle)).0);
        }
        let seqs: Vec<u8> = got.iter().map(|f| f.header.sequence).collect();
        assert_eq!(seqs, [0, 1, 2, 3, 4]);
        let signed: Vec<bool> = got.iter().map(|f| f.signed).collect();
        assert_eq!(signed, [true, false, true, false, true]);
        assert!(framer.skipped >= 7, "{}", framer.skipped);
    }

    #[test]
    fn corrupt_bytes_are_skipped_and_the_frames_around_them_kept() {
        let mut datagram = Vec::new();
        encode(&mut datagram, header(), &heartbeat(), None);
        let mut bad = Vec::new();
        encode(&mut bad, header(), &heartbeat(), None);
        let n = bad.len();
        bad[n - 3] ^= 0xff; // payload corrupted: the CRC fails
        datagram.extend_from_slice(&bad);
        datagram.extend_from_slice(b"garbage");
        encode(&mut datagram, header(), &heartbeat(), None);
        let (frames, _) = decode(&datagram, None);
        assert_eq!(frames.len(), 2);
    }
}
