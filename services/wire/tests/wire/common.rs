//! The generic tests every protocol goes through, driven by a [`Proto`] description.

use auv_wire::{Decoded, Decoder, DecoderExt, Reject};
use proptest::prelude::*;
use std::fmt::Debug;

/// The frame type of a protocol's decoder.
pub type FrameOf<P> = <<P as Proto>::D as Decoder>::Frame;

/// What the generic tests need to know about one decoder.
pub trait Proto {
    /// The decoder under test.
    type D: DecoderExt + Default;

    /// At least two valid encoded frames, each of which decodes to exactly one frame.
    fn samples() -> Vec<Vec<u8>>;

    /// A start of frame whose length field is beyond the bound (or an overlong line); `None`
    /// for a protocol without a length (Keller).
    fn oversized() -> Option<Vec<u8>>;

    /// Frames with a correct checksum and an out-of-range, NaN or infinite value.
    fn out_of_range() -> Vec<Vec<u8>>;

    /// Whether `b` may appear in the garbage of the exact-equality property. Protocols with an
    /// 8-bit checksum (or none, like Keller's missing start marker) exclude the bytes that can
    /// start a frame: otherwise a candidate born in random garbage passes its checksum once in
    /// 256 tries and the property would test the collision rate rather than the decoder.
    fn garbage_ok(_b: u8) -> bool {
        true
    }

    /// Whether the checksum is hex text whose letters may be either case (a case flip of one
    /// of its digits is then not a corruption).
    fn case_insensitive_hex() -> bool {
        false
    }

    /// Random valid encoded frames.
    fn arb_frame() -> BoxedStrategy<Vec<u8>>;
}

/// Feeds `bytes` one at a time, then drains with `flush`.
pub fn decode_all<D: DecoderExt + Default>(bytes: &[u8]) -> Vec<Decoded<D::Frame>> {
    let mut d = D::default();
    let mut out = Vec::new();
    for &b in bytes {
        if let Some(r) = d.push(b) {
            out.push(r);
        }
    }
    while let Some(r) = d.flush() {
        out.push(r);
    }
    out
}

/// Feeds `bytes` in the given chunks through `feed`, then drains with `flush`.
pub fn decode_chunked<D: DecoderExt + Default>(
    bytes: &[u8],
    cuts: &[usize],
) -> Vec<Decoded<D::Frame>> {
    let mut d = D::default();
    let mut out = Vec::new();
    let mut start = 0;
    for &cut in cuts.iter().chain(std::iter::once(&bytes.len())) {
        let cut = cut.clamp(start, bytes.len());
        d.feed(&bytes[start..cut], |r| out.push(r));
        start = cut;
    }
    while let Some(r) = d.flush() {
        out.push(r);
    }
    out
}

/// The frames among the results.
pub fn frames<F>(results: Vec<Decoded<F>>) -> Vec<F> {
    results
        .into_iter()
        .filter_map(|r| match r {
            Decoded::Frame(f) => Some(f),
            Decoded::Rejected(_) => None,
        })
        .collect()
}

/// The one frame `bytes` decodes to (panics otherwise).
pub fn single<P: Proto>(bytes: &[u8]) -> FrameOf<P>
where
    FrameOf<P>: Debug,
{
    let mut r = decode_all::<P::D>(bytes);
    assert_eq!(
        r.len(),
        1,
        "expected one result from {bytes:02X?}, got {r:?}"
    );
    match r.remove(0) {
        Decoded::Frame(f) => f,
        other => panic!("expected a frame from {bytes:02X?}, got {other:?}"),
    }
}

pub fn splits_at_every_boundary<P: Proto>()
where
    FrameOf<P>: Debug + PartialEq + Copy,
{
    for bytes in P::samples() {
        let whole = single::<P>(&bytes);
        // One byte at a time (push), and through `feed` in one chunk.
        assert_eq!(frames(decode_all::<P::D>(&bytes)), vec![whole]);
        assert_eq!(
            decode_chunked::<P::D>(&bytes, &[]),
            vec![Decoded::Frame(whole)]
        );
        for cut in 0..=bytes.len() {
            let r = decode_chunked::<P::D>(&bytes, &[cut]);
            assert_eq!(r, vec![Decoded::Frame(whole)], "split at {cut}");
        }
        // Every byte its own chunk.
        let cuts: Vec<usize> = (1..bytes.len()).collect();
        assert_eq!(
            decode_chunked::<P::D>(&bytes, &cuts),
            vec![Decoded::Frame(whole)]
        );
    }
}

/// A deterministic pseudo-random byte stream (xorshift), filtered by `keep`.
pub fn garbage(seed: u64, n: usize, keep: fn(u8) -> bool) -> Vec<u8> {
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let b = (x >> 24) as u8;
        if keep(b) {
            out.push(b);
        }
    }
    out
}

pub fn found_among_garbage<P: Proto>()
where
    FrameOf<P>: Debug + PartialEq + Copy,
{
    let samples = P::samples();
    let expected: Vec<FrameOf<P>> = samples.iter().map(|s| single::<P>(s)).collect();
    for seed in 0..20u64 {
        let mut input = garbage(seed, 37, P::garbage_ok);
        let mut want = Vec::new();
        for (k, (bytes, frame)) in samples.iter().zip(&expected).enumerate() {
            input.extend_from_slice(bytes);
            input.extend(garbage(
                seed * 31 + k as u64,
                (seed as usize * 7) % 50,
                P::garbage_ok,
            ));
            want.push(*frame);
        }
        // And the frames back to back, with no garbage between them.
        for (bytes, frame) in samples.iter().zip(&expected) {
            input.extend_from_slice(bytes);
            want.push(*frame);
        }
        input.extend(garbage(seed + 1000, 23, P::garbage_ok));
        assert_eq!(frames(decode_all::<P::D>(&input)), want, "seed {seed}");
    }
}

pub fn corrupted_byte_is_not_a_frame<P: Proto>()
where
    FrameOf<P>: Debug + PartialEq + Copy,
{
    let samples = P::samples();
    let (a, b) = (&samples[0], &samples[1]);
    let (frame_a, frame_b) = (single::<P>(a), single::<P>(b));
    // Only the bytes the decoder needs for the frame: a trailing LF after the CR that ended
    // an ASCII line is not part of it (corrupting it leaves the frame intact).
    let mut d = P::D::default();
    let needed = a
        .iter()
        .position(|&byte| d.push(byte).is_some())
        .map_or(a.len(), |i| i + 1);
    for pos in 0..needed {
        for mask in [0x01u8, 0x20, 0x80, 0xFF] {
            if mask == 0x20
                && P::case_insensitive_hex()
                && a[pos].is_ascii_hexdigit()
                && a[pos].is_ascii_alphabetic()
            {
                continue;
            }
            let mut input = a.clone();
            input[pos] ^= mask;
            input.extend_from_slice(b);
            let results = decode_all::<P::D>(&input);
            let got = frames(results.clone());
            assert!(
                !got.contains(&frame_a) || frame_a == frame_b,
                "byte {pos} ^ {mask:#04x}: the corrupted frame was accepted: {results:?}"
            );
            assert_eq!(
                got,
                vec![frame_b],
                "byte {pos} ^ {mask:#04x}: expected only the good frame, got {results:?}"
            );
        }
    }
}

pub fn oversized_is_rejected<P: Proto>()
where
    FrameOf<P>: Debug + PartialEq + Copy,
{
    let Some(mut input) = P::oversized() else {
        return;
    };
    let sample = &P::samples()[0];
    let frame = single::<P>(sample);
    input.extend_from_slice(sample);
    let results = decode_all::<P::D>(&input);
    assert_eq!(
        results.first(),
        Some(&Decoded::Rejected(Reject::Framing)),
        "{results:?}"
    );
    assert_eq!(frames(results), vec![frame]);
}

pub fn out_of_range_is_rejected<P: Proto>()
where
    FrameOf<P>: Debug + PartialEq + Copy,
{
    let sample = &P::samples()[0];
    let frame = single::<P>(sample);
    for bad in P::out_of_range() {
        let mut input = bad.clone();
        input.extend_from_slice(sample);
        let results = decode_all::<P::D>(&input);
        assert_eq!(
            results,
            vec![Decoded::Rejected(Reject::Range), Decoded::Frame(frame)],
            "{:?}",
            String::from_utf8_lossy(&bad)
        );
    }
}

pub fn reset_forgets_a_partial_frame<P: Proto>()
where
    FrameOf<P>: Debug + PartialEq + Copy,
{
    let samples = P::samples();
    let frame = single::<P>(&samples[1]);
    let mut d = P::D::default();
    let half = &samples[0][..samples[0].len() / 2];
    for &b in half {
        assert!(d.push(b).is_none());
    }
    d.reset();
    let mut out = Vec::new();
    d.feed(&samples[1], |r| out.push(r));
    assert_eq!(out, vec![Decoded::Frame(frame)]);
}

/// Interleaves frames and garbage: `garbage[0] frame[0] garbage[1] frame[1] …`.
pub fn interleave(frames: &[Vec<u8>], garbage: &[Vec<u8>]) -> Vec<u8> {
    let mut out = Vec::new();
    for (i, f) in frames.iter().enumerate() {
        if let Some(g) = garbage.get(i) {
            out.extend_from_slice(g);
        }
        out.extend_from_slice(f);
    }
    if let Some(g) = garbage.get(frames.len()) {
        out.extend_from_slice(g);
    }
    out
}

/// The property: with garbage drawn from `P::garbage_ok`, the decoder yields exactly the
/// embedded frames, in order, however the input is chunked.
pub fn prop_embedded<P: Proto>(frames_in: &[Vec<u8>], garbage: &[Vec<u8>], cuts: &[usize])
where
    FrameOf<P>: Debug + PartialEq + Copy,
{
    let expected: Vec<FrameOf<P>> = frames_in.iter().map(|f| single::<P>(f)).collect();
    let input = interleave(frames_in, garbage);
    let one_by_one = decode_all::<P::D>(&input);
    assert_eq!(frames(one_by_one.clone()), expected);
    let mut cuts = cuts.to_vec();
    cuts.sort_unstable();
    assert_eq!(decode_chunked::<P::D>(&input, &cuts), one_by_one);
}

/// Garbage for the property.
pub fn arb_garbage<P: Proto + 'static>() -> impl Strategy<Value = Vec<u8>> {
    let allowed: Vec<u8> = (0..=255u8).filter(|&b| P::garbage_ok(b)).collect();
    prop::collection::vec(prop::sample::select(allowed), 0..60)
}

/// Instantiates the generic tests and properties for one protocol.
macro_rules! protocol_tests {
    ($module:ident, $proto:ty) => {
        mod $module {
            use super::*;
            use crate::common::{self, Proto};

            #[test]
            fn samples_split_at_every_boundary_give_one_identical_frame() {
                common::splits_at_every_boundary::<$proto>();
            }

            #[test]
            fn frames_among_garbage_are_all_found() {
                common::found_among_garbage::<$proto>();
            }

            #[test]
            fn a_corrupted_byte_is_never_a_frame_and_the_next_frame_decodes() {
                common::corrupted_byte_is_not_a_frame::<$proto>();
            }

            #[test]
            fn an_oversized_length_is_rejected_and_the_decoder_recovers() {
                common::oversized_is_rejected::<$proto>();
            }

            #[test]
            fn out_of_range_nan_and_inf_are_range_rejections() {
                common::out_of_range_is_rejected::<$proto>();
            }

            #[test]
            fn reset_forgets_a_partial_frame() {
                common::reset_forgets_a_partial_frame::<$proto>();
            }

            // 256 cases by default; `PROPTEST_CASES` overrides.
            proptest! {
                #[test]
                fn arbitrary_bytes_never_panic(
                    bytes in prop::collection::vec(any::<u8>(), 0..3000),
                    cuts in prop::collection::vec(0usize..3000, 0..8),
                ) {
                    let mut cuts = cuts;
                    cuts.sort_unstable();
                    let _ = common::decode_chunked::<<$proto as Proto>::D>(&bytes, &cuts);
                }

                #[test]
                fn arbitrary_bytes_around_frames_never_panic(
                    frames in prop::collection::vec(<$proto>::arb_frame(), 1..4),
                    garbage in prop::collection::vec(prop::collection::vec(any::<u8>(), 0..80), 0..5),
                ) {
                    let input = common::interleave(&frames, &garbage);
                    let _ = common::decode_all::<<$proto as Proto>::D>(&input);
                }

                #[test]
                fn embedded_frames_are_found_and_nothing_else(
                    frames in prop::collection::vec(<$proto>::arb_frame(), 1..5),
                    garbage in prop::collection::vec(common::arb_garbage::<$proto>(), 0..6),
                    cuts in prop::collection::vec(0usize..4000, 0..6),
                ) {
                    common::prop_embedded::<$proto>(&frames, &garbage, &cuts);
                }
            }
        }
    };
}

pub(crate) use protocol_tests;
