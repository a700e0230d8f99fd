//! The Zenoh payload of one message: its `#[repr(C)]` bytes as they lie in memory
//! (little-endian: uam runs on little-endian hosts only, checked at compile time), with the
//! message's iceoryx2 type name, which carries its version (`uam_state_v2`), as the
//! attachment. docs/BRIDGE.md ("Over a network: Zenoh") gives the offsets for other clients.

use iceoryx2::prelude::ZeroCopySend;

#[cfg(target_endian = "big")]
compile_error!("the Zenoh payload is the little-endian in-memory layout of the messages");

/// Why a received payload was refused before validation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum WireReject {
    /// No attachment, or another type name or version than this binary speaks.
    #[error("wrong message type or version")]
    Type,
    /// The payload is not exactly one message long.
    #[error("wrong payload size")]
    Size,
}

/// The attachment that names a message's type and version: the iceoryx2 type name.
pub fn type_name<T: ZeroCopySend>() -> &'static str {
    // SAFETY: returns the static type-name string, no other effect.
    unsafe { <T as ZeroCopySend>::type_name() }
}

/// The message's bytes, as the payload.
pub fn encode<T: ZeroCopySend + Copy>(value: &T) -> &[u8] {
    // SAFETY: the messages are `#[repr(C)]` plain numbers with explicit padding fields, so
    // every byte is initialised; the slice borrows `value` for its lifetime.
    unsafe {
        std::slice::from_raw_parts((value as *const T).cast::<u8>(), std::mem::size_of::<T>())
    }
}

/// Checks the attachment and the size, then copies the message out (any bit pattern is a
/// valid message: the numbers are checked by the message's own `validate` afterwards).
pub fn decode<T: ZeroCopySend + Copy>(
    payload: &[u8],
    attachment: Option<&[u8]>,
) -> Result<T, WireReject> {
    if attachment != Some(type_name::<T>().as_bytes()) {
        return Err(WireReject::Type);
    }
    if payload.len() != std::mem::size_of::<T>() {
        return Err(WireReject::Size);
    }
    // SAFETY: exactly size_of::<T>() bytes; T is plain numbers (every bit pattern valid);
    // read_unaligned because a received buffer has no alignment guarantee.
    Ok(unsafe { std::ptr::read_unaligned(payload.as_ptr().cast::<T>()) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use uam_msg::{CommandV1, StateV2};

    #[test]
    fn round_trip_and_refusals() {
        let s = StateV2 {
            seq: 7,
            position: [1.0, -2.0, 3.5],
            ..StateV2::ZERO
        };
        let bytes = encode(&s).to_vec();
        assert_eq!(bytes.len(), 328);
        // Offsets of docs/BRIDGE.md: seq at 0, position at 40.
        assert_eq!(&bytes[0..8], &7u64.to_le_bytes());
        assert_eq!(&bytes[40..48], &1.0f64.to_le_bytes());
        let back: StateV2 = decode(&bytes, Some(b"uam_state_v2")).unwrap();
        assert_eq!(back, s);
        assert_eq!(
            decode::<StateV2>(&bytes, Some(b"uam_command_v1")),
            Err(WireReject::Type)
        );
        assert_eq!(decode::<StateV2>(&bytes, None), Err(WireReject::Type));
        assert_eq!(
            decode::<StateV2>(&bytes[..100], Some(b"uam_state_v2")),
            Err(WireReject::Size)
        );
        assert_eq!(std::mem::size_of::<CommandV1>(), 168);
        assert_eq!(type_name::<CommandV1>(), "uam_command_v1");
    }
}
