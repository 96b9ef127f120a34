//! TOSCA correspondence files (`.vts`): one 1-based vertex index per line.

use super::text::{perr, show, strip_comment, tokens, Lines};
use crate::error::Result;

/// Reads a TOSCA `.vts` correspondence file: one 1-based vertex index per line (blank lines and `#`
/// comments skipped; several whitespace-separated indices on one line are read in order). Line `k` of
/// `A.vts` and line `k` of `B.vts` name corresponding vertices.
///
/// Returns the indices 0-based, in file order (length = number of indices in the file).
///
/// # Errors
/// [`crate::Error::Parse`] (format `"VTS"`, with the line) for a token that is not a positive integer, and for
/// a file without any index.
pub fn read_vts(bytes: &[u8]) -> Result<Vec<usize>> {
    const NAME: &str = "VTS";
    let mut out = Vec::with_capacity(bytes.len() / 2);
    for (line, l) in Lines::new(bytes) {
        for tok in tokens(strip_comment(l)) {
            let i = std::str::from_utf8(tok)
                .ok()
                .and_then(|s| s.parse::<usize>().ok())
                .ok_or_else(|| perr(NAME, Some(line), format!("bad vertex index '{}'", show(tok))))?;
            if i == 0 {
                return Err(perr(NAME, Some(line), "vertex index 0 (.vts indices start at 1)"));
            }
            out.push(i - 1);
        }
    }
    if out.is_empty() {
        return Err(perr(NAME, None, "no vertex indices"));
    }
    Ok(out)
}
