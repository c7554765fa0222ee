//! A recorded state of a controller, the host's outputs for it, and the
//! steps both sides take with it. Shared by `build.rs` (compiled for the
//! host, against the host's controllers) and the firmware, so that both put
//! a controller into a state and read its outputs in the same way.
//!
//! States are recorded in `f64`. A controller that computes in another
//! type (`Controller::Real`, e.g. `f32`) gets every value rounded to it
//! with `Real::from_f64`, here, on both sides; its outputs are widened
//! back to `f64` (exact) for the comparison.

use tfa_runtime::Error;
use tfa_runtime::controller::{Controller, OutputSlots};
use tfa_runtime::real::Real;

/// Most values of one slot group (input values, `x_v`, `xhat_u`) a state
/// may have: the size of the buffers that hold them rounded to the
/// controller's type (no allocation here).
pub const MAX_SLOTS: usize = 64;

/// Why a controller could not be put into a state.
#[derive(Clone, Copy, Debug)]
pub enum Refused {
    /// The controller refuses a parameter or the internal state.
    Controller(Error),
    /// A slot group has more than [`MAX_SLOTS`] values.
    TooManySlots {
        /// The group (`values`, `x_v`, `xhat_u`).
        group: &'static str,
        /// Its length.
        len: usize,
    },
}

impl core::fmt::Display for Refused {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Refused::Controller(e) => write!(f, "{e:?}"),
            Refused::TooManySlots { group, len } => write!(
                f,
                "{len} values in {group}, more than the {MAX_SLOTS} of the buffers"
            ),
        }
    }
}

impl From<Error> for Refused {
    fn from(e: Error) -> Self {
        Refused::Controller(e)
    }
}

/// One state: every parameter, the input slots and the internal state.
#[derive(Clone, Copy, Debug)]
pub struct State<'a> {
    /// Every parameter, by index (`PARAM_NAMES`).
    pub params: &'a [f64],
    /// Input values (`INPUT_VALUE_NAMES`: joints, held joints, `dt`, inputs).
    pub values: &'a [f64],
    /// Switches (`SWITCH_NAMES`).
    pub switches: &'a [bool],
    /// Virtual states.
    pub x_v: &'a [f64],
    /// Estimates.
    pub xhat_u: &'a [f64],
    /// Task time, s.
    pub t: f64,
}

/// What the host's controller made of a [`State`].
#[derive(Clone, Copy, Debug)]
pub enum Host<'a> {
    /// A tick: every real output ([`f64_outputs`] order; widened to `f64`,
    /// exact, if the controller computes in `f32`), every flag
    /// ([`flag_outputs`] order) and the solver status (`Debug`).
    Ok {
        /// The f64 outputs.
        f64s: &'a [f64],
        /// The flags.
        flags: &'a [bool],
        /// `{:?}` of the status.
        status: &'a str,
    },
    /// The tick failed: `{:?}` of the error.
    // Constructed only in the generated vectors, and only if a host tick
    // failed.
    #[allow(dead_code)]
    Err(&'a str),
}

/// A state and the host's outputs for it.
#[derive(Clone, Copy, Debug)]
pub struct Case<'a> {
    /// The state.
    pub state: State<'a>,
    /// The host's outputs.
    pub host: Host<'a>,
}

impl Case<'_> {
    /// Bytes of the case and of the slices it refers to (its strings
    /// excluded: they are shared), its state's slices only if
    /// `with_state` (a table that refers to another table's states does
    /// not hold them).
    pub fn bytes(&self, with_state: bool) -> usize {
        let s = &self.state;
        let host = match self.host {
            Host::Ok { f64s, flags, .. } => size_of_val(f64s) + size_of_val(flags),
            Host::Err(_) => 0,
        };
        let state = size_of_val(s.params)
            + size_of_val(s.values)
            + size_of_val(s.switches)
            + size_of_val(s.x_v)
            + size_of_val(s.xhat_u);
        size_of::<Self>() + if with_state { state } else { 0 } + host
    }
}

/// `from` rounded to `T` (`Real::from_f64`), in the front of `buf`.
///
/// # Errors
/// [`Refused::TooManySlots`] if `from` has more than [`MAX_SLOTS`] values.
pub fn narrow<'b, T: Real>(
    group: &'static str,
    from: &[f64],
    buf: &'b mut [T; MAX_SLOTS],
) -> Result<&'b [T], Refused> {
    let dst = buf.get_mut(..from.len()).ok_or(Refused::TooManySlots {
        group,
        len: from.len(),
    })?;
    for (d, &v) in dst.iter_mut().zip(from) {
        *d = T::from_f64(v);
    }
    Ok(dst)
}

/// A fresh controller put into `s`, and the inputs of its tick, every
/// value rounded to the controller's type.
///
/// # Errors
/// A parameter or state the controller refuses, or a slot group longer
/// than [`MAX_SLOTS`].
pub fn prepare<C: Controller + Default>(s: &State<'_>) -> Result<(C, C::Inputs), Refused> {
    let mut c = C::default();
    for (k, &p) in s.params.iter().enumerate() {
        c.set_param(k, C::Real::from_f64(p))?;
    }
    let mut bufs = [[C::Real::ZERO; MAX_SLOTS]; 3];
    let [x_v, xhat_u, values] = &mut bufs;
    let x_v = narrow("x_v", s.x_v, x_v)?;
    let xhat_u = narrow("xhat_u", s.xhat_u, xhat_u)?;
    let values = narrow("values", s.values, values)?;
    c.set_state(x_v, xhat_u, C::Real::from_f64(s.t))?;
    Ok((c, C::inputs_from_slots(values, s.switches)))
}

/// Every real output, by group, in a fixed order (the host's `f64s`).
pub fn f64_outputs<'a, T>(o: &'a OutputSlots<'a, T>) -> [(&'static str, &'a [T]); 10] {
    [
        ("u_q", o.u_q),
        ("u_v", o.u_v),
        ("xhat_u_dot", o.xhat_u_dot),
        ("dhat", o.dhat),
        ("xhat_u", o.xhat_u),
        ("x_v", o.x_v),
        ("task_errors", o.task_errors),
        ("prediction_errors", o.prediction_errors),
        ("named", o.named),
        ("time", core::slice::from_ref(&o.time)),
    ]
}

/// Every flag output, by group, in a fixed order.
pub fn flag_outputs<'a, T>(o: &'a OutputSlots<'a, T>) -> [(&'static str, &'a [bool]); 4] {
    [
        ("events", o.events),
        ("relaxed_task_rows", o.relaxed_task_rows),
        ("relaxed_measurement_rows", o.relaxed_measurement_rows),
        ("saturated", o.saturated),
    ]
}
