//! The `unitree_hg::msg::dds_` messages: plain Rust values, their XCDR1 wire encoding, their C struct image and CRC.
//!
//! Layouts from shared/robots/g1/unitree_hg.idl and unitree_hg_idl.md: every type is `@final` and keyless, so the
//! wire form is plain CDR (XCDR1; XCDR2 is identical for these types because none has an 8-byte member) after a
//! 4-byte encapsulation header. CDR aligns each primitive to its size **relative to the payload start** and never
//! pads at struct boundaries; the C image (what the CRC covers) additionally aligns every nested struct to 4 bytes
//! and pads each struct's size to a multiple of 4. One field walk per type ([`Walk`]) drives all three codecs, so
//! the field order is written down once.
//!
//! The structs also derive Cyclone's `DdsType` under the exact DDS type names (with `::`; a name with dots matches
//! nothing and reports no error, shared/notes/dds_interop.md), so the DDS layer can publish them with Cyclone's own
//! serializer; a test checks that serializer against [`LowCmd::encode_cdr`] byte for byte.

use crate::crc::unitree_crc;
use cyclonedds::DdsTypeDerive;

/// Motors in the HG message arrays (the G1 29-DoF uses 0..29; the rest must be disabled).
pub const NUM_MOTORS: usize = 35;
/// Bytes of the wireless-remote blob in `LowState_`.
pub const REMOTE_LEN: usize = 40;

/// C image sizes (CRC layout) and CDR payload sizes, shared/robots/g1/unitree_hg_idl.md.
pub const LOWCMD_C_SIZE: usize = 1004;
pub const LOWCMD_CDR_SIZE: usize = 1000;
pub const LOWSTATE_C_SIZE: usize = 2092;
pub const LOWSTATE_CDR_SIZE: usize = 2088;
pub const IMUSTATE_CDR_SIZE: usize = 54;
/// XCDR encapsulation header length.
pub const ENCAP_LEN: usize = 4;

/// DDS type names (C++ scoped form, as Cyclone puts them on the wire).
pub const LOWCMD_TYPE: &str = "unitree_hg::msg::dds_::LowCmd_";
pub const LOWSTATE_TYPE: &str = "unitree_hg::msg::dds_::LowState_";
pub const IMUSTATE_TYPE: &str = "unitree_hg::msg::dds_::IMUState_";

/// `unitree_hg::msg::dds_::MotorCmd_`.
#[derive(Debug, Clone, Copy, PartialEq, Default, DdsTypeDerive)]
#[dds_typename("unitree_hg::msg::dds_::MotorCmd_")]
pub struct MotorCmd {
    /// 1 = enable (servo), 0 = disable.
    pub mode: u8,
    pub q: f32,
    pub dq: f32,
    pub tau: f32,
    pub kp: f32,
    pub kd: f32,
    pub reserve: u32,
}

/// `unitree_hg::msg::dds_::LowCmd_`.
#[derive(Debug, Clone, Copy, PartialEq, DdsTypeDerive)]
#[dds_typename("unitree_hg::msg::dds_::LowCmd_")]
pub struct LowCmd {
    pub mode_pr: u8,
    pub mode_machine: u8,
    pub motor_cmd: [MotorCmd; NUM_MOTORS],
    pub reserve: [u32; 4],
    pub crc: u32,
}

/// `unitree_hg::msg::dds_::IMUState_`.
#[derive(Debug, Clone, Copy, PartialEq, Default, DdsTypeDerive)]
#[dds_typename("unitree_hg::msg::dds_::IMUState_")]
pub struct ImuState {
    /// w, x, y, z.
    pub quaternion: [f32; 4],
    pub gyroscope: [f32; 3],
    pub accelerometer: [f32; 3],
    pub rpy: [f32; 3],
    pub temperature: i16,
}

/// `unitree_hg::msg::dds_::MotorState_`.
#[derive(Debug, Clone, Copy, PartialEq, Default, DdsTypeDerive)]
#[dds_typename("unitree_hg::msg::dds_::MotorState_")]
pub struct MotorState {
    pub mode: u8,
    pub q: f32,
    pub dq: f32,
    pub ddq: f32,
    pub tau_est: f32,
    pub temperature: [i16; 2],
    pub vol: f32,
    pub sensor: [u32; 2],
    /// Error code, 0 = ok.
    pub motorstate: u32,
    pub reserve: [u32; 4],
}

/// `unitree_hg::msg::dds_::LowState_`.
#[derive(Debug, Clone, Copy, PartialEq, DdsTypeDerive)]
#[dds_typename("unitree_hg::msg::dds_::LowState_")]
pub struct LowState {
    pub version: [u32; 2],
    pub mode_pr: u8,
    pub mode_machine: u8,
    pub tick: u32,
    /// Pelvis IMU on the G1.
    pub imu_state: ImuState,
    pub motor_state: [MotorState; NUM_MOTORS],
    pub wireless_remote: [u8; REMOTE_LEN],
    pub reserve: [u32; 4],
    pub crc: u32,
}

impl Default for LowCmd {
    fn default() -> Self {
        Self {
            mode_pr: 0,
            mode_machine: 0,
            motor_cmd: [MotorCmd::default(); NUM_MOTORS],
            reserve: [0; 4],
            crc: 0,
        }
    }
}

impl Default for LowState {
    fn default() -> Self {
        Self {
            version: [0; 2],
            mode_pr: 0,
            mode_machine: 0,
            tick: 0,
            imu_state: ImuState::default(),
            motor_state: [MotorState::default(); NUM_MOTORS],
            wireless_remote: [0; REMOTE_LEN],
            reserve: [0; 4],
            crc: 0,
        }
    }
}

/// Why a received sample was not accepted.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("sample of {got} bytes is shorter than the {need} bytes of its encapsulation header and payload")]
    Truncated { got: usize, need: usize },
    #[error(
        "unsupported CDR encapsulation 0x{0:04x} (expected plain CDR/XCDR2, little or big endian)"
    )]
    Encapsulation(u16),
    #[error("CRC mismatch: message carries 0x{carried:08x}, its content gives 0x{computed:08x}")]
    Crc { carried: u32, computed: u32 },
}

/// A visitor over a message's primitive fields in declaration order; nested structs are bracketed by
/// `begin_struct`/`end_struct` so the C image can apply struct alignment.
pub trait Walker {
    fn u8(&mut self, v: &mut u8);
    fn i16(&mut self, v: &mut i16);
    fn u32(&mut self, v: &mut u32);
    fn f32(&mut self, v: &mut f32);
    fn begin_struct(&mut self) {}
    fn end_struct(&mut self) {}
}

/// A message whose fields can be walked.
pub trait Walk {
    fn walk<W: Walker>(&mut self, w: &mut W);
}

impl Walk for MotorCmd {
    fn walk<W: Walker>(&mut self, w: &mut W) {
        w.begin_struct();
        w.u8(&mut self.mode);
        w.f32(&mut self.q);
        w.f32(&mut self.dq);
        w.f32(&mut self.tau);
        w.f32(&mut self.kp);
        w.f32(&mut self.kd);
        w.u32(&mut self.reserve);
        w.end_struct();
    }
}

impl Walk for LowCmd {
    fn walk<W: Walker>(&mut self, w: &mut W) {
        w.begin_struct();
        w.u8(&mut self.mode_pr);
        w.u8(&mut self.mode_machine);
        for m in &mut self.motor_cmd {
            m.walk(w);
        }
        for r in &mut self.reserve {
            w.u32(r);
        }
        w.u32(&mut self.crc);
        w.end_struct();
    }
}

impl Walk for ImuState {
    fn walk<W: Walker>(&mut self, w: &mut W) {
        w.begin_struct();
        for v in self
            .quaternion
            .iter_mut()
            .chain(&mut self.gyroscope)
            .chain(&mut self.accelerometer)
            .chain(&mut self.rpy)
        {
            w.f32(v);
        }
        w.i16(&mut self.temperature);
        w.end_struct();
    }
}

impl Walk for MotorState {
    fn walk<W: Walker>(&mut self, w: &mut W) {
        w.begin_struct();
        w.u8(&mut self.mode);
        w.f32(&mut self.q);
        w.f32(&mut self.dq);
        w.f32(&mut self.ddq);
        w.f32(&mut self.tau_est);
        for t in &mut self.temperature {
            w.i16(t);
        }
        w.f32(&mut self.vol);
        for s in &mut self.sensor {
            w.u32(s);
        }
        w.u32(&mut self.motorstate);
        for r in &mut self.reserve {
            w.u32(r);
        }
        w.end_struct();
    }
}

impl Walk for LowState {
    fn walk<W: Walker>(&mut self, w: &mut W) {
        w.begin_struct();
        for v in &mut self.version {
            w.u32(v);
        }
        w.u8(&mut self.mode_pr);
        w.u8(&mut self.mode_machine);
        w.u32(&mut self.tick);
        self.imu_state.walk(w);
        for m in &mut self.motor_state {
            m.walk(w);
        }
        for b in &mut self.wireless_remote {
            w.u8(b);
        }
        for r in &mut self.reserve {
            w.u32(r);
        }
        w.u32(&mut self.crc);
        w.end_struct();
    }
}

/// Which of the two layouts an [`Encoder`]/[`Decoder`] produces.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Layout {
    /// CDR: primitives aligned to their size from the payload start, no struct padding.
    Cdr,
    /// C struct image (x86-64/aarch64 ABI): additionally, nested structs start and end on 4-byte boundaries (the
    /// largest member alignment of every HG struct is 4), padding bytes are zero.
    CImage,
}

/// Writes fields little-endian into a fixed buffer. The buffers are sized by the callers from the constants above
/// and the tests check the exact sizes, so an overrun would be a programming error and panics.
struct Encoder<'a> {
    buf: &'a mut [u8],
    pos: usize,
    layout: Layout,
}

impl Encoder<'_> {
    fn align(&mut self, n: usize) {
        while !self.pos.is_multiple_of(n) {
            self.buf[self.pos] = 0;
            self.pos += 1;
        }
    }
    fn put(&mut self, bytes: &[u8]) {
        self.align(bytes.len());
        self.buf[self.pos..self.pos + bytes.len()].copy_from_slice(bytes);
        self.pos += bytes.len();
    }
}

impl Walker for Encoder<'_> {
    fn u8(&mut self, v: &mut u8) {
        self.put(&[*v]);
    }
    fn i16(&mut self, v: &mut i16) {
        self.put(&v.to_le_bytes());
    }
    fn u32(&mut self, v: &mut u32) {
        self.put(&v.to_le_bytes());
    }
    fn f32(&mut self, v: &mut f32) {
        self.put(&v.to_le_bytes());
    }
    fn begin_struct(&mut self) {
        if self.layout == Layout::CImage {
            self.align(4);
        }
    }
    fn end_struct(&mut self) {
        if self.layout == Layout::CImage {
            self.align(4);
        }
    }
}

/// Reads CDR fields; the caller checks the length up front, so reads never run past the end.
struct Decoder<'a> {
    buf: &'a [u8],
    pos: usize,
    big_endian: bool,
}

impl Decoder<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        self.pos = self.pos.next_multiple_of(N);
        let mut b = [0u8; N];
        b.copy_from_slice(&self.buf[self.pos..self.pos + N]);
        self.pos += N;
        if self.big_endian {
            b.reverse();
        }
        b
    }
}

impl Walker for Decoder<'_> {
    fn u8(&mut self, v: &mut u8) {
        *v = self.take::<1>()[0];
    }
    fn i16(&mut self, v: &mut i16) {
        *v = i16::from_le_bytes(self.take());
    }
    fn u32(&mut self, v: &mut u32) {
        *v = u32::from_le_bytes(self.take());
    }
    fn f32(&mut self, v: &mut f32) {
        *v = f32::from_le_bytes(self.take());
    }
}

/// Encodes `msg` as an XCDR1 little-endian sample (header `00 01 00 00` + payload) into `out`, returning the length.
fn encode_cdr<M: Walk + Copy>(msg: &M, out: &mut [u8]) -> usize {
    out[..ENCAP_LEN].copy_from_slice(&[0x00, 0x01, 0x00, 0x00]);
    let mut m = *msg;
    let mut e = Encoder {
        buf: &mut out[ENCAP_LEN..],
        pos: 0,
        layout: Layout::Cdr,
    };
    m.walk(&mut e);
    ENCAP_LEN + e.pos
}

/// Writes the C struct image of `msg` into `out`, returning its length.
fn c_image<M: Walk + Copy>(msg: &M, out: &mut [u8]) -> usize {
    let mut m = *msg;
    let mut e = Encoder {
        buf: out,
        pos: 0,
        layout: Layout::CImage,
    };
    m.walk(&mut e);
    e.pos
}

/// Decodes a CDR sample (encapsulation header + payload of at least `payload_len` bytes).
///
/// Accepted encapsulations: CDR_BE 0x0000, CDR_LE 0x0001, and their XCDR2 `@final` forms 0x0006/0x0007 (a Python
/// writer asking for XCDR2 sends those; for these types the body is identical). Trailing bytes (CDR padding) are
/// ignored.
fn decode_cdr<M: Walk + Default>(bytes: &[u8], payload_len: usize) -> Result<M, DecodeError> {
    let need = ENCAP_LEN + payload_len;
    if bytes.len() < need {
        return Err(DecodeError::Truncated {
            got: bytes.len(),
            need,
        });
    }
    let kind = u16::from_be_bytes([bytes[0], bytes[1]]);
    let big_endian = match kind {
        0x0000 | 0x0006 => true,
        0x0001 | 0x0007 => false,
        other => return Err(DecodeError::Encapsulation(other)),
    };
    let mut m = M::default();
    let mut d = Decoder {
        buf: &bytes[ENCAP_LEN..need],
        pos: 0,
        big_endian,
    };
    m.walk(&mut d);
    Ok(m)
}

impl LowCmd {
    /// The C struct image the CRC covers (1004 bytes, zero padding).
    pub fn c_image(&self) -> [u8; LOWCMD_C_SIZE] {
        let mut out = [0u8; LOWCMD_C_SIZE];
        let n = c_image(self, &mut out);
        debug_assert_eq!(n, LOWCMD_C_SIZE);
        out
    }
    /// CRC of the current content (the `crc` field itself is not covered).
    pub fn compute_crc(&self) -> u32 {
        unitree_crc(&self.c_image())
    }
    /// Stores the CRC of the current content in `crc`.
    pub fn seal(&mut self) {
        self.crc = self.compute_crc();
    }
    /// XCDR1 little-endian sample (header + 1000-byte payload).
    pub fn encode_cdr(&self) -> [u8; ENCAP_LEN + LOWCMD_CDR_SIZE] {
        let mut out = [0u8; ENCAP_LEN + LOWCMD_CDR_SIZE];
        let n = encode_cdr(self, &mut out);
        debug_assert_eq!(n, out.len());
        out
    }
    /// Decodes a CDR sample without checking the CRC.
    pub fn decode_cdr(bytes: &[u8]) -> Result<Self, DecodeError> {
        decode_cdr(bytes, LOWCMD_CDR_SIZE)
    }
    /// Decodes a CDR sample and checks its CRC.
    pub fn decode_checked(bytes: &[u8]) -> Result<Self, DecodeError> {
        let m = Self::decode_cdr(bytes)?;
        m.check_crc()?;
        Ok(m)
    }
    pub fn check_crc(&self) -> Result<(), DecodeError> {
        let computed = self.compute_crc();
        if computed == self.crc {
            Ok(())
        } else {
            Err(DecodeError::Crc {
                carried: self.crc,
                computed,
            })
        }
    }
}

impl LowState {
    /// The C struct image the CRC covers (2092 bytes, zero padding).
    pub fn c_image(&self) -> [u8; LOWSTATE_C_SIZE] {
        let mut out = [0u8; LOWSTATE_C_SIZE];
        let n = c_image(self, &mut out);
        debug_assert_eq!(n, LOWSTATE_C_SIZE);
        out
    }
    pub fn compute_crc(&self) -> u32 {
        unitree_crc(&self.c_image())
    }
    pub fn seal(&mut self) {
        self.crc = self.compute_crc();
    }
    /// XCDR1 little-endian sample (header + 2088-byte payload).
    pub fn encode_cdr(&self) -> [u8; ENCAP_LEN + LOWSTATE_CDR_SIZE] {
        let mut out = [0u8; ENCAP_LEN + LOWSTATE_CDR_SIZE];
        let n = encode_cdr(self, &mut out);
        debug_assert_eq!(n, out.len());
        out
    }
    /// Decodes a CDR sample without checking the CRC.
    pub fn decode_cdr(bytes: &[u8]) -> Result<Self, DecodeError> {
        decode_cdr(bytes, LOWSTATE_CDR_SIZE)
    }
    /// Decodes a CDR sample and checks its CRC: what the bridge does with every received frame.
    pub fn decode_checked(bytes: &[u8]) -> Result<Self, DecodeError> {
        let m = Self::decode_cdr(bytes)?;
        m.check_crc()?;
        Ok(m)
    }
    pub fn check_crc(&self) -> Result<(), DecodeError> {
        let computed = self.compute_crc();
        if computed == self.crc {
            Ok(())
        } else {
            Err(DecodeError::Crc {
                carried: self.crc,
                computed,
            })
        }
    }
}

impl ImuState {
    /// XCDR1 little-endian sample (header + 54-byte payload).
    pub fn encode_cdr(&self) -> [u8; ENCAP_LEN + IMUSTATE_CDR_SIZE] {
        let mut out = [0u8; ENCAP_LEN + IMUSTATE_CDR_SIZE];
        let n = encode_cdr(self, &mut out);
        debug_assert_eq!(n, out.len());
        out
    }
    /// Decodes a CDR sample (`rt/secondary_imu` carries no CRC).
    pub fn decode_cdr(bytes: &[u8]) -> Result<Self, DecodeError> {
        decode_cdr(bytes, IMUSTATE_CDR_SIZE)
    }
}
