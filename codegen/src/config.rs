//! Code generation from build scripts: task files to Rust modules in
//! `OUT_DIR`, in the manner of `prost-build`.
//!
//! A crate with task files in `tasks/` generates their controllers at build
//! time with a `build.rs` like this (and `tfa-codegen` under
//! `[build-dependencies]`):
//!
//! ```no_run
//! // build.rs
//! fn main() {
//!     if let Err(e) = tfa_codegen::Config::new()
//!         .task("tasks/force_1dof.tfa")
//!         .task("tasks/contour_scenario2.tfa")
//!         .generate()
//!     {
//!         // Cargo shows a failing build script's stderr: the task file's
//!         // errors appear as `file:line:col: error: ...` with the source line.
//!         eprintln!("{e}");
//!         std::process::exit(1);
//!     }
//! }
//! ```
//!
//! and includes each generated file (`$OUT_DIR/<module>.rs`, named after
//! the task file's stem) into a module of its own:
//!
//! ```ignore
//! mod force_1dof {
//!     include!(concat!(env!("OUT_DIR"), "/force_1dof.rs"));
//! }
//!
//! let mut ctl = force_1dof::Controller::new();
//! let out = ctl.step(&force_1dof::Inputs { dt: 1e-3, ..force_1dof::Inputs::DEFAULT })?;
//! ```
//!
//! The generated code is `no_std` and allocation-free but calls `libm`: the
//! crate that includes it needs `libm` as a dependency. Each module provides
//! `Controller` (`new`, `step`, `state`, `params`), `Inputs`, `Outputs`,
//! `Params`, `State`, `Error` and the size constants (`N_Q`, `N_V`, `N_U`,
//! `M_C`, `M_E`, ...); see [`emit_task`].
//!
//! [`Config::generate`] prints `cargo:rerun-if-changed=<path>` for every
//! task file, every included file and every URDF the tasks read (each path
//! once), so that cargo reruns the build script exactly when one of them
//! changes, and rewrites an output file only when its content changed.

// The examples are build scripts: their `fn main` is the point.
#![allow(clippy::needless_doctest_main)]

use std::collections::HashSet;
use std::ffi::OsString;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::emit::{EmitError, EmitOptions, EmitStats, Precision, emit_task};
use crate::ident::{self, IdentError};
use crate::lang::{Diagnostics, load_task};

/// Errors of [`Config::generate`] and [`compile_tasks`].
///
/// Both `Display` and `Debug` print the rustc-style text, so returning it
/// from a build script's `main` shows the task file's diagnostics.
#[derive(thiserror::Error)]
#[non_exhaustive]
pub enum BuildError {
    /// A task file (or a file it includes, or a URDF it names) has errors.
    /// Displays as the diagnostics: `file:line:col: error: ...` lines, each
    /// with its source line and a caret.
    #[error("{diagnostics}")]
    Task {
        /// The task file, as given to [`Config::task`].
        path: PathBuf,
        /// Every error found.
        diagnostics: Diagnostics,
    },
    /// Code generation failed for a task.
    #[error("{}: error: code generation failed: {source}", path.display())]
    Emit {
        /// The task file, as given to [`Config::task`].
        path: PathBuf,
        /// What went wrong.
        source: EmitError,
    },
    /// Reading or writing a file (or creating the output directory) failed.
    #[error("{}: error: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// What went wrong.
        source: std::io::Error,
    },
    /// Writing the `cargo:rerun-if-changed` lines failed.
    #[error("error: cannot write cargo:rerun-if-changed lines: {0}")]
    Rerun(#[source] std::io::Error),
    /// No output directory: neither [`Config::out_dir`] was called nor is
    /// `OUT_DIR` set (it is set when cargo runs a build script).
    #[error(
        "error: no output directory: OUT_DIR is not set (run from a build script, or call Config::out_dir)"
    )]
    NoOutDir,
    /// Two tasks would be written to the same file.
    #[error(
        "error: tasks `{}` and `{}` both generate module `{name}` (rename one with Config::module_name)",
        first.display(),
        second.display()
    )]
    DuplicateModule {
        /// The module (output file stem).
        name: String,
        /// The task that claimed it first.
        first: PathBuf,
        /// The task that claimed it again.
        second: PathBuf,
    },
    /// A name given to [`Config::module_name`] is not a plain ASCII Rust
    /// identifier.
    #[error("{}: error: module name `{name}` {reason}", path.display())]
    ModuleName {
        /// The task path given to [`Config::module_name`].
        path: PathBuf,
        /// The name given.
        name: String,
        /// Why it is refused.
        reason: IdentError,
    },
    /// [`Config::module_name`] names a task that was not added with
    /// [`Config::task`] (the paths are compared as given).
    #[error(
        "{}: error: module name `{name}` given for a task that was not added with Config::task",
        path.display()
    )]
    ModuleNameForUnknownTask {
        /// The task path given to [`Config::module_name`].
        path: PathBuf,
        /// The name given.
        name: String,
    },
}

/// Shows the same text as [`Display`](std::fmt::Display) (the rustc-style
/// `file:line:col: error: ...` diagnostics), so that a build script whose
/// `main` returns `Result<(), BuildError>`, or that calls `.unwrap()` or
/// `.expect()`, prints the diagnostics rather than a struct dump.
impl std::fmt::Debug for BuildError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        std::fmt::Display::fmt(self, f)
    }
}

/// Builder of a code generation run for a build script: which task files,
/// where to, with which emitter options. See the [module docs](self).
#[derive(Clone, Debug)]
pub struct Config {
    tasks: Vec<PathBuf>,
    out_dir: Option<PathBuf>,
    regularization: f64,
    max_iter: u32,
    module_names: Vec<(PathBuf, String)>,
    emit_rerun_if_changed: bool,
    precision: Precision,
}

impl Default for Config {
    fn default() -> Self {
        Self::new()
    }
}

/// One generated module, in a [`Report`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Module {
    /// The task file, as given.
    pub task: PathBuf,
    /// The module name (output file stem).
    pub name: String,
    /// The output file, `<out_dir>/<name>.rs`.
    pub file: PathBuf,
    /// Whether the file was (re)written: false when it already held the
    /// same content.
    pub written: bool,
    /// Figures of the generated code.
    pub stats: EmitStats,
}

/// What [`Config::generate_with`] did.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Report {
    /// The generated modules, in the order the tasks were given.
    pub modules: Vec<Module>,
    /// Every file the tasks read (task files, includes, URDFs), each once,
    /// in first-read order: the `cargo:rerun-if-changed` paths (also when
    /// printing them is turned off).
    pub sources: Vec<PathBuf>,
}

impl Report {
    /// The output files, in task order.
    pub fn files(&self) -> Vec<PathBuf> {
        self.modules.iter().map(|m| m.file.clone()).collect()
    }
}

impl Config {
    /// No tasks; output to `$OUT_DIR`; the emitter's default options
    /// (regularization `1e-5`, 32 active-set iterations); rerun lines on.
    pub fn new() -> Self {
        let d = EmitOptions::default();
        Config {
            tasks: Vec::new(),
            out_dir: None,
            regularization: d.regularization,
            max_iter: d.max_iter,
            module_names: Vec::new(),
            emit_rerun_if_changed: true,
            precision: d.precision,
        }
    }

    /// Adds a task file (relative paths are relative to the current
    /// directory, which for a build script is its package's directory).
    pub fn task(&mut self, path: impl AsRef<Path>) -> &mut Self {
        self.tasks.push(path.as_ref().to_path_buf());
        self
    }

    /// Adds task files, see [`Config::task`].
    pub fn tasks<P: AsRef<Path>>(&mut self, paths: impl IntoIterator<Item = P>) -> &mut Self {
        self.tasks
            .extend(paths.into_iter().map(|p| p.as_ref().to_path_buf()));
        self
    }

    /// The directory the modules are written to (created if missing).
    /// Default: `$OUT_DIR`.
    pub fn out_dir(&mut self, path: impl AsRef<Path>) -> &mut Self {
        self.out_dir = Some(path.as_ref().to_path_buf());
        self
    }

    /// The regularization `mu` of both generated solves
    /// ([`EmitOptions::regularization`]).
    pub fn regularization(&mut self, mu: f64) -> &mut Self {
        self.regularization = mu;
        self
    }

    /// Cap on active-set changes per generated solve
    /// ([`EmitOptions::max_iter`]).
    pub fn max_iter(&mut self, n: u32) -> &mut Self {
        self.max_iter = n;
        self
    }

    /// The floating-point type of every generated module
    /// ([`EmitOptions::precision`]; default `f64`). `Precision::F32` is for
    /// single-precision FPUs (Cortex-M4F, M33, M7-SP): the same code in
    /// `f32`, with the task's constants rounded to `f32` (see the README's
    /// "Embedded" section for what that costs in accuracy).
    pub fn precision(&mut self, precision: Precision) -> &mut Self {
        self.precision = precision;
        self
    }

    /// Names the module (output file stem) of the task given as `task`
    /// (the same path as passed to [`Config::task`]). `name` must be a Rust
    /// identifier (ASCII, checked by [`ident::check`]). Default: the task
    /// file's stem made an identifier by the rule the generated fields and
    /// constants follow ([`ident::sanitize`], case kept): other ASCII
    /// characters become `_`, a non-ASCII one `u<hex>` (`ü.tfa` is `ufc`),
    /// `_` is prefixed to a leading digit and appended to a keyword.
    pub fn module_name(&mut self, task: impl AsRef<Path>, name: impl Into<String>) -> &mut Self {
        let task = task.as_ref().to_path_buf();
        let name = name.into();
        match self.module_names.iter_mut().find(|(t, _)| *t == task) {
            Some(entry) => entry.1 = name,
            None => self.module_names.push((task, name)),
        }
        self
    }

    /// Whether [`Config::generate`] prints `cargo:rerun-if-changed` lines
    /// (default true).
    pub fn emit_rerun_if_changed(&mut self, on: bool) -> &mut Self {
        self.emit_rerun_if_changed = on;
        self
    }

    /// Generates every task's module, prints the `cargo:rerun-if-changed`
    /// lines to stdout (where cargo reads them) and returns the output
    /// files, in task order.
    ///
    /// # Errors
    /// See [`BuildError`]; the first task with errors stops the run.
    pub fn generate(&self) -> Result<Vec<PathBuf>, BuildError> {
        let stdout = std::io::stdout();
        let mut lock = stdout.lock();
        let report = self.generate_with(&mut lock)?;
        lock.flush().map_err(BuildError::Rerun)?;
        Ok(report.files())
    }

    /// [`Config::generate`] with the `cargo:rerun-if-changed` lines written
    /// to `rerun` instead of stdout; returns what was done.
    ///
    /// # Errors
    /// See [`BuildError`].
    pub fn generate_with(&self, rerun: &mut impl Write) -> Result<Report, BuildError> {
        self.generate_in(std::env::var_os("OUT_DIR"), rerun)
    }

    fn generate_in(
        &self,
        env_out_dir: Option<OsString>,
        rerun: &mut impl Write,
    ) -> Result<Report, BuildError> {
        let out_dir = match (&self.out_dir, env_out_dir) {
            (Some(d), _) => d.clone(),
            (None, Some(d)) if !d.is_empty() => PathBuf::from(d),
            (None, _) => return Err(BuildError::NoOutDir),
        };
        let names = self.module_names()?;
        std::fs::create_dir_all(&out_dir).map_err(|source| BuildError::Io {
            path: out_dir.clone(),
            source,
        })?;

        let mut seen: HashSet<PathBuf> = HashSet::new();
        let mut report = Report {
            modules: Vec::new(),
            sources: Vec::new(),
        };
        for (path, name) in self.tasks.iter().zip(names) {
            let task = load_task(path).map_err(|diagnostics| BuildError::Task {
                path: path.clone(),
                diagnostics,
            })?;
            // The task file itself first (load_task lists it, but do not
            // rely on it), then includes and URDFs in the order read.
            for src in std::iter::once(path).chain(&task.sources) {
                let key = std::fs::canonicalize(src).unwrap_or_else(|_| src.clone());
                if seen.insert(key) {
                    if self.emit_rerun_if_changed {
                        writeln!(rerun, "cargo:rerun-if-changed={}", src.display())
                            .map_err(BuildError::Rerun)?;
                    }
                    report.sources.push(src.clone());
                }
            }
            let opts = EmitOptions {
                source: path.display().to_string(),
                regularization: self.regularization,
                max_iter: self.max_iter,
                regenerate: "Regenerated by `tfa_codegen::Config` (build.rs) whenever the task file or a file it includes changes."
                    .to_owned(),
                precision: self.precision,
            };
            let (code, stats) = emit_task(&task, &opts).map_err(|source| BuildError::Emit {
                path: path.clone(),
                source,
            })?;
            let file = out_dir.join(format!("{name}.rs"));
            let written = write_if_changed(&file, code.as_bytes())?;
            report.modules.push(Module {
                task: path.clone(),
                name,
                file,
                written,
                stats,
            });
        }
        Ok(report)
    }

    /// The module name of every task, in task order; checks names and
    /// duplicates (case-insensitively, for case-insensitive file systems).
    fn module_names(&self) -> Result<Vec<String>, BuildError> {
        for (task, name) in &self.module_names {
            if !self.tasks.contains(task) {
                return Err(BuildError::ModuleNameForUnknownTask {
                    path: task.clone(),
                    name: name.clone(),
                });
            }
            if let Err(reason) = ident::check(name) {
                return Err(BuildError::ModuleName {
                    path: task.clone(),
                    name: name.clone(),
                    reason,
                });
            }
        }
        let mut names: Vec<String> = Vec::with_capacity(self.tasks.len());
        for (i, task) in self.tasks.iter().enumerate() {
            let name = match self.module_names.iter().find(|(t, _)| t == task) {
                Some((_, n)) => n.clone(),
                None => default_module_name(task),
            };
            if let Some(j) = names.iter().position(|n| n.eq_ignore_ascii_case(&name)) {
                return Err(BuildError::DuplicateModule {
                    name,
                    first: self.tasks[j].clone(),
                    second: self.tasks[i].clone(),
                });
            }
            names.push(name);
        }
        Ok(names)
    }
}

/// Generates every task in `tasks` into `$OUT_DIR` with the default
/// options, printing `cargo:rerun-if-changed` lines: the one-call form of
/// [`Config`] for a build script.
///
/// ```no_run
/// // build.rs
/// fn main() -> Result<(), tfa_codegen::BuildError> {
///     tfa_codegen::compile_tasks(&["tasks/a.tfa", "tasks/b.tfa"])
/// }
/// ```
///
/// (Returning the error from `main` prints its `Debug` form, which for
/// [`BuildError`] is the same `file:line:col: error: ...` text as its
/// `Display`.)
///
/// # Errors
/// See [`BuildError`].
pub fn compile_tasks(tasks: &[impl AsRef<Path>]) -> Result<(), BuildError> {
    Config::new().tasks(tasks).generate().map(|_| ())
}

/// Writes `content` to `file` unless it already holds exactly that; returns
/// whether it wrote. The content goes to a temporary file in the same
/// folder, which is synced and renamed to `file`: an interrupted build
/// never leaves a truncated module, and a symlink at `file` is replaced
/// (never followed, nor read to compare).
fn write_if_changed(file: &Path, content: &[u8]) -> Result<bool, BuildError> {
    let io = |source: std::io::Error| BuildError::Io {
        path: file.to_path_buf(),
        source,
    };
    match std::fs::symlink_metadata(file) {
        Ok(m) if m.file_type().is_file() => match std::fs::read(file) {
            Ok(old) if old == content => return Ok(false),
            Ok(_) => {}
            Err(source) => return Err(io(source)),
        },
        // A symlink (or anything else) is replaced by the rename.
        Ok(_) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(source) => return Err(io(source)),
    }
    let name = file
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let dir = match file.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let mut temp = tempfile::Builder::new()
        .prefix(&format!(".{name}."))
        .suffix(".partial")
        .tempfile_in(dir)
        .map_err(io)?;
    std::io::Write::write_all(&mut temp, content).map_err(io)?;
    temp.as_file().sync_all().map_err(io)?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt as _;
        temp.as_file()
            .set_permissions(std::fs::Permissions::from_mode(0o644))
            .map_err(io)?;
    }
    temp.persist(file).map_err(|e| io(e.error))?;
    Ok(true)
}

/// The task file's stem as a plain Rust identifier, by the crate's one
/// rule ([`crate::ident::sanitize`], case kept).
fn default_module_name(task: &Path) -> String {
    let stem = task
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    ident::sanitize(&stem, ident::Case::Keep)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("tfa-codegen-wic-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap_or_else(|e| panic!("{e}"));
        d
    }

    /// A symlink at a generated module's name, pointing out of the output
    /// folder, is replaced by the module; the file it pointed to is
    /// unchanged, even when it already held the same content (before:
    /// `std::fs::write` followed the symlink and overwrote the target).
    #[cfg(unix)]
    #[test]
    fn write_if_changed_replaces_a_symlink_without_following_it() {
        let dir = scratch("out");
        let outside = scratch("outside").join("victim.rs");
        for before in [&b"precious"[..], &b"// code\n"[..]] {
            std::fs::write(&outside, before).unwrap_or_else(|e| panic!("{e}"));
            let file = dir.join("task.rs");
            let _ = std::fs::remove_file(&file);
            std::os::unix::fs::symlink(&outside, &file).unwrap_or_else(|e| panic!("{e}"));
            assert!(write_if_changed(&file, b"// code\n").unwrap_or_else(|e| panic!("{e}")));
            assert_eq!(std::fs::read(&outside).ok().as_deref(), Some(before));
            let meta = std::fs::symlink_metadata(&file).unwrap_or_else(|e| panic!("{e}"));
            assert!(meta.file_type().is_file());
            assert_eq!(
                std::fs::read(&file).ok().as_deref(),
                Some(&b"// code\n"[..])
            );
            // Unchanged content: not rewritten; no temporary file left.
            assert!(!write_if_changed(&file, b"// code\n").unwrap_or_else(|e| panic!("{e}")));
            let entries = std::fs::read_dir(&dir).map(Iterator::count).unwrap_or(0);
            assert_eq!(entries, 1);
        }
    }

    #[test]
    fn default_names_are_identifiers() {
        for (path, want) in [
            ("tasks/force_1dof.tfa", "force_1dof"),
            ("a/b/contour-scenario.2.tfa", "contour_scenario_2"),
            ("1dof.tfa", "_1dof"),
            ("mod.tfa", "mod_"),
            // Non-ASCII: the same rule as the emitted identifiers
            // (`crate::ident`), not `_` (before: `ü.tfa` gave `task`, the
            // field `ü` gave `ufc`).
            ("ü.tfa", "ufc"),
            ("δ_o.tfa", "u3b4_o"),
            ("Force.tfa", "Force"),
            ("_.tfa", "_x"),
            ("x", "x"),
        ] {
            let got = default_module_name(Path::new(path));
            assert_eq!(got, want, "{path}");
            assert_eq!(ident::check(&got), Ok(()), "{path}");
        }
    }

    #[test]
    fn env_out_dir_is_used_and_empty_is_none() {
        let c = Config::new();
        let mut sink = Vec::new();
        assert!(matches!(
            c.generate_in(Some(OsString::new()), &mut sink),
            Err(BuildError::NoOutDir)
        ));
        assert!(matches!(
            c.generate_in(None, &mut sink),
            Err(BuildError::NoOutDir)
        ));
    }
}
