//! MAVLink 2 message signing (mavlink.io, "Message Signing"), as PX4 and ArduPilot implement it:
//! a frame with incompatibility flag 0x01 carries 13 more bytes after its CRC: link id (1),
//! timestamp (6, little-endian, units of 10 us since 2015-01-01 00:00 UTC) and the signature
//! (6): the first 48 bits of SHA-256(secret key (32 bytes) | frame from the 0xFD through the
//! timestamp).
//!
//! Sending: every frame is signed; the timestamp is the clock's, but at least one more than the
//! last one sent (strictly increasing on this link). Receiving: a frame is accepted only if its
//! signature matches the key and its timestamp is after the last one accepted from the same
//! stream (link id, system, component); the first frame of a new stream must not be more than
//! a minute behind our own timestamp (the newest of the clock and every accepted timestamp).
//! Unsigned frames (and MAVLink 1) are rejected unless `accept_unsigned`. The key is never
//! printed (`Debug` shows its length only). [`SigningConfig`] is the bridge config's
//! `[signing]` table.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// link id + timestamp + signature.
pub const SIGNATURE_LEN: usize = 13;
/// 2015-01-01 00:00:00 UTC in Unix seconds.
const EPOCH_2015_S: u64 = 1_420_070_400;
/// One minute in signing timestamp units (10 us).
const ONE_MINUTE: u64 = 6_000_000;
const MASK_48: u64 = (1 << 48) - 1;
/// Streams remembered (link id, system, component); the oldest is replaced beyond this.
const STREAMS: usize = 16;

/// What the receiver decided about one frame whose CRC was good.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    Accept,
    /// Not signed, and unsigned frames are not accepted.
    Unsigned,
    /// Signed with another key, or a timestamp not after the stream's last one (a replay).
    BadSignature,
}

#[derive(Debug, Clone, Copy, Default)]
struct Stream {
    link: u8,
    system: u8,
    component: u8,
    timestamp: u64,
    used: bool,
}

struct RxState {
    streams: [Stream; STREAMS],
    next: usize,
    /// The newest timestamp seen: the clock's or an accepted frame's.
    local: u64,
}

pub struct Signing {
    key: [u8; 32],
    link_id: u8,
    accept_unsigned: bool,
    /// The last timestamp sent.
    tx: AtomicU64,
    rx: Mutex<RxState>,
}

impl std::fmt::Debug for Signing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "Signing {{ key: <32 bytes>, link_id: {}, accept_unsigned: {} }}",
            self.link_id, self.accept_unsigned
        )
    }
}

/// Now as a signing timestamp: 10 us units since 2015-01-01 00:00 UTC (0 before it).
pub fn clock_timestamp() -> u64 {
    let us = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_micros() as u64)
        .unwrap_or(0);
    (us.saturating_sub(EPOCH_2015_S * 1_000_000) / 10) & MASK_48
}

/// The 6-byte signature of a signed frame `f` (its last 6 bytes excluded from the hash).
fn signature(key: &[u8; 32], f: &[u8]) -> [u8; 6] {
    let mut h = Sha256::new();
    h.update(key);
    h.update(&f[..f.len() - 6]);
    let d = h.finalize();
    let mut s = [0u8; 6];
    s.copy_from_slice(&d[..6]);
    s
}

impl Signing {
    pub fn new(key: [u8; 32], link_id: u8, accept_unsigned: bool) -> Signing {
        Signing {
            key,
            link_id,
            accept_unsigned,
            tx: AtomicU64::new(0),
            rx: Mutex::new(RxState {
                streams: [Stream::default(); STREAMS],
                next: 0,
                local: 0,
            }),
        }
    }

    /// Fills the last 13 bytes of `f` (a frame with the signed flag set and its CRC written):
    /// link id, a fresh timestamp, the signature.
    pub fn sign(&self, f: &mut [u8]) {
        let now = clock_timestamp();
        let mut last = self.tx.load(Ordering::Relaxed);
        let ts = loop {
            let ts = now.max(last + 1) & MASK_48;
            match self
                .tx
                .compare_exchange_weak(last, ts, Ordering::AcqRel, Ordering::Relaxed)
            {
                Ok(_) => break ts,
                Err(l) => last = l,
            }
        };
        let n = f.len();
        f[n - 13] = self.link_id;
        f[n - 12..n - 6].copy_from_slice(&ts.to_le_bytes()[..6]);
        let s = signature(&self.key, f);
        f[n - 6..].copy_from_slice(&s);
    }

    /// Checks frame `f` (whole, CRC already good; `signed`: its flag). MAVLink 2 layout: system
    /// id at 5, component at 6.
    pub fn verify(&self, f: &[u8], signed: bool) -> Verdict {
        if !signed {
            return if self.accept_unsigned {
                Verdict::Accept
            } else {
                Verdict::Unsigned
            };
        }
        let n = f.len();
        if n < 12 + SIGNATURE_LEN || signature(&self.key, f) != f[n - 6..] {
            return Verdict::BadSignature;
        }
        let link = f[n - 13];
        let mut b = [0u8; 8];
        b[..6].copy_from_slice(&f[n - 12..n - 6]);
        let ts = u64::from_le_bytes(b);
        let (system, component) = (f[5], f[6]);
        let mut st = self.rx.lock().unwrap_or_else(|p| p.into_inner());
        st.local = st.local.max(clock_timestamp());
        let k = st.streams.iter().position(|s| {
            s.used && s.link == link && s.system == system && s.component == component
        });
        match k {
            Some(k) if ts <= st.streams[k].timestamp => return Verdict::BadSignature,
            Some(k) => st.streams[k].timestamp = ts,
            None => {
                if ts + ONE_MINUTE < st.local {
                    return Verdict::BadSignature;
                }
                let at = st.next % STREAMS;
                st.streams[at] = Stream {
                    link,
                    system,
                    component,
                    timestamp: ts,
                    used: true,
                };
                st.next += 1;
            }
        }
        st.local = st.local.max(ts);
        Verdict::Accept
    }
}

/// A 32-byte key from 64 hex digits or standard base64 (44 characters with padding);
/// surrounding whitespace is ignored. The error never repeats the text.
pub fn parse_key(text: &str) -> Result<[u8; 32], String> {
    let t = text.trim();
    let bad = || {
        "expected 32 bytes as 64 hex digits or 44 base64 characters (the key is not shown)"
            .to_string()
    };
    let mut key = [0u8; 32];
    if t.len() == 64 && t.bytes().all(|c| c.is_ascii_hexdigit()) {
        for (k, out) in key.iter_mut().enumerate() {
            *out = u8::from_str_radix(&t[2 * k..2 * k + 2], 16).map_err(|_| bad())?;
        }
        return Ok(key);
    }
    let v = base64_decode(t).ok_or_else(bad)?;
    if v.len() != 32 {
        return Err(bad());
    }
    key.copy_from_slice(&v);
    Ok(key)
}

fn base64_decode(t: &str) -> Option<Vec<u8>> {
    let val = |c: u8| -> Option<u32> {
        Some(match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            _ => return None,
        } as u32)
    };
    let s = t.trim_end_matches('=').as_bytes();
    if !t.len().is_multiple_of(4) || t.len() - s.len() > 2 {
        return None;
    }
    let mut out = Vec::with_capacity(s.len() * 3 / 4);
    for chunk in s.chunks(4) {
        let mut acc = 0u32;
        for (k, &c) in chunk.iter().enumerate() {
            acc |= val(c)? << (18 - 6 * k);
        }
        let bytes = acc.to_be_bytes();
        out.extend_from_slice(&bytes[1..chunk.len()]);
    }
    Some(out)
}

/// MAVLink 2 message signing (mavlink.io, "Message Signing"; `crate::signing`): the secret
/// key shared with the autopilots (set it there too: PX4 and ArduPilot keep it in their own
/// storage, e.g. with a ground station's "setup signing"). Exactly one of `key` and `key_file`.
#[derive(Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SigningConfig {
    /// The 32-byte key as 64 hex digits or 44 base64 characters. Never written out or logged.
    #[serde(default, skip_serializing)]
    pub key: Option<String>,
    /// A file holding the key in the same form (keep it readable by this user only); a
    /// relative path is relative to the config file's folder.
    #[serde(default)]
    pub key_file: Option<std::path::PathBuf>,
    /// Our link id in the signature (0 .. 255), one per link of the autopilot.
    #[serde(default = "d_link_id")]
    pub link_id: u8,
    /// Also accept unsigned frames (migration only: an attacker's frames are then accepted).
    #[serde(default)]
    pub accept_unsigned: bool,
}

impl std::fmt::Debug for SigningConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SigningConfig")
            .field("key", &self.key.as_ref().map(|_| "<not shown>"))
            .field("key_file", &self.key_file)
            .field("link_id", &self.link_id)
            .field("accept_unsigned", &self.accept_unsigned)
            .finish()
    }
}

impl SigningConfig {
    /// The 32-byte key (from `key` or read from `key_file`); errors never contain it.
    pub fn load_key(&self) -> Result<[u8; 32], String> {
        match (&self.key, &self.key_file) {
            (Some(k), None) => parse_key(k).map_err(|e| format!("signing.key: {e}")),
            (None, Some(f)) => {
                let text = std::fs::read_to_string(f)
                    .map_err(|e| format!("signing.key_file: {}: {e}", f.display()))?;
                parse_key(&text).map_err(|e| format!("signing.key_file: {}: {e}", f.display()))
            }
            _ => Err("signing: give exactly one of key and key_file".into()),
        }
    }
}

fn d_link_id() -> u8 {
    1
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mavframe::{decode, encode, Parsed, MAX_FRAME};
    use mavlink::dialects::common::{MavMessage, LOCAL_POSITION_NED_DATA};
    use mavlink::MavHeader;

    const H: MavHeader = MavHeader {
        system_id: 3,
        component_id: 1,
        sequence: 0,
    };

    fn frame(s: Option<&Signing>) -> Vec<u8> {
        let m = MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            x: 5.0,
            ..Default::default()
        });
        let mut b = [0u8; MAX_FRAME];
        let n = encode(H, &m, s, &mut b);
        b[..n].to_vec()
    }

    fn verdicts(f: &[u8], s: &Signing) -> Vec<&'static str> {
        let mut v = Vec::new();
        decode(f, Some(s), |p| {
            v.push(match p {
                Parsed::Message(..) => "ok",
                Parsed::BadCrc => "crc",
                Parsed::Malformed => "malformed",
                Parsed::Unsigned => "unsigned",
                Parsed::BadSignature => "signature",
            })
        });
        v
    }

    #[test]
    fn keys_parse_from_hex_and_base64_and_errors_hide_the_text() {
        let hex = "00112233445566778899aabbccddeeff00112233445566778899AABBCCDDEEFF";
        let k = parse_key(hex).unwrap();
        assert_eq!(k[1], 0x11);
        assert_eq!(k[31], 0xff);
        // The same 32 bytes in base64.
        let b64 = "ABEiM0RVZneImaq7zN3u/wARIjNEVWZ3iJmqu8zd7v8=";
        assert_eq!(parse_key(b64).unwrap(), k);
        let e = parse_key("secret-passphrase").unwrap_err();
        assert!(!e.contains("secret"), "{e}");
        assert!(parse_key(&hex[..62]).is_err());
    }

    #[test]
    fn signed_frames_verify_only_with_the_same_key_and_never_twice() {
        let tx = Signing::new([7; 32], 1, false);
        let rx = Signing::new([7; 32], 2, false);
        let other = Signing::new([8; 32], 1, false);
        let f = frame(Some(&tx));
        assert_eq!(f[2] & 1, 1, "signed flag");
        assert_eq!(verdicts(&f, &rx), ["ok"]);
        // The same frame again: a replay.
        assert_eq!(verdicts(&f, &rx), ["signature"]);
        // A newer frame of the same stream is fine.
        assert_eq!(verdicts(&frame(Some(&tx)), &rx), ["ok"]);
        // Another key.
        let g = frame(Some(&other));
        assert_eq!(verdicts(&g, &rx), ["signature"]);
        // Unsigned.
        assert_eq!(verdicts(&frame(None), &rx), ["unsigned"]);
        let lenient = Signing::new([7; 32], 2, true);
        assert_eq!(verdicts(&frame(None), &lenient), ["ok"]);
        // A tampered signature byte (CRC still good: it covers the frame before the signature).
        let mut t = frame(Some(&tx));
        let n = t.len();
        t[n - 1] ^= 1;
        assert_eq!(verdicts(&t, &rx), ["signature"]);
        // Timestamps increase strictly even within one 10 us tick.
        let a = frame(Some(&tx));
        let b = frame(Some(&tx));
        let ts = |f: &[u8]| {
            let n = f.len();
            let mut x = [0u8; 8];
            x[..6].copy_from_slice(&f[n - 12..n - 6]);
            u64::from_le_bytes(x)
        };
        assert!(ts(&b) > ts(&a));
        // Roughly now: within a day of the clock.
        assert!(ts(&a).abs_diff(clock_timestamp()) < 8_640_000_000);
    }

    /// A signed HEARTBEAT made by pymavlink 2.4.50 (the reference implementation): key bytes
    /// 0..32, link id 3, timestamp 0x0123456789, system 1, component 1, sequence 42.
    const PYMAVLINK_HEARTBEAT: &str =
        "fd0901002a010100000000000600020c510403b99e03896745230100fc069e0444f2";

    fn unhex(t: &str) -> Vec<u8> {
        (0..t.len() / 2)
            .map(|k| u8::from_str_radix(&t[2 * k..2 * k + 2], 16).unwrap())
            .collect()
    }

    #[test]
    fn agrees_with_the_reference_implementation() {
        let f = unhex(PYMAVLINK_HEARTBEAT);
        let mut key = [0u8; 32];
        for (k, b) in key.iter_mut().enumerate() {
            *b = k as u8;
        }
        let n = f.len();
        assert_eq!(
            signature(&key, &f),
            f[n - 6..],
            "the signature pymavlink made"
        );
        // Its CRC and framing hold; with signing on, only its age (2015) is refused.
        let mut v = Vec::new();
        decode(&f, None, |p| v.push(matches!(p, Parsed::Message(..))));
        assert_eq!(v, [true]);
        assert_eq!(verdicts(&f, &Signing::new(key, 1, false)), ["signature"]);
    }

    #[test]
    fn a_new_stream_more_than_a_minute_old_is_refused() {
        let rx = Signing::new([7; 32], 2, false);
        let mut f = frame(Some(&Signing::new([7; 32], 1, false)));
        let n = f.len();
        let old = clock_timestamp() - 2 * ONE_MINUTE;
        f[n - 12..n - 6].copy_from_slice(&old.to_le_bytes()[..6]);
        let s = signature(&[7; 32], &f);
        f[n - 6..].copy_from_slice(&s);
        assert_eq!(verdicts(&f, &rx), ["signature"]);
    }
}
