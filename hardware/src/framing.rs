//! Cutting a received byte stream into lines, for both device protocols: one framer, told
//! by a [`Framing`] where a line ends, how long it may be, which bytes it may hold and
//! whether blank lines count.
//!
//! * MT-SICS (the scale, [`crate::mtsics::LineReader`]): a line ends at CR LF, LF or CR —
//!   a CR LF split across two reads is one ending — and blank lines are skipped.
//! * The bridge protocol ([`crate::bridge::LineBuffer`]): a line ends at LF, a CR right
//!   before it is dropped (also when the CR arrives in one read and the LF in the next),
//!   a CR anywhere else is part of the line; an empty line is a line (its parser refuses
//!   it by name).
//!
//! A line that grows past the cap is reported once, with its first bytes, and dropped up to
//! its ending; a line holding a byte outside the alphabet is reported with the line, the
//! byte and its position. Nothing is dropped silently, and at most `max_line_bytes` bytes
//! of a line are held however long it grows. No I/O: bytes in, lines out.

use std::collections::VecDeque;

/// Where a line ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endings {
    /// CR LF, a bare LF or a bare CR (MT-SICS).
    CrLfOrEither,
    /// LF; a CR right before it belongs to the ending, a CR elsewhere to the line (the
    /// bridge protocol).
    Lf,
}

/// What a line is, for one protocol.
#[derive(Debug, Clone, Copy)]
pub struct Framing {
    /// Where a line ends.
    pub endings: Endings,
    /// Longest line, its ending not counted (bytes), at least 1.
    pub max_line_bytes: usize,
    /// Skip lines that are empty or hold only spaces.
    pub skip_blank: bool,
    /// The bytes a line may hold (a subset of ASCII).
    pub allowed: fn(u8) -> bool,
}

/// A line that could not be taken.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FrameError {
    /// The line passed [`Framing::max_line_bytes`]; it is dropped up to its ending.
    TooLong {
        /// Its first `max_line_bytes` bytes.
        start: Vec<u8>,
    },
    /// The line holds a byte outside [`Framing::allowed`].
    Bad {
        /// Every byte of the refused line, its ending not included.
        line: Vec<u8>,
        /// Position of the first such byte (from 0).
        index: usize,
        /// The first byte that [`Framing::allowed`] rejects or that is not ASCII.
        byte: u8,
    },
}

/// The framer: push bytes as they arrive, take lines as they complete.
#[derive(Debug, Clone)]
pub struct LineFramer {
    framing: Framing,
    /// The line so far.
    line: Vec<u8>,
    /// Received bytes not yet looked at.
    pending: VecDeque<u8>,
    /// Dropping the rest of a line that passed the cap (already reported).
    skipping: bool,
    /// The last byte was a CR: with [`Endings::CrLfOrEither`] it ended a line and an LF
    /// right after it belongs to that ending; with [`Endings::Lf`] it is held until the
    /// next byte says whether it belongs to the ending or to the line.
    after_cr: bool,
}

impl LineFramer {
    /// A framer cutting lines by `framing`, holding no bytes yet.
    pub fn new(framing: Framing) -> Self {
        Self { framing, line: Vec::new(), pending: VecDeque::new(), skipping: false, after_cr: false }
    }

    /// Queues received bytes; lines are cut only when [`LineFramer::next_line`] is called.
    pub fn push(&mut self, bytes: &[u8]) {
        self.pending.extend(bytes);
    }

    /// The next complete line (without its ending), or the next problem; `None` when more
    /// bytes are needed.
    pub fn next_line(&mut self) -> Option<Result<String, FrameError>> {
        while let Some(b) = self.pending.pop_front() {
            match self.framing.endings {
                Endings::CrLfOrEither => {
                    if b == b'\n' && self.after_cr {
                        self.after_cr = false;
                        continue;
                    }
                    self.after_cr = b == b'\r';
                    if b == b'\r' || b == b'\n' {
                        match self.end_line() {
                            Some(r) => return Some(r),
                            None => continue,
                        }
                    }
                }
                Endings::Lf => {
                    if b == b'\n' {
                        self.after_cr = false;
                        match self.end_line() {
                            Some(r) => return Some(r),
                            None => continue,
                        }
                    }
                    if self.after_cr {
                        // the held CR was not the ending's: it is part of the line
                        self.after_cr = false;
                        if let Err(e) = self.take(b'\r') {
                            self.pending.push_front(b);
                            return Some(Err(e));
                        }
                    }
                    if b == b'\r' {
                        self.after_cr = true;
                        continue;
                    }
                }
            }
            if let Err(e) = self.take(b) {
                return Some(Err(e));
            }
        }
        None
    }

    /// Bytes held that do not make a complete line yet (a held CR included).
    pub fn buffered(&self) -> usize {
        let held_cr = self.framing.endings == Endings::Lf && self.after_cr;
        self.line.len() + self.pending.len() + usize::from(held_cr)
    }

    /// True when part of a line is held, waiting for its ending.
    pub fn has_partial(&self) -> bool {
        self.buffered() > 0 || self.skipping
    }

    /// Forgets everything held (after a reconnect).
    pub fn clear(&mut self) {
        *self = Self::new(self.framing);
    }

    /// One byte of the line: kept, or the report that the line passed the cap.
    fn take(&mut self, b: u8) -> Result<(), FrameError> {
        if self.skipping {
            return Ok(());
        }
        if self.line.len() >= self.framing.max_line_bytes {
            self.skipping = true;
            return Err(FrameError::TooLong { start: std::mem::take(&mut self.line) });
        }
        self.line.push(b);
        Ok(())
    }

    /// The line just ended: taken, skipped (blank, or the rest of an overlong one) or
    /// refused.
    fn end_line(&mut self) -> Option<Result<String, FrameError>> {
        let line = std::mem::take(&mut self.line);
        if std::mem::take(&mut self.skipping) {
            return None;
        }
        let allowed = |b: u8| (self.framing.allowed)(b) && b.is_ascii();
        if let Some((index, &byte)) = line.iter().enumerate().find(|(_, b)| !allowed(**b)) {
            return Some(Err(FrameError::Bad { line, index, byte }));
        }
        if self.framing.skip_blank && line.iter().all(|b| *b == b' ') {
            return None;
        }
        // only ASCII bytes: always valid UTF-8
        Some(Ok(line.iter().map(|&b| char::from(b)).collect()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn framer(endings: Endings, skip_blank: bool) -> LineFramer {
        LineFramer::new(Framing { endings, max_line_bytes: 4, skip_blank, allowed: |b| (0x20..=0x7e).contains(&b) })
    }

    fn all(f: &mut LineFramer, bytes: &[u8]) -> Vec<Result<String, FrameError>> {
        f.push(bytes);
        std::iter::from_fn(|| f.next_line()).collect()
    }

    #[test]
    fn the_two_endings_cut_the_same_bytes_differently() {
        let bytes = b"ab\r\nc\rf\n\n";
        let mut sics = framer(Endings::CrLfOrEither, true);
        assert_eq!(all(&mut sics, bytes), vec![Ok("ab".into()), Ok("c".into()), Ok("f".into())]);
        let mut lf = framer(Endings::Lf, false);
        // the bridge's CR inside a line is content, here outside the alphabet
        assert_eq!(
            all(&mut lf, bytes),
            vec![
                Ok("ab".into()),
                Err(FrameError::Bad { line: b"c\rf".to_vec(), index: 1, byte: b'\r' }),
                Ok(String::new())
            ]
        );
    }

    #[test]
    fn a_held_cr_counts_against_the_cap_only_when_it_is_content() {
        let mut lf = framer(Endings::Lf, false);
        assert_eq!(all(&mut lf, b"abcd\r"), vec![]);
        assert_eq!(lf.buffered(), 5);
        assert_eq!(all(&mut lf, b"\n"), vec![Ok("abcd".into())]);
        assert_eq!(
            all(&mut lf, b"abcd\rx\nok\n"),
            vec![Err(FrameError::TooLong { start: b"abcd".to_vec() }), Ok("ok".into())]
        );
        assert!(!lf.has_partial());
    }

    #[test]
    fn an_overlong_line_is_reported_once_and_holds_at_most_the_cap() {
        let mut sics = framer(Endings::CrLfOrEither, true);
        sics.push(b"123456789");
        assert_eq!(sics.next_line(), Some(Err(FrameError::TooLong { start: b"1234".to_vec() })));
        assert_eq!(sics.next_line(), None);
        assert!(sics.has_partial() && sics.buffered() == 0, "skipping, nothing held");
        assert_eq!(all(&mut sics, b"more\r\nok\r\n"), vec![Ok("ok".into())]);
    }

    /// Bytes of the kinds that matter: CR, LF, space, printable, control, non-ASCII.
    fn byte() -> impl proptest::strategy::Strategy<Value = u8> {
        use proptest::prelude::*;
        prop_oneof![Just(b'\r'), Just(b'\n'), Just(b' '), Just(b'a'), Just(0x07u8), Just(0xffu8), any::<u8>()]
    }

    proptest::proptest! {
        /// However the bytes are split into reads, the lines are the same, and a line
        /// never holds more than the cap.
        #[test]
        fn lines_do_not_depend_on_how_the_bytes_arrive(
            bytes in proptest::collection::vec(byte(), 0..64),
            cuts in proptest::collection::vec(0usize..64, 0..8),
            lf in proptest::prelude::any::<bool>(),
        ) {
            let endings = if lf { Endings::Lf } else { Endings::CrLfOrEither };
            let mut whole = framer(endings, !lf);
            let expected = all(&mut whole, &bytes);
            let mut pieces = framer(endings, !lf);
            let mut got = Vec::new();
            let mut cuts: Vec<usize> = cuts.into_iter().map(|c| c.min(bytes.len())).collect();
            cuts.sort_unstable();
            let mut from = 0;
            for to in cuts.into_iter().chain([bytes.len()]) {
                got.extend(all(&mut pieces, &bytes[from..to]));
                proptest::prop_assert!(pieces.line.len() <= 4);
                from = to;
            }
            proptest::prop_assert_eq!(got, expected);
        }
    }
}
