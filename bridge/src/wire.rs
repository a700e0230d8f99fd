//! The arm adapter's and the wrist sensor's UDP frames (docs/BRIDGE.md, "UDP frames").
//!
//! Fixed-size little-endian datagrams, one frame per datagram:
//!
//! | offset | type | field |
//! |---|---|---|
//! | 0 | `[u8; 4]` | magic: `UAMJ` joint state, `UAMT` joint torque, `UAMW` wrench |
//! | 4 | `u16` | version, 1 |
//! | 6 | `u16` | n_joints in use (joint frames; 0 in the wrench frame) |
//! | 8 | `u32` | seq, increasing by one per frame sent (wraps) |
//! | 12 | `u32` | flags |
//! | 16 | `u64` | stamp_ns, the sender's clock (informational) |
//! | 24 | `f64` x k | payload (`k` = 12 joint state, 6 torque, 6 wrench) |
//! | 24 + 8k | `u32` | CRC-32 (IEEE 802.3, as zlib's `crc32`) of bytes 0 .. 24 + 8k |
//!
//! A datagram of the wrong length, magic, version or CRC, with more joints than fit, or with a
//! non-finite value is rejected (the receiver counts it and drops it; never panics).

use uam_msg::MAX_JOINTS;

pub const VERSION: u16 = 1;
pub const MAGIC_JOINTS: [u8; 4] = *b"UAMJ";
pub const MAGIC_TORQUE: [u8; 4] = *b"UAMT";
pub const MAGIC_WRENCH: [u8; 4] = *b"UAMW";
const HEADER: usize = 24;

/// Joint state frame: `q[6]` (rad) then `qd[6]` (rad/s), entries past n_joints zero.
pub const JOINTS_LEN: usize = HEADER + 8 * 2 * MAX_JOINTS + 4;
/// Joint torque frame: `tau[6]` (N m).
pub const TORQUE_LEN: usize = HEADER + 8 * MAX_JOINTS + 4;
/// Wrench frame: `[fx, fy, fz, tx, ty, tz]` (N, N m).
pub const WRENCH_LEN: usize = HEADER + 8 * 6 + 4;

/// `flags` of a torque frame: the bridge is in failsafe; the adapter must hold the servos at
/// their present angles and ignore `tau`.
pub const TORQUE_FLAG_HOLD: u32 = 1;
/// `flags` of a wrench frame: the sensor reports a fault or saturation; the bridge fails safe.
pub const WRENCH_FLAG_FAULT: u32 = 1;

#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    #[error("wrong length {0}")]
    Length(usize),
    #[error("wrong magic")]
    Magic,
    #[error("unsupported version {0}")]
    Version(u16),
    #[error("CRC mismatch")]
    Crc,
    #[error("{0} joints (at most {MAX_JOINTS})")]
    Joints(u16),
    #[error("non-finite value")]
    NonFinite,
}

const fn crc_table() -> [u32; 256] {
    let mut t = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
            k += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
}

static CRC_TABLE: [u32; 256] = crc_table();

/// CRC-32/ISO-HDLC (zlib, Ethernet): reflected polynomial 0xEDB88320, init and xorout
/// 0xFFFFFFFF. `crc32(b"123456789") == 0xCBF43926`.
pub fn crc32(data: &[u8]) -> u32 {
    let mut c = 0xFFFF_FFFFu32;
    for &b in data {
        c = CRC_TABLE[((c ^ b as u32) & 0xFF) as usize] ^ (c >> 8);
    }
    c ^ 0xFFFF_FFFF
}

/// The common header of every frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Header {
    pub n_joints: u16,
    pub seq: u32,
    pub flags: u32,
    pub stamp_ns: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointFrame {
    pub header: Header,
    pub q: [f64; MAX_JOINTS],
    pub qd: [f64; MAX_JOINTS],
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TorqueFrame {
    pub header: Header,
    pub tau: [f64; MAX_JOINTS],
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WrenchFrame {
    pub header: Header,
    pub wrench: [f64; 6],
}

fn put_header(buf: &mut [u8], magic: [u8; 4], h: &Header) {
    buf[0..4].copy_from_slice(&magic);
    buf[4..6].copy_from_slice(&VERSION.to_le_bytes());
    buf[6..8].copy_from_slice(&h.n_joints.to_le_bytes());
    buf[8..12].copy_from_slice(&h.seq.to_le_bytes());
    buf[12..16].copy_from_slice(&h.flags.to_le_bytes());
    buf[16..24].copy_from_slice(&h.stamp_ns.to_le_bytes());
}

fn put_f64s(buf: &mut [u8], at: usize, v: &[f64]) -> usize {
    let mut o = at;
    for x in v {
        buf[o..o + 8].copy_from_slice(&x.to_le_bytes());
        o += 8;
    }
    o
}

fn seal(buf: &mut [u8], end: usize) {
    let c = crc32(&buf[..end]);
    buf[end..end + 4].copy_from_slice(&c.to_le_bytes());
}

fn u16_at(b: &[u8], o: usize) -> u16 {
    u16::from_le_bytes([b[o], b[o + 1]])
}
fn u32_at(b: &[u8], o: usize) -> u32 {
    u32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]])
}
fn u64_at(b: &[u8], o: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[o..o + 8]);
    u64::from_le_bytes(a)
}
fn f64_at(b: &[u8], o: usize) -> f64 {
    f64::from_bits(u64_at(b, o))
}

/// Checks length, magic, version and CRC; returns the header.
fn open(b: &[u8], magic: [u8; 4], len: usize) -> Result<Header, WireError> {
    if b.len() != len {
        return Err(WireError::Length(b.len()));
    }
    if b[0..4] != magic {
        return Err(WireError::Magic);
    }
    let v = u16_at(b, 4);
    if v != VERSION {
        return Err(WireError::Version(v));
    }
    if crc32(&b[..len - 4]) != u32_at(b, len - 4) {
        return Err(WireError::Crc);
    }
    Ok(Header {
        n_joints: u16_at(b, 6),
        seq: u32_at(b, 8),
        flags: u32_at(b, 12),
        stamp_ns: u64_at(b, 16),
    })
}

fn read_f64s<const N: usize>(b: &[u8], at: usize) -> Result<[f64; N], WireError> {
    let mut v = [0.0; N];
    for (k, x) in v.iter_mut().enumerate() {
        *x = f64_at(b, at + 8 * k);
        if !x.is_finite() {
            return Err(WireError::NonFinite);
        }
    }
    Ok(v)
}

impl JointFrame {
    pub fn encode(&self, buf: &mut [u8; JOINTS_LEN]) {
        put_header(buf, MAGIC_JOINTS, &self.header);
        let o = put_f64s(buf, HEADER, &self.q);
        let o = put_f64s(buf, o, &self.qd);
        seal(buf, o);
    }
    pub fn decode(b: &[u8]) -> Result<JointFrame, WireError> {
        let header = open(b, MAGIC_JOINTS, JOINTS_LEN)?;
        if header.n_joints as usize > MAX_JOINTS {
            return Err(WireError::Joints(header.n_joints));
        }
        Ok(JointFrame {
            header,
            q: read_f64s(b, HEADER)?,
            qd: read_f64s(b, HEADER + 8 * MAX_JOINTS)?,
        })
    }
}

impl TorqueFrame {
    pub fn encode(&self, buf: &mut [u8; TORQUE_LEN]) {
        put_header(buf, MAGIC_TORQUE, &self.header);
        let o = put_f64s(buf, HEADER, &self.tau);
        seal(buf, o);
    }
    pub fn decode(b: &[u8]) -> Result<TorqueFrame, WireError> {
        let header = open(b, MAGIC_TORQUE, TORQUE_LEN)?;
        if header.n_joints as usize > MAX_JOINTS {
            return Err(WireError::Joints(header.n_joints));
        }
        Ok(TorqueFrame {
            header,
            tau: read_f64s(b, HEADER)?,
        })
    }
}

impl WrenchFrame {
    pub fn encode(&self, buf: &mut [u8; WRENCH_LEN]) {
        put_header(buf, MAGIC_WRENCH, &self.header);
        let o = put_f64s(buf, HEADER, &self.wrench);
        seal(buf, o);
    }
    pub fn decode(b: &[u8]) -> Result<WrenchFrame, WireError> {
        let header = open(b, MAGIC_WRENCH, WRENCH_LEN)?;
        Ok(WrenchFrame {
            header,
            wrench: read_f64s(b, HEADER)?,
        })
    }
}

/// `seq` of a new frame is after `last` (wrap-aware: within half the u32 range ahead).
pub fn seq_after(seq: u32, last: Option<u32>) -> bool {
    match last {
        None => true,
        Some(l) => {
            let d = seq.wrapping_sub(l);
            d != 0 && d < 0x8000_0000
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
    }

    #[test]
    fn lengths() {
        assert_eq!(JOINTS_LEN, 124);
        assert_eq!(TORQUE_LEN, 76);
        assert_eq!(WRENCH_LEN, 76);
    }

    #[test]
    fn joint_round_trip_and_layout() {
        let f = JointFrame {
            header: Header {
                n_joints: 2,
                seq: 7,
                flags: 0,
                stamp_ns: 123,
            },
            q: [1.5, -0.25, 0.0, 0.0, 0.0, 0.0],
            qd: [0.1, 0.2, 0.0, 0.0, 0.0, 0.0],
        };
        let mut b = [0u8; JOINTS_LEN];
        f.encode(&mut b);
        assert_eq!(&b[0..4], b"UAMJ");
        assert_eq!(&b[4..6], &[1, 0]);
        assert_eq!(&b[6..8], &[2, 0]);
        assert_eq!(&b[8..12], &[7, 0, 0, 0]);
        assert_eq!(&b[24..32], &1.5f64.to_le_bytes());
        assert_eq!(&b[72..80], &0.1f64.to_le_bytes());
        assert_eq!(JointFrame::decode(&b), Ok(f));
    }

    #[test]
    fn torque_and_wrench_round_trip() {
        let t = TorqueFrame {
            header: Header {
                n_joints: 2,
                seq: 1,
                flags: TORQUE_FLAG_HOLD,
                stamp_ns: 9,
            },
            tau: [0.5, -0.5, 0.0, 0.0, 0.0, 0.0],
        };
        let mut b = [0u8; TORQUE_LEN];
        t.encode(&mut b);
        assert_eq!(TorqueFrame::decode(&b), Ok(t));
        let w = WrenchFrame {
            header: Header {
                seq: 3,
                ..Header::default()
            },
            wrench: [1.0, 2.0, -3.0, 0.1, 0.2, 0.3],
        };
        let mut b = [0u8; WRENCH_LEN];
        w.encode(&mut b);
        assert_eq!(WrenchFrame::decode(&b), Ok(w));
        // A torque frame is not a wrench frame even though both are 76 bytes.
        let mut bt = [0u8; TORQUE_LEN];
        t.encode(&mut bt);
        assert_eq!(WrenchFrame::decode(&bt), Err(WireError::Magic));
    }

    #[test]
    fn malformed_frames_are_rejected() {
        let mut b = [0u8; WRENCH_LEN];
        WrenchFrame::default().encode(&mut b);
        assert_eq!(WrenchFrame::decode(&b[..10]), Err(WireError::Length(10)));
        assert_eq!(WrenchFrame::decode(&[]), Err(WireError::Length(0)));
        let mut c = b;
        c[30] ^= 1;
        assert_eq!(WrenchFrame::decode(&c), Err(WireError::Crc));
        let mut c = b;
        c[4] = 2;
        assert_eq!(WrenchFrame::decode(&c), Err(WireError::Version(2)));
        // A NaN with a valid CRC is still rejected.
        let w = WrenchFrame {
            wrench: [f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0],
            ..WrenchFrame::default()
        };
        w.encode(&mut b);
        assert_eq!(WrenchFrame::decode(&b), Err(WireError::NonFinite));
        let j = JointFrame {
            header: Header {
                n_joints: 7,
                ..Header::default()
            },
            ..JointFrame::default()
        };
        let mut b = [0u8; JOINTS_LEN];
        j.encode(&mut b);
        assert_eq!(JointFrame::decode(&b), Err(WireError::Joints(7)));
        // Random garbage of every length never panics.
        let mut x = 0x1234_5678u32;
        for len in 0..200 {
            let g: Vec<u8> = (0..len)
                .map(|_| {
                    x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                    (x >> 24) as u8
                })
                .collect();
            assert!(JointFrame::decode(&g).is_err());
            assert!(WrenchFrame::decode(&g).is_err());
        }
    }

    #[test]
    fn sequence_wraps() {
        assert!(seq_after(0, None));
        assert!(seq_after(5, Some(4)));
        assert!(!seq_after(4, Some(4)));
        assert!(!seq_after(3, Some(4)));
        assert!(seq_after(0, Some(u32::MAX)));
    }
}
