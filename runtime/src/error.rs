//! The errors and the solver status that every generated controller shares
//! (`no_std`).
//!
//! Indices refer to the name lists of the controller that returned the
//! error (the `*_NAMES` consts of its module, or of the
//! [`Controller`](crate::Controller) trait): [`Error`]'s [`Display`] prints
//! the indices alone, [`Error::describe`] with names.
//!
//! [`Display`]: core::fmt::Display

use core::fmt;

use crate::solver;

/// Which solve an error concerns.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Side {
    /// The estimator (eq. 20).
    Estimator,
    /// The controller (eq. 15).
    Controller,
}

impl Side {
    /// `"estimator"` or `"controller"`.
    pub const fn as_str(self) -> &'static str {
        match self {
            Side::Estimator => "estimator",
            Side::Controller => "controller",
        }
    }
}

impl fmt::Display for Side {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Why a tick (or a parameter change) of a generated controller did not
/// happen; the controller's state and parameters are left unchanged.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Error {
    /// An input or state is NaN or infinite.
    NonFiniteInput {
        /// Index into the controller's `INPUT_NAMES`.
        index: usize,
    },
    /// A parameter is NaN or infinite.
    NonFiniteParam {
        /// Index into the controller's `PARAM_NAMES`.
        index: usize,
    },
    /// A parameter value makes a gain or soft weight non-positive or
    /// non-finite.
    InvalidParam {
        /// Index into the controller's `PARAM_NAMES`.
        index: usize,
        /// Index into the controller's `PARAM_CHECK_NAMES`.
        check: usize,
    },
    /// No parameter has this index or name.
    UnknownParam,
    /// `dt` is not finite and > 0.
    TimeStep,
    /// A row evaluated to a non-finite value.
    NonFiniteRow {
        /// Which solve.
        side: Side,
        /// Row index: into `TASK_ROW_NAMES` for the controller, into
        /// `MEASUREMENT_ROW_NAMES` for the estimator.
        row: usize,
    },
    /// The hard rows and bounds cannot all hold.
    Infeasible {
        /// Which solve.
        side: Side,
        /// The hard row the least-violation compromise violates most
        /// (index into the side's row names; `usize::MAX` if none could
        /// be told).
        row: usize,
    },
    /// A start value (`at_start = ..`, taken at the first robot state) is
    /// not finite.
    NonFiniteStart {
        /// Index into the task's start values, in declaration order.
        index: usize,
    },
    /// A disturbance model's gains (from its frequency, pole and
    /// measurement gain) are not finite.
    NonFiniteModel {
        /// Index of its uncertainty (into `UNCERTAINTY_NAMES`).
        uncertainty: usize,
    },
    /// Internal to generated controllers, never returned by `step`: the
    /// tick's specialized solve declined it (a side or bound active, a
    /// value not finite, the conditioning too poor), and `step` runs the
    /// general solve instead. It lets the common tick return `step`'s own
    /// type, so that its outputs are written in place rather than copied
    /// out of an `Option`.
    Declined,
}

/// The name lists an [`Error`]'s indices refer to, for
/// [`Error::describe`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ErrorNames<'a> {
    /// Checked inputs and states (`INPUT_NAMES`).
    pub inputs: &'a [&'a str],
    /// Parameters (`PARAM_NAMES`).
    pub params: &'a [&'a str],
    /// Gains and soft weights that depend on parameters
    /// (`PARAM_CHECK_NAMES`).
    pub param_checks: &'a [&'a str],
    /// Controller rows (`TASK_ROW_NAMES`).
    pub task_rows: &'a [&'a str],
    /// Estimator rows (`MEASUREMENT_ROW_NAMES`).
    pub measurement_rows: &'a [&'a str],
}

/// An [`Error`] with the names its indices refer to; see
/// [`Error::describe`].
#[derive(Clone, Copy, Debug)]
pub struct Described<'a> {
    error: Error,
    names: ErrorNames<'a>,
}

impl Error {
    /// The error with names instead of indices, for display: e.g.
    /// ``non-finite input `f_s.x` `` rather than `non-finite input #7`
    /// (an index outside a list shows as `?`).
    pub const fn describe(self, names: ErrorNames<'_>) -> Described<'_> {
        Described { error: self, names }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Error::NonFiniteInput { index } => write!(f, "non-finite input #{index}"),
            Error::NonFiniteParam { index } => write!(f, "non-finite parameter #{index}"),
            Error::InvalidParam { index, check } => write!(
                f,
                "parameter #{index} makes check #{check} non-positive or non-finite"
            ),
            Error::UnknownParam => f.write_str("unknown parameter"),
            Error::TimeStep => f.write_str("time step must be finite and > 0"),
            Error::NonFiniteRow { side, row } => write!(f, "{side} row #{row} is not finite"),
            Error::Infeasible { side, row } => {
                write!(f, "{side}: infeasible hard rows (row #{row} violated most)")
            }
            Error::NonFiniteStart { index } => {
                write!(f, "start value #{index} (at_start) is not finite")
            }
            Error::NonFiniteModel { uncertainty } => write!(
                f,
                "the disturbance model of uncertainty #{uncertainty} has a non-finite gain (from its frequency or pole)"
            ),
            Error::Declined => f.write_str("the specialized solve declined the tick (internal)"),
        }
    }
}

impl<'a> fmt::Display for Described<'a> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let n = &self.names;
        let get =
            |names: &'a [&'a str], k: usize| -> &'a str { names.get(k).copied().unwrap_or("?") };
        match self.error {
            Error::NonFiniteInput { index } => {
                write!(f, "non-finite input `{}`", get(n.inputs, index))
            }
            Error::NonFiniteParam { index } => {
                write!(f, "non-finite parameter `{}`", get(n.params, index))
            }
            Error::InvalidParam { index, check } => write!(
                f,
                "parameter `{}` makes {} non-positive or non-finite",
                get(n.params, index),
                get(n.param_checks, check)
            ),
            Error::NonFiniteRow {
                side: Side::Controller,
                row,
            } => write!(f, "controller row {} is not finite", get(n.task_rows, row)),
            Error::NonFiniteRow {
                side: Side::Estimator,
                row,
            } => write!(
                f,
                "estimator row {} is not finite",
                get(n.measurement_rows, row)
            ),
            Error::Infeasible {
                side: Side::Controller,
                row,
            } => write!(
                f,
                "controller: infeasible hard rows, violated most: {}",
                get(n.task_rows, row)
            ),
            Error::Infeasible {
                side: Side::Estimator,
                row,
            } => write!(
                f,
                "estimator: infeasible hard rows, violated most: {}",
                get(n.measurement_rows, row)
            ),
            other => other.fmt(f),
        }
    }
}

impl core::error::Error for Error {}

/// Solver status of both solves of one tick.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Status {
    /// Estimator (eq. 20).
    pub estimator: solver::Status,
    /// Controller (eq. 15).
    pub controller: solver::Status,
}
