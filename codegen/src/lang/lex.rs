//! Tokenizing a task file with proc-macro2 (Rust's token syntax), with
//! positioned messages for what its lexer refuses, a nesting limit, and doc
//! comments (`///`, `//!`) dropped like ordinary comments.

use std::str::FromStr;

use proc_macro2::{Delimiter, Group, LineColumn, TokenStream, TokenTree};

use super::diag::Diagnostic;
use super::source::{FileId, Files, Loc};

/// Deepest nesting of `( [ {` accepted; deeper text is refused before syn's
/// recursive expression parser could exhaust the stack on it.
pub(super) const MAX_GROUP_DEPTH: usize = 64;

/// The tokens of file `id`, or the diagnostic of the first lexical error.
pub(super) fn tokenize(files: &Files, id: FileId) -> Result<TokenStream, Diagnostic> {
    let text = &files.get(id).text;
    let tokens = match TokenStream::from_str(text) {
        Ok(t) => t,
        Err(e) => {
            let (start, width, message) = scan(text).unwrap_or_else(|| {
                let start = e.span().start();
                let found = text
                    .lines()
                    .nth(start.line.saturating_sub(1))
                    .and_then(|l| l.chars().nth(start.column));
                let message = match found {
                    Some('"') => "invalid string literal".to_owned(),
                    Some('\'') => "invalid character literal".to_owned(),
                    Some(c) if c.is_control() => {
                        format!("unexpected control character U+{:04X}", c as u32)
                    }
                    Some(c) => format!("unrecognized token starting with `{c}`"),
                    None => "unrecognized token".to_owned(),
                };
                (start, 1, message)
            });
            let end = LineColumn {
                line: start.line,
                column: start.column + width,
            };
            return Err(files.diag(
                Loc {
                    file: id,
                    start,
                    end,
                },
                message,
            ));
        }
    };
    check_depth(files, id, &tokens, 0)?;
    Ok(strip_doc(tokens))
}

fn check_depth(
    files: &Files,
    id: FileId,
    ts: &TokenStream,
    depth: usize,
) -> Result<(), Diagnostic> {
    for tt in ts.clone() {
        if let TokenTree::Group(g) = tt {
            if depth + 1 > MAX_GROUP_DEPTH {
                let start = g.span_open().start();
                let end = g.span_open().end();
                return Err(files.diag(
                    Loc {
                        file: id,
                        start,
                        end,
                    },
                    format!(
                        "brackets nested more than {MAX_GROUP_DEPTH} deep; use `let` to name parts"
                    ),
                ));
            }
            check_depth(files, id, &g.stream(), depth + 1)?;
        }
    }
    Ok(())
}

/// Removes `#[doc = ".."]` and `#![doc = ".."]`, which is how the tokenizer
/// returns `///` and `//!` comments.
fn strip_doc(ts: TokenStream) -> TokenStream {
    let toks: Vec<TokenTree> = ts.into_iter().collect();
    let mut out = Vec::with_capacity(toks.len());
    let mut i = 0;
    while i < toks.len() {
        if let TokenTree::Punct(p) = &toks[i]
            && p.as_char() == '#'
        {
            let mut j = i + 1;
            if matches!(toks.get(j), Some(TokenTree::Punct(q)) if q.as_char() == '!') {
                j += 1;
            }
            if let Some(TokenTree::Group(g)) = toks.get(j)
                && g.delimiter() == Delimiter::Bracket
                && matches!(g.stream().into_iter().next(), Some(TokenTree::Ident(id)) if id == "doc")
            {
                i = j + 1;
                continue;
            }
        }
        match &toks[i] {
            TokenTree::Group(g) => {
                let mut ng = Group::new(g.delimiter(), strip_doc(g.stream()));
                ng.set_span(g.span());
                out.push(TokenTree::Group(ng));
            }
            t => out.push(t.clone()),
        }
        i += 1;
    }
    out.into_iter().collect()
}

/// Finds the first unterminated string or block comment, or unbalanced
/// delimiter, in `text`: `(position, width, message)`.
fn scan(text: &str) -> Option<(LineColumn, usize, String)> {
    let chars: Vec<char> = text.chars().collect();
    let mut pos = Vec::with_capacity(chars.len() + 1);
    let (mut line, mut col) = (1, 0);
    for &c in &chars {
        pos.push(LineColumn { line, column: col });
        if c == '\n' {
            line += 1;
            col = 0;
        } else {
            col += 1;
        }
    }
    pos.push(LineColumn { line, column: col });
    let at = |k: usize| chars.get(k).copied();
    let ident_char = |c: char| c.is_alphanumeric() || c == '_';
    let mut stack: Vec<(char, usize)> = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        match c {
            '/' if at(i + 1) == Some('/') => {
                while i < chars.len() && chars[i] != '\n' {
                    i += 1;
                }
            }
            '/' if at(i + 1) == Some('*') => {
                let start = i;
                let mut depth = 0usize;
                loop {
                    if i >= chars.len() {
                        return Some((pos[start], 2, "unterminated block comment".to_owned()));
                    }
                    if chars[i] == '/' && at(i + 1) == Some('*') {
                        depth += 1;
                        i += 2;
                    } else if chars[i] == '*' && at(i + 1) == Some('/') {
                        depth -= 1;
                        i += 2;
                        if depth == 0 {
                            break;
                        }
                    } else {
                        i += 1;
                    }
                }
                continue;
            }
            'r' | 'b' | 'c' if i == 0 || !ident_char(chars[i - 1]) => {
                // Raw strings r"..", r#".."#, br"..", cr"..".
                let mut j = i + 1;
                if c != 'r' && at(j) == Some('r') {
                    j += 1;
                } else if c != 'r' {
                    i += 1;
                    continue;
                }
                let mut hashes = 0;
                while at(j) == Some('#') {
                    hashes += 1;
                    j += 1;
                }
                if at(j) == Some('"') {
                    let start = i;
                    j += 1;
                    loop {
                        if j >= chars.len() {
                            return Some((
                                pos[start],
                                1,
                                "unterminated raw string literal".to_owned(),
                            ));
                        }
                        if chars[j] == '"' && (1..=hashes).all(|h| at(j + h) == Some('#')) {
                            i = j + 1 + hashes;
                            break;
                        }
                        j += 1;
                    }
                    continue;
                }
            }
            '"' => {
                let start = i;
                i += 1;
                loop {
                    match at(i) {
                        None => {
                            return Some((pos[start], 1, "unterminated string literal".to_owned()));
                        }
                        Some('\\') => i += 2,
                        Some('"') => break,
                        Some(_) => i += 1,
                    }
                }
            }
            '\'' => {
                // A character literal 'x' or '\n'; otherwise a lifetime.
                if at(i + 1) == Some('\\') {
                    let mut j = i + 2;
                    while j < chars.len() && chars[j] != '\'' && chars[j] != '\n' {
                        j += 1;
                    }
                    i = j;
                } else if at(i + 2) == Some('\'') {
                    i += 2;
                }
            }
            '(' | '[' | '{' => stack.push((c, i)),
            ')' | ']' | '}' => {
                let open = match c {
                    ')' => '(',
                    ']' => '[',
                    _ => '{',
                };
                match stack.pop() {
                    None => {
                        return Some((pos[i], 1, format!("unexpected closing delimiter `{c}`")));
                    }
                    Some((o, k)) if o != open => {
                        let p = pos[k];
                        return Some((
                            pos[i],
                            1,
                            format!(
                                "mismatched closing delimiter `{c}`: the `{o}` opened at line {}, column {} is still open",
                                p.line,
                                p.column + 1
                            ),
                        ));
                    }
                    Some(_) => {}
                }
            }
            _ => {}
        }
        i += 1;
    }
    stack
        .pop()
        .map(|(o, k)| (pos[k], 1, format!("unclosed delimiter `{o}`")))
}
