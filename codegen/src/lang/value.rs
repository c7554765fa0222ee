//! Typed values of the task language and its operators.

use crate::expr::{Graph, Id};
use crate::geom::{Frame, Rotation, Vector3};

/// A value: a scalar node, a vector, a rotation or a frame of nodes, the
/// robot, or a string (only as a function argument: link and joint names).
#[derive(Clone, Debug, PartialEq)]
pub(super) enum Value {
    Scalar(Id),
    Vector(Vector3),
    Rotation(Rotation),
    Frame(Frame),
    /// The robot (by its name in the task).
    Robot(String),
    Str(String),
}

impl Value {
    /// The type's name, for messages.
    pub fn type_name(&self) -> &'static str {
        match self {
            Value::Scalar(_) => "scalar",
            Value::Vector(_) => "vector",
            Value::Rotation(_) => "rotation",
            Value::Frame(_) => "frame",
            Value::Robot(_) => "robot",
            Value::Str(_) => "string",
        }
    }

    /// Applies `f` to every scalar node (elementwise).
    pub fn map(&self, g: &mut Graph, f: &mut impl FnMut(&mut Graph, Id) -> Id) -> Value {
        match self {
            Value::Scalar(a) => Value::Scalar(f(g, *a)),
            Value::Vector(v) => Value::Vector(map_vec(g, v, f)),
            Value::Rotation(r) => Value::Rotation(map_rot(g, r, f)),
            Value::Frame(fr) => {
                Value::Frame(Frame::new(map_rot(g, &fr.rot, f), map_vec(g, &fr.pos, f)))
            }
            other => other.clone(),
        }
    }

    /// The scalar nodes of a numeric value, in a fixed order.
    pub fn nodes(&self) -> Vec<Id> {
        match self {
            Value::Scalar(a) => vec![*a],
            Value::Vector(v) => v.0.to_vec(),
            Value::Rotation(r) => r.0.iter().flatten().copied().collect(),
            Value::Frame(f) => f.rot.0.iter().flatten().copied().chain(f.pos.0).collect(),
            Value::Robot(_) | Value::Str(_) => Vec::new(),
        }
    }
}

fn map_vec(g: &mut Graph, v: &Vector3, f: &mut impl FnMut(&mut Graph, Id) -> Id) -> Vector3 {
    Vector3([f(g, v.0[0]), f(g, v.0[1]), f(g, v.0[2])])
}

fn map_rot(g: &mut Graph, r: &Rotation, f: &mut impl FnMut(&mut Graph, Id) -> Id) -> Rotation {
    let mut m = r.0;
    for row in &mut m {
        for e in row.iter_mut() {
            *e = f(g, *e);
        }
    }
    Rotation(m)
}

/// A binary operator of the language.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub(super) enum Op {
    Add,
    Sub,
    Mul,
    Div,
}

impl Op {
    pub fn symbol(self) -> &'static str {
        match self {
            Op::Add => "+",
            Op::Sub => "-",
            Op::Mul => "*",
            Op::Div => "/",
        }
    }
}

/// `a op b`, or the message of a type error.
pub(super) fn binary(g: &mut Graph, op: Op, a: &Value, b: &Value) -> Result<Value, String> {
    use Value::*;
    Ok(match (op, a, b) {
        (Op::Add, Scalar(x), Scalar(y)) => Scalar(g.add(*x, *y)),
        (Op::Sub, Scalar(x), Scalar(y)) => Scalar(g.sub(*x, *y)),
        (Op::Mul, Scalar(x), Scalar(y)) => Scalar(g.mul(*x, *y)),
        (Op::Div, Scalar(x), Scalar(y)) => Scalar(g.div(*x, *y)),
        (Op::Add, Vector(x), Vector(y)) => Vector(x.add(g, y)),
        (Op::Sub, Vector(x), Vector(y)) => Vector(x.sub(g, y)),
        (Op::Mul, Scalar(s), Vector(v)) | (Op::Mul, Vector(v), Scalar(s)) => Vector(v.scale(g, *s)),
        (Op::Div, Vector(v), Scalar(s)) => Vector(Vector3(v.0.map(|c| g.div(c, *s)))),
        (Op::Mul, Rotation(r), Rotation(q)) => Rotation(r.compose(g, q)),
        (Op::Mul, Rotation(r), Vector(v)) => Vector(r.apply(g, v)),
        (Op::Mul, Frame(f), Frame(h)) => Frame(f.compose(g, h)),
        (Op::Mul, Frame(f), Vector(v)) => Vector(f.apply_point(g, v)),
        _ => {
            let hint = match (op, a, b) {
                (Op::Mul, Vector(_), Vector(_)) => " (use `dot(a, b)` or `cross(a, b)`)",
                (Op::Mul, Frame(_), Rotation(_)) | (Op::Mul, Rotation(_), Frame(_)) => {
                    " (make both frames: `frame(R, vector(0, 0, 0))`, or take `rotation(F)`)"
                }
                (Op::Add | Op::Sub, Scalar(_), Vector(_))
                | (Op::Add | Op::Sub, Vector(_), Scalar(_)) => {
                    " (build a vector with `vector(x, y, z)`)"
                }
                _ => "",
            };
            return Err(format!(
                "cannot apply `{}` to {} and {}{hint}",
                op.symbol(),
                a.type_name(),
                b.type_name()
            ));
        }
    })
}

/// `-a`
pub(super) fn neg(g: &mut Graph, a: &Value) -> Result<Value, String> {
    match a {
        Value::Scalar(x) => Ok(Value::Scalar(g.neg(*x))),
        Value::Vector(v) => Ok(Value::Vector(v.neg(g))),
        Value::Rotation(_) | Value::Frame(_) => Err(format!(
            "cannot negate a {} (use `inverse(...)` for the inverse)",
            a.type_name()
        )),
        _ => Err(format!("cannot negate a {}", a.type_name())),
    }
}

/// `v.x`, `v.y`, `v.z`
pub(super) fn field(a: &Value, name: &str) -> Result<Value, String> {
    match a {
        Value::Vector(v) => match name {
            "x" => Ok(Value::Scalar(v.x())),
            "y" => Ok(Value::Scalar(v.y())),
            "z" => Ok(Value::Scalar(v.z())),
            _ => Err(format!(
                "a vector has the fields `.x`, `.y` and `.z`, not `.{name}`"
            )),
        },
        Value::Frame(_) if matches!(name, "x" | "y" | "z") => Err(format!(
            "a frame has no field `.{name}`; take `origin(F).{name}` for its position"
        )),
        _ => Err(format!(
            "only vectors have fields (`.x`, `.y`, `.z`); this is a {}",
            a.type_name()
        )),
    }
}
