//! A minimal reader of the shipped `.npz` (a zip of `.npy` files, deflate-compressed by NumPy's
//! `savez_compressed`): the central directory, a DEFLATE decoder (RFC 1951) checked by each
//! member's CRC-32, and little-endian f64 `.npy` arrays in C order. Only what the shipped closure
//! file uses; anything else is a panic naming the problem.

use std::collections::HashMap;

/// The members of the zip archive `bytes`, decompressed and CRC-checked, by file name.
pub fn members(bytes: &[u8]) -> HashMap<String, Vec<u8>> {
    let u16_at = |o: usize| u16::from_le_bytes([bytes[o], bytes[o + 1]]) as usize;
    let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
    // End of central directory: the last signature 0x06054b50 (no archive comment expected).
    let eocd = (0..=bytes.len() - 22).rev().find(|&o| u32_at(o) == 0x0605_4b50).expect("npz: no end of central directory");
    let (entries, mut o) = (u16_at(eocd + 10), u32_at(eocd + 16) as usize);
    let mut out = HashMap::new();
    for _ in 0..entries {
        assert_eq!(u32_at(o), 0x0201_4b50, "npz: bad central directory entry at {o}");
        let (method, crc, csize, size) = (u16_at(o + 10), u32_at(o + 16), u32_at(o + 20), u32_at(o + 24));
        let (name_len, extra_len, comment_len) = (u16_at(o + 28), u16_at(o + 30), u16_at(o + 32));
        let local = u32_at(o + 42) as usize;
        assert!(csize != u32::MAX && size != u32::MAX && local != u32::MAX as usize, "npz: zip64 sizes in the central directory are not handled");
        let name = String::from_utf8(bytes[o + 46..o + 46 + name_len].to_vec()).unwrap();
        o += 46 + name_len + extra_len + comment_len;
        assert_eq!(u32_at(local), 0x0403_4b50, "npz: bad local header of {name}");
        let start = local + 30 + u16_at(local + 26) + u16_at(local + 28);
        let raw = &bytes[start..start + csize as usize];
        let data = match method {
            0 => raw.to_vec(),
            8 => inflate(raw),
            m => panic!("npz: {name}: compression method {m} is not handled"),
        };
        assert_eq!(data.len(), size as usize, "npz: {name}: size");
        assert_eq!(crc32(&data), crc, "npz: {name}: CRC-32 of the decompressed data");
        out.insert(name, data);
    }
    out
}

/// A little-endian f64 `.npy` array in C order: its shape and values.
pub fn npy_f64(data: &[u8]) -> (Vec<usize>, Vec<f64>) {
    assert_eq!(&data[..6], b"\x93NUMPY", "npy: magic");
    let (header_len, start) = match data[6] {
        1 => (u16::from_le_bytes([data[8], data[9]]) as usize, 10),
        2 | 3 => (u32::from_le_bytes(data[8..12].try_into().unwrap()) as usize, 12),
        v => panic!("npy: version {v}"),
    };
    let header = std::str::from_utf8(&data[start..start + header_len]).unwrap();
    assert!(header.contains("'descr': '<f8'"), "npy: not little-endian f64: {header}");
    assert!(header.contains("'fortran_order': False"), "npy: not C order: {header}");
    let shape_text = header.split("'shape': (").nth(1).and_then(|s| s.split(')').next()).expect("npy: shape");
    let shape: Vec<usize> = shape_text.split(',').map(str::trim).filter(|s| !s.is_empty()).map(|s| s.parse().unwrap()).collect();
    let body = &data[start + header_len..];
    let count: usize = shape.iter().product();
    assert_eq!(body.len(), 8 * count, "npy: {} bytes for shape {shape:?}", body.len());
    (shape, body.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect())
}

/// CRC-32 (IEEE, reflected polynomial 0xEDB88320), as zip records it.
pub fn crc32(data: &[u8]) -> u32 {
    let mut table = [0u32; 256];
    for (i, t) in table.iter_mut().enumerate() {
        let mut c = i as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
        }
        *t = c;
    }
    !data.iter().fold(!0u32, |c, &b| table[((c ^ b as u32) & 0xff) as usize] ^ (c >> 8))
}

struct Bits<'a> {
    data: &'a [u8],
    pos: usize,
    buf: u64,
    count: u32,
}

impl Bits<'_> {
    fn bits(&mut self, need: u32) -> usize {
        while self.count < need {
            let byte = *self.data.get(self.pos).expect("deflate: ran out of input");
            self.pos += 1;
            self.buf |= (byte as u64) << self.count;
            self.count += 8;
        }
        let v = self.buf & ((1u64 << need) - 1);
        self.buf >>= need;
        self.count -= need;
        v as usize
    }
}

/// Canonical Huffman code: number of codes of each length and the symbols in code order.
struct Huffman {
    count: [usize; 16],
    symbol: Vec<usize>,
}

impl Huffman {
    fn new(lengths: &[usize]) -> Huffman {
        let mut count = [0usize; 16];
        for &l in lengths {
            count[l] += 1;
        }
        count[0] = 0;
        let mut offs = [0usize; 16];
        for l in 1..15 {
            offs[l + 1] = offs[l] + count[l];
        }
        let mut symbol = vec![0; lengths.len()];
        for (s, &l) in lengths.iter().enumerate() {
            if l != 0 {
                symbol[offs[l]] = s;
                offs[l] += 1;
            }
        }
        Huffman { count, symbol }
    }

    fn decode(&self, b: &mut Bits) -> usize {
        // Codes of one length are consecutive integers (bits read most significant first).
        let (mut code, mut first, mut index) = (0usize, 0usize, 0usize);
        for len in 1..16 {
            code |= b.bits(1);
            let count = self.count[len];
            if code < first + count {
                return self.symbol[index + code - first];
            }
            index += count;
            first = (first + count) << 1;
            code <<= 1;
        }
        panic!("deflate: invalid Huffman code");
    }
}

const LEN_BASE: [usize; 29] = [3, 4, 5, 6, 7, 8, 9, 10, 11, 13, 15, 17, 19, 23, 27, 31, 35, 43, 51, 59, 67, 83, 99, 115, 131, 163, 195, 227, 258];
const LEN_EXTRA: [u32; 29] = [0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3, 4, 4, 4, 4, 5, 5, 5, 5, 0];
const DIST_BASE: [usize; 30] = [1, 2, 3, 4, 5, 7, 9, 13, 17, 25, 33, 49, 65, 97, 129, 193, 257, 385, 513, 769, 1025, 1537, 2049, 3073, 4097, 6145, 8193, 12289, 16385, 24577];
const DIST_EXTRA: [u32; 30] = [0, 0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7, 8, 8, 9, 9, 10, 10, 11, 11, 12, 12, 13, 13];

/// Decompress a raw DEFLATE stream.
pub fn inflate(data: &[u8]) -> Vec<u8> {
    let mut b = Bits { data, pos: 0, buf: 0, count: 0 };
    let mut out = Vec::new();
    loop {
        let last = b.bits(1) == 1;
        match b.bits(2) {
            0 => {
                // Stored: skip to the byte boundary, LEN and its complement, then LEN bytes.
                b.buf = 0;
                b.count = 0;
                let p = b.pos;
                let len = u16::from_le_bytes([data[p], data[p + 1]]) as usize;
                assert_eq!(len ^ 0xffff, u16::from_le_bytes([data[p + 2], data[p + 3]]) as usize, "deflate: stored length");
                out.extend_from_slice(&data[p + 4..p + 4 + len]);
                b.pos = p + 4 + len;
            }
            1 => {
                let mut lengths = [0usize; 288];
                lengths[..144].fill(8);
                lengths[144..256].fill(9);
                lengths[256..280].fill(7);
                lengths[280..].fill(8);
                codes(&mut b, &mut out, &Huffman::new(&lengths), &Huffman::new(&[5; 30]));
            }
            2 => {
                let (nlen, ndist, ncode) = (b.bits(5) + 257, b.bits(5) + 1, b.bits(4) + 4);
                const ORDER: [usize; 19] = [16, 17, 18, 0, 8, 7, 9, 6, 10, 5, 11, 4, 12, 3, 13, 2, 14, 1, 15];
                let mut cl = [0usize; 19];
                for &i in &ORDER[..ncode] {
                    cl[i] = b.bits(3);
                }
                let clh = Huffman::new(&cl);
                let mut lengths = Vec::with_capacity(nlen + ndist);
                while lengths.len() < nlen + ndist {
                    match clh.decode(&mut b) {
                        s @ 0..=15 => lengths.push(s),
                        16 => {
                            let prev = *lengths.last().expect("deflate: repeat with no previous length");
                            let r = 3 + b.bits(2);
                            lengths.extend(std::iter::repeat_n(prev, r));
                        }
                        17 => {
                            let r = 3 + b.bits(3);
                            lengths.extend(std::iter::repeat_n(0, r));
                        }
                        _ => {
                            let r = 11 + b.bits(7);
                            lengths.extend(std::iter::repeat_n(0, r));
                        }
                    }
                }
                assert_eq!(lengths.len(), nlen + ndist, "deflate: code lengths overrun");
                codes(&mut b, &mut out, &Huffman::new(&lengths[..nlen]), &Huffman::new(&lengths[nlen..]));
            }
            _ => panic!("deflate: invalid block type"),
        }
        if last {
            return out;
        }
    }
}

fn codes(b: &mut Bits, out: &mut Vec<u8>, lit: &Huffman, dist: &Huffman) {
    loop {
        match lit.decode(b) {
            s @ 0..=255 => out.push(s as u8),
            256 => return,
            s => {
                let s = s - 257;
                let len = LEN_BASE[s] + b.bits(LEN_EXTRA[s]);
                let d = dist.decode(b);
                let back = DIST_BASE[d] + b.bits(DIST_EXTRA[d]);
                assert!(back <= out.len(), "deflate: distance {back} beyond the output");
                let from = out.len() - back;
                for i in 0..len {
                    out.push(out[from + i]);
                }
            }
        }
    }
}
