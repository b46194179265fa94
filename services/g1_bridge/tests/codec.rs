//! The unitree_hg codec: sizes and offsets from shared/robots/g1/unitree_hg_idl.md, the CRC test vectors, and
//! properties of encode/decode/CRC over random messages against independent reimplementations written here.
// Joint loops index several parallel per-joint arrays (command, limits, record) at once.
#![allow(clippy::needless_range_loop)]

use kino_g1_bridge::codec::*;
use kino_g1_bridge::crc;
use proptest::prelude::*;

// ---- independent references -----------------------------------------------------------------------------------

/// Unitree's `crc32_core` as described in the shared notes: bit-serial over 32-bit words, MSB first.
fn crc32_core_words(words: &[u32]) -> u32 {
    let poly = 0x04C1_1DB7u32;
    let mut crc = 0xFFFF_FFFFu32;
    for &w in words {
        for bit in (0..32).rev() {
            if crc & 0x8000_0000 != 0 {
                crc = (crc << 1) ^ poly;
            } else {
                crc <<= 1;
            }
            if w & (1 << bit) != 0 {
                crc ^= poly;
            }
        }
    }
    crc
}

/// Bit-serial CRC-32/MPEG-2 over bytes (a textbook form, independent of the table in the crate).
fn mpeg2_bitwise(bytes: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in bytes {
        crc ^= (b as u32) << 24;
        for _ in 0..8 {
            crc = if crc & 0x8000_0000 != 0 {
                (crc << 1) ^ 0x04C1_1DB7
            } else {
                crc << 1
            };
        }
    }
    crc
}

/// CRC-32/MPEG-2 over the image with every 4-byte group byte-swapped, excluding the trailing crc word.
fn reference_crc(image: &[u8]) -> u32 {
    let body = &image[..image.len() - 4];
    let swapped: Vec<u8> = body
        .chunks_exact(4)
        .flat_map(|w| [w[3], w[2], w[1], w[0]])
        .collect();
    mpeg2_bitwise(&swapped)
}

fn words(image: &[u8]) -> Vec<u32> {
    image[..image.len() - 4]
        .chunks_exact(4)
        .map(|w| u32::from_le_bytes([w[0], w[1], w[2], w[3]]))
        .collect()
}

/// The LowCmd_ C image built from the offset table (not from the crate's field walk).
fn lowcmd_image_by_table(m: &LowCmd) -> Vec<u8> {
    let mut b = vec![0u8; 1004];
    b[0] = m.mode_pr;
    b[1] = m.mode_machine;
    for (i, c) in m.motor_cmd.iter().enumerate() {
        let o = 4 + 28 * i;
        b[o] = c.mode;
        for (k, v) in [c.q, c.dq, c.tau, c.kp, c.kd].iter().enumerate() {
            b[o + 4 + 4 * k..o + 8 + 4 * k].copy_from_slice(&v.to_le_bytes());
        }
        b[o + 24..o + 28].copy_from_slice(&c.reserve.to_le_bytes());
    }
    for (k, r) in m.reserve.iter().enumerate() {
        b[984 + 4 * k..988 + 4 * k].copy_from_slice(&r.to_le_bytes());
    }
    b[1000..1004].copy_from_slice(&m.crc.to_le_bytes());
    b
}

/// The LowState_ C image built from the offset table.
fn lowstate_image_by_table(m: &LowState) -> Vec<u8> {
    let mut b = vec![0u8; 2092];
    let put = |b: &mut Vec<u8>, o: usize, v: &[u8]| b[o..o + v.len()].copy_from_slice(v);
    put(&mut b, 0, &m.version[0].to_le_bytes());
    put(&mut b, 4, &m.version[1].to_le_bytes());
    b[8] = m.mode_pr;
    b[9] = m.mode_machine;
    put(&mut b, 12, &m.tick.to_le_bytes());
    let imu = &m.imu_state;
    let floats: Vec<f32> = imu
        .quaternion
        .iter()
        .chain(&imu.gyroscope)
        .chain(&imu.accelerometer)
        .chain(&imu.rpy)
        .copied()
        .collect();
    for (k, f) in floats.iter().enumerate() {
        put(&mut b, 16 + 4 * k, &f.to_le_bytes());
    }
    put(&mut b, 16 + 52, &imu.temperature.to_le_bytes());
    for (i, s) in m.motor_state.iter().enumerate() {
        let o = 72 + 56 * i;
        b[o] = s.mode;
        for (k, v) in [s.q, s.dq, s.ddq, s.tau_est].iter().enumerate() {
            put(&mut b, o + 4 + 4 * k, &v.to_le_bytes());
        }
        put(&mut b, o + 20, &s.temperature[0].to_le_bytes());
        put(&mut b, o + 22, &s.temperature[1].to_le_bytes());
        put(&mut b, o + 24, &s.vol.to_le_bytes());
        put(&mut b, o + 28, &s.sensor[0].to_le_bytes());
        put(&mut b, o + 32, &s.sensor[1].to_le_bytes());
        put(&mut b, o + 36, &s.motorstate.to_le_bytes());
        for (k, r) in s.reserve.iter().enumerate() {
            put(&mut b, o + 40 + 4 * k, &r.to_le_bytes());
        }
    }
    put(&mut b, 2032, &m.wireless_remote);
    for (k, r) in m.reserve.iter().enumerate() {
        put(&mut b, 2072 + 4 * k, &r.to_le_bytes());
    }
    put(&mut b, 2088, &m.crc.to_le_bytes());
    b
}

// ---- vectors --------------------------------------------------------------------------------------------------

fn v2() -> LowCmd {
    let mut m = LowCmd {
        mode_machine: 5,
        ..LowCmd::default()
    };
    for i in 0..29 {
        m.motor_cmd[i] = MotorCmd {
            mode: 1,
            q: (0.01 * i as f64) as f32,
            dq: 0.0,
            tau: 0.0,
            kp: 40.0,
            kd: 1.0,
            reserve: 0,
        };
    }
    m
}

fn v3() -> LowCmd {
    let mut m = LowCmd {
        mode_pr: 1,
        mode_machine: 5,
        reserve: [1, 2, 3, 4],
        ..LowCmd::default()
    };
    for i in 0..35 {
        m.motor_cmd[i] = MotorCmd {
            mode: 1,
            q: (-0.5 + 0.03 * i as f64) as f32,
            dq: 0.1,
            tau: -0.2,
            kp: 100.0,
            kd: 2.5,
            reserve: 0,
        };
    }
    m
}

#[test]
fn crc_matches_the_four_shared_test_vectors() {
    assert_eq!(LowCmd::default().compute_crc(), 0xFE17_2F9F, "V1");
    assert_eq!(v2().compute_crc(), 0xCF09_A33A, "V2");
    assert_eq!(v3().compute_crc(), 0x3196_A145, "V3");
    assert_eq!(LowState::default().compute_crc(), 0xD64B_B04A, "V4");
}

#[test]
fn table_crc_gives_the_mpeg2_check_value() {
    assert_eq!(crc::mpeg2(b"123456789"), 0x0376_E6E7);
    assert_eq!(mpeg2_bitwise(b"123456789"), 0x0376_E6E7);
}

#[test]
fn the_crc_ignores_the_crc_field_itself() {
    let mut m = v3();
    let c = m.compute_crc();
    m.crc = 0xDEAD_BEEF;
    assert_eq!(m.compute_crc(), c);
    m.seal();
    assert_eq!(m.crc, c);
    assert!(m.check_crc().is_ok());
}

#[test]
fn c_images_and_cdr_payloads_have_the_documented_sizes() {
    assert_eq!(LowCmd::default().c_image().len(), 1004);
    assert_eq!(LowState::default().c_image().len(), 2092);
    assert_eq!(LowCmd::default().encode_cdr().len(), 4 + 1000);
    assert_eq!(LowState::default().encode_cdr().len(), 4 + 2088);
    assert_eq!(words(&LowCmd::default().c_image()).len(), 250);
    assert_eq!(words(&LowState::default().c_image()).len(), 522);
}

#[test]
fn lowcmd_cdr_fields_sit_at_the_documented_offsets() {
    let mut m = LowCmd {
        mode_pr: 0x11,
        mode_machine: 0x22,
        reserve: [0xA0, 0xA1, 0xA2, 0xA3],
        crc: 0xC0C1C2C3,
        ..LowCmd::default()
    };
    for i in 0..35 {
        m.motor_cmd[i].mode = 0x80 | i as u8;
        m.motor_cmd[i].q = i as f32 + 0.5;
        m.motor_cmd[i].reserve = 0x5000 + i as u32;
    }
    let b = m.encode_cdr();
    assert_eq!(&b[..4], &[0, 1, 0, 0], "XCDR1 little-endian header");
    let p = &b[4..];
    assert_eq!((p[0], p[1]), (0x11, 0x22));
    assert_eq!(p[2], 0x80, "motor 0 mode at 2");
    assert_eq!(
        f32::from_le_bytes(p[4..8].try_into().unwrap()),
        0.5,
        "motor 0 q at 4"
    );
    for i in 1..35 {
        assert_eq!(p[28 * i], 0x80 | i as u8, "motor {i} mode");
        assert_eq!(
            f32::from_le_bytes(p[28 * i + 4..28 * i + 8].try_into().unwrap()),
            i as f32 + 0.5
        );
        assert_eq!(
            u32::from_le_bytes(p[28 * i + 24..28 * i + 28].try_into().unwrap()),
            0x5000 + i as u32
        );
    }
    assert_eq!(u32::from_le_bytes(p[980..984].try_into().unwrap()), 0xA0);
    assert_eq!(
        u32::from_le_bytes(p[996..1000].try_into().unwrap()),
        0xC0C1C2C3
    );
}

#[test]
fn lowstate_cdr_fields_sit_at_the_documented_offsets() {
    let mut m = LowState {
        mode_pr: 1,
        mode_machine: 5,
        tick: 0x01020304,
        crc: 0xCAFEF00D,
        ..LowState::default()
    };
    m.imu_state.quaternion = [1.0, 2.0, 3.0, 4.0];
    m.imu_state.temperature = -3;
    for i in 0..35 {
        m.motor_state[i].mode = i as u8 + 1;
        m.motor_state[i].q = -(i as f32);
        m.motor_state[i].reserve[3] = 0x7000 + i as u32;
    }
    m.wireless_remote[0] = 0x55;
    m.wireless_remote[39] = 0x99;
    m.reserve = [7, 8, 9, 10];
    let b = m.encode_cdr();
    let p = &b[4..];
    assert_eq!(
        u32::from_le_bytes(p[12..16].try_into().unwrap()),
        0x01020304,
        "tick at 12"
    );
    assert_eq!(
        f32::from_le_bytes(p[16..20].try_into().unwrap()),
        1.0,
        "quaternion w at 16"
    );
    assert_eq!(
        i16::from_le_bytes(p[68..70].try_into().unwrap()),
        -3,
        "imu temperature at 68"
    );
    assert_eq!(p[70], 1, "motor 0 mode at 70");
    assert_eq!(
        f32::from_le_bytes(p[72..76].try_into().unwrap()),
        0.0,
        "motor 0 q at 72"
    );
    for i in 1..35 {
        let o = 68 + 56 * i;
        assert_eq!(p[o], i as u8 + 1, "motor {i} mode at {o}");
        assert_eq!(
            f32::from_le_bytes(p[o + 4..o + 8].try_into().unwrap()),
            -(i as f32)
        );
        assert_eq!(
            u32::from_le_bytes(p[o + 52..o + 56].try_into().unwrap()),
            0x7000 + i as u32
        );
    }
    assert_eq!((p[2028], p[2067]), (0x55, 0x99), "wireless_remote at 2028");
    assert_eq!(
        u32::from_le_bytes(p[2068..2072].try_into().unwrap()),
        7,
        "reserve at 2068"
    );
    assert_eq!(
        u32::from_le_bytes(p[2084..2088].try_into().unwrap()),
        0xCAFEF00D,
        "crc at 2084"
    );
}

#[test]
fn decoding_rejects_short_samples_and_unknown_encapsulations() {
    let b = LowState::default().encode_cdr();
    assert!(matches!(
        LowState::decode_cdr(&b[..2091]),
        Err(DecodeError::Truncated {
            got: 2091,
            need: 2092
        })
    ));
    assert!(matches!(
        LowState::decode_cdr(&[]),
        Err(DecodeError::Truncated { .. })
    ));
    let mut pl = b;
    pl[1] = 0x03; // PL_CDR_LE: parameter lists are not how these @final types travel
    assert_eq!(
        LowState::decode_cdr(&pl),
        Err(DecodeError::Encapsulation(0x0003))
    );
    let mut x2 = b;
    x2[1] = 0x07; // XCDR2 little endian: same body for these types
    assert_eq!(LowState::decode_cdr(&x2).unwrap(), LowState::default());
}

#[test]
fn decoding_checks_the_crc() {
    let mut m = LowState {
        mode_machine: 5,
        tick: 9,
        ..LowState::default()
    };
    m.seal();
    let mut b = m.encode_cdr();
    assert_eq!(LowState::decode_checked(&b).unwrap(), m);
    b[4 + 12] ^= 0x01; // tick
    assert!(matches!(
        LowState::decode_checked(&b),
        Err(DecodeError::Crc { .. })
    ));
}

/// A big-endian CDR encoder written against the public field walk, to check the decoder's byte order handling.
struct BeEncoder(Vec<u8>);
impl BeEncoder {
    fn put(&mut self, b: &[u8]) {
        while !self.0.len().is_multiple_of(b.len()) {
            self.0.push(0);
        }
        self.0.extend_from_slice(b);
    }
}
impl Walker for BeEncoder {
    fn u8(&mut self, v: &mut u8) {
        self.put(&[*v]);
    }
    fn i16(&mut self, v: &mut i16) {
        self.put(&v.to_be_bytes());
    }
    fn u32(&mut self, v: &mut u32) {
        self.put(&v.to_be_bytes());
    }
    fn f32(&mut self, v: &mut f32) {
        self.put(&v.to_be_bytes());
    }
}

// ---- random messages ----------------------------------------------------------------------------------------------

fn any_f32() -> impl Strategy<Value = f32> {
    // Raw bit patterns: NaNs, infinities, subnormals and signed zeros included.
    any::<u32>().prop_map(f32::from_bits)
}

fn any_motor_cmd() -> impl Strategy<Value = MotorCmd> {
    (
        any::<u8>(),
        [any_f32(), any_f32(), any_f32(), any_f32(), any_f32()],
        any::<u32>(),
    )
        .prop_map(|(mode, f, reserve)| MotorCmd {
            mode,
            q: f[0],
            dq: f[1],
            tau: f[2],
            kp: f[3],
            kd: f[4],
            reserve,
        })
}

fn any_lowcmd() -> impl Strategy<Value = LowCmd> {
    (
        any::<u8>(),
        any::<u8>(),
        prop::collection::vec(any_motor_cmd(), 35),
        any::<[u32; 4]>(),
        any::<u32>(),
    )
        .prop_map(|(mode_pr, mode_machine, motors, reserve, crc)| LowCmd {
            mode_pr,
            mode_machine,
            motor_cmd: motors.try_into().unwrap(),
            reserve,
            crc,
        })
}

fn any_motor_state() -> impl Strategy<Value = MotorState> {
    (
        any::<u8>(),
        [any_f32(), any_f32(), any_f32(), any_f32(), any_f32()],
        any::<[i16; 2]>(),
        any::<[u32; 7]>(),
    )
        .prop_map(|(mode, f, temperature, u)| MotorState {
            mode,
            q: f[0],
            dq: f[1],
            ddq: f[2],
            tau_est: f[3],
            temperature,
            vol: f[4],
            sensor: [u[0], u[1]],
            motorstate: u[2],
            reserve: [u[3], u[4], u[5], u[6]],
        })
}

fn any_lowstate() -> impl Strategy<Value = LowState> {
    (
        (any::<[u32; 2]>(), any::<u8>(), any::<u8>(), any::<u32>()),
        (prop::collection::vec(any_f32(), 13), any::<i16>()),
        prop::collection::vec(any_motor_state(), 35),
        (
            prop::collection::vec(any::<u8>(), 40),
            any::<[u32; 4]>(),
            any::<u32>(),
        ),
    )
        .prop_map(
            |(
                (version, mode_pr, mode_machine, tick),
                (imu, temperature),
                motors,
                (remote, reserve, crc),
            )| {
                LowState {
                    version,
                    mode_pr,
                    mode_machine,
                    tick,
                    imu_state: ImuState {
                        quaternion: imu[0..4].try_into().unwrap(),
                        gyroscope: imu[4..7].try_into().unwrap(),
                        accelerometer: imu[7..10].try_into().unwrap(),
                        rpy: imu[10..13].try_into().unwrap(),
                        temperature,
                    },
                    motor_state: motors.try_into().unwrap(),
                    wireless_remote: remote.try_into().unwrap(),
                    reserve,
                    crc,
                }
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn lowcmd_crc_equals_independent_mpeg2_over_byte_swapped_words(m in any_lowcmd()) {
        let img = m.c_image();
        prop_assert_eq!(img.to_vec(), lowcmd_image_by_table(&m));
        prop_assert_eq!(m.compute_crc(), reference_crc(&img));
        prop_assert_eq!(m.compute_crc(), crc32_core_words(&words(&img)));
    }

    #[test]
    fn lowstate_crc_equals_independent_mpeg2_over_byte_swapped_words(m in any_lowstate()) {
        let img = m.c_image();
        prop_assert_eq!(img.to_vec(), lowstate_image_by_table(&m));
        prop_assert_eq!(m.compute_crc(), reference_crc(&img));
        prop_assert_eq!(m.compute_crc(), crc32_core_words(&words(&img)));
    }

    #[test]
    fn lowcmd_cdr_round_trips_bit_exactly(m in any_lowcmd()) {
        let b = m.encode_cdr();
        let d = LowCmd::decode_cdr(&b).unwrap();
        prop_assert_eq!(d.encode_cdr().to_vec(), b.to_vec());
        prop_assert_eq!(d.c_image().to_vec(), m.c_image().to_vec());
    }

    #[test]
    fn lowstate_cdr_round_trips_bit_exactly_in_both_byte_orders(m in any_lowstate()) {
        let b = m.encode_cdr();
        let d = LowState::decode_cdr(&b).unwrap();
        prop_assert_eq!(d.c_image().to_vec(), m.c_image().to_vec());
        let mut be = BeEncoder(vec![0x00, 0x00, 0x00, 0x00]);
        // The walker's offsets count from the payload start, which is where CDR alignment is measured from.
        let mut payload = BeEncoder(Vec::new());
        let mut copy = m;
        copy.walk(&mut payload);
        be.0.extend_from_slice(&payload.0);
        let dbe = LowState::decode_cdr(&be.0).unwrap();
        prop_assert_eq!(dbe.c_image().to_vec(), m.c_image().to_vec());
    }

    #[test]
    fn a_single_flipped_bit_is_caught_unless_it_lands_in_padding(mut m in any_lowstate(), pos in 4usize..2092, bit in 0u8..8) {
        m.seal();
        let mut b = m.encode_cdr();
        b[pos] ^= 1 << bit;
        let decoded = LowState::decode_cdr(&b).unwrap();
        let changed = decoded.c_image() != m.c_image();
        // Only CDR padding bytes (not decoded at all) may change without the CRC noticing.
        prop_assert_eq!(LowState::decode_checked(&b).is_err(), changed);
    }

    #[test]
    fn the_lowstate_decoder_never_panics_on_arbitrary_bytes(bytes in prop::collection::vec(any::<u8>(), 0..2400)) {
        let _ = LowState::decode_checked(&bytes);
        let _ = LowCmd::decode_checked(&bytes);
        let _ = ImuState::decode_cdr(&bytes);
    }

    #[test]
    fn the_lowstate_decoder_never_panics_on_mutated_valid_frames(
        mut m in any_lowstate(),
        edits in prop::collection::vec((0usize..2092, any::<u8>()), 0..16),
        cut in 0usize..2300,
    ) {
        m.seal();
        let mut b = m.encode_cdr().to_vec();
        for (p, v) in edits { b[p] = v; }
        b.resize(cut, 0xA5);
        if let Ok(d) = LowState::decode_checked(&b) {
            prop_assert!(d.check_crc().is_ok());
        }
    }
}

// ---- against Cyclone's own serializer ----------------------------------------------------------------------------

#[test]
fn cyclone_serializes_lowcmd_exactly_like_the_codec() {
    use cyclonedds::{CdrDeserializer, CdrEncoding, CdrSerializer};
    let mut m = v3();
    m.motor_cmd[7].q = -1.25;
    m.seal();
    let ours = m.encode_cdr();
    // Cyclone's stream API produces and consumes the payload without the encapsulation header.
    let theirs = CdrSerializer::<LowCmd>::serialize(&m, CdrEncoding::Xcdr1).unwrap();
    assert_eq!(&theirs[..], &ours[4..]);
    let back = CdrDeserializer::<LowCmd>::deserialize(&ours[4..], CdrEncoding::Xcdr1).unwrap();
    assert_eq!(back, m);
}

#[test]
fn cyclone_serializes_lowstate_exactly_like_the_codec() {
    use cyclonedds::{CdrEncoding, CdrSerializer};
    let mut m = LowState {
        mode_machine: 5,
        tick: 123,
        version: [1, u32::MAX],
        ..LowState::default()
    };
    m.imu_state.temperature = -12;
    for i in 0..35 {
        m.motor_state[i].temperature = [i as i16, -(i as i16)];
        m.motor_state[i].q = 0.1 * i as f32;
        m.motor_state[i].sensor = [u32::MAX, i as u32];
    }
    m.wireless_remote[3] = 0x22;
    m.seal();
    let ours = m.encode_cdr();
    let theirs = CdrSerializer::<LowState>::serialize(&m, CdrEncoding::Xcdr1).unwrap();
    assert_eq!(&theirs[..], &ours[4..]);
    let framed: Vec<u8> = [0u8, 1, 0, 0].iter().chain(&theirs).copied().collect();
    assert_eq!(LowState::decode_checked(&framed).unwrap(), m);
}
