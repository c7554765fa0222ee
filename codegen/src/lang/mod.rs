//! The task language: task files (`*.tfa`) lowered onto the
//! [`TaskBuilder`](crate::task::TaskBuilder).
//!
//! A task file is a sequence of statements in Rust's token syntax
//! (tokenized by proc-macro2, expressions parsed by syn), written close to
//! the paper's notation `y -K-> y_d`:
//!
//! ```text
//! robot ur10 = urdf("ur10.urdf", base = "base_link");
//! param K1 = 3;
//! virtual x_v1 = 0, weight = 0.01;
//! let tf = ur10.link("tool0") * frame(rot_z(x_v1), vector(0, 0, 0));
//! task g3: origin(tf).z -> 0.3, K = K1;
//! ```
//!
//! The full reference is `docs/language.md`. Every error is a
//! [`Diagnostic`] with file, line and column; loading reports all of them
//! ([`Diagnostics`]), not just the first.
//!
//! ```
//! use tfa_codegen::lang::parse_task;
//! let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("robots");
//! let text = r#"
//!     robot ur10 = urdf("ur10.urdf", base = "base_link");
//!     param K = 2;
//!     task height: origin(ur10.link("tool0")).z -> 0.5, K = K;
//! "#;
//! let task = parse_task(text, "lift.tfa", &dir).map_err(|d| d.to_string())?;
//! assert_eq!(task.name, "lift");
//! assert_eq!(task.constraints[0].name, "height");
//!
//! let err = parse_task("virtual x = 0;\ntask g: x -> 0, K = 2", "bad.tfa", &dir).unwrap_err();
//! assert_eq!(err.0[0].line, 2);
//! assert!(err.to_string().starts_with("bad.tfa:2:22: error: expected `;`"));
//! # Ok::<(), String>(())
//! ```

mod ast;
mod diag;
mod elab;
mod functions;
mod lex;
mod load;
mod parse;
mod source;
mod value;

use std::collections::BTreeMap;
use std::path::Path;

/// Largest file the loader reads (task file, includes, URDFs), in bytes.
pub use crate::urdf::MAX_FILE_BYTES;
pub use diag::{Diagnostic, Diagnostics};

use crate::task::{Task, TaskError};

/// Stack of the thread that parses and elaborates (syn's parser and the
/// elaborator recurse on expressions; the token limits bound the depth).
const STACK_SIZE: usize = 128 << 20;

/// Parameter defaults to use instead of those written in the task file
/// (`param K1 = 3;` with the override `K1 = 5` declares `K1` with default
/// 5). An override naming no parameter is an error.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overrides {
    params: BTreeMap<String, f64>,
}

impl Overrides {
    /// No overrides.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds (or replaces) the override of parameter `name`.
    pub fn with(mut self, name: impl Into<String>, value: f64) -> Self {
        self.set(name, value);
        self
    }

    /// Sets the override of parameter `name`.
    pub fn set(&mut self, name: impl Into<String>, value: f64) {
        self.params.insert(name.into(), value);
    }

    /// The override of `name`, if any.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.params.get(name).copied()
    }

    /// The overridden names, sorted.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.params.keys().map(String::as_str)
    }
}

impl<S: Into<String>> FromIterator<(S, f64)> for Overrides {
    fn from_iter<I: IntoIterator<Item = (S, f64)>>(iter: I) -> Self {
        let mut o = Overrides::new();
        for (k, v) in iter {
            o.set(k, v);
        }
        o
    }
}

/// Reads the task file at `path` with its includes and URDFs (paths in it
/// are relative to the file's directory). The task is named after the
/// file's stem; [`Task::sources`] lists every file read.
///
/// # Errors
/// Every problem found, each at its file, line and column.
pub fn load_task(path: impl AsRef<Path>) -> Result<Task, Diagnostics> {
    load_task_with(path, &Overrides::new())
}

/// [`load_task`] with parameter defaults overridden.
///
/// # Errors
/// As [`load_task`]; also an override that names no parameter.
pub fn load_task_with(path: impl AsRef<Path>, overrides: &Overrides) -> Result<Task, Diagnostics> {
    let path = path.as_ref();
    let name = path.display().to_string();
    let text = crate::urdf::read_file_limited(path).map_err(|e| {
        Diagnostics(vec![Diagnostic::new(
            name.clone(),
            0,
            0,
            format!("cannot read task file: {e}"),
        )])
    })?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    isolated(&name, || {
        load::load(text.clone(), &name, &dir, Some(path), overrides)
    })
}

/// Parses task text; `file` names it in messages (its stem names the task)
/// and `base_dir` is the directory include and URDF paths are relative to.
///
/// # Errors
/// Every problem found, each at its file, line and column.
pub fn parse_task(text: &str, file: &str, base_dir: &Path) -> Result<Task, Diagnostics> {
    parse_task_with(text, file, base_dir, &Overrides::new())
}

/// [`parse_task`] with parameter defaults overridden.
///
/// # Errors
/// As [`parse_task`]; also an override that names no parameter.
pub fn parse_task_with(
    text: &str,
    file: &str,
    base_dir: &Path,
    overrides: &Overrides,
) -> Result<Task, Diagnostics> {
    isolated(file, || {
        load::load(text.to_owned(), file, base_dir, None, overrides)
    })
}

/// Runs `f` on a thread of its own with a large stack. proc-macro2 keeps
/// the text of every tokenized file in a thread-local source map (for span
/// positions); doing the work on a short-lived thread frees it afterwards.
/// A panic (a bug) becomes a diagnostic instead of unwinding into the
/// caller.
fn isolated<F>(file: &str, f: F) -> Result<Task, Diagnostics>
where
    F: Fn() -> Result<Task, Diagnostics> + Sync,
{
    let f = &f;
    let spawned = std::thread::scope(|s| {
        let handle = std::thread::Builder::new()
            .name("tfa-lang".to_owned())
            .stack_size(STACK_SIZE)
            .spawn_scoped(s, f);
        handle.ok().map(|h| h.join())
    });
    match spawned {
        Some(Ok(r)) => r,
        Some(Err(payload)) => {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            Err(Diagnostics(vec![Diagnostic::new(
                file,
                0,
                0,
                format!("internal error: the task language panicked: {msg}"),
            )]))
        }
        // No thread could be started: run here.
        None => f(),
    }
}

/// The message of a [`TaskError`] without its leading `origin: `.
pub(crate) fn task_error_message(e: &TaskError) -> String {
    let s = e.to_string();
    let prefix = format!("{}: ", e.origin());
    match s.strip_prefix(&prefix) {
        Some(rest) => rest.to_owned(),
        None => s,
    }
}

/// The candidate closest to `name` by edit distance, if close enough to be
/// a likely typo.
pub(crate) fn suggest<'a>(
    name: &str,
    candidates: impl Iterator<Item = &'a str>,
) -> Option<&'a str> {
    // The same name but for case and underscores (`Kr`, `k_r` for `K_r`)
    // first; then by edits, at most one per three characters (one for
    // names of two to five), none for a single character.
    let plain = |s: &str| -> String {
        s.chars()
            .filter(|c| *c != '_')
            .flat_map(char::to_lowercase)
            .collect()
    };
    let n = name.chars().count();
    let limit = if n < 2 { 0 } else { (n / 3).max(1) };
    let key = plain(name);
    let candidates: Vec<&'a str> = candidates.filter(|c| *c != name).collect();
    if let Some(c) = candidates.iter().find(|c| plain(c) == key) {
        return Some(c);
    }
    candidates
        .into_iter()
        .map(|c| (edit_distance(name, c), c))
        .filter(|(d, _)| *d <= limit)
        .min()
        .map(|(_, c)| c)
}

fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != *cb);
            cur[j + 1] = sub.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}
