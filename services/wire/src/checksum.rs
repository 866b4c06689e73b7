//! The checksums and CRCs the protocols use, as plain functions over byte slices.
//!
//! | function | used by | check value of `"123456789"` |
//! |---|---|---|
//! | [`xor8`] | NMEA 0183 | `0x31` |
//! | [`sum8`] | Xsens (two's complement of it), Dynamixel (one's complement of it) | `0xDD` |
//! | [`sum16`] | Teledyne PD0, Blue Robotics Ping | `0x01DD` |
//! | [`crc8`] | Water Linked DVL-A50 (CRC-8, poly 0x07, init 0, no reflection) | `0xF4` |
//! | [`crc16_modbus`] | Keller bus (CRC-16/MODBUS) | `0x4B37` |
//! | [`crc16_ccitt_false`] | the project's `auvbus` (CRC-16/CCITT-FALSE) | `0x29B1` |

/// XOR of all bytes.
pub fn xor8(data: &[u8]) -> u8 {
    data.iter().fold(0, |acc, &b| acc ^ b)
}

/// Sum of all bytes, modulo 256.
pub fn sum8(data: &[u8]) -> u8 {
    data.iter().fold(0u8, |acc, &b| acc.wrapping_add(b))
}

/// Sum of all bytes, modulo 65536.
pub fn sum16(data: &[u8]) -> u16 {
    data.iter()
        .fold(0u16, |acc, &b| acc.wrapping_add(u16::from(b)))
}

/// CRC-8 (polynomial 0x07, init 0x00, not reflected, no final XOR; also called CRC-8/SMBUS).
pub fn crc8(data: &[u8]) -> u8 {
    let mut crc = 0u8;
    for &b in data {
        crc ^= b;
        for _ in 0..8 {
            crc = if crc & 0x80 != 0 {
                (crc << 1) ^ 0x07
            } else {
                crc << 1
            };
        }
    }
    crc
}

/// CRC-16/MODBUS (polynomial 0x8005 reflected = 0xA001, init 0xFFFF, no final XOR).
///
/// The value is returned as a number; which byte goes first on the wire is the protocol's
/// business (Modbus RTU sends the low byte first, the Keller bus the high byte first).
pub fn crc16_modbus(data: &[u8]) -> u16 {
    let mut crc = 0xFFFFu16;
    for &b in data {
        crc ^= u16::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xA001
            } else {
                crc >> 1
            };
        }
    }
    crc
}

/// CRC-16/CCITT-FALSE (polynomial 0x1021, init 0xFFFF, not reflected, no final XOR).
pub fn crc16_ccitt_false(data: &[u8]) -> u16 {
    let mut crc = 0xFFFFu16;
    for &b in data {
        crc ^= u16::from(b) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x1021
            } else {
                crc << 1
            };
        }
    }
    crc
}

#[cfg(test)]
mod tests {
    use super::*;

    const CHECK: &[u8] = b"123456789";

    #[test]
    fn check_values() {
        assert_eq!(crc8(CHECK), 0xF4);
        assert_eq!(crc16_modbus(CHECK), 0x4B37);
        assert_eq!(crc16_ccitt_false(CHECK), 0x29B1);
        assert_eq!(xor8(CHECK), 0x31);
        assert_eq!(sum8(CHECK), 0xDD);
        assert_eq!(sum16(CHECK), 0x01DD);
    }

    #[test]
    fn empty_input_gives_the_initial_value() {
        assert_eq!(crc8(&[]), 0);
        assert_eq!(crc16_modbus(&[]), 0xFFFF);
        assert_eq!(crc16_ccitt_false(&[]), 0xFFFF);
    }
}
