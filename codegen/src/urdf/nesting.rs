//! A pre-scan bounding the element nesting depth before urdf-rs sees the
//! text.
//!
//! urdf-rs (through RustyXML and serde-xml-rs) recurses once per level of
//! element nesting, in several passes, and a deep enough document (a few
//! thousand levels in a debug build on a 2 MiB thread stack) overflows the
//! stack, which aborts the process: `catch_unwind` cannot help. So the
//! text is scanned first with a tokenizer that follows RustyXML's state
//! machine (`RustyXML-0.3.0/src/parser.rs`) for everything that affects
//! nesting: tags, attribute values, comments, CDATA, processing
//! instructions and DOCTYPE. Where RustyXML would stop with an error, the
//! scan just carries on, which can only over-estimate the depth RustyXML
//! builds: the check is conservative.

/// Deepest element nesting accepted (the `<robot>` element is level 1;
/// real URDFs stay below 10, `<gazebo>` extensions included).
pub(super) const MAX_DEPTH: usize = 64;

#[derive(Clone, Copy)]
enum State {
    Outside,
    TagOpened,
    /// `seen_question`: RustyXML's `level == 1` (a `?` was seen; it is
    /// never reset by other characters).
    ProcessingInstruction {
        seen_question: bool,
    },
    TagName,
    CloseTagName,
    InTag,
    AttrName,
    ExpectDelimiter,
    AttrValue {
        delim: char,
    },
    ExpectClose,
    ExpectSpaceOrClose,
    Exclamation,
    CdataOpening {
        matched: usize,
    },
    /// `brackets`: consecutive `]` just seen.
    Cdata {
        brackets: usize,
    },
    CommentOpening,
    /// `dashes`: consecutive `-` just seen (0 or 1).
    Comment {
        dashes: usize,
    },
    CommentClosing,
    /// `matched`: RustyXML's `level` (letters of "OCTYPE", then the space).
    Doctype {
        matched: usize,
    },
}

fn is_space(c: char) -> bool {
    matches!(c, ' ' | '\t' | '\r' | '\n')
}

/// True if the elements of `text` nest deeper than `limit` (as RustyXML
/// would build them, over-estimated where the text is malformed).
pub(super) fn nests_deeper_than(text: &str, limit: usize) -> bool {
    let mut depth: usize = 0;
    let mut state = State::Outside;
    for c in text.chars() {
        let mut open = false;
        let mut close = false;
        state = match state {
            State::Outside => match c {
                '<' => State::TagOpened,
                _ => State::Outside,
            },
            State::TagOpened => match c {
                '?' => State::ProcessingInstruction {
                    seen_question: false,
                },
                '!' => State::Exclamation,
                '/' => State::CloseTagName,
                _ => State::TagName,
            },
            State::ProcessingInstruction { seen_question } => match c {
                '?' => State::ProcessingInstruction {
                    seen_question: true,
                },
                '>' if seen_question => State::Outside,
                _ => State::ProcessingInstruction { seen_question },
            },
            State::TagName => match c {
                '/' => {
                    open = true;
                    State::ExpectClose
                }
                '>' => {
                    open = true;
                    State::Outside
                }
                c if is_space(c) => State::InTag,
                _ => State::TagName,
            },
            State::CloseTagName => match c {
                '>' => {
                    close = true;
                    State::Outside
                }
                c if is_space(c) => {
                    close = true;
                    State::ExpectSpaceOrClose
                }
                _ => State::CloseTagName,
            },
            State::InTag => match c {
                '/' => {
                    open = true;
                    State::ExpectClose
                }
                '>' => {
                    open = true;
                    State::Outside
                }
                c if is_space(c) => State::InTag,
                _ => State::AttrName,
            },
            State::AttrName => match c {
                '=' => State::ExpectDelimiter,
                _ => State::AttrName,
            },
            State::ExpectDelimiter => match c {
                '"' | '\'' => State::AttrValue { delim: c },
                _ => State::ExpectDelimiter,
            },
            State::AttrValue { delim } => {
                if c == delim {
                    State::InTag
                } else {
                    State::AttrValue { delim }
                }
            }
            State::ExpectClose => {
                // RustyXML: '>' ends the empty element, anything else is
                // an error. Count the end only for '>'.
                if c == '>' {
                    close = true;
                }
                State::Outside
            }
            State::ExpectSpaceOrClose => match c {
                '>' => State::Outside,
                _ => State::ExpectSpaceOrClose,
            },
            State::Exclamation => match c {
                '-' => State::CommentOpening,
                '[' => State::CdataOpening { matched: 0 },
                'D' => State::Doctype { matched: 0 },
                _ => State::Outside,
            },
            State::CdataOpening { matched } => {
                const PATTERN: [char; 6] = ['C', 'D', 'A', 'T', 'A', '['];
                if PATTERN.get(matched) == Some(&c) {
                    if matched + 1 == PATTERN.len() {
                        State::Cdata { brackets: 0 }
                    } else {
                        State::CdataOpening {
                            matched: matched + 1,
                        }
                    }
                } else {
                    State::Outside
                }
            }
            State::Cdata { brackets } => match c {
                // RustyXML counts brackets in a u8 (which overflows, see
                // the module docs of `load`); the scan needs only `>= 2`.
                ']' => State::Cdata {
                    brackets: brackets.saturating_add(1),
                },
                '>' if brackets >= 2 => State::Outside,
                _ => State::Cdata { brackets: 0 },
            },
            State::CommentOpening => match c {
                '-' => State::Comment { dashes: 0 },
                _ => State::Outside,
            },
            State::Comment { dashes } => match c {
                '-' if dashes == 1 => State::CommentClosing,
                '-' => State::Comment { dashes: 1 },
                _ => State::Comment { dashes: 0 },
            },
            // RustyXML errors on anything but '>' after "--".
            State::CommentClosing => State::Outside,
            State::Doctype { matched } => {
                const PATTERN: [char; 6] = ['O', 'C', 'T', 'Y', 'P', 'E'];
                match matched {
                    0..=5 => {
                        if PATTERN.get(matched) == Some(&c) {
                            State::Doctype {
                                matched: matched + 1,
                            }
                        } else {
                            State::Outside
                        }
                    }
                    6 => {
                        if is_space(c) {
                            State::Doctype { matched: 7 }
                        } else {
                            State::Outside
                        }
                    }
                    _ if c == '>' => State::Outside,
                    _ => State::Doctype { matched },
                }
            }
        };
        if open {
            depth += 1;
            if depth > limit {
                return true;
            }
        }
        if close {
            depth = depth.saturating_sub(1);
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::nests_deeper_than;

    fn nested(n: usize, open: &str, close: &str) -> String {
        format!("{}{}", open.repeat(n), close.repeat(n))
    }

    #[test]
    fn urdf_nesting_counts_elements() {
        assert!(!nests_deeper_than("<a><b/><c x='1'></c></a>", 2));
        assert!(nests_deeper_than("<a><b><c/></b></a>", 2));
        assert!(!nests_deeper_than(&nested(10, "<x a=\"/>\">", "</x >"), 10));
        assert!(nests_deeper_than(&nested(11, "<x a=\"/>\">", "</x>"), 10));
        // Siblings do not add up.
        assert!(!nests_deeper_than(&"<a></a><b/>".repeat(100), 1));
    }

    #[test]
    fn urdf_nesting_skips_comments_cdata_pi_doctype() {
        for (prefix, suffix) in [("<!--", "-->"), ("<![CDATA[", "]]>"), ("<?pi", "?>")] {
            // Closing tags hidden in a construct must not be counted...
            let hidden = format!("<a><a>{prefix} </a></a></a> {suffix}<a><a>");
            assert!(nests_deeper_than(&hidden, 3), "{prefix}");
            // ...nor opening ones.
            let hidden = format!("<a>{prefix}<b><b><b><b>{suffix}</a>");
            assert!(!nests_deeper_than(&hidden, 1), "{prefix}");
        }
        // A DOCTYPE ends at its first '>' (RustyXML knows no internal
        // subset).
        assert!(!nests_deeper_than("<!DOCTYPE robot><a><b/></a>", 2));
        assert!(nests_deeper_than("<!DOCTYPE robot><a><b><c/></b></a>", 2));
    }
}
