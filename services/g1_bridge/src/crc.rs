//! The Unitree HG CRC32 (`crc32_core` in unitree_sdk2).
//!
//! Facts (shared/robots/g1/unitree_hg_idl.md): the checksum runs over the message's **C struct memory image** read as
//! little-endian 32-bit words, all words except the trailing `crc` field; per word the bits are fed MSB first into a
//! non-reflected CRC with poly 0x04C11DB7 and init 0xFFFFFFFF, no final xor. That is CRC-32/MPEG-2 over the byte
//! stream in which every word is emitted big-endian. This module implements it table-driven (one table lookup per
//! byte instead of 32 shift steps per word, since the bridge checks 2 KB at 500 Hz); the tests compare it with a
//! bit-serial, word-oriented reimplementation of the same algorithm.

/// CRC-32/MPEG-2 polynomial.
pub const POLY: u32 = 0x04C1_1DB7;
/// CRC-32/MPEG-2 initial value.
pub const INIT: u32 = 0xFFFF_FFFF;

const fn make_table() -> [u32; 256] {
    let mut table = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = (i as u32) << 24;
        let mut bit = 0;
        while bit < 8 {
            c = if c & 0x8000_0000 != 0 {
                (c << 1) ^ POLY
            } else {
                c << 1
            };
            bit += 1;
        }
        table[i] = c;
        i += 1;
    }
    table
}

static TABLE: [u32; 256] = make_table();

/// Feeds `bytes` (in stream order) into a running CRC-32/MPEG-2 state.
#[inline]
pub fn mpeg2_update(mut crc: u32, bytes: &[u8]) -> u32 {
    for &b in bytes {
        crc = (crc << 8) ^ TABLE[((crc >> 24) as u8 ^ b) as usize];
    }
    crc
}

/// CRC-32/MPEG-2 of a byte stream (check value of "123456789" is 0x0376E6E7).
pub fn mpeg2(bytes: &[u8]) -> u32 {
    mpeg2_update(INIT, bytes)
}

/// The Unitree CRC of a C struct image: every 4-byte group (little-endian word) except the last one (the `crc` field
/// itself) is fed most significant byte first.
///
/// `image.len()` must be a multiple of 4 and at least 4; the message images in [`crate::codec`] always are.
pub fn unitree_crc(image: &[u8]) -> u32 {
    debug_assert!(image.len() >= 4 && image.len().is_multiple_of(4));
    let body = &image[..image.len() - 4];
    let mut crc = INIT;
    for w in body.chunks_exact(4) {
        crc = mpeg2_update(crc, &[w[3], w[2], w[1], w[0]]);
    }
    crc
}
