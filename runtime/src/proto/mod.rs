//! Wire protocols of the robot and the force/torque sensor.
//!
//! This module is the byte-level packet layer only: no sockets, no
//! threads, no heap allocation per packet. Encoders write into a
//! caller-provided `&mut [u8]` and return the number of bytes written;
//! decoders take `&[u8]` and return typed values or views borrowing the
//! input, or a named error. Decoders never panic, whatever the input.
//!
//! - [`rtde`]: UR Real-Time Data Exchange (TCP 30004), framing, the
//!   control messages, recipes and data packages, the variable table.
//! - [`dashboard`]: UR dashboard server (TCP 29999), line-based ASCII
//!   commands and replies, both directions.
//! - [`netft`]: ATI Net F/T RDT over UDP 49152 (request and response
//!   records), counts to SI conversion, the `/netftapi2.xml` calibration
//!   page, and a sequence tracker for lost and reordered records.
//!
//! Every codec is written for both directions, so the same code serves
//! the clients (encode requests, decode replies) and the simulator
//! (decode requests, encode replies).

pub mod dashboard;
pub mod netft;
pub mod rtde;

use core::fmt;

/// A read ran past the end of the input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Short {
    /// Bytes the read needed in total, counted from the start of the input.
    pub(crate) needed: usize,
    /// Bytes the input has.
    pub(crate) available: usize,
}

/// A write ran past the end of the output buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Overflow {
    /// Bytes the write needed in total.
    pub(crate) needed: usize,
    /// Bytes the buffer has.
    pub(crate) available: usize,
}

/// Big-endian cursor over an input slice. Never panics.
#[derive(Debug, Clone)]
pub(crate) struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    pub(crate) fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0 }
    }

    pub(crate) fn remaining(&self) -> usize {
        self.buf.len().saturating_sub(self.pos)
    }

    pub(crate) fn take(&mut self, n: usize) -> Result<&'a [u8], Short> {
        let end = self.pos.checked_add(n).ok_or(Short {
            needed: usize::MAX,
            available: self.buf.len(),
        })?;
        match self.buf.get(self.pos..end) {
            Some(s) => {
                self.pos = end;
                Ok(s)
            }
            None => Err(Short {
                needed: end,
                available: self.buf.len(),
            }),
        }
    }

    pub(crate) fn array<const N: usize>(&mut self) -> Result<[u8; N], Short> {
        let s = self.take(N)?;
        let mut out = [0u8; N];
        out.copy_from_slice(s);
        Ok(out)
    }

    pub(crate) fn rest(&mut self) -> &'a [u8] {
        let s = self.buf.get(self.pos..).unwrap_or(&[]);
        self.pos = self.buf.len();
        s
    }

    pub(crate) fn u8(&mut self) -> Result<u8, Short> {
        Ok(u8::from_be_bytes(self.array()?))
    }
    pub(crate) fn u16(&mut self) -> Result<u16, Short> {
        Ok(u16::from_be_bytes(self.array()?))
    }
    pub(crate) fn u32(&mut self) -> Result<u32, Short> {
        Ok(u32::from_be_bytes(self.array()?))
    }
    pub(crate) fn u64(&mut self) -> Result<u64, Short> {
        Ok(u64::from_be_bytes(self.array()?))
    }
    pub(crate) fn i32(&mut self) -> Result<i32, Short> {
        Ok(i32::from_be_bytes(self.array()?))
    }
    pub(crate) fn f64(&mut self) -> Result<f64, Short> {
        Ok(f64::from_be_bytes(self.array()?))
    }
}

/// Big-endian cursor over an output slice. Never panics.
#[derive(Debug)]
pub(crate) struct Writer<'a> {
    buf: &'a mut [u8],
    pos: usize,
}

impl<'a> Writer<'a> {
    pub(crate) fn new(buf: &'a mut [u8]) -> Self {
        Self { buf, pos: 0 }
    }

    pub(crate) fn position(&self) -> usize {
        self.pos
    }

    pub(crate) fn put(&mut self, bytes: &[u8]) -> Result<(), Overflow> {
        let available = self.buf.len();
        let end = self.pos.checked_add(bytes.len()).ok_or(Overflow {
            needed: usize::MAX,
            available,
        })?;
        match self.buf.get_mut(self.pos..end) {
            Some(dst) => {
                dst.copy_from_slice(bytes);
                self.pos = end;
                Ok(())
            }
            None => Err(Overflow {
                needed: end,
                available,
            }),
        }
    }

    pub(crate) fn u8(&mut self, v: u8) -> Result<(), Overflow> {
        self.put(&v.to_be_bytes())
    }
    pub(crate) fn u16(&mut self, v: u16) -> Result<(), Overflow> {
        self.put(&v.to_be_bytes())
    }
    pub(crate) fn u32(&mut self, v: u32) -> Result<(), Overflow> {
        self.put(&v.to_be_bytes())
    }
    pub(crate) fn u64(&mut self, v: u64) -> Result<(), Overflow> {
        self.put(&v.to_be_bytes())
    }
    pub(crate) fn i32(&mut self, v: i32) -> Result<(), Overflow> {
        self.put(&v.to_be_bytes())
    }
    pub(crate) fn f64(&mut self, v: f64) -> Result<(), Overflow> {
        self.put(&v.to_be_bytes())
    }
}

/// Counts the bytes `fmt` would produce.
struct Counter(usize);

impl fmt::Write for Counter {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        self.0 = self.0.saturating_add(s.len());
        Ok(())
    }
}

/// `fmt::Write` adapter over a [`Writer`]; remembers an overflow.
struct FmtSink<'w, 'a> {
    w: &'w mut Writer<'a>,
    overflow: Option<Overflow>,
}

impl fmt::Write for FmtSink<'_, '_> {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        self.w.put(s.as_bytes()).map_err(|e| {
            self.overflow = Some(e);
            fmt::Error
        })
    }
}

/// Formats `args` into `out` without allocating. Returns the length, or
/// the full length needed when `out` is too small (nothing is promised
/// about the content of `out` then).
pub(crate) fn format_into(out: &mut [u8], args: fmt::Arguments<'_>) -> Result<usize, Overflow> {
    let mut counter = Counter(0);
    // Counting never fails; a Display impl returning Err is a bug of that impl.
    let _ = fmt::write(&mut counter, args);
    let needed = counter.0;
    if needed > out.len() {
        return Err(Overflow {
            needed,
            available: out.len(),
        });
    }
    let mut w = Writer::new(out);
    let mut sink = FmtSink {
        w: &mut w,
        overflow: None,
    };
    if fmt::write(&mut sink, args).is_err() {
        return Err(sink.overflow.unwrap_or(Overflow {
            needed,
            available: needed,
        }));
    }
    Ok(w.position())
}

/// Copies `s` into a fixed-capacity string, cutting it at a char boundary
/// when it is too long (used to keep offending values inside errors).
pub(crate) fn clip<const N: usize>(s: &str) -> heapless::String<N> {
    let mut out = heapless::String::new();
    for c in s.chars() {
        if out.push(c).is_err() {
            break;
        }
    }
    out
}

/// Like [`clip`] for bytes that may not be UTF-8 (invalid bytes are
/// replaced by `\u{FFFD}`).
pub(crate) fn clip_lossy<const N: usize>(bytes: &[u8]) -> heapless::String<N> {
    let mut out = heapless::String::new();
    for chunk in bytes.utf8_chunks() {
        for c in chunk.valid().chars() {
            if out.push(c).is_err() {
                return out;
            }
        }
        if !chunk.invalid().is_empty() && out.push('\u{FFFD}').is_err() {
            return out;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn reader_reports_short_reads() {
        let mut r = Reader::new(&[1, 2, 3]);
        assert_eq!(r.u16(), Ok(0x0102));
        assert_eq!(
            r.u16(),
            Err(Short {
                needed: 4,
                available: 3
            })
        );
        assert_eq!(r.u8(), Ok(3));
        assert_eq!(r.remaining(), 0);
    }

    #[test]
    fn writer_reports_overflow() {
        let mut buf = [0u8; 3];
        let mut w = Writer::new(&mut buf);
        assert_eq!(w.u16(0xABCD), Ok(()));
        assert_eq!(
            w.u16(1),
            Err(Overflow {
                needed: 4,
                available: 3
            })
        );
        assert_eq!(buf, [0xAB, 0xCD, 0]);
    }

    #[test]
    fn format_into_measures_first() {
        let mut buf = [0u8; 4];
        assert_eq!(
            format_into(&mut buf, format_args!("{}-{}", 12, 345)),
            Err(Overflow {
                needed: 6,
                available: 4
            })
        );
        let mut big = [0u8; 8];
        assert_eq!(format_into(&mut big, format_args!("{}-{}", 12, 345)), Ok(6));
        assert_eq!(&big[..6], b"12-345");
    }

    #[test]
    fn clip_cuts_at_char_boundary() {
        let s: heapless::String<4> = clip("aéé");
        assert_eq!(s.as_str(), "aé");
        let l: heapless::String<8> = clip_lossy(b"a\xffb");
        assert_eq!(l.as_str(), "a\u{FFFD}b");
    }
}
