//! The builtin functions: their table (names, signatures, arities) and
//! their implementation onto the expression graph and the task builder.

use super::source::Loc;
use super::value::Value;
use super::{suggest, task_error_message};
use crate::expr::{Graph, Id, Node};
use crate::geom::{Frame, Rotation, Vector3};
use crate::task::TaskBuilder;

/// A builtin function.
#[derive(Debug)]
pub(super) struct Builtin {
    /// Its name (what is called).
    pub name: &'static str,
    /// The canonical name, for aliases (`relative_angle` is `angle_diff`).
    pub canonical: &'static str,
    /// The signature, for messages and the reference.
    pub signature: &'static str,
    /// Fewest arguments.
    pub min: usize,
    /// Most arguments.
    pub max: usize,
}

macro_rules! builtins {
    ($( $name:literal $(as $canon:literal)? : $sig:literal, $min:literal ..= $max:literal; )*) => {
        /// Every builtin, in the order of the language reference.
        pub(super) const BUILTINS: &[Builtin] = &[
            $( Builtin {
                name: $name,
                canonical: builtins!(@canon $name $(, $canon)?),
                signature: $sig,
                min: $min,
                max: $max,
            }, )*
        ];
    };
    (@canon $name:literal) => { $name };
    (@canon $name:literal, $canon:literal) => { $canon };
}

builtins! {
    "sin": "sin(x)", 1..=1;
    "cos": "cos(x)", 1..=1;
    "tan": "tan(x)", 1..=1;
    "asin": "asin(x)", 1..=1;
    "acos": "acos(x)", 1..=1;
    "atan": "atan(x)", 1..=1;
    "atan2": "atan2(y, x)", 2..=2;
    "sqrt": "sqrt(x)", 1..=1;
    "exp": "exp(x)", 1..=1;
    "log": "log(x)", 1..=1;
    "abs": "abs(x)", 1..=1;
    "sqr": "sqr(x)", 1..=1;
    "pow": "pow(x, constant)", 2..=2;
    "hypot": "hypot(a, b)", 2..=2;
    "min": "min(a, b)", 2..=2;
    "max": "max(a, b)", 2..=2;
    "angle_diff": "angle_diff(a, b)", 2..=2;
    "relative_angle" as "angle_diff": "relative_angle(a, b)", 2..=2;
    "conditional": "conditional(c, a, b)", 3..=3;
    "make_constant": "make_constant(e)", 1..=1;
    "vector": "vector(x, y, z)", 3..=3;
    "dot": "dot(a, b)", 2..=2;
    "cross": "cross(a, b)", 2..=2;
    "norm": "norm(v)", 1..=1;
    "normalized": "normalized(v)", 1..=1;
    "rot_x": "rot_x(angle)", 1..=1;
    "rot_y": "rot_y(angle)", 1..=1;
    "rot_z": "rot_z(angle)", 1..=1;
    "rot_axis": "rot_axis(axis, angle)", 2..=2;
    "rpy": "rpy(roll, pitch, yaw)", 3..=3;
    "rot_quat": "rot_quat(x, y, z, w)", 4..=4;
    "quat_vec": "quat_vec(R)", 1..=1;
    "quat_w": "quat_w(R)", 1..=1;
    "roll": "roll(R)", 1..=1;
    "pitch": "pitch(R)", 1..=1;
    "yaw": "yaw(R)", 1..=1;
    "rotation_vector": "rotation_vector(R)", 1..=1;
    "unit_x": "unit_x(R)", 1..=1;
    "unit_y": "unit_y(R)", 1..=1;
    "unit_z": "unit_z(R)", 1..=1;
    "inverse": "inverse(R)", 1..=1;
    "frame": "frame(R, p)", 2..=2;
    "translation": "translation(p)", 1..=1;
    "rotation": "rotation(F)", 1..=1;
    "origin": "origin(F)", 1..=1;
    "link": "link(robot, \"link\"[, \"in_link\"])", 2..=3;
    "joint": "joint(robot, \"joint\")", 2..=2;
}

/// The builtin called `name`.
pub(super) fn lookup(name: &str) -> Option<&'static Builtin> {
    BUILTINS.iter().find(|b| b.name == name)
}

/// An evaluated argument and where it was written.
#[derive(Debug)]
pub(super) struct Arg {
    pub value: Value,
    pub loc: Loc,
}

/// An error of a call: where and what.
pub(super) type CallError = (Loc, String);

/// The name of a symbol `id` depends on, if any (for "must be a constant"
/// messages).
pub(super) fn depends_on(g: &Graph, id: Id) -> Option<String> {
    g.cone(&[id]).into_iter().find_map(|n| match g.node(n) {
        Node::Sym(s) => Some(g.symbol_info(*s).name.clone()),
        _ => None,
    })
}

/// The message for a value that should fold to a constant but does not.
pub(super) fn not_constant(g: &Graph, what: &str, ids: &[Id]) -> String {
    let dep = ids.iter().find_map(|&i| depends_on(g, i));
    match dep {
        Some(n) => format!("{what} must be a constant expression, but it depends on `{n}`"),
        None => format!("{what} must be a constant expression"),
    }
}

struct Args<'a> {
    f: &'static Builtin,
    args: &'a [Arg],
    /// Called as a method: `args[0]` is the receiver (`panda.joint(4)`).
    method: bool,
}

impl Args<'_> {
    fn bad(&self, i: usize, want: &str) -> CallError {
        let a = &self.args[i];
        let name = self.f.name;
        // A method's arguments are counted after its receiver, as written.
        let which = match (self.method, i, self.args.len()) {
            (true, 0, _) => format!("the receiver of `.{name}(..)`"),
            (true, _, 2) => format!("the argument of `.{name}(..)`"),
            (true, i, _) => format!("argument {i} of `.{name}(..)`"),
            (false, _, 1) => format!("the argument of `{name}`"),
            (false, i, _) => format!("argument {} of `{name}`", i + 1),
        };
        (
            a.loc,
            format!("{which} must be {want}, found {}", a.value.type_name()),
        )
    }

    fn scalar(&self, i: usize) -> Result<Id, CallError> {
        match self.args[i].value {
            Value::Scalar(x) => Ok(x),
            _ => Err(self.bad(i, "a scalar")),
        }
    }

    fn vector(&self, i: usize) -> Result<Vector3, CallError> {
        match self.args[i].value {
            Value::Vector(v) => Ok(v),
            _ => Err(self.bad(i, "a vector")),
        }
    }

    /// A rotation, or the rotation of a frame.
    fn rotation(&self, i: usize) -> Result<Rotation, CallError> {
        match self.args[i].value {
            Value::Rotation(r) => Ok(r),
            Value::Frame(f) => Ok(f.rot),
            _ => Err(self.bad(i, "a rotation or a frame")),
        }
    }

    fn frame(&self, i: usize) -> Result<Frame, CallError> {
        match self.args[i].value {
            Value::Frame(f) => Ok(f),
            _ => Err(self.bad(i, "a frame")),
        }
    }

    fn string(&self, i: usize) -> Result<&str, CallError> {
        match &self.args[i].value {
            Value::Str(s) => Ok(s),
            _ => Err(self.bad(i, "a name in quotes")),
        }
    }

    fn robot(&self, i: usize) -> Result<(), CallError> {
        match self.args[i].value {
            Value::Robot(_) => Ok(()),
            _ => Err(self.bad(i, "the robot")),
        }
    }
}

/// Calls builtin `f` on `args`; `at` is the call's location (for arity
/// errors).
pub(super) fn call(
    b: &mut TaskBuilder,
    f: &'static Builtin,
    at: Loc,
    args: &[Arg],
    method: bool,
) -> Result<Value, CallError> {
    if args.len() < f.min || args.len() > f.max {
        // A method is told with its arguments counted as written.
        let skip = usize::from(method);
        let (min, max) = (f.min.saturating_sub(skip), f.max.saturating_sub(skip));
        let n = if min == max {
            format!("{min} argument{}", if min == 1 { "" } else { "s" })
        } else {
            format!("{min} to {max} arguments")
        };
        let what = if method {
            format!("`.{}(..)` takes {n} after its receiver", f.name)
        } else {
            format!("`{}` takes {n}", f.name)
        };
        return Err((
            at,
            format!(
                "{what} (`{}`), found {}",
                f.signature,
                args.len().saturating_sub(skip)
            ),
        ));
    }
    let a = Args { f, args, method };
    // Strings are only link and joint names.
    if !matches!(f.canonical, "link" | "joint")
        && let Some(i) = args.iter().position(|x| matches!(x.value, Value::Str(_)))
    {
        return Err(a.bad(i, "a number or an expression"));
    }
    let g = b.graph();
    let un = |g: &mut Graph, op: fn(&mut Graph, Id) -> Id| -> Result<Value, CallError> {
        Ok(Value::Scalar(op(g, a.scalar(0)?)))
    };
    let bin = |g: &mut Graph, op: fn(&mut Graph, Id, Id) -> Id| -> Result<Value, CallError> {
        Ok(Value::Scalar(op(g, a.scalar(0)?, a.scalar(1)?)))
    };
    match f.canonical {
        "sin" => un(g, Graph::sin),
        "cos" => un(g, Graph::cos),
        "tan" => un(g, Graph::tan),
        "asin" => un(g, Graph::asin),
        "acos" => un(g, Graph::acos),
        "atan" => un(g, Graph::atan),
        "sqrt" => un(g, Graph::sqrt),
        "exp" => un(g, Graph::exp),
        "log" => un(g, Graph::log),
        "abs" => un(g, Graph::abs),
        "sqr" => un(g, Graph::sqr),
        "atan2" => bin(g, Graph::atan2),
        "hypot" => bin(g, Graph::hypot),
        "min" => bin(g, Graph::min),
        "max" => bin(g, Graph::max),
        "angle_diff" => bin(g, Graph::angle_diff),
        "pow" => {
            let x = a.scalar(0)?;
            let e = a.scalar(1)?;
            match g.as_const(e) {
                Some(c) => Ok(Value::Scalar(g.pow(x, c))),
                None => Err((args[1].loc, not_constant(g, "the exponent of `pow`", &[e]))),
            }
        }
        "conditional" => {
            let c = a.scalar(0)?;
            let (x, y) = (&args[1].value, &args[2].value);
            if std::mem::discriminant(x) != std::mem::discriminant(y)
                || matches!(x, Value::Robot(_) | Value::Str(_))
            {
                return Err((
                    args[2].loc,
                    format!(
                        "the branches of `conditional` must have the same type, found {} and {}",
                        x.type_name(),
                        y.type_name()
                    ),
                ));
            }
            // `map` visits the nodes in the order of `nodes`.
            let ys = y.nodes();
            let mut k = 0;
            Ok(x.map(g, &mut |g, xi| {
                let r = g.conditional(c, xi, ys.get(k).copied().unwrap_or(xi));
                k += 1;
                r
            }))
        }
        "make_constant" => match &args[0].value {
            v @ (Value::Scalar(_) | Value::Vector(_) | Value::Rotation(_) | Value::Frame(_)) => {
                Ok(v.map(g, &mut |g, x| g.make_constant(x)))
            }
            _ => Err(a.bad(0, "a scalar, vector, rotation or frame")),
        },
        "vector" => Ok(Value::Vector(Vector3::new(
            a.scalar(0)?,
            a.scalar(1)?,
            a.scalar(2)?,
        ))),
        "dot" => Ok(Value::Scalar(a.vector(0)?.dot(g, &a.vector(1)?))),
        "cross" => Ok(Value::Vector(a.vector(0)?.cross(g, &a.vector(1)?))),
        "norm" => Ok(Value::Scalar(a.vector(0)?.norm(g))),
        "normalized" => Ok(Value::Vector(a.vector(0)?.normalized(g))),
        "rot_x" => Ok(Value::Rotation(crate::geom::Rotation::rot_x(
            g,
            a.scalar(0)?,
        ))),
        "rot_y" => Ok(Value::Rotation(crate::geom::Rotation::rot_y(
            g,
            a.scalar(0)?,
        ))),
        "rot_z" => Ok(Value::Rotation(crate::geom::Rotation::rot_z(
            g,
            a.scalar(0)?,
        ))),
        "rot_axis" => {
            let axis = a.vector(0)?;
            Ok(Value::Rotation(crate::geom::Rotation::rot_axis(
                g,
                &axis,
                a.scalar(1)?,
            )))
        }
        "rpy" => {
            let (r, p, y) = (a.scalar(0)?, a.scalar(1)?, a.scalar(2)?);
            Ok(Value::Rotation(crate::geom::Rotation::from_rpy(g, r, p, y)))
        }
        "rot_quat" => {
            let (x, y, z, w) = (a.scalar(0)?, a.scalar(1)?, a.scalar(2)?, a.scalar(3)?);
            Ok(Value::Rotation(crate::geom::Rotation::from_quaternion(
                g, x, y, z, w,
            )))
        }
        "quat_vec" | "quat_w" => {
            let q = a.rotation(0)?.quaternion(g);
            Ok(if f.canonical == "quat_w" {
                Value::Scalar(q[3])
            } else {
                Value::Vector(Vector3::new(q[0], q[1], q[2]))
            })
        }
        "roll" | "pitch" | "yaw" => {
            let rpy = a.rotation(0)?.rpy(g);
            let k = match f.canonical {
                "roll" => 0,
                "pitch" => 1,
                _ => 2,
            };
            Ok(Value::Scalar(rpy[k]))
        }
        "rotation_vector" => Ok(Value::Vector(a.rotation(0)?.rotation_vector(g))),
        "unit_x" => Ok(Value::Vector(a.rotation(0)?.unit_x())),
        "unit_y" => Ok(Value::Vector(a.rotation(0)?.unit_y())),
        "unit_z" => Ok(Value::Vector(a.rotation(0)?.unit_z())),
        "inverse" => match args[0].value {
            Value::Rotation(r) => Ok(Value::Rotation(r.inverse())),
            Value::Frame(fr) => Ok(Value::Frame(fr.inverse(g))),
            _ => Err(a.bad(0, "a rotation or a frame")),
        },
        "frame" => {
            let r = match args[0].value {
                Value::Rotation(r) => r,
                _ => return Err(a.bad(0, "a rotation")),
            };
            Ok(Value::Frame(crate::geom::Frame::new(r, a.vector(1)?)))
        }
        "translation" => Ok(Value::Frame(crate::geom::Frame::translation(
            g,
            a.vector(0)?,
        ))),
        "rotation" => Ok(Value::Rotation(a.frame(0)?.rotation())),
        "origin" => Ok(Value::Vector(a.frame(0)?.origin())),
        "link" => {
            a.robot(0)?;
            let link = a.string(1)?.to_owned();
            let result = if args.len() == 3 {
                let base = a.string(2)?.to_owned();
                b.link_in(&link, &base)
            } else {
                b.link(&link)
            };
            result.map(Value::Frame).map_err(|e| {
                // Point at the name that is unknown.
                let i = match &e {
                    crate::task::TaskError::UnknownLink { link: l, .. }
                        if args.len() == 3 && *l != link =>
                    {
                        2
                    }
                    _ => 1,
                };
                let unknown = a.string(i).unwrap_or_default();
                let links = b
                    .task()
                    .robot
                    .as_ref()
                    .map(|r| {
                        r.robot
                            .links()
                            .iter()
                            .map(|l| l.name.clone())
                            .collect::<Vec<_>>()
                    })
                    .unwrap_or_default();
                let hint = suggest(unknown, links.iter().map(String::as_str))
                    .map(|s| format!(" (did you mean `{s}`?)"))
                    .unwrap_or_default();
                (args[i].loc, format!("{}{hint}", task_error_message(&e)))
            })
        }
        "joint" => {
            a.robot(0)?;
            let name = a.string(1)?;
            let Some(r) = b.task().robot.as_ref() else {
                return Err((args[0].loc, "no robot is declared".to_owned()));
            };
            let names: Vec<&str> = r.robot.joints().iter().map(|j| j.name.as_str()).collect();
            match r.robot.joint(name) {
                Some(j) => match r.kinematics.joint_position(j) {
                    Some(id) => Ok(Value::Scalar(id)),
                    None => Err((
                        args[1].loc,
                        format!(
                            "joint `{name}` of robot {} is fixed: it has no position",
                            r.robot.source()
                        ),
                    )),
                },
                None => {
                    let hint = suggest(name, names.iter().copied())
                        .map(|s| format!(" (did you mean `{s}`?)"))
                        .unwrap_or_default();
                    Err((
                        args[1].loc,
                        format!("robot {} has no joint `{name}`{hint}", r.robot.source()),
                    ))
                }
            }
        }
        other => Err((at, format!("builtin `{other}` is not implemented"))),
    }
}
