//! The compact binary training state behind `eftb train --resume`: every number a learner needs
//! to continue a run bit for bit (weights, optimiser moments, target networks, random streams,
//! counters, the replay buffer), written field by field in little-endian order and closed by a
//! 64-bit FNV-1a checksum of everything before it.
//!
//! The writer streams (a 4e6-transition replay buffer is never copied in memory). The reader is
//! used twice: [`verify`] streams the whole file once and checks its length and checksum, so a
//! truncated or flipped file is refused before anything is parsed; only then does a learner
//! read its fields, each checked against the shape the learner expects. A learner reads into a
//! freshly built copy of itself, so a refused file never leaves a half-loaded learner behind.

use std::io::{self, Read, Write};

use rand_chacha::ChaCha8Rng;

/// Why a state file cannot be read back; names the field or what was wrong.
#[derive(Debug, thiserror::Error)]
pub enum StateError {
    /// Reading the file failed (including an early end).
    #[error("{0}")]
    Io(#[from] io::Error),
    /// The checksum, the length or a value is wrong; the text names what.
    #[error("the training state is corrupted: {0}")]
    Corrupt(String),
    /// A well-formed field whose shape is not what this learner expects.
    #[error("the training state does not fit this run: `{field}` {detail}")]
    Shape {
        /// The field's name.
        field: String,
        /// How it differs, e.g. `has 64 values, this run needs 128`.
        detail: String,
    },
}

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
const FNV_PRIME: u64 = 0x0000_0100_0000_01b3;

fn fnv(mut h: u64, bytes: &[u8]) -> u64 {
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(FNV_PRIME);
    }
    h
}

/// Writes fields and keeps the running checksum; [`StateWriter::finish`] appends it.
pub struct StateWriter<'a> {
    w: &'a mut dyn Write,
    hash: u64,
    buf: Vec<u8>,
}

impl<'a> StateWriter<'a> {
    /// A writer onto `w`, its checksum at the FNV-1a offset basis.
    pub fn new(w: &'a mut dyn Write) -> Self {
        Self {
            w,
            hash: FNV_OFFSET,
            buf: Vec::new(),
        }
    }

    /// Raw bytes, added to the checksum.
    pub fn bytes(&mut self, b: &[u8]) -> io::Result<()> {
        self.hash = fnv(self.hash, b);
        self.w.write_all(b)
    }

    /// A `u64`, 8 bytes little-endian.
    pub fn u64(&mut self, v: u64) -> io::Result<()> {
        self.bytes(&v.to_le_bytes())
    }

    /// A `usize`, written as a `u64`.
    pub fn usize(&mut self, v: usize) -> io::Result<()> {
        self.u64(v as u64)
    }

    /// A length-prefixed byte string.
    pub fn blob(&mut self, b: &[u8]) -> io::Result<()> {
        self.usize(b.len())?;
        self.bytes(b)
    }

    /// A length-prefixed run of `f32`s (their exact bits).
    pub fn f32s(&mut self, v: &[f32]) -> io::Result<()> {
        self.f32s_from(v.len(), v.chunks(16 * 1024))
    }

    /// The same field as [`StateWriter::f32s`] from the runs of values `parts` hands out, `len`
    /// in all (a column read out of a buffer's rows, never copied whole); panics if the parts
    /// hold another number of values.
    pub fn f32s_from<'v>(
        &mut self,
        len: usize,
        parts: impl Iterator<Item = &'v [f32]>,
    ) -> io::Result<()> {
        const BLOCK: usize = 64 * 1024;
        self.usize(len)?;
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        let mut written = 0;
        let mut res = Ok(());
        for part in parts {
            written += part.len();
            for x in part {
                buf.extend_from_slice(&x.to_le_bytes());
            }
            if buf.len() >= BLOCK {
                res = self.bytes(&buf);
                buf.clear();
                if res.is_err() {
                    break;
                }
            }
        }
        if res.is_ok() && !buf.is_empty() {
            res = self.bytes(&buf);
        }
        self.buf = buf;
        res?;
        assert_eq!(
            written, len,
            "a state field had another number of values than its length"
        );
        Ok(())
    }

    /// A length-prefixed run of booleans (one byte each).
    pub fn bools(&mut self, v: &[bool]) -> io::Result<()> {
        self.bools_from(v.len(), v.iter().copied())
    }

    /// The same field as [`StateWriter::bools`] from the `len` values `values` hands out;
    /// panics if it has fewer.
    pub fn bools_from(&mut self, len: usize, values: impl Iterator<Item = bool>) -> io::Result<()> {
        self.usize(len)?;
        let mut values = values.take(len).map(u8::from);
        let mut bytes = Vec::with_capacity(len.min(64 * 1024));
        let mut written = 0;
        loop {
            bytes.clear();
            bytes.extend(values.by_ref().take(64 * 1024));
            if bytes.is_empty() {
                break;
            }
            written += bytes.len();
            self.bytes(&bytes)?;
        }
        assert_eq!(
            written, len,
            "a state field had fewer values than its length"
        );
        Ok(())
    }

    /// A ChaCha8 stream's exact position (seed, stream, word position).
    pub fn rng(&mut self, rng: &ChaCha8Rng) -> io::Result<()> {
        self.bytes(&rng.get_seed())?;
        self.u64(rng.get_stream())?;
        self.bytes(&rng.get_word_pos().to_le_bytes())
    }

    /// Append the checksum; the file is complete after this.
    pub fn finish(self) -> io::Result<()> {
        let h = self.hash;
        self.w.write_all(&h.to_le_bytes())
    }
}

/// Stream `r` to its end and check the trailing checksum against everything before it. Returns
/// the payload length (the file minus its 8-byte checksum).
pub fn verify(r: &mut dyn Read) -> Result<u64, StateError> {
    let mut hash = FNV_OFFSET;
    let mut tail: Vec<u8> = Vec::with_capacity(8);
    let mut buf = vec![0u8; 1 << 20];
    let mut total: u64 = 0;
    loop {
        let n = r.read(&mut buf)?;
        if n == 0 {
            break;
        }
        total += n as u64;
        // Keep the last 8 bytes out of the hash until the end is known.
        tail.extend_from_slice(&buf[..n]);
        if tail.len() > 8 {
            let cut = tail.len() - 8;
            hash = fnv(hash, &tail[..cut]);
            tail.drain(..cut);
        }
    }
    if tail.len() < 8 {
        return Err(StateError::Corrupt(format!(
            "{total} bytes, shorter than its checksum"
        )));
    }
    let want = u64::from_le_bytes(tail[..8].try_into().expect("8 bytes"));
    if want != hash {
        return Err(StateError::Corrupt(format!(
            "checksum {hash:016x} of the contents differs from the recorded {want:016x} (a truncated or altered file)"
        )));
    }
    Ok(total - 8)
}

/// Reads fields back in the order they were written; every read names its field in errors.
pub struct StateReader<'a> {
    r: &'a mut dyn Read,
    /// Payload bytes not yet read (from [`verify`]): a length field can never ask for more.
    left: u64,
}

impl<'a> StateReader<'a> {
    /// A reader over a payload of `len` bytes (as [`verify`] returned).
    pub fn new(r: &'a mut dyn Read, len: u64) -> Self {
        Self { r, left: len }
    }

    fn take(&mut self, field: &str, out: &mut [u8]) -> Result<(), StateError> {
        if out.len() as u64 > self.left {
            return Err(StateError::Corrupt(format!(
                "`{field}` needs {} bytes, {} left",
                out.len(),
                self.left
            )));
        }
        self.r.read_exact(out)?;
        self.left -= out.len() as u64;
        Ok(())
    }

    /// Bytes not yet read.
    pub fn left(&self) -> u64 {
        self.left
    }

    /// Exactly `out.len()` raw bytes (a magic number).
    pub fn raw(&mut self, field: &str, out: &mut [u8]) -> Result<(), StateError> {
        self.take(field, out)
    }

    /// A `u64` (8 bytes little-endian); `field` names it in errors.
    pub fn u64(&mut self, field: &str) -> Result<u64, StateError> {
        let mut b = [0u8; 8];
        self.take(field, &mut b)?;
        Ok(u64::from_le_bytes(b))
    }

    /// A `usize` written as a `u64`; refused as corrupt when it does not fit this platform.
    pub fn usize(&mut self, field: &str) -> Result<usize, StateError> {
        let v = self.u64(field)?;
        usize::try_from(v).map_err(|_| StateError::Corrupt(format!("`{field}` = {v}")))
    }

    /// A length prefix of `width`-byte items, checked against what is left.
    fn len(&mut self, field: &str, width: u64) -> Result<usize, StateError> {
        let n = self.usize(field)?;
        if (n as u64).saturating_mul(width) > self.left {
            return Err(StateError::Corrupt(format!(
                "`{field}` claims {n} values, more than the file holds"
            )));
        }
        Ok(n)
    }

    /// A length-prefixed byte string, its length checked against the bytes left.
    pub fn blob(&mut self, field: &str) -> Result<Vec<u8>, StateError> {
        let n = self.len(field, 1)?;
        let mut v = vec![0u8; n];
        self.take(field, &mut v)?;
        Ok(v)
    }

    /// `f32`s into `out` (cleared first); `expect` is the count the caller needs, if known.
    pub fn f32s_into(
        &mut self,
        field: &str,
        expect: Option<usize>,
        out: &mut Vec<f32>,
    ) -> Result<(), StateError> {
        out.clear();
        self.f32s_rows(field, expect, 1, |n, _, v| {
            if out.capacity() < n {
                out.reserve_exact(n);
            }
            out.extend_from_slice(v)
        })
    }

    /// The field [`StateWriter::f32s`] wrote, `width` values at a time: `each(n, r, values)`
    /// with the run's length `n`, for runs `r = 0..n / width` in order (a column spread into a
    /// buffer's rows, never read whole). Refused unless `width` divides the length.
    pub fn f32s_rows(
        &mut self,
        field: &str,
        expect: Option<usize>,
        width: usize,
        mut each: impl FnMut(usize, usize, &[f32]),
    ) -> Result<(), StateError> {
        assert!(width > 0, "f32s_rows: width 0");
        let n = self.run_len(field, expect, 4)?;
        if n % width != 0 {
            return Err(StateError::Shape {
                field: field.into(),
                detail: format!("has {n} values, not a whole number of rows of {width}"),
            });
        }
        // Blocks of whole rows, about 16 K values each.
        let rows_per_block = (16 * 1024 / width).max(1);
        let mut bytes = vec![0u8; 4 * width * rows_per_block.min(n / width)];
        let mut values = Vec::with_capacity(width * rows_per_block.min(n / width));
        let (mut r, mut left) = (0, n / width);
        while left > 0 {
            let m = left.min(rows_per_block);
            self.take(field, &mut bytes[..4 * width * m])?;
            values.clear();
            values.extend(
                bytes[..4 * width * m]
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes"))),
            );
            for row in values.chunks_exact(width) {
                each(n, r, row);
                r += 1;
            }
            left -= m;
        }
        Ok(())
    }

    /// `f32`s into a slice of exactly its length (network weights, optimiser moments).
    pub fn f32s_exact(&mut self, field: &str, out: &mut [f32]) -> Result<(), StateError> {
        let mut v = Vec::new();
        self.f32s_into(field, Some(out.len()), &mut v)?;
        out.copy_from_slice(&v);
        Ok(())
    }

    /// Exactly `expect` booleans (one byte each, 0 or 1) into `out`, cleared first.
    pub fn bools_into(
        &mut self,
        field: &str,
        expect: usize,
        out: &mut Vec<bool>,
    ) -> Result<(), StateError> {
        out.clear();
        out.reserve_exact(expect);
        self.bools_each(field, expect, |_, v| out.push(v))
    }

    /// The field [`StateWriter::bools`] wrote, value by value: `each(i, value)` in order; a
    /// byte other than 0 or 1 is refused.
    pub fn bools_each(
        &mut self,
        field: &str,
        expect: usize,
        mut each: impl FnMut(usize, bool),
    ) -> Result<(), StateError> {
        let n = self.run_len(field, Some(expect), 1)?;
        let mut b = vec![0u8; n.min(64 * 1024)];
        let (mut i, mut left) = (0, n);
        while left > 0 {
            let m = left.min(b.len());
            self.take(field, &mut b[..m])?;
            for &x in &b[..m] {
                match x {
                    0 => each(i, false),
                    1 => each(i, true),
                    _ => {
                        return Err(StateError::Corrupt(format!(
                            "`{field}`[{i}] = {x}, not a boolean"
                        )))
                    }
                }
                i += 1;
            }
            left -= m;
        }
        Ok(())
    }

    /// A run's length prefix (items of `width` bytes), checked against `expect`.
    fn run_len(
        &mut self,
        field: &str,
        expect: Option<usize>,
        width: u64,
    ) -> Result<usize, StateError> {
        let n = self.len(field, width)?;
        match expect {
            Some(e) if n != e => Err(StateError::Shape {
                field: field.into(),
                detail: format!("has {n} values, this run needs {e}"),
            }),
            _ => Ok(n),
        }
    }

    /// A ChaCha8 generator: its 32-byte seed, stream and word position.
    pub fn rng(&mut self, field: &str) -> Result<ChaCha8Rng, StateError> {
        use rand::SeedableRng;
        let mut seed = [0u8; 32];
        self.take(field, &mut seed)?;
        let stream = self.u64(field)?;
        let mut pos = [0u8; 16];
        self.take(field, &mut pos)?;
        let mut rng = ChaCha8Rng::from_seed(seed);
        rng.set_stream(stream);
        rng.set_word_pos(u128::from_le_bytes(pos));
        Ok(rng)
    }

    /// Require the payload to be fully consumed (no trailing fields of another layout).
    pub fn end(&self) -> Result<(), StateError> {
        if self.left != 0 {
            return Err(StateError::Corrupt(format!(
                "{} bytes left after the last field",
                self.left
            )));
        }
        Ok(())
    }

    /// A counter that must equal what the caller already knows.
    pub fn expect_usize(&mut self, field: &str, want: usize) -> Result<(), StateError> {
        let v = self.usize(field)?;
        if v != want {
            return Err(StateError::Shape {
                field: field.into(),
                detail: format!("is {v}, this run has {want}"),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn sample() -> Vec<u8> {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let _: u32 = rng.gen();
        let mut out = Vec::new();
        let mut w = StateWriter::new(&mut out);
        w.u64(7).unwrap();
        w.f32s(&[1.5, -0.0, f32::MIN_POSITIVE]).unwrap();
        w.bools(&[true, false]).unwrap();
        w.rng(&rng).unwrap();
        w.blob(b"hi").unwrap();
        w.finish().unwrap();
        out
    }

    #[test]
    fn round_trips_exact_bits_and_rng_position() {
        let bytes = sample();
        let len = verify(&mut bytes.as_slice()).unwrap();
        let mut src = bytes.as_slice();
        let mut r = StateReader::new(&mut src, len);
        assert_eq!(r.u64("a").unwrap(), 7);
        let mut v = Vec::new();
        r.f32s_into("b", Some(3), &mut v).unwrap();
        assert_eq!(v[1].to_bits(), (-0.0f32).to_bits());
        let mut b = Vec::new();
        r.bools_into("c", 2, &mut b).unwrap();
        assert_eq!(b, vec![true, false]);
        let mut back = r.rng("rng").unwrap();
        let mut want = ChaCha8Rng::seed_from_u64(5);
        let _: u32 = want.gen();
        assert_eq!(back.gen::<u64>(), want.gen::<u64>());
        assert_eq!(r.blob("d").unwrap(), b"hi");
        r.end().unwrap();
    }

    #[test]
    fn refuses_flipped_truncated_and_misshaped_files() {
        let bytes = sample();
        for i in [0, 9, bytes.len() - 1] {
            let mut bad = bytes.clone();
            bad[i] ^= 0x10;
            let e = verify(&mut bad.as_slice()).unwrap_err().to_string();
            assert!(e.contains("checksum"), "{e}");
        }
        let e = verify(&mut &bytes[..bytes.len() - 3]).unwrap_err();
        assert!(e.to_string().contains("corrupted"), "{e}");
        let e = verify(&mut &bytes[..4]).unwrap_err();
        assert!(e.to_string().contains("shorter"), "{e}");
        // A valid file whose field has another length: named.
        let len = verify(&mut bytes.as_slice()).unwrap();
        let mut src = bytes.as_slice();
        let mut r = StateReader::new(&mut src, len);
        r.u64("a").unwrap();
        let e = r.f32s_into("critic", Some(4), &mut Vec::new()).unwrap_err();
        assert!(
            e.to_string()
                .contains("`critic` has 3 values, this run needs 4"),
            "{e}"
        );
    }
}
