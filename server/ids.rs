//! Opaque identifiers and secrets.
//!
//! Ids are a short type prefix and 16 random base32 characters (80 bits): unique without a central
//! counter (so PostgreSQL and SQLite behave the same), stable across restarts, and readable in logs.
//! Tokens carry 160 random bits; only their SHA-256 is stored, which is enough for secrets of that
//! entropy (a slow password hash buys nothing against brute force of 2^160).

use rand::{RngCore, SeedableRng, rngs::StdRng};
use sha2::{Digest, Sha256};

const ALPHABET: &[u8; 32] = b"abcdefghijklmnopqrstuvwxyz234567";

fn random_base32(chars: usize) -> String {
    let mut rng = StdRng::from_os_rng();
    let mut bytes = vec![0u8; chars];
    rng.fill_bytes(&mut bytes);
    bytes.iter().map(|b| ALPHABET[(b & 31) as usize] as char).collect()
}

/// A new id such as `site_k3j5…`.
pub fn new_id(prefix: &str) -> String {
    format!("{prefix}_{}", random_base32(16))
}

/// A new bearer token: `stk_` followed by 32 base32 characters.
pub fn new_token() -> String {
    format!("stk_{}", random_base32(32))
}

/// Lower-case hex of the SHA-256 of `data`.
pub fn sha256_hex(data: &[u8]) -> String {
    to_hex(&Sha256::digest(data))
}

/// Lower-case hex of bytes.
pub fn to_hex(bytes: &[u8]) -> String {
    const HEX: &[u8; 16] = b"0123456789abcdef";
    let mut s = String::with_capacity(bytes.len() * 2);
    for b in bytes {
        s.push(HEX[(b >> 4) as usize] as char);
        s.push(HEX[(b & 15) as usize] as char);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_prefixed_and_distinct() {
        let a = new_id("site");
        let b = new_id("site");
        assert!(a.starts_with("site_") && a.len() == 21);
        assert_ne!(a, b);
    }

    #[test]
    fn sha256_matches_known_vector() {
        assert_eq!(sha256_hex(b"abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
    }
}
