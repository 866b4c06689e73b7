//! MAVLink frames in and out of datagrams, with MAVLink 2 message signing.

use crate::signing::{SignatureCheck, Verdict};
use mavlink::dialects::common::MavMessage;
use mavlink::{MAVLinkMessageRaw, MavHeader, MavlinkReader, MavlinkVersion, Message, SigningData};

/// One message of a datagram.
#[derive(Debug, Clone)]
pub struct Received {
    pub header: MavHeader,
    pub message: MavMessage,
    /// It carries a valid signature with the vehicle's key and a timestamp newer than its
    /// stream's last ([`crate::signing`]).
    pub signed: bool,
    /// What the signature check said (`Unsigned` when the link does not sign).
    pub verdict: Verdict,
}

/// Reads MAVLink frames out of the bytes a link delivers (datagrams, or pieces of a serial
/// stream): mavlink's own frame decoder, kept for the link's lifetime, so reading frames
/// allocates nothing. A torn or corrupt frame is skipped up to the next start marker; the bytes
/// of a frame torn at a datagram's end wait for more and fail their CRC with them.
pub struct FrameReader {
    reader: MavlinkReader<Feed>,
}

/// The bytes pushed into a [`FrameReader`] and not yet taken by its decoder.
struct Feed {
    bytes: Box<[u8]>,
    start: usize,
    end: usize,
}

impl std::io::Read for Feed {
    /// What is there, then `Ok(0)`: the decoder's "no more for now".
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = buf.len().min(self.end - self.start);
        buf[..n].copy_from_slice(&self.bytes[self.start..self.start + n]);
        self.start += n;
        Ok(n)
    }
}

/// The most bytes a [`FrameReader`] takes in one push (a whole datagram, or one serial read).
pub const FEED_BYTES: usize = 2048;

impl Default for FrameReader {
    fn default() -> Self {
        Self {
            reader: MavlinkReader::new(Feed {
                bytes: vec![0; FEED_BYTES].into_boxed_slice(),
                start: 0,
                end: 0,
            }),
        }
    }
}

impl FrameReader {
    /// Adds `bytes` behind what is waiting; returns how many did not fit (dropped). Take the
    /// frames ([`FrameReader::read_into`]) after each push so that a whole datagram fits: that
    /// hands the decoder everything pushed (its buffer, 16 KiB, always has room for it).
    #[must_use = "bytes that did not fit are dropped"]
    pub fn push(&mut self, bytes: &[u8]) -> usize {
        let feed = self.reader.get_mut();
        if feed.start == feed.end {
            (feed.start, feed.end) = (0, 0);
        }
        let n = bytes.len().min(feed.bytes.len() - feed.end);
        feed.bytes[feed.end..feed.end + n].copy_from_slice(&bytes[..n]);
        feed.end += n;
        bytes.len() - n
    }

    /// Appends every CRC-valid frame now complete to `out`, at most `max_frames` of them (the
    /// rest wait for the next call); returns how many valid frames did not decode (a message
    /// this dialect lacks). A V2 frame's `signed` tells whether it carries a valid signature
    /// with `signing`'s key and a new timestamp.
    pub fn read_into(
        &mut self,
        mut signing: Option<&mut SignatureCheck>,
        out: &mut Vec<Received>,
        max_frames: usize,
    ) -> u32 {
        let mut undecodable = 0;
        let mut taken = 0;
        while taken < max_frames
            && let Ok(raw) = self.reader.read_any_raw_message::<MavMessage>()
        {
            taken += 1;
            let (version, verdict) = match &raw {
                MAVLinkMessageRaw::V1(_) => (MavlinkVersion::V1, Verdict::Unsigned),
                MAVLinkMessageRaw::V2(v2) => (
                    MavlinkVersion::V2,
                    signing
                        .as_deref_mut()
                        .map_or(Verdict::Unsigned, |s| s.verify(v2)),
                ),
            };
            let signed = verdict == Verdict::Valid;
            match MavMessage::parse(version, raw.message_id(), raw.payload()) {
                Ok(message) => out.push(Received {
                    header: MavHeader {
                        system_id: raw.system_id(),
                        component_id: raw.component_id(),
                        sequence: raw.sequence(),
                    },
                    message,
                    signed,
                    verdict,
                }),
                Err(_) => undecodable += 1,
            }
        }
        undecodable
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::signing::ReplayState;
    use mavlink::SigningConfig;
    use mavlink::dialects::common::*;

    fn check(key: [u8; 32]) -> SignatureCheck {
        SignatureCheck::new(key, ReplayState::default(), 0.0, None)
    }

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

    /// The frames of `datagram` read by a reader of its own.
    fn decode(datagram: &[u8], signing: Option<&mut SignatureCheck>) -> (Vec<Received>, u32) {
        let mut reader = FrameReader::default();
        assert_eq!(reader.push(datagram), 0);
        let mut frames = Vec::new();
        let undecodable = reader.read_into(signing, &mut frames, usize::MAX);
        (frames, undecodable)
    }

    #[test]
    fn signed_frames_verify_with_the_key_only() {
        let key = [7u8; 32];
        let gcs = SigningData::from_config(SigningConfig::new(key, 1, true, false));
        let mut vehicle = check(key);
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
        let (frames, undecodable) = decode(&datagram, Some(&mut vehicle));
        assert_eq!(undecodable, 0);
        let signed: Vec<bool> = frames.iter().map(|f| f.signed).collect();
        assert_eq!(signed, [true, false, false]);
        let verdicts: Vec<Verdict> = frames.iter().map(|f| f.verdict).collect();
        assert_eq!(
            verdicts,
            [Verdict::Valid, Verdict::Unsigned, Verdict::BadSignature]
        );
        assert_eq!(frames[0].header.system_id, 255);
        assert_eq!(frames[0].header.sequence, 7);
        // The same signed frame again is a replay: its timestamp is not newer.
        let mut replay = Vec::new();
        encode(&mut replay, header(), &heartbeat(), Some(&gcs));
        let (first, _) = decode(&replay, Some(&mut vehicle));
        let (again, _) = decode(&replay, Some(&mut vehicle));
        assert!(first[0].signed && !again[0].signed);
        assert_eq!(again[0].verdict, Verdict::Replayed);
        // Without a key nothing is signed, and every frame still decodes.
        let (frames, _) = decode(&datagram, None);
        assert_eq!(frames.len(), 3);
        assert!(frames.iter().all(|f| !f.signed));
    }

    #[test]
    fn a_byte_stream_in_pieces_yields_its_frames_and_skips_the_noise() {
        let key = [3u8; 32];
        let gcs = SigningData::from_config(SigningConfig::new(key, 1, true, false));
        let mut vehicle = check(key);
        let mut stream = b"\xfe\x00noise".to_vec();
        for n in 0..5u8 {
            let mut h = header();
            h.sequence = n;
            encode(&mut stream, h, &heartbeat(), (n % 2 == 0).then_some(&gcs));
            if n == 2 {
                stream.extend_from_slice(&[0xfd, 0x09, 0x00]); // a torn frame
            }
        }
        let mut reader = FrameReader::default();
        let mut got = Vec::new();
        for chunk in stream.chunks(7) {
            assert_eq!(reader.push(chunk), 0);
            reader.read_into(Some(&mut vehicle), &mut got, usize::MAX);
        }
        let seqs: Vec<u8> = got.iter().map(|f| f.header.sequence).collect();
        assert_eq!(seqs, [0, 1, 2, 3, 4]);
        let signed: Vec<bool> = got.iter().map(|f| f.signed).collect();
        assert_eq!(signed, [true, false, true, false, true]);
    }

    #[test]
    fn a_frame_torn_at_a_datagrams_end_costs_none_of_the_next_datagrams_frames() {
        let mut first = Vec::new();
        encode(&mut first, header(), &heartbeat(), None);
        let mut torn = Vec::new();
        encode(&mut torn, header(), &heartbeat(), None);
        first.extend_from_slice(&torn[..torn.len() / 2]);
        let mut second = Vec::new();
        for n in 0..3u8 {
            let mut h = header();
            h.sequence = n;
            encode(&mut second, h, &heartbeat(), None);
        }
        let mut reader = FrameReader::default();
        let mut got = Vec::new();
        assert_eq!(reader.push(&first), 0);
        reader.read_into(None, &mut got, usize::MAX);
        assert_eq!(got.len(), 1);
        assert_eq!(reader.push(&second), 0);
        reader.read_into(None, &mut got, usize::MAX);
        let seqs: Vec<u8> = got.iter().map(|f| f.header.sequence).collect();
        assert_eq!(seqs, [7, 0, 1, 2]);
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

    #[test]
    fn a_push_larger_than_the_feed_keeps_what_fits_and_says_how_much_it_dropped() {
        let mut reader = FrameReader::default();
        let mut frame = Vec::new();
        encode(&mut frame, header(), &heartbeat(), None);
        let mut bytes = frame.clone();
        bytes.resize(FEED_BYTES + 100, 0);
        assert_eq!(reader.push(&bytes), 100);
        let mut got = Vec::new();
        reader.read_into(None, &mut got, usize::MAX);
        assert_eq!(got.len(), 1);
        // The next push starts clean.
        assert_eq!(reader.push(&frame), 0);
        reader.read_into(None, &mut got, usize::MAX);
        assert_eq!(got.len(), 2);
    }
}
