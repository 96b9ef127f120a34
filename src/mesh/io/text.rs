//! Shared helpers of the readers: error construction, line and token scanning over raw bytes, number
//! parsing, allocation caps and polygon triangulation. Nothing here allocates by a count read from a file.

use crate::error::{Error, Result};

/// Builds an [`Error::Parse`].
pub(crate) fn perr(format: &'static str, line: Option<usize>, message: impl Into<String>) -> Error {
    Error::Parse { format, line, message: message.into() }
}

/// A short, printable rendering of a token for error messages (lossy UTF-8, at most 40 characters).
pub(crate) fn show(tok: &[u8]) -> String {
    let s = String::from_utf8_lossy(tok);
    let mut out: String = s.chars().take(40).map(|c| if c.is_control() { '?' } else { c }).collect();
    if s.chars().count() > 40 {
        out.push_str("...");
    }
    out
}

/// A reservation that the input can actually fill: `min(count, remaining_bytes / min_item_bytes)`.
pub(crate) fn cap(count: u64, remaining_bytes: usize, min_item_bytes: usize) -> usize {
    let fit = remaining_bytes / min_item_bytes.max(1);
    usize::try_from(count).unwrap_or(usize::MAX).min(fit)
}

/// Parses an ASCII decimal floating point token (`1`, `-2.5e-3`, `inf`, `nan`, ...). Non-finite values are
/// accepted on purpose: validation rejects them later with the vertex index.
pub(crate) fn parse_f64(tok: &[u8]) -> Option<f64> {
    std::str::from_utf8(tok).ok()?.parse::<f64>().ok()
}

/// Parses a non-negative decimal integer token.
pub(crate) fn parse_usize(tok: &[u8]) -> Option<usize> {
    if tok.is_empty() || !tok.iter().all(|b| b.is_ascii_digit() || *b == b'+') {
        return None;
    }
    std::str::from_utf8(tok).ok()?.parse::<usize>().ok()
}

/// Parses a signed decimal integer token.
pub(crate) fn parse_i64(tok: &[u8]) -> Option<i64> {
    std::str::from_utf8(tok).ok()?.parse::<i64>().ok()
}

/// Splits a line into ASCII-whitespace separated tokens.
pub(crate) fn tokens(line: &[u8]) -> impl Iterator<Item = &[u8]> {
    line.split(|b| b.is_ascii_whitespace()).filter(|t| !t.is_empty())
}

/// Removes everything from the first `#` on.
pub(crate) fn strip_comment(line: &[u8]) -> &[u8] {
    match line.iter().position(|&b| b == b'#') {
        Some(i) => &line[..i],
        None => line,
    }
}

/// Iterates over the lines of a byte buffer as `(1-based line number, line without "\n" / "\r\n")`.
pub(crate) struct Lines<'a> {
    data: &'a [u8],
    pos: usize,
    line: usize,
}

impl<'a> Lines<'a> {
    /// Starts at the beginning of `data`.
    pub(crate) fn new(data: &'a [u8]) -> Self {
        Self { data, pos: 0, line: 0 }
    }

    /// Byte offset of the next unread line.
    pub(crate) fn offset(&self) -> usize {
        self.pos
    }
}

impl<'a> Iterator for Lines<'a> {
    type Item = (usize, &'a [u8]);

    fn next(&mut self) -> Option<Self::Item> {
        if self.pos >= self.data.len() {
            return None;
        }
        let rest = &self.data[self.pos..];
        let (mut line, advance) = match rest.iter().position(|&b| b == b'\n') {
            Some(i) => (&rest[..i], i + 1),
            None => (rest, rest.len()),
        };
        if let Some(stripped) = line.strip_suffix(b"\r") {
            line = stripped;
        }
        self.pos += advance;
        self.line += 1;
        Some((self.line, line))
    }
}

/// A whitespace token stream over a byte buffer that tracks line numbers.
#[derive(Clone)]
pub(crate) struct Tokens<'a> {
    data: &'a [u8],
    pos: usize,
    line: usize,
}

impl<'a> Tokens<'a> {
    /// Starts at byte `pos` of `data`, which lies on 1-based line `line`.
    pub(crate) fn new(data: &'a [u8], pos: usize, line: usize) -> Self {
        Self { data, pos: pos.min(data.len()), line }
    }

    /// Current 1-based line number (that of the last token returned, or of the position).
    pub(crate) fn line(&self) -> usize {
        self.line
    }

    /// The next token and its line number, or `None` at the end of the data.
    pub(crate) fn next_token(&mut self) -> Option<(usize, &'a [u8])> {
        while self.pos < self.data.len() && self.data[self.pos].is_ascii_whitespace() {
            if self.data[self.pos] == b'\n' {
                self.line += 1;
            }
            self.pos += 1;
        }
        if self.pos >= self.data.len() {
            return None;
        }
        let start = self.pos;
        while self.pos < self.data.len() && !self.data[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        Some((self.line, &self.data[start..self.pos]))
    }

    /// Skips the rest of the current line (up to and including its `\n`).
    pub(crate) fn skip_line(&mut self) {
        while self.pos < self.data.len() {
            let b = self.data[self.pos];
            self.pos += 1;
            if b == b'\n' {
                self.line += 1;
                return;
            }
        }
    }
}

/// Appends polygon `poly` as a triangle fan `(p0, p_i, p_i+1)`, counting polygons with more than 3 vertices
/// in `triangulated`.
///
/// # Errors
/// [`Error::TooLarge`] when the face count would exceed `max_faces`.
pub(crate) fn push_polygon(
    faces: &mut Vec<[usize; 3]>,
    poly: &[usize],
    triangulated: &mut usize,
    max_faces: usize,
) -> Result<()> {
    if poly.len() < 3 {
        return Ok(());
    }
    let new_total = faces.len() as u64 + (poly.len() as u64 - 2);
    if new_total > max_faces as u64 {
        return Err(Error::TooLarge { what: "faces", actual: new_total, limit: max_faces as u64 });
    }
    if poly.len() > 3 {
        *triangulated += 1;
    }
    for i in 1..poly.len() - 1 {
        faces.push([poly[0], poly[i], poly[i + 1]]);
    }
    Ok(())
}

/// [`Error::TooLarge`] unless `actual <= limit`.
pub(crate) fn check_limit(what: &'static str, actual: u64, limit: usize) -> Result<()> {
    if actual > limit as u64 {
        Err(Error::TooLarge { what, actual, limit: limit as u64 })
    } else {
        Ok(())
    }
}
