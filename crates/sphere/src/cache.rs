//! An on-disk cache of Cholesky factors keyed by everything they depend on.
//!
//! File layout (little endian): magic `AFCHOL01`, key length (u64) and key text, dimension
//! (u64), shift and condition (f64), the lower triangle packed by columns (f64), and a
//! checksum (u64) of everything before it. A block factor (a symmetric marker set) is magic
//! `AFCHOL02`, the key, the block count (u64), the whole matrix's shift and condition (f64), then
//! per block its dimension (u64), condition (f64) and packed lower triangle, and the checksum.
//! A file whose magic, key, size, layout or checksum does not match is reported and ignored (the
//! caller rebuilds and overwrites it), never used. Files are written to a temporary name and
//! renamed, so a crash never leaves a half-written cache entry.

use crate::blocks::{BlockFactor, BoundaryFactor};
use crate::{SpdFactor, SphereError};
use faer::Mat;
use std::fs;
use std::io::{Read, Write};
use std::path::PathBuf;

const MAGIC: &[u8; 8] = b"AFCHOL01";
const MAGIC_BLOCKS: &[u8; 8] = b"AFCHOL02";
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
    Hit(BoundaryFactor),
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

    /// The factor stored for `key`; `components` (unknowns per marker) rebuilds a block factor.
    pub fn load(&self, key: &CacheKey, components: usize) -> Lookup {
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
        match decode(&bytes, key, components) {
            Ok(f) => Lookup::Hit(f),
            Err(reason) => Lookup::Rejected(reason),
        }
    }

    pub fn store(&self, key: &CacheKey, factor: &BoundaryFactor) -> Result<PathBuf, SphereError> {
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

fn encode(key: &CacheKey, factor: &BoundaryFactor) -> Vec<u8> {
    let parts = factor.parts();
    let packed: usize = parts.iter().map(|f| 4 * f.dim() * (f.dim() + 1)).sum();
    let mut out = Vec::with_capacity(64 + key.0.len() + 16 * parts.len() + packed);
    let dense = matches!(factor, BoundaryFactor::Dense(_));
    out.extend_from_slice(if dense { MAGIC } else { MAGIC_BLOCKS });
    out.extend_from_slice(&(key.0.len() as u64).to_le_bytes());
    out.extend_from_slice(key.0.as_bytes());
    if !dense {
        out.extend_from_slice(&(parts.len() as u64).to_le_bytes());
        out.extend_from_slice(&factor.shift().to_le_bytes());
        out.extend_from_slice(&factor.condition().to_le_bytes());
    }
    for f in parts {
        out.extend_from_slice(&(f.dim() as u64).to_le_bytes());
        if dense {
            out.extend_from_slice(&f.shift.to_le_bytes());
        }
        out.extend_from_slice(&f.condition.to_le_bytes());
        let l = f.lower();
        for j in 0..f.dim() {
            for i in j..f.dim() {
                out.extend_from_slice(&l[(i, j)].to_le_bytes());
            }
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

/// The most blocks a file may hold (a dense factor is 1, a symmetric set's 8).
const MAX_BLOCKS: u64 = 8;

fn decode(bytes: &[u8], key: &CacheKey, components: usize) -> Result<BoundaryFactor, String> {
    let mut c = Cursor { bytes, pos: 0 };
    let dense = match c.take(8)? {
        m if m == MAGIC => true,
        m if m == MAGIC_BLOCKS => false,
        _ => return Err("not an activefiber factor file".into()),
    };
    let klen = c.u64()? as usize;
    if c.take(klen)? != key.0.as_bytes() {
        return Err("written for other inputs (key mismatch)".into());
    }
    let (count, whole) = if dense {
        (1, None)
    } else {
        let count = c.u64()?;
        if count == 0 || count > MAX_BLOCKS {
            return Err(format!("{count} blocks (at most {MAX_BLOCKS})"));
        }
        (count as usize, Some((c.f64()?, c.f64()?)))
    };
    let mut parts = Vec::with_capacity(count);
    for _ in 0..count {
        let n = c.u64()? as usize;
        let shift = if dense { c.f64()? } else { whole.map_or(0.0, |w| w.0) };
        let condition = c.f64()?;
        let body = c.take(n.checked_mul(n + 1).ok_or("truncated")? * 4)?;
        parts.push((n, shift, condition, body));
    }
    let end = c.pos;
    let stored = c.u64()?;
    if c.pos != bytes.len() {
        return Err("trailing bytes".into());
    }
    if checksum(&bytes[..end]) != stored {
        return Err("checksum mismatch (corrupt file)".into());
    }
    let mut factors = parts.into_iter().map(|(n, shift, condition, body)| {
        let mut l = Mat::<f64>::zeros(n, n);
        let mut k = 0;
        for j in 0..n {
            for i in j..n {
                l[(i, j)] = f64::from_le_bytes(body[8 * k..8 * k + 8].try_into().unwrap());
                k += 1;
            }
        }
        SpdFactor::from_lower(l, shift, condition)
    });
    match whole {
        None => Ok(BoundaryFactor::Dense(factors.next().expect("one part"))),
        Some((shift, condition)) => BlockFactor::from_blocks(factors.collect(), components, shift, condition).map(BoundaryFactor::Blocks).map_err(|e| e.to_string()),
    }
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
        assert!(matches!(cache.load(&key, 1), Lookup::Miss));
        let f = factor();
        let path = cache.store(&key, &BoundaryFactor::Dense(factor())).unwrap();
        match cache.load(&key, 1) {
            Lookup::Hit(BoundaryFactor::Dense(g)) => {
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
        assert!(matches!(cache.load(&other, 1), Lookup::Rejected(r) if r.contains("key mismatch")));
        // flip one byte of the factor
        let mut bytes = fs::read(&path).unwrap();
        let k = bytes.len() - 20;
        bytes[k] ^= 0x40;
        fs::write(&path, &bytes).unwrap();
        assert!(matches!(cache.load(&key, 1), Lookup::Rejected(r) if r.contains("checksum")));
        // truncation
        fs::write(&path, &bytes[..bytes.len() - 9]).unwrap();
        assert!(matches!(cache.load(&key, 1), Lookup::Rejected(_)));
        fs::remove_dir_all(&dir).unwrap();
    }
}
