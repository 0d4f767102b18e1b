//! bzip2 decoded on several cores, block by block.
//!
//! A bzip2 file is one or more streams (`BZh1`..`BZh9`, then blocks, then an end marker with
//! the stream's CRC). Every block starts with the 48-bit magic `0x314159265359` at any *bit*
//! offset and decodes on its own: cut out (the bits from its magic to the next block's or the
//! end marker), re-wrapped as a one-block stream and handed to libbzip2 (the `bzip2` crate the
//! sequential path uses), blocks decode on as many threads as there are cores and reach the
//! caller in file order. Intel's 2.3 MB log is 18 blocks: decompression was most of the load
//! stage, and one core decodes while the other matches nothing yet.
//!
//! Nothing here decides what a damaged file means: a file whose layout is not exactly what a
//! well-formed stream gives (truncated, trailing bytes, a magic inside the data that cuts a
//! block short, a stream CRC that disagrees) is reported as [`Decoded::Unsplit`] and the
//! caller decodes it sequentially, which either succeeds (a false magic) or reports the
//! damage. Each re-wrapped block is checked by libbzip2 against its own CRC, and the blocks'
//! CRCs are combined and checked against every stream's end marker before anything counts.

use std::collections::BTreeMap;
use std::io::Read;
use std::sync::atomic::{AtomicUsize, Ordering};

const BLOCK_MAGIC: u64 = 0x3141_5926_5359;
const END_MAGIC: u64 = 0x1772_4538_5090;
const MAGIC_BITS: u64 = 48;
const CRC_BITS: u64 = 32;
/// `BZh` and the block-size digit.
const HEADER_BITS: u64 = 32;

/// How a parallel decode ended.
#[derive(Debug)]
pub enum Decoded<E> {
    /// Every block decoded and was handed to the sink, in order.
    Done,
    /// Not split: fewer than two blocks or threads, or a layout or block that did not decode
    /// as a well-formed file would. The sink may have seen some blocks: decode sequentially
    /// from scratch.
    Unsplit,
    /// More than the limit of decompressed bytes.
    TooLarge,
    /// The sink refused a block (its error).
    Sink(E),
}

/// One block: bits `[start_bit, end_bit)` of the file, from its magic to the next magic.
#[derive(Clone, Copy, Debug, PartialEq)]
struct BlockBits {
    start_bit: u64,
    end_bit: u64,
}

/// Decodes the bzip2 file `raw` on up to `threads` threads, calling `sink` with each block's
/// bytes in file order, refusing more than `limit` decompressed bytes in all.
pub fn decode_parallel<E>(
    raw: &[u8],
    limit: u64,
    threads: usize,
    mut sink: impl FnMut(&[u8]) -> Result<(), E>,
) -> Decoded<E> {
    let blocks = match split_blocks(raw) {
        Some(blocks) if blocks.len() >= 2 && threads >= 2 => blocks,
        _ => return Decoded::Unsplit,
    };
    let threads = threads.min(blocks.len());
    let next_block = AtomicUsize::new(0);
    let (tx, rx) = std::sync::mpsc::sync_channel::<(usize, Option<Vec<u8>>)>(2 * threads);
    std::thread::scope(|scope| {
        for _ in 0..threads {
            let tx = tx.clone();
            let (blocks, next_block) = (&blocks, &next_block);
            scope.spawn(move || {
                loop {
                    let i = next_block.fetch_add(1, Ordering::Relaxed);
                    let Some(block) = blocks.get(i) else { return };
                    // A closed receiver: the caller has stopped (an error it reports), and
                    // dropped the receiver, so no further block is decoded.
                    if tx.send((i, decode_block(raw, *block, limit))).is_err() {
                        return;
                    }
                }
            });
        }
        drop(tx);
        deliver_in_order(rx, blocks.len(), limit, &mut sink)
    })
}

/// Hands the decoded blocks arriving in any order from `rx` to `sink` in file order.
fn deliver_in_order<E>(
    rx: std::sync::mpsc::Receiver<(usize, Option<Vec<u8>>)>,
    n_blocks: usize,
    limit: u64,
    sink: &mut impl FnMut(&[u8]) -> Result<(), E>,
) -> Decoded<E> {
    let mut waiting: BTreeMap<usize, Option<Vec<u8>>> = BTreeMap::new();
    let mut next = 0;
    let mut total_bytes = 0u64;
    for (i, bytes) in rx {
        waiting.insert(i, bytes);
        while let Some(bytes) = waiting.remove(&next) {
            let Some(bytes) = bytes else {
                return Decoded::Unsplit;
            };
            total_bytes += bytes.len() as u64;
            if total_bytes > limit {
                return Decoded::TooLarge;
            }
            if let Err(e) = sink(&bytes) {
                return Decoded::Sink(e);
            }
            next += 1;
        }
    }
    match next == n_blocks {
        true => Decoded::Done,
        false => Decoded::Unsplit,
    }
}

/// One block's bytes, or `None` when it does not decode as a one-block stream (then the file
/// is decoded sequentially). At most `limit + 1` bytes are produced.
fn decode_block(raw: &[u8], block: BlockBits, limit: u64) -> Option<Vec<u8>> {
    let stream = one_block_stream(raw, block);
    let mut out = Vec::with_capacity(1 << 20);
    bzip2::read::BzDecoder::new(&stream[..])
        .take(limit.saturating_add(1))
        .read_to_end(&mut out)
        .ok()?;
    Some(out)
}

/// The block re-wrapped as a whole stream: `BZh9` (the largest block size, so any block
/// fits), the block's bits, the end marker and, as the stream CRC of a single block, the
/// block's own CRC (the 32 bits after its magic).
fn one_block_stream(raw: &[u8], block: BlockBits) -> Vec<u8> {
    let mut out = BitWriter::with_capacity((block.end_bit - block.start_bit) as usize / 8 + 16);
    for &b in b"BZh9" {
        out.push(u64::from(b), 8);
    }
    let mut bit = block.start_bit;
    while bit + 8 <= block.end_bit {
        out.push(bits_at(raw, bit, 8), 8);
        bit += 8;
    }
    if bit < block.end_bit {
        let n = block.end_bit - bit;
        out.push(bits_at(raw, bit, n as u32), n as u32);
    }
    out.push(END_MAGIC, MAGIC_BITS as u32);
    out.push(block_crc(raw, block), CRC_BITS as u32);
    out.finish()
}

fn block_crc(raw: &[u8], block: BlockBits) -> u64 {
    bits_at(raw, block.start_bit + MAGIC_BITS, CRC_BITS as u32)
}

/// The blocks of a well-formed file, or `None` when its layout is anything else: every stream
/// a `BZh[1-9]` header, blocks, an end marker whose CRC is the combination of its blocks'
/// CRCs, zero bits to the byte; streams back to back to the file's last byte.
fn split_blocks(raw: &[u8]) -> Option<Vec<BlockBits>> {
    let total_bits = raw.len() as u64 * 8;
    let magics = find_magics(raw);
    let mut blocks = Vec::new();
    let mut stream_start = 0u64;
    let mut stream_crc = 0u32;
    let mut expect_header = true;
    for (k, &(bit, is_block)) in magics.iter().enumerate() {
        if expect_header {
            let header = stream_start as usize / 8;
            if !is_header(raw.get(header..header + 4)?) || bit != stream_start + HEADER_BITS {
                return None;
            }
            expect_header = false;
        }
        if is_block {
            let end_bit = magics.get(k + 1)?.0;
            let block = BlockBits {
                start_bit: bit,
                end_bit,
            };
            if end_bit < bit + MAGIC_BITS + CRC_BITS {
                return None;
            }
            stream_crc = stream_crc.rotate_left(1) ^ block_crc(raw, block) as u32;
            blocks.push(block);
        } else {
            let crc_end = bit + MAGIC_BITS + CRC_BITS;
            if crc_end > total_bits
                || bits_at(raw, bit + MAGIC_BITS, CRC_BITS as u32) as u32 != stream_crc
            {
                return None;
            }
            stream_start = crc_end.div_ceil(8) * 8;
            let padding = stream_start - crc_end;
            if padding > 0 && bits_at(raw, crc_end, padding as u32) != 0 {
                return None;
            }
            stream_crc = 0;
            expect_header = true;
        }
    }
    (expect_header && stream_start == total_bits && !blocks.is_empty()).then_some(blocks)
}

fn is_header(bytes: &[u8]) -> bool {
    bytes.starts_with(b"BZh") && (b'1'..=b'9').contains(&bytes[3])
}

/// Bit offsets of every block (`true`) and end (`false`) magic, in file order. One pass over
/// the bytes: after each byte, the 64-bit window's last 48 bits at the 8 shifts are the 8
/// magics that can end in that byte.
fn find_magics(raw: &[u8]) -> Vec<(u64, bool)> {
    const MASK: u64 = (1 << MAGIC_BITS) - 1;
    let mut found = Vec::new();
    let mut window = 0u64;
    for (k, &byte) in raw.iter().enumerate() {
        window = (window << 8) | u64::from(byte);
        let bits_in = (k as u64 + 1) * 8;
        if bits_in < MAGIC_BITS {
            continue;
        }
        for shift in (0..8u64).rev() {
            let candidate = (window >> shift) & MASK;
            if candidate != BLOCK_MAGIC && candidate != END_MAGIC {
                continue;
            }
            let Some(start) = (bits_in - shift).checked_sub(MAGIC_BITS) else {
                continue;
            };
            found.push((start, candidate == BLOCK_MAGIC));
        }
    }
    found
}

/// `n` ≤ 57 bits of `raw` from bit `bit` (most significant first), zero past the end.
fn bits_at(raw: &[u8], bit: u64, n: u32) -> u64 {
    let first = (bit / 8) as usize;
    let mut window = 0u64;
    for k in 0..8 {
        window = (window << 8) | u64::from(raw.get(first + k).copied().unwrap_or(0));
    }
    let skip = (bit % 8) as u32;
    (window << skip) >> (64 - n)
}

/// Bits appended most significant first, packed into bytes.
struct BitWriter {
    bytes: Vec<u8>,
    acc: u64,
    n_acc: u32,
}

impl BitWriter {
    fn with_capacity(bytes: usize) -> Self {
        BitWriter {
            bytes: Vec::with_capacity(bytes),
            acc: 0,
            n_acc: 0,
        }
    }

    /// Appends the low `n` (≤ 48) bits of `value`.
    fn push(&mut self, value: u64, n: u32) {
        self.acc = (self.acc << n) | (value & ((1u64 << n) - 1));
        self.n_acc += n;
        while self.n_acc >= 8 {
            self.n_acc -= 8;
            self.bytes.push((self.acc >> self.n_acc) as u8);
        }
        self.acc &= (1u64 << self.n_acc) - 1;
    }

    /// The bytes, the last one padded with zero bits.
    fn finish(mut self) -> Vec<u8> {
        if self.n_acc > 0 {
            self.bytes.push((self.acc << (8 - self.n_acc)) as u8);
        }
        self.bytes
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    /// Deterministic text that compresses like a log (numbers, spaces, newlines).
    fn log_like_text(lines: usize, seed: u64) -> Vec<u8> {
        let mut state = seed;
        let mut text = Vec::new();
        for i in 0..lines {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            writeln!(
                text,
                "FLASER {i} {} {:.3} x",
                state >> 40,
                (state % 997) as f64 / 7.0
            )
            .unwrap();
        }
        text
    }

    fn compress(data: &[u8], level: u32) -> Vec<u8> {
        let mut enc = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::new(level));
        enc.write_all(data).unwrap();
        enc.finish().unwrap()
    }

    fn decode_all(raw: &[u8], limit: u64, threads: usize) -> (Decoded<()>, Vec<u8>) {
        let mut out = Vec::new();
        let outcome = decode_parallel(raw, limit, threads, |b| {
            out.extend_from_slice(b);
            Ok(())
        });
        (outcome, out)
    }

    #[test]
    fn blocks_decoded_on_several_threads_give_back_the_text_in_order() {
        // Level 1: 100 kB blocks, so 1.3 MB of text is a dozen blocks.
        let text = log_like_text(30_000, 7);
        let raw = compress(&text, 1);
        let blocks = split_blocks(&raw).expect("a well-formed file splits");
        assert!(blocks.len() >= 10, "{} blocks", blocks.len());
        for threads in [2, 3, 8] {
            let (outcome, out) = decode_all(&raw, u64::MAX, threads);
            assert!(matches!(outcome, Decoded::Done), "{outcome:?}");
            assert!(out == text, "{threads} threads: the text differs");
        }
    }

    #[test]
    fn concatenated_streams_split_at_every_block_of_each() {
        let (a, b) = (log_like_text(12_000, 1), log_like_text(9_000, 2));
        let mut raw = compress(&a, 1);
        raw.extend(compress(&b, 2));
        let (outcome, out) = decode_all(&raw, u64::MAX, 2);
        assert!(matches!(outcome, Decoded::Done), "{outcome:?}");
        assert!(out == [a, b].concat());
    }

    #[test]
    fn a_damaged_truncated_or_padded_file_is_left_to_the_sequential_decoder() {
        let raw = compress(&log_like_text(30_000, 3), 1);
        // A flipped bit inside a block: libbzip2 refuses the block (its CRC or its Huffman
        // codes), or the stream CRC disagrees.
        let mut flipped = raw.clone();
        flipped[raw.len() / 2] ^= 0x10;
        assert!(matches!(
            decode_all(&flipped, u64::MAX, 2).0,
            Decoded::Unsplit
        ));
        let truncated = &raw[..raw.len() - 3];
        assert!(matches!(
            decode_all(truncated, u64::MAX, 2).0,
            Decoded::Unsplit
        ));
        let mut padded = raw.clone();
        padded.push(0);
        assert!(matches!(
            decode_all(&padded, u64::MAX, 2).0,
            Decoded::Unsplit
        ));
        // The sequential decoder agrees the flipped file is bad.
        let mut out = Vec::new();
        assert!(
            bzip2::read::MultiBzDecoder::new(&flipped[..])
                .read_to_end(&mut out)
                .is_err()
        );
    }

    #[test]
    fn more_than_the_limit_is_refused_and_one_block_or_core_is_not_split() {
        let text = log_like_text(30_000, 4);
        let raw = compress(&text, 1);
        let limit = text.len() as u64 - 1;
        assert!(matches!(decode_all(&raw, limit, 2).0, Decoded::TooLarge));
        assert!(matches!(decode_all(&raw, u64::MAX, 1).0, Decoded::Unsplit));
        let small = compress(b"ODOM 1 2 3\n", 9);
        assert!(matches!(
            decode_all(&small, u64::MAX, 2).0,
            Decoded::Unsplit
        ));
    }

    #[test]
    fn a_sink_error_stops_the_decode_and_is_returned() {
        let raw = compress(&log_like_text(30_000, 5), 1);
        let mut calls = 0;
        let outcome = decode_parallel(&raw, u64::MAX, 2, |_| {
            calls += 1;
            match calls {
                3 => Err("bad line"),
                _ => Ok(()),
            }
        });
        assert!(matches!(outcome, Decoded::Sink("bad line")));
        assert_eq!(calls, 3);
    }

    #[test]
    fn bits_are_read_and_written_most_significant_first() {
        let raw = [0b1010_1100, 0b0101_0011, 0xff];
        assert_eq!(bits_at(&raw, 0, 4), 0b1010);
        assert_eq!(bits_at(&raw, 6, 5), 0b00010);
        assert_eq!(bits_at(&raw, 20, 8), 0b1111_0000);
        let mut w = BitWriter::with_capacity(4);
        w.push(0b101, 3);
        w.push(0b0_1100_0101, 9);
        w.push(0b0011, 4);
        w.push(0b1, 1);
        assert_eq!(w.finish(), vec![0b1010_1100, 0b0101_0011, 0b1000_0000]);
    }
}
