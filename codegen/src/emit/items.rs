//! The items of a generated module around its code: sizes, index modules,
//! name and constant arrays, the `Params`, `State`, `Inputs`, `Outputs`,
//! `Evaluation` and `Controller` types, and the `tfa_runtime::Controller`
//! impl.

use proc_macro2::TokenStream;
use quote::{format_ident, quote};

use super::body::{Body, float};
use super::module::{doc, f64_array, index_module, lit_usize, str_array};
use super::shape::Shape;
use crate::expr::{Id, SymId};
use crate::task::InputKind;

/// The size constants `N_Q`, ..., `C_E` and their const assert.
pub(super) fn sizes(s: &Shape) -> TokenStream {
    let (nq, nv, nc, nu, nh, mc, me, nm) = (
        lit_usize(s.n_q),
        lit_usize(s.n_v),
        lit_usize(s.n_c),
        lit_usize(s.n_u),
        lit_usize(s.n_held),
        lit_usize(s.m_c),
        lit_usize(s.m_e),
        lit_usize(s.n_mon),
    );
    let cc = lit_usize(s.m_c + s.n_c);
    let ce = lit_usize(s.m_e + s.n_u);
    let n_checked = lit_usize(s.checked.len());
    let n_input_values = lit_usize(s.input_values.len());
    let n_switches = lit_usize(s.switches.len());
    let n_params = lit_usize(s.param_fields.len());
    let n_param_checks = lit_usize(s.task.param_checks().len());
    let n_named = lit_usize(s.dual.named_outputs.len());
    let models = if s.dual.models.is_empty() {
        TokenStream::new()
    } else {
        let n = lit_usize(s.dual.models.len());
        let of = s.dual.models.iter().map(|m| lit_usize(m.uncertainty));
        let names: Vec<String> = s
            .dual
            .models
            .iter()
            .map(|m| {
                let u = &s.task.uncertainties[m.uncertainty];
                format!("`{}`: {}", u.name, u.model.keyword())
            })
            .collect();
        let d = doc(&format!(
            "Disturbance models other than constant velocity ({}).",
            names.join(", ")
        ));
        quote! {
            #d
            pub const N_MODELS: usize = #n;
            #[doc = " Per disturbance model: its uncertainty (index into `State::xhat_u`)."]
            pub const MODEL_UNCERTAINTY: [usize; N_MODELS] = [#(#of),*];
        }
    };
    let max_iter = proc_macro2::Literal::u32_unsuffixed(s.opts.max_iter);
    let mu_lit = float(s.opts.regularization);
    quote! {
        #[doc = " Controlled robot joints `x_q`."]
        pub const N_Q: usize = #nq;
        #[doc = " Virtual states `x_v`."]
        pub const N_V: usize = #nv;
        #[doc = " Controllable states `x_c = [x_q; x_v]`: the controller's unknowns."]
        pub const N_C: usize = #nc;
        #[doc = " Uncontrollable states `x_u`: the estimator's unknowns."]
        pub const N_U: usize = #nu;
        #[doc = " Robot joints that are not controlled (inputs)."]
        pub const N_HELD: usize = #nh;
        #[doc = " Controller rows (task constraints and joint limits)."]
        pub const M_C: usize = #mc;
        #[doc = " Estimator rows (measurement constraints)."]
        pub const M_E: usize = #me;
        #[doc = " Monitors."]
        pub const N_MONITORS: usize = #nm;
        #[doc = " Checked `f64` inputs and states (see [`INPUT_NAMES`])."]
        pub const N_CHECKED: usize = #n_checked;
        #[doc = " `f64` input slots of the trait's `inputs_to_slots` (see [`INPUT_VALUE_NAMES`])."]
        pub const N_INPUT_VALUES: usize = #n_input_values;
        #[doc = " Switches (see [`SWITCH_NAMES`])."]
        pub const N_SWITCHES: usize = #n_switches;
        #[doc = " Parameters."]
        pub const N_PARAMS: usize = #n_params;
        #[doc = " Gains and soft weights that depend on parameters (see [`PARAM_CHECK_NAMES`])."]
        pub const N_PARAM_CHECKS: usize = #n_param_checks;
        #[doc = " Named outputs (see [`NAMED_OUTPUT_NAMES`])."]
        pub const N_NAMED_OUTPUTS: usize = #n_named;
        #models
        #[doc = " Regularization `mu` of both solves."]
        pub const REGULARIZATION: f64 = #mu_lit;
        #[doc = " Cap on active-set changes per solve."]
        pub const MAX_ITER: u32 = #max_iter;
        #[doc = " Rows of the controller's solver workspace: at least `M_C + N_C` (rows plus bounds)."]
        pub const C_C: usize = #cc;
        #[doc = " Rows of the estimator's solver workspace: at least `M_E + N_U` (rows plus bounds)."]
        pub const C_E: usize = #ce;
        // A task without an estimator has `M_E + N_U = 0`.
        #[allow(clippy::absurd_extreme_comparisons)]
        const _: () = assert!(C_C >= M_C + N_C && C_E >= M_E + N_U, "solver workspaces too small");
    }
}

/// Names of the states and rows, by index.
struct NameLists {
    joints: Vec<String>,
    held: Vec<String>,
    virtuals: Vec<String>,
    uncertainties: Vec<String>,
    task_rows: Vec<String>,
    measurement_rows: Vec<String>,
    monitors: Vec<String>,
    named: Vec<String>,
}

impl NameLists {
    fn new(s: &Shape) -> Self {
        let t = s.task;
        NameLists {
            joints: t.joints.iter().map(|j| j.name.clone()).collect(),
            held: t.held_joints.iter().map(|j| j.name.clone()).collect(),
            virtuals: t.virtuals.iter().map(|v| v.name.clone()).collect(),
            uncertainties: t.uncertainties.iter().map(|u| u.name.clone()).collect(),
            task_rows: s
                .dual
                .controller
                .rows
                .iter()
                .map(|r| r.name.clone())
                .collect(),
            measurement_rows: s
                .dual
                .estimator
                .rows
                .iter()
                .map(|r| r.name.clone())
                .collect(),
            monitors: s.dual.monitors.iter().map(|(n, _)| n.clone()).collect(),
            named: s
                .dual
                .named_outputs
                .iter()
                .map(|(n, _)| n.clone())
                .collect(),
        }
    }
}

/// The index modules `joint`, `held_joint`, ..., `monitor`.
pub(super) fn index_modules(s: &Shape) -> TokenStream {
    let n = NameLists::new(s);
    let mods = [
        index_module(
            "joint",
            "controlled joints in `Inputs::q` and `Outputs::u_q`",
            &n.joints,
        ),
        index_module("held_joint", "held joints in `Inputs::held`", &n.held),
        index_module(
            "virtual_state",
            "virtual states in `State::x_v` and `Outputs::u_v`",
            &n.virtuals,
        ),
        index_module(
            "uncertainty",
            "uncontrollable states in `State::xhat_u` and `Outputs::dhat`",
            &n.uncertainties,
        ),
        index_module(
            "task_row",
            "controller rows in `Outputs::task_errors`",
            &n.task_rows,
        ),
        index_module(
            "measurement_row",
            "estimator rows in `Outputs::prediction_errors`",
            &n.measurement_rows,
        ),
        index_module("monitor", "monitors in `Outputs::events`", &n.monitors),
        index_module(
            "named_output",
            "named outputs in `Outputs::named`",
            &n.named,
        ),
    ];
    quote!(#(#mods)*)
}

/// The name arrays `JOINT_NAMES`, ..., `PARAM_CHECK_NAMES`.
pub(super) fn name_arrays(s: &Shape) -> TokenStream {
    let n = NameLists::new(s);
    let checked_names: Vec<String> = s.checked.iter().map(|(_, n)| n.clone()).collect();
    let param_names: Vec<String> = s.task.params.iter().map(|p| p.name.clone()).collect();
    let param_check_names: Vec<String> = s
        .task
        .param_checks()
        .iter()
        .map(|c| c.what.clone())
        .collect();
    let arrays = [
        str_array("JOINT_NAMES", &quote!(N_Q), "controlled joints", &n.joints),
        str_array("HELD_JOINT_NAMES", &quote!(N_HELD), "held joints", &n.held),
        str_array("VIRTUAL_NAMES", &quote!(N_V), "virtual states", &n.virtuals),
        str_array(
            "UNCERTAINTY_NAMES",
            &quote!(N_U),
            "uncontrollable states",
            &n.uncertainties,
        ),
        str_array(
            "TASK_ROW_NAMES",
            &quote!(M_C),
            "controller rows (with task file positions)",
            &s.describe_rows(&s.dual.controller),
        ),
        str_array(
            "MEASUREMENT_ROW_NAMES",
            &quote!(M_E),
            "estimator rows (with task file positions)",
            &s.describe_rows(&s.dual.estimator),
        ),
        str_array(
            "MONITOR_NAMES",
            &quote!(N_MONITORS),
            "monitors",
            &n.monitors,
        ),
        str_array(
            "NAMED_OUTPUT_NAMES",
            &quote!(N_NAMED_OUTPUTS),
            "named outputs (`output name = ..`; `name.x`, `name.y`, `name.z` for a vector)",
            &n.named,
        ),
        str_array(
            "INPUT_NAMES",
            &quote!(N_CHECKED),
            "checked inputs and states",
            &checked_names,
        ),
        str_array(
            "INPUT_VALUE_NAMES",
            &quote!(N_INPUT_VALUES),
            "`f64` input slots (joints, held joints, `dt`, scalar and vector inputs)",
            &s.input_values
                .iter()
                .map(|(_, n)| n.clone())
                .collect::<Vec<_>>(),
        ),
        str_array(
            "SWITCH_NAMES",
            &quote!(N_SWITCHES),
            "switches",
            &s.switches
                .iter()
                .map(|(_, n)| n.clone())
                .collect::<Vec<_>>(),
        ),
        str_array("PARAM_NAMES", &quote!(N_PARAMS), "parameters", &param_names),
        str_array(
            "PARAM_CHECK_NAMES",
            &quote!(N_PARAM_CHECKS),
            "gains and soft weights that depend on parameters",
            &param_check_names,
        ),
    ];
    quote!(#(#arrays)*)
}

/// The `f64` arrays: velocity limits, regularizations, initial states,
/// parameter defaults.
pub(super) fn const_arrays(s: &Shape) -> TokenStream {
    let t = s.task;
    let mu = s.opts.regularization;
    let reg_c: Vec<f64> = s.dual.weight_c.iter().map(|w| mu * w).collect();
    let reg_u: Vec<f64> = s.dual.weight_u.iter().map(|w| mu * w).collect();
    let x_v_init: Vec<f64> = t.virtuals.iter().map(|v| v.init).collect();
    let x_u_init: Vec<f64> = t.uncertainties.iter().map(|u| u.init).collect();
    let arrays = [
        f64_array(
            "VELOCITY_LIMIT",
            &quote!(N_C),
            "Bound on `|u_j|` per controllable state (`inf`: none).",
            &s.dual.velocity_limit,
        ),
        f64_array(
            "POSITION_LOWER",
            &quote!(N_Q),
            "The URDF's lower position limit per controlled joint (rad or m; `-inf`: none), as the joint-limit rows use it when `options joint_limits` is on.",
            &t.joints.iter().map(|j| j.lower).collect::<Vec<_>>(),
        ),
        f64_array(
            "POSITION_UPPER",
            &quote!(N_Q),
            "The URDF's upper position limit per controlled joint (rad or m; `inf`: none).",
            &t.joints.iter().map(|j| j.upper).collect::<Vec<_>>(),
        ),
        f64_array(
            "REG_C",
            &quote!(N_C),
            "Controller regularization `mu w_j`.",
            &reg_c,
        ),
        f64_array(
            "REG_E",
            &quote!(N_U),
            "Estimator regularization `mu w_j`.",
            &reg_u,
        ),
        f64_array(
            "X_V_INIT",
            &quote!(N_V),
            "Initial virtual states.",
            &x_v_init,
        ),
        f64_array("XHAT_U_INIT", &quote!(N_U), "Initial estimates.", &x_u_init),
    ];
    quote! {
        #(#arrays)*
        #[doc = " The task file's parameter values, by index (as in [`PARAM_NAMES`])."]
        pub const PARAM_DEFAULTS: [f64; N_PARAMS] = Params::DEFAULT.to_array();
    }
}

/// `Params`, its defaults and `Params::check` (finiteness, and the gains
/// and soft weights that depend on parameters positive and finite).
pub(super) fn params(s: &Shape) -> TokenStream {
    let task = s.task;
    let param_struct_fields = s.param_fields.iter().map(|(f, p)| {
        let f = format_ident!("{}", f);
        let d = doc(&format!("`{}` (default {})", p.name, p.default));
        quote!(#d pub #f: f64,)
    });
    let param_defaults = s.param_fields.iter().map(|(f, p)| {
        let f = format_ident!("{}", f);
        let v = float(p.default);
        quote!(#f: #v,)
    });
    let param_self_reads = s.param_fields.iter().map(|(f, _)| {
        let f = format_ident!("{}", f);
        quote!(self.#f)
    });
    // Gains and soft weights that depend on parameters: `Params::check`
    // refuses parameter values that make one non-positive or non-finite.
    let param_checks = task.param_checks();
    let check_nodes: Vec<Id> = param_checks.iter().map(|c| c.node).collect();
    let check_read = |sym: SymId| match s.param_fields.iter().find(|(_, p)| p.sym == sym) {
        Some((f, _)) => {
            let f = format_ident!("{}", f);
            quote!(self.#f)
        }
        // Gains depend on parameters only (TaskBuilder::constraint).
        None => quote!(f64::NAN),
    };
    let check_body = Body::new(&s.g, &check_nodes, &check_read);
    let check_lets = &check_body.lets;
    let check_tests = param_checks.iter().enumerate().map(|(k, c)| {
        let v = check_body.expr(c.node);
        let index = task
            .params
            .iter()
            .position(|p| c.params.first() == Some(&p.sym))
            .unwrap_or(0);
        let index = lit_usize(index);
        let k = lit_usize(k);
        quote!(::tfa_runtime::eval::positive(#v, #index, #k)?;)
    });
    // The same tests without a branch each, for the common case.
    // A gain that is a parameter itself is finite once `all_finite` holds;
    // one computed from parameters can still overflow.
    let check_all = param_checks.iter().map(|c| {
        let v = check_body.expr(c.node);
        if matches!(s.g.node(c.node), crate::expr::Node::Sym(_)) {
            quote!(& (#v > 0.0))
        } else {
            quote!(& (#v > 0.0) & (#v < f64::INFINITY))
        }
    });
    quote! {
        #[doc = " Parameters: constants with defaults that may be changed at run time."]
        #[derive(Clone, Copy, Debug, PartialEq)]
        pub struct Params { #(#param_struct_fields)* }
        #[allow(clippy::approx_constant, clippy::excessive_precision, clippy::unreadable_literal, unused_variables)]
        impl Params {
            #[doc = " The task file's defaults."]
            pub const DEFAULT: Params = Params { #(#param_defaults)* };

            #[doc = " The values by index (as in [`PARAM_NAMES`])."]
            pub const fn to_array(self) -> [f64; N_PARAMS] {
                [#(#param_self_reads),*]
            }

            #[doc = " Checks the parameters: each finite ([`Error::NonFiniteParam`]), and every gain and soft weight that depends on them positive and finite ([`Error::InvalidParam`]). [`Controller::step`] calls it every tick."]
            // Every tick: one branch where all is well, the error in
            // order only when something is not.
            #[inline]
            pub fn check(&self) -> Result<(), Error> {
                let values = self.to_array();
                #check_lets
                if ::tfa_runtime::eval::all_finite(&values) #(#check_all)* {
                    return Ok(());
                }
                for (i, v) in values.iter().enumerate() {
                    if !v.is_finite() {
                        return Err(Error::NonFiniteParam { index: i });
                    }
                }
                #(#check_tests)*
                Ok(())
            }
        }
        impl Default for Params {
            fn default() -> Self { Self::DEFAULT }
        }
    }
}

/// `State` (virtual states, estimates, time, and the states of the
/// disturbance models if the task has any) and its initial value.
pub(super) fn state(s: &Shape) -> TokenStream {
    let (model_field, model_init) = if s.dual.models.is_empty() {
        (TokenStream::new(), TokenStream::new())
    } else {
        (
            quote! {
                #[doc = " Per disturbance model (see [`MODEL_UNCERTAINTY`]): its rate `v` and acceleration `a`."]
                pub model: [[f64; 2]; N_MODELS],
            },
            quote!(model: [[0.0; 2]; N_MODELS],),
        )
    };
    quote! {
        #[doc = " The controller's internal state."]
        #[derive(Clone, Copy, Debug, PartialEq)]
        pub struct State {
            #[doc = " Virtual states `x_v` (eq. 3)."]
            pub x_v: [f64; N_V],
            #[doc = " Estimates `xhat_u` (eq. 16)."]
            pub xhat_u: [f64; N_U],
            #[doc = " Task time (s)."]
            pub t: f64,
            #model_field
        }
        impl State {
            #[doc = " The task file's initial values, at `t = 0`."]
            pub const INITIAL: State = State { x_v: X_V_INIT, xhat_u: XHAT_U_INIT, t: 0.0, #model_init };
        }
        impl Default for State {
            fn default() -> Self { Self::INITIAL }
        }
    }
}

/// `Inputs` (joints, held joints, `dt`, one field per declared input) and
/// its defaults.
pub(super) fn inputs(s: &Shape) -> TokenStream {
    let input_struct_fields = s.input_fields.iter().map(|(f, i)| {
        let f = format_ident!("{}", f);
        match i.kind {
            InputKind::Scalar => {
                let d = doc(&format!("Input `{}` (default {}).", i.name, i.default[0]));
                quote!(#d pub #f: f64,)
            }
            InputKind::Vector => {
                let d = doc(&format!("Vector input `{}`.", i.name));
                quote!(#d pub #f: [f64; 3],)
            }
            InputKind::Switch => {
                let d = doc(&format!("Switch `{}`.", i.name));
                quote!(#d pub #f: bool,)
            }
        }
    });
    let input_defaults = s.input_fields.iter().map(|(f, i)| {
        let f = format_ident!("{}", f);
        match i.kind {
            InputKind::Scalar => {
                let v = float(i.default[0]);
                quote!(#f: #v,)
            }
            InputKind::Vector => {
                let v = i.default.iter().map(|&x| float(x));
                quote!(#f: [#(#v),*],)
            }
            InputKind::Switch => {
                let on = i.default[0] >= 0.5;
                quote!(#f: #on,)
            }
        }
    });
    quote! {
        #[doc = " What one tick reads."]
        #[derive(Clone, Copy, Debug, PartialEq)]
        pub struct Inputs {
            #[doc = " Measured positions of the controlled joints (see [`joint`])."]
            pub q: [f64; N_Q],
            #[doc = " Positions of the held joints (see [`held_joint`])."]
            pub held: [f64; N_HELD],
            #[doc = " Time step (s), > 0."]
            pub dt: f64,
            #(#input_struct_fields)*
        }
        impl Inputs {
            #[doc = " Joints at 0, `dt` 0 (must be set), inputs at the task file's defaults."]
            #[allow(clippy::approx_constant, clippy::excessive_precision, clippy::unreadable_literal)]
            pub const DEFAULT: Inputs = Inputs { q: [0.0; N_Q], held: [0.0; N_HELD], dt: 0.0, #(#input_defaults)* };
        }
        impl Default for Inputs {
            fn default() -> Self { Self::DEFAULT }
        }
    }
}

/// The runtime's `Error`, `Side`, `Status` re-exported, `Outputs` and
/// `Evaluation`.
pub(super) fn outputs_and_evaluation(s: &Shape) -> TokenStream {
    let rate_doc = if s.dual.models.is_empty() {
        quote!(#[doc = " The estimator's solution `xhat_u_dot`."])
    } else {
        quote!(#[doc = " The estimates' rates `xhat_u_dot`: the estimator's solution (eq. 20), plus the model's rate `c0 delta + v` for an uncertainty with a disturbance model (see [`N_MODELS`])."])
    };
    // The models' states after a tick are in `Controller::state.model`.
    let model_ev = if s.dual.models.is_empty() {
        TokenStream::new()
    } else {
        quote! {
            #[doc = " Per disturbance model: its gains `[c0, k1, k2, omega^2]`."]
            pub model_gains: [[f64; 4]; N_MODELS],
        }
    };
    quote! {
        pub use ::tfa_runtime::{Error, Side, Status};

        #[doc = " What one tick produced."]
        #[derive(Clone, Copy, Debug, PartialEq)]
        pub struct Outputs {
            #[doc = " Joint velocities to command (see [`joint`])."]
            pub u_q: [f64; N_Q],
            #[doc = " Virtual state rates."]
            pub u_v: [f64; N_V],
            #rate_doc
            pub xhat_u_dot: [f64; N_U],
            #[doc = " Disturbance estimates used by the controller (0 where rejection is off)."]
            pub dhat: [f64; N_U],
            #[doc = " Estimates after this tick."]
            pub xhat_u: [f64; N_U],
            #[doc = " Virtual states after this tick."]
            pub x_v: [f64; N_V],
            #[doc = " Task errors per controller row (model value for range rows)."]
            pub task_errors: [f64; M_C],
            #[doc = " Prediction errors per estimator row."]
            pub prediction_errors: [f64; M_E],
            #[doc = " Monitor events raised."]
            pub events: [bool; N_MONITORS],
            #[doc = " Named outputs at the evaluated state (see [`named_output`])."]
            pub named: [f64; N_NAMED_OUTPUTS],
            #[doc = " Per controller row: a hard row the least-violation compromise of an infeasible tick violates (`options on_infeasible = relax`)."]
            pub relaxed_task_rows: [bool; M_C],
            #[doc = " Per estimator row: as `relaxed_task_rows`."]
            pub relaxed_measurement_rows: [bool; M_E],
            #[doc = " Per controllable state: its velocity bound is active."]
            pub saturated: [bool; N_C],
            #[doc = " Solver status."]
            pub status: Status,
            #[doc = " Time at which the tick was evaluated."]
            pub time: f64,
        }

        #[doc = " The dual problem evaluated at one state: the rows of both solves."]
        #[derive(Clone, Copy, Debug, PartialEq)]
        pub struct Evaluation {
            #[doc = " Controller rows before disturbance rejection, with bounds and regularization."]
            pub controller: ::tfa_runtime::solver::Problem<N_C, M_C, f64>,
            #[doc = " `J_y,xu` per controller row."]
            pub j_u: [[f64; N_U]; M_C],
            #[doc = " Estimator rows."]
            pub estimator: ::tfa_runtime::solver::Problem<N_U, M_E, f64>,
            #[doc = " Task errors."]
            pub task_errors: [f64; M_C],
            #[doc = " Model values `y` of the controller rows (the expressions their Jacobians are of)."]
            pub task_values: [f64; M_C],
            #[doc = " Prediction errors."]
            pub prediction_errors: [f64; M_E],
            #[doc = " Predicted measurements `zhat` of the estimator rows."]
            pub predictions: [f64; M_E],
            #[doc = " Monitor events."]
            pub events: [bool; N_MONITORS],
            #[doc = " Named outputs."]
            pub named: [f64; N_NAMED_OUTPUTS],
            #model_ev
        }
    }
}

/// The `Controller` struct (state, parameters, solver workspaces).
pub(super) fn controller_struct() -> TokenStream {
    quote! {
        #[doc = " The generated controller and estimator, with state, parameters and solver workspaces."]
        #[derive(Clone, Debug)]
        pub struct Controller {
            #[doc = " Internal state (integrated by [`Controller::step`])."]
            pub state: State,
            #[doc = " Parameters."]
            pub params: Params,
            est_work: ::tfa_runtime::solver::Workspace<N_U, C_E, f64>,
            ctl_work: ::tfa_runtime::solver::Workspace<N_C, C_C, f64>,
        }
        impl Default for Controller {
            fn default() -> Self { Self::new() }
        }
    }
}

/// `impl ::tfa_runtime::Controller for Controller`: the consts of the
/// module, methods delegating to the inherent ones, parameters by index.
pub(super) fn trait_impl(s: &Shape, deployment: &TokenStream) -> TokenStream {
    let param_arms = s.param_fields.iter().enumerate().map(|(k, (f, _))| {
        let f = format_ident!("{}", f);
        let k = lit_usize(k);
        quote!(#k => &mut params.#f,)
    });
    let value_places: Vec<&TokenStream> = s.input_values.iter().map(|(p, _)| p).collect();
    let value_index = (0..value_places.len()).map(lit_usize);
    let switch_places: Vec<&TokenStream> = s.switches.iter().map(|(p, _)| p).collect();
    let switch_index = (0..switch_places.len()).map(lit_usize);
    quote! {
        #[doc = " The task-independent interface ([`Controller`](::tfa_runtime::Controller), the trait); every method delegates to the inherent one of the same name, or reads the consts of this module."]
        impl ::tfa_runtime::Controller for Controller {
            const N_Q: usize = N_Q;
            const N_V: usize = N_V;
            const N_C: usize = N_C;
            const N_U: usize = N_U;
            const N_HELD: usize = N_HELD;
            const M_C: usize = M_C;
            const M_E: usize = M_E;
            const N_MONITORS: usize = N_MONITORS;
            const N_CHECKED: usize = N_CHECKED;
            const N_INPUT_VALUES: usize = N_INPUT_VALUES;
            const N_SWITCHES: usize = N_SWITCHES;
            const N_PARAMS: usize = N_PARAMS;
            const N_PARAM_CHECKS: usize = N_PARAM_CHECKS;
            const REGULARIZATION: f64 = REGULARIZATION;
            const MAX_ITER: u32 = MAX_ITER;
            const JOINT_NAMES: &'static [&'static str] = &JOINT_NAMES;
            const HELD_JOINT_NAMES: &'static [&'static str] = &HELD_JOINT_NAMES;
            const VIRTUAL_NAMES: &'static [&'static str] = &VIRTUAL_NAMES;
            const UNCERTAINTY_NAMES: &'static [&'static str] = &UNCERTAINTY_NAMES;
            const TASK_ROW_NAMES: &'static [&'static str] = &TASK_ROW_NAMES;
            const MEASUREMENT_ROW_NAMES: &'static [&'static str] = &MEASUREMENT_ROW_NAMES;
            const MONITOR_NAMES: &'static [&'static str] = &MONITOR_NAMES;
            const INPUT_NAMES: &'static [&'static str] = &INPUT_NAMES;
            const INPUT_VALUE_NAMES: &'static [&'static str] = &INPUT_VALUE_NAMES;
            const SWITCH_NAMES: &'static [&'static str] = &SWITCH_NAMES;
            const PARAM_NAMES: &'static [&'static str] = &PARAM_NAMES;
            const PARAM_DEFAULTS: &'static [f64] = &PARAM_DEFAULTS;
            const PARAM_CHECK_NAMES: &'static [&'static str] = &PARAM_CHECK_NAMES;
            const VELOCITY_LIMIT: &'static [f64] = &VELOCITY_LIMIT;
            const POSITION_LOWER: &'static [f64] = &POSITION_LOWER;
            const POSITION_UPPER: &'static [f64] = &POSITION_UPPER;
            const NAMED_OUTPUT_NAMES: &'static [&'static str] = &NAMED_OUTPUT_NAMES;
            #deployment
            type Real = f64;
            type Inputs = Inputs;
            type Outputs = Outputs;
            type Params = Params;
            type Evaluation = Evaluation;
            fn step(&mut self, inputs: &Inputs) -> Result<Outputs, Error> {
                Controller::step(self, inputs)
            }
            fn evaluate(&self, inputs: &Inputs) -> Result<Evaluation, Error> {
                Controller::evaluate(self, inputs)
            }
            fn reset(&mut self) {
                Controller::reset(self);
            }
            // A task without joints has `N_Q + N_HELD = 0`.
            #[allow(clippy::absurd_extreme_comparisons)]
            fn start(&mut self, q: &[f64]) -> Result<(), Error> {
                if q.len() < N_Q + N_HELD {
                    return Err(Error::NonFiniteInput { index: q.len() });
                }
                let held = q.get(N_Q..).unwrap_or(&[]);
                Controller::start(self, &::tfa_runtime::controller::array_from_slots(q, 0.0), &::tfa_runtime::controller::array_from_slots(held, 0.0))
            }
            fn params(&self) -> &Params {
                &self.params
            }
            fn param(&self, index: usize) -> Option<f64> {
                self.params.to_array().get(index).copied()
            }
            fn inputs_to_slots(inputs: &Inputs, values: &mut [f64], switches: &mut [bool]) {
                let v: [f64; N_INPUT_VALUES] = [#(inputs.#value_places),*];
                for (slot, x) in values.iter_mut().zip(v) {
                    *slot = x;
                }
                let s: [bool; N_SWITCHES] = [#(inputs.#switch_places),*];
                for (slot, x) in switches.iter_mut().zip(s) {
                    *slot = x;
                }
            }
            #[allow(unused_mut, unused_variables, unused_imports)]
            fn inputs_from_slots(values: &[f64], switches: &[bool]) -> Inputs {
                use ::tfa_runtime::controller::slot_or as slot;
                let mut inputs = Inputs::DEFAULT;
                #(inputs.#value_places = slot(values, #value_index, inputs.#value_places);)*
                #(inputs.#switch_places = slot(switches, #switch_index, inputs.#switch_places);)*
                inputs
            }
            fn output_slots(outputs: &Outputs) -> ::tfa_runtime::controller::OutputSlots<'_, f64> {
                ::tfa_runtime::controller::OutputSlots {
                    u_q: &outputs.u_q,
                    u_v: &outputs.u_v,
                    xhat_u_dot: &outputs.xhat_u_dot,
                    dhat: &outputs.dhat,
                    xhat_u: &outputs.xhat_u,
                    x_v: &outputs.x_v,
                    task_errors: &outputs.task_errors,
                    prediction_errors: &outputs.prediction_errors,
                    events: &outputs.events,
                    named: &outputs.named,
                    relaxed_task_rows: &outputs.relaxed_task_rows,
                    relaxed_measurement_rows: &outputs.relaxed_measurement_rows,
                    saturated: &outputs.saturated,
                    status: outputs.status,
                    time: outputs.time,
                }
            }
            fn outputs_from_slots(s: &::tfa_runtime::controller::OutputSlots<'_, f64>) -> Outputs {
                use ::tfa_runtime::controller::array_from_slots as from;
                Outputs {
                    u_q: from(s.u_q, 0.0),
                    u_v: from(s.u_v, 0.0),
                    xhat_u_dot: from(s.xhat_u_dot, 0.0),
                    dhat: from(s.dhat, 0.0),
                    xhat_u: from(s.xhat_u, 0.0),
                    x_v: from(s.x_v, 0.0),
                    task_errors: from(s.task_errors, 0.0),
                    prediction_errors: from(s.prediction_errors, 0.0),
                    events: from(s.events, false),
                    named: from(s.named, 0.0),
                    relaxed_task_rows: from(s.relaxed_task_rows, false),
                    relaxed_measurement_rows: from(s.relaxed_measurement_rows, false),
                    saturated: from(s.saturated, false),
                    status: s.status,
                    time: s.time,
                }
            }
            fn set_state(&mut self, x_v: &[f64], xhat_u: &[f64], t: f64) -> Result<(), Error> {
                for (x, v) in self.state.x_v.iter_mut().zip(x_v) {
                    *x = *v;
                }
                for (x, v) in self.state.xhat_u.iter_mut().zip(xhat_u) {
                    *x = *v;
                }
                self.state.t = t;
                Ok(())
            }
            #[allow(unreachable_code, unused_mut, unused_variables)]
            fn set_param(&mut self, index: usize, value: f64) -> Result<(), Error> {
                let mut params = self.params;
                let slot: &mut f64 = match index {
                    #(#param_arms)*
                    _ => return Err(Error::UnknownParam),
                };
                *slot = value;
                params.check()?;
                self.params = params;
                Ok(())
            }
        }
    }
}
