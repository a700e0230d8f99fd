//! MAVLink frames in one UDP datagram, framed by hand so that every frame that is dropped is
//! counted for its reason: a bad CRC, a truncated or unparsable frame, an unknown message id.
//! (The `mavlink` crate's reader skips a frame with a bad CRC silently and searches on.) The
//! payloads themselves are (de)serialised by the crate's generated `common` dialect.
//!
//! MAVLink 2 frame (mavlink.io, "Serialization"): `0xFD`, payload length, incompatibility flags
//! (bit 0: signed), compatibility flags, sequence, system id, component id, message id (3 bytes,
//! little-endian), payload (trailing zeros truncated), CRC-16/MCRF4XX over everything after the
//! `0xFD` plus the message's CRC_EXTRA byte, then, if signed, the 13-byte signature
//! ([`crate::signing`]). MAVLink 1 (`0xFE`, no flags, one-byte id) is read too.

use mavlink::dialects::common::MavMessage;
use mavlink::{calculate_crc, MavHeader, MavlinkVersion, Message};

use crate::signing::{Signing, Verdict, SIGNATURE_LEN};

pub const STX_V1: u8 = 0xFE;
pub const STX_V2: u8 = 0xFD;
/// Incompatibility flag: the frame carries a signature.
pub const IFLAG_SIGNED: u8 = 0x01;
const V2_HEADER: usize = 10;
const V1_HEADER: usize = 6;
/// The longest MAVLink 2 frame: header, 255 payload bytes, CRC, signature.
pub const MAX_FRAME: usize = V2_HEADER + 255 + 2 + SIGNATURE_LEN;

/// What one frame of a datagram gave. Handed to a callback once, never stored: the large
/// variant costs nothing, and boxing it would allocate per frame.
#[allow(clippy::large_enum_variant)]
pub enum Parsed {
    Message(MavHeader, MavMessage),
    /// The CRC does not match (corrupted on the way): dropped.
    BadCrc,
    /// Cut short, unknown incompatibility flags, an unknown message id or a payload the
    /// dialect cannot parse: dropped.
    Malformed,
    /// Signing is on and the frame is not signed (or is MAVLink 1): dropped.
    Unsigned,
    /// Signing is on and the signature is wrong (another key) or replayed: dropped.
    BadSignature,
}

/// Serialises `msg` as one MAVLink 2 frame into `buf`, signed when `signing` is given; returns
/// its length. No allocation.
pub fn encode(
    header: MavHeader,
    msg: &MavMessage,
    signing: Option<&Signing>,
    buf: &mut [u8; MAX_FRAME],
) -> usize {
    let id = msg.message_id();
    let n = msg.ser(MavlinkVersion::V2, &mut buf[V2_HEADER..V2_HEADER + 255]);
    let signed = signing.is_some();
    buf[0] = STX_V2;
    buf[1] = n as u8;
    buf[2] = if signed { IFLAG_SIGNED } else { 0 };
    buf[3] = 0;
    buf[4] = header.sequence;
    buf[5] = header.system_id as u8;
    buf[6] = header.component_id;
    buf[7..10].copy_from_slice(&id.to_le_bytes()[..3]);
    let end = V2_HEADER + n;
    let crc = calculate_crc(&buf[1..end], MavMessage::extra_crc(id));
    buf[end..end + 2].copy_from_slice(&crc.to_le_bytes());
    match signing {
        Some(s) => {
            s.sign(&mut buf[..end + 2 + SIGNATURE_LEN]);
            end + 2 + SIGNATURE_LEN
        }
        _ => end + 2,
    }
}

/// Splits one datagram into frames and hands each to `out`. Bytes before a start marker are
/// skipped; after a bad CRC the search resumes one byte on, and the bytes skipped until the
/// next good frame are not counted again. With `signing` that rejects unsigned frames, only
/// correctly signed MAVLink 2 frames come out as messages.
pub fn decode(b: &[u8], signing: Option<&Signing>, mut out: impl FnMut(Parsed)) {
    let mut i = 0;
    // After a dropped frame: the junk that follows is part of it, not news.
    let mut resync = false;
    fn emit(p: Parsed, resync: &mut bool, out: &mut dyn FnMut(Parsed)) {
        if !*resync {
            out(p);
        }
        *resync = true;
    }
    while i < b.len() {
        let rest = &b[i..];
        let (len, hdr, id, version, signed) = match rest[0] {
            STX_V2 if rest.len() >= V2_HEADER + 2 => {
                let flags = rest[2];
                if flags & !IFLAG_SIGNED != 0 {
                    emit(Parsed::Malformed, &mut resync, &mut out);
                    i += 1;
                    continue;
                }
                let id = u32::from_le_bytes([rest[7], rest[8], rest[9], 0]);
                let signed = flags & IFLAG_SIGNED != 0;
                let len = V2_HEADER + rest[1] as usize + 2 + if signed { SIGNATURE_LEN } else { 0 };
                (len, V2_HEADER, id, MavlinkVersion::V2, signed)
            }
            STX_V1 if rest.len() >= V1_HEADER + 2 => {
                let len = V1_HEADER + rest[1] as usize + 2;
                (len, V1_HEADER, rest[5] as u32, MavlinkVersion::V1, false)
            }
            STX_V1 | STX_V2 => {
                emit(Parsed::Malformed, &mut resync, &mut out);
                break;
            }
            _ => {
                // Junk where a frame should start: one count for the run of it.
                emit(Parsed::Malformed, &mut resync, &mut out);
                i += 1;
                continue;
            }
        };
        if rest.len() < len {
            emit(Parsed::Malformed, &mut resync, &mut out);
            i += 1;
            continue;
        }
        let f = &rest[..len];
        let payload_end = hdr + f[1] as usize;
        let known = MavMessage::default_message_from_id(id).is_some();
        let crc = u16::from_le_bytes([f[payload_end], f[payload_end + 1]]);
        if !known || crc != calculate_crc(&f[1..payload_end], MavMessage::extra_crc(id)) {
            emit(
                if known {
                    Parsed::BadCrc
                } else {
                    Parsed::Malformed
                },
                &mut resync,
                &mut out,
            );
            i += 1;
            continue;
        }
        // A frame whose CRC holds: from here on each outcome is counted on its own.
        resync = false;
        i += len;
        if let Some(s) = signing {
            match s.verify(f, signed) {
                Verdict::Accept => {}
                Verdict::Unsigned => {
                    out(Parsed::Unsigned);
                    continue;
                }
                Verdict::BadSignature => {
                    out(Parsed::BadSignature);
                    continue;
                }
            }
        }
        let (sys, comp, seq) = match version {
            MavlinkVersion::V2 => (f[5], f[6], f[4]),
            MavlinkVersion::V1 => (f[3], f[4], f[2]),
        };
        match MavMessage::parse(version, id, &f[hdr..payload_end]) {
            Ok(m) => out(Parsed::Message(
                MavHeader {
                    system_id: sys as u32,
                    component_id: comp,
                    sequence: seq,
                },
                m,
            )),
            Err(_) => out(Parsed::Malformed),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{
        MavAutopilot, MavModeFlag, MavState, MavType, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA,
    };

    fn hb() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 6 << 16,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    const H: MavHeader = MavHeader {
        system_id: 7,
        component_id: 1,
        sequence: 42,
    };

    fn collect(b: &[u8]) -> Vec<Parsed> {
        let mut v = Vec::new();
        decode(b, None, |p| v.push(p));
        v
    }

    #[test]
    fn round_trip_agrees_with_the_crate() {
        let mut buf = [0u8; MAX_FRAME];
        let n = encode(H, &hb(), None, &mut buf);
        // The crate's own writer produces the same bytes.
        let mut theirs = Vec::new();
        mavlink::write_v2_msg(&mut theirs, H, &hb()).unwrap();
        assert_eq!(&buf[..n], &theirs[..]);
        let got = collect(&buf[..n]);
        assert_eq!(got.len(), 1);
        match &got[0] {
            Parsed::Message(h, m) => {
                assert_eq!((h.system_id, h.component_id, h.sequence), (7, 1, 42));
                assert_eq!(*m, hb());
            }
            _ => panic!("not a message"),
        }
    }

    #[test]
    fn bad_crc_is_reported_once_per_frame_and_the_next_frame_survives() {
        let mut a = [0u8; MAX_FRAME];
        let na = encode(H, &hb(), None, &mut a);
        let pos = MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            x: 1.0,
            ..Default::default()
        });
        let mut b = [0u8; MAX_FRAME];
        let nb = encode(H, &pos, None, &mut b);
        let mut d = a[..na].to_vec();
        d[12] ^= 0x10; // a payload bit
        d.extend_from_slice(&b[..nb]);
        let got = collect(&d);
        assert_eq!(got.len(), 2, "one bad CRC, then the position");
        assert!(matches!(got[0], Parsed::BadCrc));
        assert!(
            matches!(&got[1], Parsed::Message(_, MavMessage::LOCAL_POSITION_NED(p)) if p.x == 1.0)
        );
        // A flipped CRC byte, a flipped header byte: bad CRC too.
        for k in [na - 1, 4] {
            let mut d = a[..na].to_vec();
            d[k] ^= 1;
            let got = collect(&d);
            assert_eq!(got.len(), 1);
            assert!(matches!(got[0], Parsed::BadCrc));
        }
    }

    #[test]
    fn junk_and_truncation_are_malformed_never_a_panic() {
        let mut a = [0u8; MAX_FRAME];
        let n = encode(H, &hb(), None, &mut a);
        assert!(matches!(collect(&a[..n - 3])[..], [Parsed::Malformed]));
        assert!(matches!(collect(&[1, 2, 3])[..], [Parsed::Malformed]));
        assert!(collect(&[]).is_empty());
        let mut x = 0x1234_5678u32;
        for len in 0..400 {
            let g: Vec<u8> = (0..len)
                .map(|_| {
                    x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                    (x >> 24) as u8
                })
                .collect();
            collect(&g);
        }
    }
}
