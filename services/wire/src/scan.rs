//! The resynchronising scanner every decoder of this crate is built on.
//!
//! A protocol supplies a [`Framer`]: which bytes may start a frame, and what a buffer that
//! starts at such a byte is (need more bytes, not a frame here, a bad candidate, or a complete
//! frame of so many bytes). The [`Scanner`] keeps the bytes of the current candidate in a
//! fixed array, drops leading bytes that cannot start a frame, and after a bad candidate drops
//! only its first byte and scans the rest again, so a frame hidden inside it is still found.
//!
//! A framer's verdict on a buffer other than "need more" must depend only on the bytes it
//! looked at (a prefix of the buffer): feeding more bytes must not change it. That makes the
//! results independent of how the input is chunked and of when `poll` is called.

use crate::{Decoded, Reject};

/// A framer's verdict on a buffer whose first byte is a possible start byte.
pub(crate) enum Step<F> {
    /// The buffer is a valid prefix of a frame: wait for more bytes.
    NeedMore,
    /// No frame starts here (e.g. the second marker byte is wrong): drop one byte silently.
    Skip,
    /// A candidate that cannot be a frame (impossible length, overlong, checksum): drop one
    /// byte, report why.
    Bad(Reject),
    /// A complete frame of this many bytes whose checksum passed: consume it, return this.
    Done(usize, Decoded<F>),
}

/// What a protocol tells the scanner.
pub(crate) trait Framer {
    /// What a complete frame decodes to.
    type Frame;

    /// Whether a frame may start with this byte.
    fn is_start(&self, byte: u8) -> bool;

    /// Judges `buf`, whose first byte satisfies [`Framer::is_start`].
    fn step(&self, buf: &[u8]) -> Step<Self::Frame>;
}

/// A fixed-capacity buffer of at most `N` bytes (one maximal frame) and the scan over it.
#[derive(Debug, Clone)]
pub(crate) struct Scanner<P, const N: usize> {
    pub(crate) framer: P,
    buf: [u8; N],
    len: usize,
}

impl<P: Framer, const N: usize> Scanner<P, N> {
    pub(crate) fn new(framer: P) -> Self {
        Self {
            framer,
            buf: [0; N],
            len: 0,
        }
    }

    pub(crate) fn reset(&mut self) {
        self.len = 0;
    }

    fn drop_front(&mut self, n: usize) {
        let n = n.min(self.len);
        self.buf.copy_within(n..self.len, 0);
        self.len -= n;
    }

    pub(crate) fn push(&mut self, byte: u8) -> Option<Decoded<P::Frame>> {
        // The scan keeps `len < N` between calls (a framer reports a candidate that would not
        // fit as `Bad`); should a framer fail to, the oldest byte goes rather than a panic.
        if self.len >= N {
            self.drop_front(1);
        }
        if let Some(slot) = self.buf.get_mut(self.len) {
            *slot = byte;
            self.len += 1;
        }
        self.poll()
    }

    pub(crate) fn poll(&mut self) -> Option<Decoded<P::Frame>> {
        loop {
            let framer = &self.framer;
            let start = self.buf[..self.len]
                .iter()
                .position(|&b| framer.is_start(b));
            match start {
                None => {
                    self.len = 0;
                    return None;
                }
                Some(i) => self.drop_front(i),
            }
            match self.framer.step(&self.buf[..self.len]) {
                Step::NeedMore => {
                    if self.len >= N {
                        // A framer that keeps asking for more than fits: treat as overlong.
                        self.drop_front(1);
                        return Some(Decoded::Rejected(Reject::Framing));
                    }
                    return None;
                }
                Step::Skip => self.drop_front(1),
                Step::Bad(reject) => {
                    self.drop_front(1);
                    return Some(Decoded::Rejected(reject));
                }
                Step::Done(n, result) => {
                    self.drop_front(n.max(1));
                    return Some(result);
                }
            }
        }
    }

    pub(crate) fn flush(&mut self) -> Option<Decoded<P::Frame>> {
        if let Some(result) = self.poll() {
            return Some(result);
        }
        if self.len > 0 {
            self.drop_front(1);
            return Some(Decoded::Rejected(Reject::Framing));
        }
        None
    }
}

/// Declares a public decoder type wrapping a [`Scanner`], with its [`crate::Decoder`] and
/// [`crate::DecoderExt`] implementations.
macro_rules! scanner_decoder {
    ($(#[$meta:meta])* $name:ident, $framer:ty, $frame:ty, $cap:expr) => {
        $(#[$meta])*
        #[derive(Debug, Clone)]
        pub struct $name {
            inner: $crate::scan::Scanner<$framer, { $cap }>,
        }

        impl $crate::Decoder for $name {
            type Frame = $frame;

            fn push(&mut self, byte: u8) -> Option<$crate::Decoded<$frame>> {
                self.inner.push(byte)
            }

            fn reset(&mut self) {
                self.inner.reset();
            }
        }

        impl $crate::DecoderExt for $name {
            fn poll(&mut self) -> Option<$crate::Decoded<$frame>> {
                self.inner.poll()
            }

            fn flush(&mut self) -> Option<$crate::Decoded<$frame>> {
                self.inner.flush()
            }
        }
    };
}

pub(crate) use scanner_decoder;

#[cfg(test)]
mod tests {
    use super::*;

    /// A toy protocol: `S len payload sum8`, max payload 4.
    struct Toy;

    impl Framer for Toy {
        type Frame = u8;
        fn is_start(&self, byte: u8) -> bool {
            byte == b'S'
        }
        fn step(&self, buf: &[u8]) -> Step<u8> {
            let Some(&len) = buf.get(1) else {
                return Step::NeedMore;
            };
            if len > 4 {
                return Step::Bad(Reject::Framing);
            }
            let total = 3 + usize::from(len);
            if buf.len() < total {
                return Step::NeedMore;
            }
            let sum = crate::checksum::sum8(&buf[1..total - 1]);
            if sum != buf[total - 1] {
                return Step::Bad(Reject::Checksum);
            }
            Step::Done(total, Decoded::Frame(len))
        }
    }

    #[test]
    fn finds_a_frame_hidden_in_a_bad_candidate() {
        let mut s: Scanner<Toy, 7> = Scanner::new(Toy);
        // A bogus candidate `S 4 ...` swallows a real frame `S 0 0`; its checksum fails.
        let input = [b'S', 4, b'S', 0, 0, 9, 9];
        let mut out = Vec::new();
        for b in input {
            if let Some(r) = s.push(b) {
                out.push(r);
            }
        }
        while let Some(r) = s.flush() {
            out.push(r);
        }
        assert_eq!(
            out,
            vec![Decoded::Rejected(Reject::Checksum), Decoded::Frame(0)]
        );
    }
}
