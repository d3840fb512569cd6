//! The MAVLink checksum (mavlink.io "Serialization": CRC-16/MCRF4XX, the X.25 polynomial
//! 0x1021 reflected as 0x8408, initial value 0xFFFF, no final XOR), four bytes per step.
//!
//! The `mavlink` crate computes the same checksum one byte per step through a general CRC
//! crate whose table sits behind an enum; in `fieldpilot fly` that was 10 % of the CPU
//! time (issue #16). Here the four tables of the "slicing-by-4" method are built at
//! compile time and a step folds four bytes with four independent lookups. The result is
//! the same number (a property test checks it against `mavlink_core::calculate_crc`).

const POLY: u16 = 0x8408;

/// `TABLES[0]` is the one-byte table; `TABLES[k][b]` advances `TABLES[k - 1][b]` by one
/// zero byte.
const TABLES: [[u16; 256]; 4] = tables();

const fn tables() -> [[u16; 256]; 4] {
    let mut t = [[0u16; 256]; 4];
    let mut b = 0;
    while b < 256 {
        let mut c = b as u16;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 { (c >> 1) ^ POLY } else { c >> 1 };
            k += 1;
        }
        t[0][b] = c;
        b += 1;
    }
    let mut s = 1;
    while s < 4 {
        let mut b = 0;
        while b < 256 {
            let prev = t[s - 1][b];
            t[s][b] = (prev >> 8) ^ t[0][(prev & 0xFF) as usize];
            b += 1;
        }
        s += 1;
    }
    t
}

/// Adds `data` to a running checksum `crc`.
#[inline]
pub fn accumulate(mut crc: u16, data: &[u8]) -> u16 {
    let mut chunks = data.chunks_exact(4);
    for c in &mut chunks {
        let lo = (crc as u8) ^ c[0];
        let hi = ((crc >> 8) as u8) ^ c[1];
        crc = TABLES[3][usize::from(lo)]
            ^ TABLES[2][usize::from(hi)]
            ^ TABLES[1][usize::from(c[2])]
            ^ TABLES[0][usize::from(c[3])];
    }
    for &b in chunks.remainder() {
        crc = (crc >> 8) ^ TABLES[0][usize::from((crc as u8) ^ b)];
    }
    crc
}

/// The checksum of a frame: `data` is everything after the start byte up to the end of
/// the payload, `extra` the message's CRC_EXTRA.
#[inline]
pub fn frame_crc(data: &[u8], extra: u8) -> u16 {
    accumulate(accumulate(0xFFFF, data), &[extra])
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn the_standard_check_value() {
        // CRC-16/MCRF4XX of "123456789" is 0x6F91 (the catalogue's check value).
        assert_eq!(accumulate(0xFFFF, b"123456789"), 0x6F91);
    }

    proptest! {
        #[test]
        fn the_same_checksum_as_the_mavlink_crate(data in prop::collection::vec(any::<u8>(), 0..300), extra: u8) {
            prop_assert_eq!(frame_crc(&data, extra), mavlink_core::calculate_crc(&data, extra));
        }
    }
}
