//! The optional shared key of the plant link: HMAC-SHA256 (RFC 2104,
//! FIPS 180-4) over every datagram, checked in constant time.
//!
//! A key file holds the key's bytes; one trailing newline (`\n` or `\r\n`)
//! is not part of the key, so `openssl rand -hex 32 > link.key` and
//! `head -c 32 /dev/urandom > link.key` both make a good key. Keys shorter
//! than [`MIN_KEY_LEN`] bytes are refused (a short key is guessable);
//! files larger than [`MAX_KEY_FILE`] bytes are refused before they are read.

use crate::error::{Result, SimError};
use hmac::{Hmac, Mac};
use sha2::Sha256;
use std::path::Path;

/// Bytes of the authentication tag appended to a keyed datagram.
pub const TAG_LEN: usize = 32;
/// Shortest key accepted (bytes).
pub const MIN_KEY_LEN: usize = 16;
/// Largest key file read (bytes).
pub const MAX_KEY_FILE: u64 = 4096;

type HmacSha256 = Hmac<Sha256>;

/// A shared link key with its HMAC state precomputed (cloning it per
/// datagram does not allocate). `Debug` does not print the key.
#[derive(Clone)]
pub struct LinkKey {
    mac: HmacSha256,
    /// The key's fingerprint (first 8 bytes of SHA-256 of the key), for
    /// logs and equality; not secret.
    fingerprint: [u8; 8],
}

impl std::fmt::Debug for LinkKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "LinkKey({})", self.fingerprint_hex())
    }
}

impl PartialEq for LinkKey {
    fn eq(&self, other: &Self) -> bool {
        self.fingerprint == other.fingerprint
    }
}

impl LinkKey {
    /// A key from its bytes.
    ///
    /// # Errors
    /// [`SimError::LinkKey`] if the key is shorter than [`MIN_KEY_LEN`] bytes.
    pub fn from_bytes(key: &[u8]) -> Result<LinkKey> {
        if key.len() < MIN_KEY_LEN {
            return Err(SimError::LinkKey {
                path: "<bytes>".into(),
                reason: format!(
                    "key of {} bytes is too short (at least {MIN_KEY_LEN})",
                    key.len()
                ),
            });
        }
        // HMAC takes keys of any length: new_from_slice cannot fail here.
        let mac = HmacSha256::new_from_slice(key).map_err(|e| SimError::LinkKey {
            path: "<bytes>".into(),
            reason: e.to_string(),
        })?;
        use sha2::Digest;
        let digest = Sha256::digest(key);
        let mut fingerprint = [0u8; 8];
        fingerprint.copy_from_slice(&digest[..8]);
        Ok(LinkKey { mac, fingerprint })
    }

    /// Reads a key file (see the module docs).
    ///
    /// # Errors
    /// [`SimError::LinkKey`] naming the file if it cannot be read, is larger
    /// than [`MAX_KEY_FILE`] bytes or holds a key shorter than [`MIN_KEY_LEN`].
    pub fn load(path: &Path) -> Result<LinkKey> {
        let err = |reason: String| SimError::LinkKey {
            path: path.to_path_buf(),
            reason,
        };
        let meta = std::fs::metadata(path).map_err(|e| err(e.to_string()))?;
        if !meta.is_file() {
            return Err(err("not a regular file".into()));
        }
        if meta.len() > MAX_KEY_FILE {
            return Err(err(format!(
                "{} bytes; a key file holds at most {MAX_KEY_FILE}",
                meta.len()
            )));
        }
        let mut bytes = std::fs::read(path).map_err(|e| err(e.to_string()))?;
        if bytes.len() as u64 > MAX_KEY_FILE {
            return Err(err(format!("grew past {MAX_KEY_FILE} bytes while read")));
        }
        if bytes.last() == Some(&b'\n') {
            bytes.pop();
            if bytes.last() == Some(&b'\r') {
                bytes.pop();
            }
        }
        LinkKey::from_bytes(&bytes).map_err(|e| match e {
            SimError::LinkKey { reason, .. } => err(reason),
            other => other,
        })
    }

    /// The key's fingerprint as 16 hex digits (not secret: a truncated hash).
    pub fn fingerprint_hex(&self) -> String {
        self.fingerprint
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }

    /// The tag of `data`.
    pub(crate) fn tag(&self, data: &[u8]) -> [u8; TAG_LEN] {
        let mut m = self.mac.clone();
        m.update(data);
        m.finalize().into_bytes().into()
    }

    /// Whether `tag` is the tag of `data`, compared in constant time.
    pub(crate) fn verify(&self, data: &[u8], tag: &[u8]) -> bool {
        let mut m = self.mac.clone();
        m.update(data);
        m.verify_slice(tag).is_ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// RFC 4231 test case 2 (HMAC-SHA256, key "Jefe"): the primitive is
    /// the standard one. The key is too short for a link key, so the MAC is
    /// built directly here.
    #[test]
    fn hmac_sha256_matches_rfc_4231() {
        let mut m = HmacSha256::new_from_slice(b"Jefe").unwrap_or_else(|_| unreachable!());
        m.update(b"what do ya want for nothing?");
        let tag: [u8; 32] = m.finalize().into_bytes().into();
        let hex: String = tag.iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(
            hex,
            "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843"
        );
    }

    /// RFC 4231 test case 1 (20-byte key 0x0b..): through LinkKey.
    #[test]
    fn link_key_tags_match_rfc_4231() {
        let k = LinkKey::from_bytes(&[0x0b; 20]).unwrap_or_else(|e| panic!("{e}"));
        let tag = k.tag(b"Hi There");
        let hex: String = tag.iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(
            hex,
            "b0344c61d8db38535ca8afceaf0bf12b881dc200c9833da726e9376c2e32cff7"
        );
        assert!(k.verify(b"Hi There", &tag));
        let mut bad = tag;
        bad[31] ^= 1;
        assert!(!k.verify(b"Hi There", &bad));
        assert!(!k.verify(b"Hi There", &tag[..31]));
    }

    #[test]
    fn short_and_oversized_keys_are_refused() {
        let e = LinkKey::from_bytes(b"short").unwrap_err().to_string();
        assert!(e.contains("too short"), "{e}");
        let dir = std::env::temp_dir().join(format!("recede-key-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
        let big = dir.join("big.key");
        std::fs::write(&big, vec![b'k'; 5000]).unwrap_or_else(|e| panic!("{e}"));
        let e = LinkKey::load(&big).unwrap_err().to_string();
        assert!(e.contains("big.key") && e.contains("at most"), "{e}");
        let ok = dir.join("ok.key");
        std::fs::write(&ok, b"0123456789abcdef0123\n").unwrap_or_else(|e| panic!("{e}"));
        let a = LinkKey::load(&ok).unwrap_or_else(|e| panic!("{e}"));
        let b = LinkKey::from_bytes(b"0123456789abcdef0123").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(a, b, "the trailing newline is not part of the key");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
