//! Fixed-capacity text that can live in shared memory (names, reasons).
//!
//! Stored as NUL-padded UTF-8; always valid UTF-8 because the only way in is
//! [`FixedText::new`], which cuts at a character boundary.

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

macro_rules! fixed_text {
    ($(#[$doc:meta])* $name:ident, $cap:literal) => {
        $(#[$doc])*
        #[derive(Clone, Copy, PartialEq, Eq, ZeroCopySend)]
        #[repr(C)]
        pub struct $name {
            bytes: [u8; $cap],
        }

        impl $name {
            /// Capacity in bytes.
            pub const CAPACITY: usize = $cap;

            /// Empty text.
            pub const fn empty() -> Self {
                Self { bytes: [0; $cap] }
            }

            /// Copies `text`, cut at the last character boundary that fits.
            pub fn new(text: &str) -> Self {
                let mut end = text.len().min($cap);
                while !text.is_char_boundary(end) {
                    end -= 1;
                }
                let mut bytes = [0u8; $cap];
                bytes[..end].copy_from_slice(&text.as_bytes()[..end]);
                Self { bytes }
            }

            /// The text, without the padding.
            pub fn as_str(&self) -> &str {
                let len = self.bytes.iter().position(|&b| b == 0).unwrap_or($cap);
                // Only `new` writes the bytes, and it writes whole characters.
                core::str::from_utf8(&self.bytes[..len]).unwrap_or("")
            }

            /// True when no text is held.
            pub fn is_empty(&self) -> bool {
                self.bytes[0] == 0
            }
        }

        impl Default for $name {
            fn default() -> Self {
                Self::empty()
            }
        }

        impl core::fmt::Debug for $name {
            fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                core::fmt::Debug::fmt(self.as_str(), f)
            }
        }

        impl core::fmt::Display for $name {
            fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                f.write_str(self.as_str())
            }
        }

        impl Serialize for $name {
            fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
                serializer.serialize_str(self.as_str())
            }
        }

        impl<'de> Deserialize<'de> for $name {
            /// Text longer than the capacity is an error, not cut: what was serialized fitted.
            fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
                let text = <std::borrow::Cow<'de, str>>::deserialize(deserializer)?;
                if text.len() > $cap {
                    return Err(serde::de::Error::invalid_length(text.len(), &concat!("at most ", $cap, " bytes")));
                }
                Ok(Self::new(&text))
            }
        }

        impl From<&str> for $name {
            fn from(text: &str) -> Self {
                Self::new(text)
            }
        }
    };
}

fixed_text!(
    /// A short name (service, counter): up to 16 bytes.
    Name16,
    16
);
fixed_text!(
    /// A name (service, issuer): up to 32 bytes.
    Name32,
    32
);
fixed_text!(
    /// A reason or message: up to 96 bytes.
    Text96,
    96
);

/// Text formatted in place, for a `Health` note: at most [`Text96::CAPACITY`]
/// bytes, cut at a character boundary (allocation-free, fit for the loop).
#[derive(Clone, Copy)]
pub struct NoteText {
    bytes: [u8; Text96::CAPACITY],
    len: usize,
    cut: bool,
}

impl NoteText {
    pub const fn new() -> Self {
        Self {
            bytes: [0; Text96::CAPACITY],
            len: 0,
            cut: false,
        }
    }

    pub fn clear(&mut self) {
        *self = Self::new();
    }

    pub fn as_str(&self) -> &str {
        // Only `write_str` fills it, with whole characters.
        core::str::from_utf8(&self.bytes[..self.len]).unwrap_or("")
    }
}

impl Default for NoteText {
    fn default() -> Self {
        Self::new()
    }
}

impl core::fmt::Debug for NoteText {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        core::fmt::Debug::fmt(self.as_str(), f)
    }
}

impl core::fmt::Write for NoteText {
    fn write_str(&mut self, text: &str) -> core::fmt::Result {
        if self.cut {
            return Ok(());
        }
        let room = self.bytes.len() - self.len;
        let mut end = text.len().min(room);
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        self.bytes[self.len..self.len + end].copy_from_slice(&text.as_bytes()[..end]);
        self.len += end;
        self.cut = end < text.len();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_short_text_and_cuts_long_text_at_a_char_boundary() {
        assert_eq!(Name16::new("imu").as_str(), "imu");
        assert_eq!(
            Name16::new("0123456789abcdefXYZ").as_str(),
            "0123456789abcdef"
        );
        // 'é' is two bytes; 15 ASCII + 'é' would need 17 bytes, so the 'é' is dropped.
        assert_eq!(Name16::new("aaaaaaaaaaaaaaaé").as_str(), "aaaaaaaaaaaaaaa");
        assert!(Name16::empty().is_empty());
        assert_eq!(
            serde_json::to_string(&Name32::new("auv-imu")).unwrap(),
            "\"auv-imu\""
        );
    }
}
