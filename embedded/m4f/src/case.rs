//! A recorded state of a controller, the host's outputs for it, and the
//! steps both sides take with it. Shared by `build.rs` (compiled for the
//! host, against the host's controllers) and the firmware, so that both put
//! a controller into a state and read its outputs in the same way.

use tfa_runtime::Error;
use tfa_runtime::controller::{Controller, OutputSlots};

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
    /// A tick: every f64 output ([`f64_outputs`] order), every flag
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
    /// excluded: they are shared).
    pub fn bytes(&self) -> usize {
        let s = &self.state;
        let host = match self.host {
            Host::Ok { f64s, flags, .. } => size_of_val(f64s) + size_of_val(flags),
            Host::Err(_) => 0,
        };
        size_of::<Self>()
            + size_of_val(s.params)
            + size_of_val(s.values)
            + size_of_val(s.switches)
            + size_of_val(s.x_v)
            + size_of_val(s.xhat_u)
            + host
    }
}

/// A fresh controller put into `s`, and the inputs of its tick.
///
/// # Errors
/// A parameter or state the controller refuses.
pub fn prepare<C: Controller + Default>(s: &State<'_>) -> Result<(C, C::Inputs), Error> {
    let mut c = C::default();
    for (k, &p) in s.params.iter().enumerate() {
        c.set_param(k, p)?;
    }
    c.set_state(s.x_v, s.xhat_u, s.t)?;
    Ok((c, C::inputs_from_slots(s.values, s.switches)))
}

/// Every f64 output, by group, in a fixed order.
pub fn f64_outputs<'a>(o: &'a OutputSlots<'a>) -> [(&'static str, &'a [f64]); 10] {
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
pub fn flag_outputs<'a>(o: &'a OutputSlots<'a>) -> [(&'static str, &'a [bool]); 4] {
    [
        ("events", o.events),
        ("relaxed_task_rows", o.relaxed_task_rows),
        ("relaxed_measurement_rows", o.relaxed_measurement_rows),
        ("saturated", o.saturated),
    ]
}
