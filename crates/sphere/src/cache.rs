//! An on-disk cache of Cholesky factors keyed by everything they depend on.
//!
//! File layout (little endian): magic `AFCHOL01`, key length (u64) and key text, dimension
//! (u64), shift and condition (f64), the lower triangle packed by columns (f64), and a
//! checksum (u64) of everything before it. A file whose magic, key, size or checksum does not
//! match is reported and ignored (the caller rebuilds and overwrites it), never used. Files are
//! written to a temporary name and renamed, so a crash never leaves a half-written cache entry.

use crate::{SpdFactor, SphereError};
use faer::Mat;
use std::fs;
use std::io::{Read, Write};
use std::path::PathBuf;

const MAGIC: &[u8; 8] = b"AFCHOL01";
/// Bump when the meaning of a cached factor changes (markers, kernels, operators).
pub const FORMAT_VERSION: u32 = 1;

/// The inputs a factor depends on, as ordered `name=value` pairs.
#[derive(Clone, Debug, PartialEq)]
pub struct CacheKey(String);

impl CacheKey {
    pub fn new(kind: &str, fields: &[(&str, String)]) -> Self {
        let mut s = format!("activefiber factor v{FORMAT_VERSION}; kind={kind}");
        for (k, v) in fields {
            s.push_str(&format!("; {k}={v}"));
        }
        CacheKey(s)
    }
    pub fn text(&self) -> &str {
        &self.0
    }
    fn file_name(&self) -> String {
        format!("factor-{:016x}.bin", checksum(self.0.as_bytes()))
    }
}

/// Word-wise FNV-1a style checksum: detects corruption and truncation (not cryptographic).
fn checksum(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut chunks = bytes.chunks_exact(8);
    for c in &mut chunks {
        h ^= u64::from_le_bytes(c.try_into().unwrap());
        h = h.wrapping_mul(0x0000_0100_0000_01b3).rotate_left(29);
    }
    for &b in chunks.remainder() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h ^ bytes.len() as u64
}

/// A folder of cached factors.
pub struct FactorCache {
    dir: PathBuf,
}

/// What a cache lookup found.
pub enum Lookup {
    Hit(SpdFactor),
    Miss,
    /// A file was there but unusable (the reason); it will be rebuilt.
    Rejected(String),
}

impl FactorCache {
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        FactorCache { dir: dir.into() }
    }

    pub fn path(&self, key: &CacheKey) -> PathBuf {
        self.dir.join(key.file_name())
    }

    pub fn load(&self, key: &CacheKey) -> Lookup {
        let path = self.path(key);
        let mut bytes = Vec::new();
        match fs::File::open(&path) {
            Ok(mut f) => {
                if let Err(e) = f.read_to_end(&mut bytes) {
                    return Lookup::Rejected(format!("unreadable: {e}"));
                }
            }
            Err(_) => return Lookup::Miss,
        }
        match decode(&bytes, key) {
            Ok(f) => Lookup::Hit(f),
            Err(reason) => Lookup::Rejected(reason),
        }
    }

    pub fn store(&self, key: &CacheKey, factor: &SpdFactor) -> Result<PathBuf, SphereError> {
        let path = self.path(key);
        let err = |reason: String| SphereError::Cache { path: path.display().to_string(), reason };
        fs::create_dir_all(&self.dir).map_err(|e| err(format!("cannot create the folder: {e}")))?;
        let bytes = encode(key, factor);
        let tmp = self.dir.join(format!("{}.tmp-{}", key.file_name(), std::process::id()));
        let write = || -> std::io::Result<()> {
            let mut f = fs::File::create(&tmp)?;
            f.write_all(&bytes)?;
            f.sync_all()?;
            fs::rename(&tmp, &path)
        };
        write().map_err(|e| {
            let _ = fs::remove_file(&tmp);
            err(format!("cannot write: {e}"))
        })?;
        Ok(path)
    }
}

fn encode(key: &CacheKey, factor: &SpdFactor) -> Vec<u8> {
    let n = factor.dim();
    let l = factor.lower();
    let mut out = Vec::with_capacity(48 + key.0.len() + 4 * n * (n + 1));
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&(key.0.len() as u64).to_le_bytes());
    out.extend_from_slice(key.0.as_bytes());
    out.extend_from_slice(&(n as u64).to_le_bytes());
    out.extend_from_slice(&factor.shift.to_le_bytes());
    out.extend_from_slice(&factor.condition.to_le_bytes());
    for j in 0..n {
        for i in j..n {
            out.extend_from_slice(&l[(i, j)].to_le_bytes());
        }
    }
    let sum = checksum(&out);
    out.extend_from_slice(&sum.to_le_bytes());
    out
}

/// A reading position in a byte buffer.
struct Cursor<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, len: usize) -> Result<&'a [u8], String> {
        let s = self.bytes.get(self.pos..self.pos + len).ok_or("truncated")?;
        self.pos += len;
        Ok(s)
    }
    fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
    fn f64(&mut self) -> Result<f64, String> {
        Ok(f64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
}

fn decode(bytes: &[u8], key: &CacheKey) -> Result<SpdFactor, String> {
    let mut c = Cursor { bytes, pos: 0 };
    if c.take(8)? != MAGIC {
        return Err("not an activefiber factor file".into());
    }
    let klen = c.u64()? as usize;
    if c.take(klen)? != key.0.as_bytes() {
        return Err("written for other inputs (key mismatch)".into());
    }
    let n = c.u64()? as usize;
    let shift = c.f64()?;
    let condition = c.f64()?;
    let body = c.take(8 * n * (n + 1) / 2)?;
    let end = c.pos;
    let stored = c.u64()?;
    if c.pos != bytes.len() {
        return Err("trailing bytes".into());
    }
    if checksum(&bytes[..end]) != stored {
        return Err("checksum mismatch (corrupt file)".into());
    }
    let mut l = Mat::<f64>::zeros(n, n);
    let mut k = 0;
    for j in 0..n {
        for i in j..n {
            l[(i, j)] = f64::from_le_bytes(body[8 * k..8 * k + 8].try_into().unwrap());
            k += 1;
        }
    }
    Ok(SpdFactor::from_lower(l, shift, condition))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn factor() -> SpdFactor {
        let a = Mat::<f64>::from_fn(6, 6, |i, j| if i == j { 4.0 } else { 1.0 / (1 + i + j) as f64 });
        SpdFactor::new(a, 0.0).unwrap()
    }

    #[test]
    fn round_trip_mismatch_and_corruption() {
        let dir = std::env::temp_dir().join(format!("afcache-test-{}", std::process::id()));
        let cache = FactorCache::new(&dir);
        let key = CacheKey::new("stokes", &[("n", "32".into()), ("kappa", "0".into())]);
        assert!(matches!(cache.load(&key), Lookup::Miss));
        let f = factor();
        let path = cache.store(&key, &f).unwrap();
        match cache.load(&key) {
            Lookup::Hit(g) => {
                assert_eq!(g.dim(), 6);
                for j in 0..6 {
                    for i in 0..6 {
                        assert_eq!(g.lower()[(i, j)], f.lower()[(i, j)]);
                    }
                }
                assert_eq!(g.condition, f.condition);
            }
            _ => panic!("expected a hit"),
        }
        // a different key maps to a different file; if forced onto this one it is rejected
        let other = CacheKey::new("stokes", &[("n", "64".into()), ("kappa", "0".into())]);
        fs::copy(&path, cache.path(&other)).unwrap();
        assert!(matches!(cache.load(&other), Lookup::Rejected(r) if r.contains("key mismatch")));
        // flip one byte of the factor
        let mut bytes = fs::read(&path).unwrap();
        let k = bytes.len() - 20;
        bytes[k] ^= 0x40;
        fs::write(&path, &bytes).unwrap();
        assert!(matches!(cache.load(&key), Lookup::Rejected(r) if r.contains("checksum")));
        // truncation
        fs::write(&path, &bytes[..bytes.len() - 9]).unwrap();
        assert!(matches!(cache.load(&key), Lookup::Rejected(_)));
        fs::remove_dir_all(&dir).unwrap();
    }
}
