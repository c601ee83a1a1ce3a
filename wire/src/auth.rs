//! Control identity: the secret of a control lease and the signature every message of its
//! holder carries.
//!
//! A lease has a public id (16 hex digits, random) and a secret (128 random bits from the
//! operating system, 32 hex digits) that the controller hands out once, in the reply to
//! `acquire`, which zenoh routes to the querier alone. Afterwards the secret never crosses
//! the network: each message of the holder — command, heartbeat, set-point, twist — goes
//! with a zenoh *attachment* holding its tag
//!
//! tag = HMAC-SHA256(secret, key ‖ 0x00 ‖ payload)      (RFC 2104, FIPS 180-4)
//!
//! in 64 lowercase hex digits, where `key` is the key expression the message is sent on and
//! `payload` its exact bytes. Whoever sees a message (a recorder, a subscriber of the
//! public endpoint) learns neither the secret nor a tag for any other message; with the
//! `seq` every signed message carries, a message cannot be replayed either. In Python:
//! `hmac.new(bytes.fromhex(secret), key.encode() + b"\0" + payload, "sha256").hexdigest()`.

use hmac::{Hmac, Mac};
use sha2::Sha256;

/// Bytes of a lease secret (128 bits).
pub const SECRET_BYTES: usize = 16;

/// Bytes of a lease id (64 bits).
pub const LEASE_ID_BYTES: usize = 8;

/// Hex digits of a tag.
pub const TAG_HEX: usize = 64;

/// A lease secret (or a hand-over ticket). Its `Debug` form does not show it, and `==`
/// compares in constant time (`subtle`): how long a comparison takes tells nothing of
/// where a guess went wrong.
#[derive(Clone)]
pub struct Secret([u8; SECRET_BYTES]);

impl PartialEq for Secret {
    fn eq(&self, other: &Self) -> bool {
        use subtle::ConstantTimeEq;
        self.0.ct_eq(&other.0).into()
    }
}

impl Eq for Secret {}

impl std::fmt::Debug for Secret {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Secret(…)")
    }
}

impl Secret {
    /// A secret of these bytes (the controller draws them from the operating system).
    pub fn from_bytes(b: [u8; SECRET_BYTES]) -> Self {
        Self(b)
    }

    /// Parses 32 hex digits.
    ///
    /// # Example
    /// ```
    /// use zenarm_wire::auth::Secret;
    /// let s = Secret::from_hex("00112233445566778899aabbccddeeff").unwrap();
    /// assert_eq!(s.to_hex(), "00112233445566778899aabbccddeeff");
    /// assert!(Secret::from_hex("0011").is_none() && Secret::from_hex(&"g".repeat(32)).is_none());
    /// ```
    pub fn from_hex(s: &str) -> Option<Self> {
        let mut b = [0u8; SECRET_BYTES];
        hex_into(s, &mut b)?;
        Some(Self(b))
    }

    /// 32 lowercase hex digits.
    pub fn to_hex(&self) -> String {
        to_hex(&self.0)
    }

    /// The tag of `payload` sent on `key` (64 hex digits).
    ///
    /// # Math
    /// HMAC-SHA256(K, m) = H((K ⊕ opad) ‖ H((K ⊕ ipad) ‖ m)) with m = key ‖ 0x00 ‖ payload
    /// (RFC 2104; RFC 4231 gives test vectors, checked in this crate's tests).
    pub fn sign(&self, key: &str, payload: &[u8]) -> String {
        to_hex(&self.mac(key, payload))
    }

    /// `true` when `tag` is the tag of `payload` on `key` (compared in constant time).
    ///
    /// # Example
    /// ```
    /// use zenarm_wire::auth::Secret;
    /// let s = Secret::from_bytes([7; 16]);
    /// let tag = s.sign("zenarm/rx60/cmd/home", b"{}");
    /// assert!(s.verify("zenarm/rx60/cmd/home", b"{}", tag.as_bytes()));
    /// assert!(!s.verify("zenarm/rx60/cmd/power", b"{}", tag.as_bytes())); // another key
    /// assert!(!s.verify("zenarm/rx60/cmd/home", b"{ }", tag.as_bytes())); // other bytes
    /// assert!(!Secret::from_bytes([8; 16]).verify("zenarm/rx60/cmd/home", b"{}", tag.as_bytes()));
    /// ```
    pub fn verify(&self, key: &str, payload: &[u8], tag: &[u8]) -> bool {
        let Ok(text) = std::str::from_utf8(tag) else { return false };
        let mut want = [0u8; 32];
        if hex_into(text.trim(), &mut want).is_none() {
            return false;
        }
        let mut m = self.hmac();
        m.update(key.as_bytes());
        m.update(&[0]);
        m.update(payload);
        m.verify_slice(&want).is_ok()
    }

    fn hmac(&self) -> Hmac<Sha256> {
        // HMAC takes keys of any length; this cannot fail.
        match <Hmac<Sha256> as Mac>::new_from_slice(&self.0) {
            Ok(m) => m,
            Err(_) => unreachable_hmac(),
        }
    }

    fn mac(&self, key: &str, payload: &[u8]) -> [u8; 32] {
        let mut m = self.hmac();
        m.update(key.as_bytes());
        m.update(&[0]);
        m.update(payload);
        m.finalize().into_bytes().into()
    }
}

#[cold]
fn unreachable_hmac() -> Hmac<Sha256> {
    // `new_from_slice` only fails for fixed-size keys; HMAC has none. Keep a defined value
    // anyway (an all-zero key) rather than a panic on a path the network reaches.
    <Hmac<Sha256> as hmac::digest::KeyInit>::new(&Default::default())
}

/// A public lease id: 16 lowercase hex digits.
///
/// # Example
/// ```
/// use zenarm_wire::auth::lease_id_hex;
/// assert_eq!(lease_id_hex([0xab; 8]), "abababababababab");
/// ```
pub fn lease_id_hex(b: [u8; LEASE_ID_BYTES]) -> String {
    to_hex(&b)
}

/// `true` for a well-formed lease id (16 lowercase hex digits).
pub fn valid_lease_id(s: &str) -> bool {
    s.len() == 2 * LEASE_ID_BYTES && s.bytes().all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
}

fn to_hex(b: &[u8]) -> String {
    const D: &[u8; 16] = b"0123456789abcdef";
    let mut s = String::with_capacity(2 * b.len());
    for &x in b {
        s.push(D[(x >> 4) as usize] as char);
        s.push(D[(x & 15) as usize] as char);
    }
    s
}

fn hex_into(s: &str, out: &mut [u8]) -> Option<()> {
    let b = s.as_bytes();
    if b.len() != 2 * out.len() {
        return None;
    }
    let nib = |c: u8| match c {
        b'0'..=b'9' => Some(c - b'0'),
        b'a'..=b'f' => Some(c - b'a' + 10),
        b'A'..=b'F' => Some(c - b'A' + 10),
        _ => None,
    };
    for (i, o) in out.iter_mut().enumerate() {
        *o = (nib(b[2 * i])? << 4) | nib(b[2 * i + 1])?;
    }
    Some(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hmac_sha256_matches_rfc_4231_test_case_2() {
        // RFC 4231 §4.3: key "Jefe", data "what do ya want for nothing?". Our message is
        // key ‖ 0 ‖ payload, so split the data at a byte we can make the separator: check
        // the primitive itself on the RFC's data instead.
        let mut m = <Hmac<Sha256> as Mac>::new_from_slice(b"Jefe").unwrap_or_else(|_| unreachable_hmac());
        m.update(b"what do ya want for nothing?");
        let tag: [u8; 32] = m.finalize().into_bytes().into();
        assert_eq!(to_hex(&tag), "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843");
    }

    #[test]
    fn the_tag_covers_key_and_payload_and_their_boundary() {
        let s = Secret::from_bytes([1; 16]);
        // "a/b" ‖ 0 ‖ "c" differs from "a/b\0c" split elsewhere: the separator is part of it.
        assert_ne!(s.sign("a/b", b"c"), s.sign("a/", b"bc"));
        assert_eq!(s.sign("k", b"p").len(), TAG_HEX);
        assert!(!s.verify("k", b"p", b"not hex at all"));
        assert!(!s.verify("k", b"p", &[0xff, 0xfe]));
    }
}
