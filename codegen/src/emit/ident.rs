//! Rust identifiers for task names: field names (`snake_case`) and index
//! constants (`SCREAMING_SNAKE_CASE`), ASCII only, never a keyword, unique
//! within their scope.

use std::collections::HashSet;

const KEYWORDS: &[&str] = &[
    "as", "async", "await", "break", "const", "continue", "crate", "dyn", "else", "enum", "extern",
    "false", "fn", "for", "gen", "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut",
    "pub", "ref", "return", "self", "Self", "static", "struct", "super", "trait", "true", "type",
    "unsafe", "use", "where", "while", "abstract", "become", "box", "do", "final", "macro",
    "override", "priv", "typeof", "unsized", "virtual", "yield", "try", "union",
];

/// Hands out unique identifiers within one scope.
#[derive(Debug, Default)]
pub struct Names {
    taken: HashSet<String>,
}

impl Names {
    /// A scope in which `reserved` are already taken.
    pub fn with_reserved(reserved: &[&str]) -> Self {
        Names {
            taken: reserved.iter().map(|s| (*s).to_owned()).collect(),
        }
    }

    /// A `snake_case` identifier for `name`, unique in this scope.
    pub fn field(&mut self, name: &str) -> String {
        self.unique(sanitize(name, false))
    }

    /// A `SCREAMING_SNAKE_CASE` identifier for `name`, unique in this scope.
    pub fn constant(&mut self, name: &str) -> String {
        self.unique(sanitize(name, true))
    }

    fn unique(&mut self, base: String) -> String {
        let mut candidate = base.clone();
        let mut k = 2;
        while self.taken.contains(&candidate) {
            candidate = format!("{base}_{k}");
            k += 1;
        }
        self.taken.insert(candidate.clone());
        candidate
    }
}

/// ASCII letters, digits and `_`; anything else becomes `_` (non-ASCII
/// letters become `u<hex>`); never empty, never starting with a digit,
/// never a keyword.
fn sanitize(name: &str, upper: bool) -> String {
    let mut s = String::new();
    for c in name.chars() {
        if c.is_ascii_alphanumeric() || c == '_' {
            s.push(if upper {
                c.to_ascii_uppercase()
            } else {
                c.to_ascii_lowercase()
            });
        } else if c.is_alphanumeric() {
            s.push_str(&format!("{}{:x}", if upper { 'U' } else { 'u' }, c as u32));
        } else {
            s.push('_');
        }
    }
    if s.is_empty() || s.starts_with(|c: char| c.is_ascii_digit()) {
        s.insert(0, '_');
    }
    if s.chars().all(|c| c == '_') {
        s.push_str(if upper { "X" } else { "x" });
    }
    if KEYWORDS.contains(&s.as_str()) {
        s.push('_');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sanitizes_and_deduplicates() {
        let mut n = Names::with_reserved(&["dt"]);
        assert_eq!(n.field("f_s"), "f_s");
        assert_eq!(n.field("F_S"), "f_s_2");
        assert_eq!(n.field("dt"), "dt_2");
        assert_eq!(n.field("type"), "type_");
        assert_eq!(n.field("δ_o"), "u3b4_o");
        assert_eq!(n.field("1x"), "_1x");
        let mut c = Names::default();
        assert_eq!(
            c.constant("joint_limit.shoulder_pan_joint"),
            "JOINT_LIMIT_SHOULDER_PAN_JOINT"
        );
        assert_eq!(c.constant("pos.x"), "POS_X");
        assert_eq!(c.constant("..."), "___X");
        assert_eq!(c.constant("Self"), "SELF");
    }
}
