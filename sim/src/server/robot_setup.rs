//! The robot set-up calls of a program: `set_tcp`, `set_payload`,
//! `set_target_payload` and `zero_ftsensor`, parsed from the program text
//! (the simulator does not interpret URScript in general) and recorded in
//! the controller's state when the program starts ([`RobotSetupState`],
//! in every [`super::CellSnapshot`]).
//!
//! Forms accepted (one call per line, anywhere in the program; numbers
//! finite):
//! - `set_tcp(p[x, y, z, rx, ry, rz])`;
//! - `set_payload(m)`, `set_payload(m, [cx, cy, cz])`;
//! - `set_target_payload(m, [cx, cy, cz])`, optionally followed by the
//!   inertia `[6 numbers]` and a transition time (both ignored);
//! - `zero_ftsensor()`.
//!
//! A call that does not parse, a non-finite number or a negative mass is
//! a runtime error on a real controller; here the program is refused with
//! a message naming the line.

/// The payload a program set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PayloadSet {
    /// Mass, kg.
    pub mass: f64,
    /// Centre of gravity in the flange frame, m.
    pub cog: [f64; 3],
    /// `true` for `set_target_payload`, `false` for `set_payload`.
    pub target_payload: bool,
}

/// What the programs run so far set up on the controller (kept across
/// programs, as on a real controller, until the simulator restarts).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RobotSetupState {
    /// The last payload set (`None`: never set; the controller's
    /// installation default, 0 kg, applies).
    pub payload: Option<PayloadSet>,
    /// The last TCP set, flange frame (m, rotation vector rad).
    pub tcp: Option<[f64; 6]>,
    /// How many times `zero_ftsensor()` ran.
    pub ft_zeroed: u32,
}

/// The calls of one program, in order.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum SetupCall {
    Tcp([f64; 6]),
    Payload(PayloadSet),
    ZeroFtSensor,
}

fn numbers(s: &str, line: &str) -> Result<Vec<f64>, String> {
    s.split(',')
        .map(|x| {
            let x = x.trim();
            x.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("`{line}`: `{x}` is not a finite number"))
        })
        .collect()
}

/// Splits `a, [b, c], [d]` at the commas outside brackets.
fn top_level_args(s: &str) -> Vec<&str> {
    let mut out = Vec::new();
    let mut depth = 0i32;
    let mut start = 0;
    for (i, ch) in s.char_indices() {
        match ch {
            '[' => depth += 1,
            ']' => depth -= 1,
            ',' if depth == 0 => {
                out.push(s.get(start..i).unwrap_or("").trim());
                start = i + 1;
            }
            _ => {}
        }
    }
    out.push(s.get(start..).unwrap_or("").trim());
    out
}

fn bracketed<'a>(s: &'a str, line: &str, prefix: &str) -> Result<&'a str, String> {
    s.strip_prefix(prefix)
        .and_then(|r| r.strip_suffix(']'))
        .ok_or_else(|| format!("`{line}`: expected {prefix}...]"))
}

fn payload(args: &str, line: &str, target: bool) -> Result<PayloadSet, String> {
    let parts = top_level_args(args);
    let mass = numbers(parts.first().copied().unwrap_or(""), line)?;
    let mass = match mass.as_slice() {
        [m] if *m >= 0.0 => *m,
        _ => return Err(format!("`{line}`: the mass must be one number >= 0 kg")),
    };
    let cog = match parts.get(1) {
        None if !target => [0.0; 3],
        None => {
            return Err(format!(
                "`{line}`: set_target_payload needs a centre of gravity"
            ));
        }
        Some(c) => match numbers(bracketed(c, line, "[")?, line)?.as_slice() {
            [x, y, z] => [*x, *y, *z],
            _ => return Err(format!("`{line}`: the centre of gravity needs 3 numbers")),
        },
    };
    if !target && parts.len() > 2 || target && parts.len() > 4 {
        return Err(format!("`{line}`: too many arguments"));
    }
    Ok(PayloadSet {
        mass,
        cog,
        target_payload: target,
    })
}

/// The set-up calls in `text`, in order.
///
/// # Errors
/// A malformed call, naming its line.
pub(crate) fn parse(text: &str) -> Result<Vec<SetupCall>, String> {
    let mut calls = Vec::new();
    for raw in text.lines() {
        let line = raw.split('#').next().unwrap_or("").trim();
        let call = |name: &str| {
            line.strip_prefix(name)
                .map(str::trim_start)
                .and_then(|r| r.strip_prefix('('))
                .and_then(|r| r.strip_suffix(')'))
                .map(str::trim)
        };
        if let Some(args) = call("set_tcp") {
            let v = numbers(bracketed(args, line, "p[")?, line)?;
            let t: [f64; 6] = v
                .try_into()
                .map_err(|_| format!("`{line}`: set_tcp needs a pose of 6 numbers"))?;
            calls.push(SetupCall::Tcp(t));
        } else if let Some(args) = call("set_target_payload") {
            calls.push(SetupCall::Payload(payload(args, line, true)?));
        } else if let Some(args) = call("set_payload") {
            calls.push(SetupCall::Payload(payload(args, line, false)?));
        } else if let Some(args) = call("zero_ftsensor") {
            if !args.is_empty() {
                return Err(format!("`{line}`: zero_ftsensor takes no argument"));
            }
            calls.push(SetupCall::ZeroFtSensor);
        }
    }
    Ok(calls)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn calls_are_parsed_and_bad_ones_named() {
        let text = "def p():\n  set_tcp(p[0.0, 0.0, 0.15, 0.0, 0.0, 1.5707963267948966])\n  \
                    set_target_payload(1.25, [0.0, -0.01, 0.06])\n  set_payload(2, [0, 0, 0.1]) # CB3\n  \
                    zero_ftsensor()\n  set_target_payload(1, [0,0,0], [0,0,0,0,0,0], 0.5)\nend\n";
        let calls = parse(text).unwrap();
        assert_eq!(
            calls,
            vec![
                SetupCall::Tcp([0.0, 0.0, 0.15, 0.0, 0.0, std::f64::consts::FRAC_PI_2]),
                SetupCall::Payload(PayloadSet {
                    mass: 1.25,
                    cog: [0.0, -0.01, 0.06],
                    target_payload: true
                }),
                SetupCall::Payload(PayloadSet {
                    mass: 2.0,
                    cog: [0.0, 0.0, 0.1],
                    target_payload: false
                }),
                SetupCall::ZeroFtSensor,
                SetupCall::Payload(PayloadSet {
                    mass: 1.0,
                    cog: [0.0; 3],
                    target_payload: true
                }),
            ]
        );
        for bad in [
            "set_tcp(p[0, 0, 0.1])",
            "set_tcp([0, 0, 0.1, 0, 0, 0])",
            "set_payload(-1)",
            "set_payload(nan, [0, 0, 0])",
            "set_target_payload(1)",
            "set_target_payload(1, [0, 0])",
            "zero_ftsensor(1)",
        ] {
            let e = parse(bad).unwrap_err();
            assert!(e.contains(bad), "{bad}: {e}");
        }
    }
}
