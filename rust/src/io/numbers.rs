//! Whitespace-separated decimal numbers, as in the body of an ASCII PLY: every token
//! parsed as an f64, with the token count of every line (so a reader can check its
//! element structure line by line), in parallel over chunks of the text.
//!
//! Whitespace is the six ASCII bytes space, `\t`, `\n`, `\v`, `\f`, `\r`; a line
//! ends at `\n`. Tokens are read by [`str::parse::<f64>`] (decimal with optional sign,
//! fraction and exponent; `inf`, `nan`): the result does not depend on the thread
//! count, and a bad token is reported by its byte offset.

use rayon::prelude::*;

/// The numbers of a text and how many lie on each line.
#[derive(Debug, Clone, PartialEq)]
pub struct Numbers {
    /// every token, in order
    pub values: Vec<f64>,
    /// tokens per line: one entry per line (`\n` count + 1)
    pub per_line: Vec<u32>,
}

/// The first token that is not a number: its byte offset in the text and its length.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BadToken {
    /// byte offset of the token
    pub offset: usize,
    /// length of the token in bytes
    pub len: usize,
}

#[inline]
fn is_space(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\n' | 0x0b | 0x0c | b'\r')
}

/// One chunk's numbers, and its tokens per line segment (`\n` count + 1 segments:
/// the first continues the previous chunk's last line).
type Chunk = Result<(Vec<f64>, Vec<u32>), BadToken>;

/// The numbers of the chunk `text` at byte `base` of the whole (see [`Chunk`]).
fn parse_chunk(text: &[u8], base: usize) -> Chunk {
    let mut values = Vec::with_capacity(text.len() / 8);
    let mut per_line = vec![0u32];
    let mut i = 0;
    while i < text.len() {
        let b = text[i];
        if is_space(b) {
            if b == b'\n' {
                per_line.push(0);
            }
            i += 1;
            continue;
        }
        let start = i;
        while i < text.len() && !is_space(text[i]) {
            i += 1;
        }
        let tok = &text[start..i];
        let bad = BadToken {
            offset: base + start,
            len: tok.len(),
        };
        let v = std::str::from_utf8(tok)
            .ok()
            .and_then(|s| s.parse::<f64>().ok())
            .ok_or(bad)?;
        values.push(v);
        *per_line.last_mut().expect("one segment at least") += 1;
    }
    Ok((values, per_line))
}

/// Parse every whitespace-separated token of `text` as a number.
///
/// Errors with the first token (lowest offset) that is not one.
pub fn parse_numbers(text: &[u8]) -> Result<Numbers, BadToken> {
    // chunks of about 256 KiB, each starting after a whitespace byte
    const CHUNK: usize = 1 << 18;
    let mut cuts = vec![0];
    let mut at = CHUNK;
    while at < text.len() {
        match text[at..].iter().position(|&b| is_space(b)) {
            Some(p) => {
                let c = at + p + 1;
                if c < text.len() {
                    cuts.push(c);
                }
                at = c + CHUNK;
            }
            None => break,
        }
    }
    cuts.push(text.len());
    let parts: Vec<Chunk> = cuts
        .par_windows(2)
        .map(|w| parse_chunk(&text[w[0]..w[1]], w[0]))
        .collect();
    let mut values = Vec::with_capacity(
        parts
            .iter()
            .map(|p| p.as_ref().map_or(0, |p| p.0.len()))
            .sum(),
    );
    let mut per_line: Vec<u32> = Vec::new();
    for part in parts {
        let (v, lines) = part?;
        values.extend_from_slice(&v);
        match per_line.last_mut() {
            // a chunk starts inside the previous chunk's last line
            Some(last) => {
                *last += lines[0];
                per_line.extend_from_slice(&lines[1..]);
            }
            None => per_line = lines,
        }
    }
    Ok(Numbers { values, per_line })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_and_their_lines() {
        let n = parse_numbers(b"3 1.5 -2e3\n\n  +4\t.5 5.\r\n7").unwrap();
        assert_eq!(n.values, vec![3.0, 1.5, -2000.0, 4.0, 0.5, 5.0, 7.0]);
        assert_eq!(n.per_line, vec![3, 0, 3, 1]);
        let e = parse_numbers(b"").unwrap();
        assert!(e.values.is_empty() && e.per_line == vec![0]);
        let t = parse_numbers(b"1 2\n").unwrap();
        assert_eq!(t.per_line, vec![2, 0]);
    }

    #[test]
    fn the_first_bad_token_is_reported_by_offset() {
        let e = parse_numbers(b"1 2\n3 x4 5 y\n").unwrap_err();
        assert_eq!(e, BadToken { offset: 6, len: 2 });
        assert!(parse_numbers(b"1,5").is_err());
        assert!(parse_numbers("1 \u{e9}".as_bytes()).is_err());
    }

    #[test]
    fn chunks_give_the_same_result_as_one_pass() {
        // lines of varying length, long enough for many chunks
        let mut text = String::new();
        let mut expect_values = Vec::new();
        let mut expect_lines = Vec::new();
        for i in 0..120_000u32 {
            let k = (i % 5) as usize;
            for j in 0..k {
                let v = (i as f64) * 0.25 - j as f64 * 1e-3;
                text.push_str(&format!("{v} "));
                expect_values.push(v);
            }
            expect_lines.push(k as u32);
            text.push('\n');
        }
        expect_lines.push(0);
        assert!(text.len() > 4 << 18);
        let n = parse_numbers(text.as_bytes()).unwrap();
        assert_eq!(n.values, expect_values);
        assert_eq!(n.per_line, expect_lines);
        // a bad token far in is found, and the earliest of two is the one reported
        let mut bad = text.into_bytes();
        let mut starts = Vec::new();
        for at in [bad.len() - 10, bad.len() / 3] {
            let s = at + bad[at..].iter().position(|&b| b == b' ').unwrap() + 1;
            bad[s] = b'z';
            starts.push(s);
        }
        let e = parse_numbers(&bad).unwrap_err();
        assert_eq!(e.offset, starts[1]);
    }
}
