//! Diagnostics: `file:line:col: error: message`, with the source line and
//! a caret line underneath, as rustc prints them.

use std::fmt;

/// One error in a task file (or in a file it includes or a URDF it loads).
///
/// `line` and `column` are 1-based (columns count characters); both are 0
/// when the error concerns the file as a whole (it cannot be read, an
/// override names no parameter).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Diagnostic {
    /// The file, as given to the loader (includes: joined to the including
    /// file's directory).
    pub file: String,
    /// 1-based line; 0 for the whole file.
    pub line: usize,
    /// 1-based column in characters; 0 for the whole file.
    pub column: usize,
    /// What is wrong.
    pub message: String,
    /// The source line and the caret width, for display.
    snippet: Option<(String, usize)>,
}

impl Diagnostic {
    /// A diagnostic without a source excerpt.
    pub fn new(
        file: impl Into<String>,
        line: usize,
        column: usize,
        message: impl Into<String>,
    ) -> Self {
        Diagnostic {
            file: file.into(),
            line,
            column,
            message: message.into(),
            snippet: None,
        }
    }

    /// Attaches the source line `text` the diagnostic points into and the
    /// width (in characters, at least 1) of the caret underline.
    pub fn with_snippet(mut self, text: impl Into<String>, width: usize) -> Self {
        self.snippet = Some((text.into(), width.max(1)));
        self
    }

    /// The source line shown under the message, if any.
    pub fn source_line(&self) -> Option<&str> {
        self.snippet.as_ref().map(|(s, _)| s.as_str())
    }
}

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line == 0 {
            return write!(f, "{}: error: {}", self.file, self.message);
        }
        write!(
            f,
            "{}:{}:{}: error: {}",
            self.file, self.line, self.column, self.message
        )?;
        if let Some((text, width)) = &self.snippet {
            let num = self.line.to_string();
            let pad = " ".repeat(num.len());
            // Keep tabs in the indentation so that the caret lines up.
            let indent: String = text
                .chars()
                .take(self.column.saturating_sub(1))
                .map(|c| if c == '\t' { '\t' } else { ' ' })
                .collect();
            write!(
                f,
                "\n{pad} |\n{num} | {text}\n{pad} | {indent}{}",
                "^".repeat(*width)
            )?;
        }
        Ok(())
    }
}

/// All errors found in a task, in source order (the main file first, then
/// included files in the order they were first included; by line and
/// column within a file).
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct Diagnostics(pub Vec<Diagnostic>);

impl Diagnostics {
    /// Number of diagnostics.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Whether there is none.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The diagnostics, in order.
    pub fn iter(&self) -> std::slice::Iter<'_, Diagnostic> {
        self.0.iter()
    }
}

impl<'a> IntoIterator for &'a Diagnostics {
    type Item = &'a Diagnostic;
    type IntoIter = std::slice::Iter<'a, Diagnostic>;
    fn into_iter(self) -> Self::IntoIter {
        self.0.iter()
    }
}

impl fmt::Display for Diagnostics {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, d) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str("\n")?;
            }
            write!(f, "{d}")?;
        }
        Ok(())
    }
}

impl std::error::Error for Diagnostics {}
