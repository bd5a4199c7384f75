//! PNG encoding of the masks `segment` writes every frame (three per frame pair: fused,
//! local colour, local thermal; contract: 8-bit grey PNG).
//!
//! Written by hand because the general encoder was a measured hot loop: `image`'s PNG encoder
//! at its fastest setting (`fdeflate`, `Up` filter) took 17 ms for the 900 masks of a
//! 300-frame `whiteboard` run on one core, about 4.5 % of the whole `segment` process.
//!
//! A mask is long runs of one byte. Rows are filtered by `Up` (the row above subtracted, so a
//! row that repeats the one above is all zeros); empty rows go unfiltered, so that a stretch
//! of them is one run. The filtered stream is coded as runs (a literal, then distance-1
//! matches of up to 258 bytes) in one deflate block whose Huffman code is fixed in advance
//! for such streams: short codes for the byte 0, the filter byte, the edge bytes and the
//! longest match (RFC 1951 §3.2.7). Rows equal to the one above are skipped whole, the rest
//! eight bytes at a time, and the zlib Adler-32 of a run is computed in closed form, so the
//! cost follows the mask's edges rather than its area.
//!
//! Measured on that run (callgrind, whole process): the mask writes went from 223 M to 106 M
//! instructions, and the 900 files from 1.30 MB to 0.65 MB. Any 8-bit grey image encodes
//! correctly (every byte value has a code); only masks with few edges are also small.

use image::GrayImage;

/// The zlib modulus of Adler-32.
const ADLER_MOD: u64 = 65521;

/// The image as a PNG file: signature, IHDR (8-bit grey), one IDAT, IEND. `None` for an
/// image with no pixels, which PNG cannot hold.
pub fn encode_gray_png(img: &GrayImage) -> Option<Vec<u8>> {
    let (w, h) = img.dimensions();
    if w == 0 || h == 0 {
        return None;
    }
    let mut out = Vec::with_capacity(2048);
    out.extend_from_slice(b"\x89PNG\r\n\x1a\n");
    let mut ihdr = [0u8; 13];
    ihdr[..4].copy_from_slice(&w.to_be_bytes());
    ihdr[4..8].copy_from_slice(&h.to_be_bytes());
    // Bit depth 8, colour type 0 (grey), deflate, adaptive filtering, no interlace.
    ihdr[8..].copy_from_slice(&[8, 0, 0, 0, 0]);
    chunk(&mut out, b"IHDR", &ihdr);
    // Only the image's own bytes: a buffer may be longer than its rows.
    let z = zlib_up_filtered(&img.as_raw()[..w as usize * h as usize], w as usize);
    chunk(&mut out, b"IDAT", &z);
    chunk(&mut out, b"IEND", &[]);
    Some(out)
}

fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
    // PNG's limit, 2³¹ − 1 bytes: a mask's stream is a few bytes a row.
    debug_assert!(data.len() < 1 << 31);
    out.extend_from_slice(&(data.len() as u32).to_be_bytes());
    let start = out.len();
    out.extend_from_slice(kind);
    out.extend_from_slice(data);
    let crc = crc32fast::hash(&out[start..]);
    out.extend_from_slice(&crc.to_be_bytes());
}

/// The zlib stream of the rows of `raw` (`w` bytes each). An all-zero row (a mask's empty
/// row) goes unfiltered (filter byte 0), so that a stretch of them is one run of zeros; every
/// other row is filtered by `Up` (filter byte 2).
fn zlib_up_filtered(raw: &[u8], w: usize) -> Vec<u8> {
    let mut rle = Runs::new();
    // CMF 0x78 (deflate, 32 KiB window), FLG 0x01 (fastest; the pair is a multiple of 31).
    rle.bits.out.extend_from_slice(&[0x78, 0x01]);
    put_block_header(&mut rle.bits);
    let zeros = vec![0u8; w];
    let (mut above, mut above_empty): (&[u8], bool) = (&zeros, true);
    for row in raw.chunks_exact(w) {
        let same = row == above;
        let empty = if same {
            above_empty
        } else {
            row.iter().all(|&v| v == 0)
        };
        if empty {
            rle.push_same(0, w + 1);
        } else if same {
            rle.push(2);
            rle.push_same(0, w);
        } else {
            rle.push(2);
            filtered_row(row, above, &mut rle);
        }
        (above, above_empty) = (row, empty);
    }
    rle.finish()
}

/// One row's `Up`-filtered bytes into the runs: stretches where the row equals the one above
/// (filtered zeros) are found eight bytes at a time.
fn filtered_row(row: &[u8], above: &[u8], rle: &mut Runs) {
    let w = row.len();
    let mut x = 0;
    while x < w {
        let start = x;
        while x + 8 <= w {
            let a = u64::from_le_bytes(row[x..x + 8].try_into().expect("8 bytes"));
            let b = u64::from_le_bytes(above[x..x + 8].try_into().expect("8 bytes"));
            if a != b {
                // The first differing byte (little-endian: the lowest set byte of the XOR).
                x += ((a ^ b).trailing_zeros() / 8) as usize;
                break;
            }
            x += 8;
        }
        while x < w && row[x] == above[x] {
            x += 1;
        }
        if x > start {
            rle.push_same(0, x - start);
        }
        if x < w {
            rle.push(row[x].wrapping_sub(above[x]));
            x += 1;
        }
    }
}

/// The filtered stream as maximal runs of one byte, each coded as a literal and distance-1
/// matches, with the stream's Adler-32 kept per run.
struct Runs {
    bits: Bits,
    value: u8,
    len: usize,
    adler: (u64, u64),
}

impl Runs {
    fn new() -> Self {
        Runs {
            bits: Bits::default(),
            value: 0,
            len: 0,
            adler: (1, 0),
        }
    }

    #[inline]
    fn push(&mut self, v: u8) {
        self.push_same(v, 1);
    }

    #[inline]
    fn push_same(&mut self, v: u8, n: usize) {
        if self.len > 0 && v == self.value {
            self.len += n;
        } else {
            self.flush();
            (self.value, self.len) = (v, n);
        }
    }

    /// Codes the pending run: its byte as a literal, the rest as matches of length 3–258 at
    /// distance 1 (each repeats the byte before it), and at most two closing literals.
    fn flush(&mut self) {
        let (v, n) = (self.value, self.len);
        if n == 0 {
            return;
        }
        self.adler = adler_run(self.adler, v, n as u64);
        let lit = CODES[v as usize];
        self.bits.put(lit.0, lit.1);
        let mut left = n - 1;
        while left >= 3 {
            // Never leave 1 or 2 after a full match: they would cost literals.
            let m = if left > 258 && left - 258 < 3 {
                left - 3
            } else {
                left.min(258)
            };
            let (code, len) = match_code(m);
            // Distance 1 is the block's only distance code: one zero bit.
            self.bits.put(code, len + 1);
            left -= m;
        }
        for _ in 0..left {
            self.bits.put(lit.0, lit.1);
        }
        self.len = 0;
    }

    /// The end of block, the byte alignment and the Adler-32 (big-endian).
    fn finish(mut self) -> Vec<u8> {
        self.flush();
        let eob = CODES[256];
        self.bits.put(eob.0, eob.1);
        let mut out = self.bits.finish();
        let (a, b) = self.adler;
        out.extend_from_slice(&(((b << 16) | a) as u32).to_be_bytes());
        out
    }
}

/// Adler-32 state (a, b) after `n` bytes of value `v`: a gains n·v, b gains n·a + v·n(n+1)/2.
fn adler_run((a, b): (u64, u64), v: u8, n: u64) -> (u64, u64) {
    if v == 0 {
        // A mask's usual run: a is unchanged.
        return (a, (b + (n % ADLER_MOD) * a) % ADLER_MOD);
    }
    let v = v as u64;
    // n(n + 1)/2 mod M, the even factor halved before anything is reduced.
    let (p, q) = if n % 2 == 0 {
        (n / 2, n + 1)
    } else {
        (n, n.div_ceil(2))
    };
    let tri = (p % ADLER_MOD) * (q % ADLER_MOD) % ADLER_MOD;
    let nm = n % ADLER_MOD;
    ((a + nm * v) % ADLER_MOD, (b + nm * a + v * tri) % ADLER_MOD)
}

/// Deflate's output: bits packed from the least significant end of each byte.
#[derive(Default)]
struct Bits {
    out: Vec<u8>,
    acc: u64,
    n: u32,
}

impl Bits {
    /// The low `len` bits of `v` (at most 32).
    #[inline]
    fn put(&mut self, v: u32, len: u32) {
        self.acc |= (v as u64) << self.n;
        self.n += len;
        if self.n >= 32 {
            self.out.extend_from_slice(&(self.acc as u32).to_le_bytes());
            self.acc >>= 32;
            self.n -= 32;
        }
    }

    fn finish(mut self) -> Vec<u8> {
        while self.n > 0 {
            self.out.push(self.acc as u8);
            self.acc >>= 8;
            self.n = self.n.saturating_sub(8);
        }
        self.out
    }
}

/// `code`'s `len` low bits in reverse order: Huffman codes are sent most significant bit first
/// into the least-significant-first stream.
const fn reversed(code: u32, len: u32) -> u32 {
    let mut r = 0;
    let mut k = 0;
    while k < len {
        r |= ((code >> k) & 1) << (len - 1 - k);
        k += 1;
    }
    r
}

/// The block's literal/length code lengths, chosen for masks' filtered streams: 0 (runs of
/// background, and of unchanged rows) 2 bits, the filter byte 2 and the edge bytes 255 and 1
/// 3–4 bits, a match of 258 4 bits, the other lengths 7, every other byte and the end of
/// block 10–11. The lengths fill the code exactly (Kraft sum 1), as inflaters require.
const LENGTHS: [u32; 286] = {
    let mut t = [0; 286];
    let mut s = 0;
    while s < 286 {
        t[s] = match s {
            0 => 2,
            1 => 4,
            2 | 255 => 3,
            3..=68 | 256 => 10,
            69..=254 => 11,
            257..=284 => 7,
            _ => 4,
        };
        s += 1;
    }
    t
};

/// The canonical Huffman codes of [`LENGTHS`] (RFC 1951 §3.2.2), as (bits to send, count).
static CODES: [(u32, u32); 286] = {
    let mut count = [0u32; 16];
    let mut s = 0;
    while s < 286 {
        count[LENGTHS[s] as usize] += 1;
        s += 1;
    }
    let mut next = [0u32; 16];
    let mut code = 0;
    let mut len = 1;
    while len < 16 {
        code = (code + count[len - 1]) << 1;
        next[len] = code;
        len += 1;
    }
    let mut t = [(0, 0); 286];
    let mut s = 0;
    while s < 286 {
        let len = LENGTHS[s];
        t[s] = (reversed(next[len as usize], len), len);
        next[len as usize] += 1;
        s += 1;
    }
    t
};

/// The code-length symbols the header uses (the distinct lengths, and 16: repeat the previous
/// 3–6 times), each with a 3-bit code: eight symbols fill a 3-bit code exactly.
const CL_SYMBOLS: [u32; 8] = [1, 2, 3, 4, 7, 10, 11, 16];

/// The order in which the header gives the code-length code's lengths (RFC 1951 §3.2.7).
const CL_ORDER: [u32; 19] = [
    16, 17, 18, 0, 8, 7, 9, 6, 10, 5, 11, 4, 12, 3, 13, 2, 14, 1, 15,
];

fn put_cl_symbol(bits: &mut Bits, sym: u32) {
    let k = CL_SYMBOLS
        .iter()
        .position(|&c| c == sym)
        .expect("every code length is a code-length symbol (tested)") as u32;
    bits.put(reversed(k, 3), 3);
}

/// BFINAL and BTYPE (a final block with its own codes), then the codes: 286 literal/length
/// lengths ([`LENGTHS`]) and one distance code of length 1 (distance 1, the only one used),
/// run-length coded with symbol 16.
fn put_block_header(bits: &mut Bits) {
    bits.put(0b101, 3);
    // HLIT = 286 − 257, HDIST = 1 − 1, HCLEN = 18 − 4 (the last used entry of CL_ORDER, 1,
    // is the 18th).
    bits.put(29, 5);
    bits.put(0, 5);
    bits.put(14, 4);
    for &sym in &CL_ORDER[..18] {
        bits.put(if CL_SYMBOLS.contains(&sym) { 3 } else { 0 }, 3);
    }
    let seq = LENGTHS.iter().copied().chain([1]);
    let mut lengths = seq.peekable();
    while let Some(len) = lengths.next() {
        let mut run = 0;
        while lengths.next_if_eq(&len).is_some() {
            run += 1;
        }
        put_cl_symbol(bits, len);
        while run >= 3 {
            let k = if run > 6 && run - 6 < 3 {
                run - 3
            } else {
                run.min(6)
            };
            put_cl_symbol(bits, 16);
            bits.put(k - 3, 2);
            run -= k;
        }
        for _ in 0..run {
            put_cl_symbol(bits, len);
        }
    }
}

/// The first length of each length symbol 257..=285 and its extra bits (RFC 1951 §3.2.5).
const LENGTH_BASE: [(u32, u32); 29] = [
    (3, 0),
    (4, 0),
    (5, 0),
    (6, 0),
    (7, 0),
    (8, 0),
    (9, 0),
    (10, 0),
    (11, 1),
    (13, 1),
    (15, 1),
    (17, 1),
    (19, 2),
    (23, 2),
    (27, 2),
    (31, 2),
    (35, 3),
    (43, 3),
    (51, 3),
    (59, 3),
    (67, 4),
    (83, 4),
    (99, 4),
    (115, 4),
    (131, 5),
    (163, 5),
    (195, 5),
    (227, 5),
    (258, 0),
];

/// A match of length `m` (3..=258): its length symbol's code, then the extra bits, as one
/// (bits, count) pair.
#[inline]
fn match_code(m: usize) -> (u32, u32) {
    MATCHES[m - 3]
}

/// [`match_code`] of every length 3..=258, looked up rather than searched per match.
static MATCHES: [(u32, u32); 256] = {
    let mut t = [(0, 0); 256];
    let mut m = 3u32;
    while m <= 258 {
        let mut k = 0;
        while k + 1 < LENGTH_BASE.len() && LENGTH_BASE[k + 1].0 <= m {
            k += 1;
        }
        let (base, extra) = LENGTH_BASE[k];
        let (code, len) = CODES[257 + k];
        t[(m - 3) as usize] = (code | (m - base) << len, len + extra);
        m += 1;
    }
    t
};

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Decoded with every checksum verified (the chunks' CRCs and the zlib Adler-32, which
    /// the `png` crate skips by default and `image` leaves skipped).
    fn decode(bytes: &[u8]) -> GrayImage {
        let mut d = png::Decoder::new(std::io::Cursor::new(bytes));
        d.ignore_checksums(false);
        let mut r = d.read_info().expect("a valid PNG header");
        let mut buf = vec![0; r.output_buffer_size().expect("a size")];
        let info = r.next_frame(&mut buf).expect("a valid PNG stream");
        assert_eq!(
            (info.color_type, info.bit_depth),
            (png::ColorType::Grayscale, png::BitDepth::Eight)
        );
        buf.truncate(info.buffer_size());
        GrayImage::from_raw(info.width, info.height, buf).expect("the frame's size")
    }

    /// Adler-32 byte by byte, as zlib defines it.
    fn adler_bytes(data: &[u8]) -> u32 {
        let (mut a, mut b) = (1u64, 0u64);
        for &v in data {
            a = (a + v as u64) % ADLER_MOD;
            b = (b + a) % ADLER_MOD;
        }
        ((b << 16) | a) as u32
    }

    #[test]
    fn a_run_s_adler_is_the_byte_by_byte_one() {
        for (v, n) in [
            (0u8, 1u64),
            (0, 70_000),
            (255, 2),
            (7, 3),
            (255, 65520),
            (255, 65521),
            (1, 200_001),
        ] {
            let (a, b) = adler_run((1, 0), v, n);
            let data = vec![v; n as usize];
            assert_eq!(((b << 16) | a) as u32, adler_bytes(&data), "v {v} n {n}");
        }
    }

    #[test]
    fn runs_in_turn_keep_the_byte_by_byte_adler() {
        let runs = [
            (0u8, 321u64),
            (2, 1),
            (255, 70_000),
            (0, 5),
            (1, 3),
            (0, 65_521),
        ];
        let (mut state, mut data) = ((1, 0), Vec::new());
        for (v, n) in runs {
            state = adler_run(state, v, n);
            data.extend(std::iter::repeat_n(v, n as usize));
            assert_eq!(((state.1 << 16) | state.0) as u32, adler_bytes(&data));
        }
    }

    #[test]
    fn a_wrong_adler_is_caught_by_the_test_decoder() {
        // The test decoder verifies the Adler-32, so the round trips above check it too.
        let mask = GrayImage::from_fn(40, 30, |x, y| image::Luma([if x > y { 255 } else { 0 }]));
        let mut png = encode_gray_png(&mask).unwrap();
        assert_eq!(decode(&png), mask);
        // IDAT follows the signature and IHDR (8 + 25 bytes): flip its Adler-32's last bit and
        // mend its CRC, so that only the Adler-32 is wrong.
        let len = u32::from_be_bytes(png[33..37].try_into().unwrap()) as usize;
        let end = 41 + len;
        png[end - 1] ^= 1;
        let crc = crc32fast::hash(&png[37..end]);
        png[end..end + 4].copy_from_slice(&crc.to_be_bytes());
        let mut d = png::Decoder::new(std::io::Cursor::new(&png[..]));
        d.ignore_checksums(false);
        let decoded = d.read_info().and_then(|mut r| {
            let mut buf = vec![0; r.output_buffer_size().unwrap()];
            r.next_frame(&mut buf).map(|_| buf)
        });
        assert!(decoded.is_err(), "a corrupt stream decoded");
    }

    #[test]
    fn every_code_length_is_a_code_length_symbol() {
        assert!(LENGTHS.iter().chain(&[1]).all(|l| CL_SYMBOLS.contains(l)));
    }

    #[test]
    fn an_oversized_buffer_writes_only_the_image_s_rows() {
        let mut raw = vec![255u8; 6 * 4];
        raw.extend([0u8; 12]);
        let img = GrayImage::from_raw(6, 4, raw).unwrap();
        let png = encode_gray_png(&img).unwrap();
        assert_eq!(decode(&png).as_raw(), &vec![255u8; 24]);
    }

    #[test]
    fn the_literal_length_code_is_complete() {
        // Kraft sum exactly 1, in units of 2^-15.
        let sum: u32 = LENGTHS.iter().map(|&l| 1 << (15 - l)).sum();
        assert_eq!(sum, 1 << 15);
    }

    #[test]
    fn every_match_length_codes_its_length() {
        // The symbol's base plus the extra bits give the length back.
        for m in 3..=258usize {
            let (bits, len) = match_code(m);
            let k = LENGTH_BASE
                .iter()
                .rposition(|&(b, _)| b as usize <= m)
                .unwrap();
            let (base, extra) = LENGTH_BASE[k];
            let code_len = len - extra;
            assert_eq!(bits & ((1 << code_len) - 1), CODES[257 + k].0);
            assert_eq!(base + (bits >> code_len), m as u32, "length {m}");
        }
    }

    #[test]
    fn a_person_shaped_mask_round_trips_and_is_small() {
        let mask = GrayImage::from_fn(320, 240, |x, y| {
            let body = (140..180).contains(&x) && (60..230).contains(&y);
            let head = (x as i32 - 160).pow(2) + (y as i32 - 45).pow(2) < 225;
            image::Luma([if body || head { 255 } else { 0 }])
        });
        let png = encode_gray_png(&mask).unwrap();
        assert_eq!(decode(&png), mask);
        // Mostly runs: a few hundred bytes, against 76 800 pixels.
        assert!(png.len() < 1500, "{} bytes", png.len());
    }

    #[test]
    fn an_image_without_pixels_is_refused() {
        assert!(encode_gray_png(&GrayImage::new(0, 5)).is_none());
        assert!(encode_gray_png(&GrayImage::new(5, 0)).is_none());
    }

    proptest! {
        /// Any grey image decodes to itself: masks of 0/255 boxes on noise-free ground, and
        /// arbitrary bytes (every literal, runs cut anywhere), at widths around a word.
        #[test]
        fn encoded_images_decode_to_themselves(
            w in 1u32..70, h in 1u32..30, seed in any::<u64>(), kind in 0u8..3,
        ) {
            let mut rng = thermovis::rng::Rng::new(seed);
            let img = GrayImage::from_fn(w, h, |x, y| {
                image::Luma([match kind {
                    0 => if (x / 7 + y / 5) % 3 == 0 { 255 } else { 0 },
                    1 => if rng.uniform() < 0.1 { 255 } else { 0 },
                    _ => rng.below(256) as u8,
                }])
            });
            let png = encode_gray_png(&img).unwrap();
            prop_assert_eq!(decode(&png), img);
        }

        /// Long runs, past 258 and across rows, of one byte or two alternating in long
        /// stretches.
        #[test]
        fn long_runs_decode_to_themselves(w in 1u32..700, h in 1u32..6, cut in 0u32..4000) {
            let img = GrayImage::from_fn(w, h, |x, y| {
                image::Luma([if y * w + x < cut { 255 } else { 0 }])
            });
            let png = encode_gray_png(&img).unwrap();
            prop_assert_eq!(decode(&png), img);
        }
    }
}
