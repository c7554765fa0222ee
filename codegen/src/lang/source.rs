//! The files of a task (the main file and its includes) and the mapping
//! from token spans to diagnostics.

use std::path::PathBuf;

use proc_macro2::{LineColumn, Span};

use super::diag::Diagnostic;

/// Index of a file in [`Files`]; the main file is 0.
pub(super) type FileId = usize;

/// One file of the task.
#[derive(Debug)]
pub(super) struct SourceFile {
    /// Name used in messages.
    pub name: String,
    /// Directory that include and URDF paths in it are relative to.
    pub dir: PathBuf,
    /// Its text.
    pub text: String,
}

/// The files read so far, in the order they were first read.
#[derive(Debug, Default)]
pub(super) struct Files {
    files: Vec<SourceFile>,
}

/// A position: 1-based line, 0-based character column (proc-macro2's
/// convention), plus the end of the underlined range.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub(super) struct Loc {
    pub file: FileId,
    pub start: LineColumn,
    pub end: LineColumn,
}

impl Loc {
    /// The location of a real token span in `file`; `None` for spans that
    /// are not in the source (syn's end-of-input `call_site`).
    pub fn of(file: FileId, span: Span) -> Option<Loc> {
        span.source_text()?;
        Some(Loc {
            file,
            start: span.start(),
            end: span.end(),
        })
    }

    /// The empty location just after this one (where a missing token goes).
    pub fn after(self) -> Loc {
        Loc {
            file: self.file,
            start: self.end,
            end: self.end,
        }
    }
}

impl Files {
    /// Adds a file, returning its id.
    pub fn add(&mut self, name: String, dir: PathBuf, text: String) -> FileId {
        self.files.push(SourceFile { name, dir, text });
        self.files.len() - 1
    }

    /// Number of files.
    pub fn len(&self) -> usize {
        self.files.len()
    }

    /// The file `id`.
    pub fn get(&self, id: FileId) -> &SourceFile {
        &self.files[id]
    }

    /// A diagnostic at `loc`, with the source line and a caret line
    /// underlining the range (to the end of the line when it spans lines).
    pub fn diag(&self, loc: Loc, message: impl Into<String>) -> Diagnostic {
        let f = &self.files[loc.file];
        let d = Diagnostic::new(
            f.name.clone(),
            loc.start.line,
            loc.start.column + 1,
            message,
        );
        match f.text.lines().nth(loc.start.line.saturating_sub(1)) {
            Some(text) => {
                let len = text.chars().count();
                let end = if loc.end.line == loc.start.line {
                    loc.end.column
                } else {
                    len
                };
                let width = end.saturating_sub(loc.start.column).max(1);
                d.with_snippet(text, width)
            }
            None => d,
        }
    }

    /// A diagnostic about file `id` as a whole (line and column 0).
    pub fn diag_file(&self, id: FileId, message: impl Into<String>) -> Diagnostic {
        Diagnostic::new(self.files[id].name.clone(), 0, 0, message)
    }
}
