//! The statements that say how a task is deployed: `sensor`, the
//! bindings and options of `input`, `phase` blocks and monitor actions.
//!
//! ```text
//! sensor ft: force_torque, frame = w_T_sensor;
//! input f_s: vector from ft.force, gravity = tool_mass, bias = 0.2 s, lowpass = 1 Hz;
//! input f_d = 10, range = 0 .. 40, unit = "N";
//! phase approach { v_d = 0; when contact -> settle; }
//! phase settle { after 1 s -> follow; }
//! phase follow { reject_d1 = on after 5 s; when lost for 50 ms -> safe_stop("contact lost"); }
//! monitor too_hard: norm(f_s) > 50 => safe_stop("contact force above 50 N");
//! ```

use proc_macro2::{Delimiter, Spacing, TokenTree};
use syn::Expr;
use syn::ext::IdentExt;

use super::*;

/// Units of a duration, to seconds.
pub(super) const TIME_UNITS: &[(&str, f64)] = &[("s", 1.0), ("ms", 1e-3)];
/// Units of a frequency, to hertz.
pub(super) const FREQUENCY_UNITS: &[(&str, f64)] = &[("Hz", 1.0)];

/// Options of an input bound to a signal (`from`), and of a set-point.
const SIGNAL_OPTIONS: &[&str] = &[
    "scale", "offset", "valid", "bias", "lowpass", "order", "gravity", "com", "unit", "rate",
];
const SETPOINT_OPTIONS: &[&str] = &["range", "unit", "rate"];

fn is_ident(tt: &TokenTree, s: &str) -> bool {
    matches!(tt, TokenTree::Ident(id) if id == s)
}

/// The first top-level token index `k` with `pred(toks, k)`.
fn find(toks: &[TokenTree], pred: impl Fn(&[TokenTree], usize) -> bool) -> Option<usize> {
    (0..toks.len()).find(|&k| pred(toks, k))
}

/// `a b` with `a` a joint punct `x` followed by punct `y` (`->`, `=>`).
fn is_pair(toks: &[TokenTree], k: usize, x: char, y: char) -> bool {
    matches!(&toks[k], TokenTree::Punct(p) if p.as_char() == x && p.spacing() == Spacing::Joint)
        && toks.get(k + 1).is_some_and(|t| is_punct(t, y))
}

fn span_loc(file: FileId, toks: &[TokenTree], fallback: Loc) -> Loc {
    match (toks.first(), toks.last()) {
        (Some(a), Some(b)) => Loc {
            end: tloc(file, b).end,
            ..tloc(file, a)
        },
        _ => fallback,
    }
}

/// A constant with a unit from `units`: `1 s`, `50 ms`, `50ms`, `(T / 2) s`;
/// `what` says what it is for the error.
pub(super) fn quantity(
    file: FileId,
    toks: &[TokenTree],
    eof: Loc,
    units: &[(&str, f64)],
    what: &str,
) -> Result<Quantity, PError> {
    let loc = span_loc(file, toks, eof);
    let example = units
        .iter()
        .map(|(u, _)| format!("`1 {u}`"))
        .collect::<Vec<_>>()
        .join(" or ");
    let unit_of = |u: &str| units.iter().find(|(n, _)| *n == u).map(|(_, s)| *s);
    if let [value @ .., TokenTree::Ident(u)] = toks
        && !value.is_empty()
    {
        let Some(scale) = unit_of(&u.to_string()) else {
            return Err((
                tloc(file, toks.last().unwrap_or(&toks[0])),
                format!("unknown unit `{u}` for {what} (expected {example})"),
            ));
        };
        return Ok(Quantity {
            value: parse_expr(file, value, loc)?,
            scale,
            loc,
        });
    }
    // A literal with its unit as suffix: `50ms`, `1s`.
    if let [TokenTree::Literal(l)] = toks {
        let (digits, suffix) = match syn::Lit::new(l.clone()) {
            syn::Lit::Int(i) => (i.base10_digits().to_owned(), i.suffix().to_owned()),
            syn::Lit::Float(f) => (f.base10_digits().to_owned(), f.suffix().to_owned()),
            _ => (String::new(), String::new()),
        };
        if let Some(scale) = unit_of(&suffix)
            && let Ok(value) = syn::parse_str::<Expr>(&digits)
        {
            return Ok(Quantity { value, scale, loc });
        }
    }
    Err((loc, format!("expected {what} with its unit ({example})")))
}

/// Where a transition leads: a phase's name, `stop` or
/// `safe_stop("cause")`.
fn dest(file: FileId, toks: &[TokenTree], eof: Loc) -> Result<Dest, PError> {
    let loc = span_loc(file, toks, eof);
    let expected = "expected a phase's name, `stop` or `safe_stop(\"cause\")`";
    match toks {
        [TokenTree::Ident(id)] if id == "stop" => Ok(Dest::Stop),
        [TokenTree::Ident(id), TokenTree::Group(g)]
            if id == "safe_stop" && g.delimiter() == Delimiter::Parenthesis =>
        {
            let inner: Vec<TokenTree> = g.stream().into_iter().collect();
            match inner.as_slice() {
                [t @ TokenTree::Literal(l)] => match syn::Lit::new(l.clone()) {
                    syn::Lit::Str(s) if !s.value().trim().is_empty() => Ok(Dest::SafeStop(Str {
                        value: s.value(),
                        loc: tloc(file, t),
                    })),
                    _ => Err((
                        tloc(file, t),
                        "`safe_stop` takes its cause as a non-empty text in quotes".to_owned(),
                    )),
                },
                _ => Err((
                    loc,
                    "`safe_stop` takes its cause as a text in quotes: `safe_stop(\"contact lost\")`"
                        .to_owned(),
                )),
            }
        }
        [t @ TokenTree::Ident(id)] => {
            let name = Name {
                text: id.unraw().to_string(),
                loc: tloc(file, t),
            };
            check_name(&name)?;
            Ok(Dest::Phase(name))
        }
        _ => Err((loc, expected.to_owned())),
    }
}

/// `cond_part -> dest` split at its top-level `->`, or an error at `loc`.
fn arrow_split(
    file: FileId,
    toks: &[TokenTree],
    eof: Loc,
) -> Result<(&[TokenTree], Dest, Loc), PError> {
    let Some(k) = find(toks, |t, k| is_pair(t, k, '-', '>')) else {
        let loc = span_loc(file, toks, eof);
        return Err((
            loc.after(),
            "expected `->` and where the transition leads".to_owned(),
        ));
    };
    let arrow = tloc(file, &toks[k]);
    Ok((
        &toks[..k],
        dest(file, &toks[k + 2..], arrow.after())?,
        arrow,
    ))
}

/// `when monitor [for 50 ms] -> dest`, `after 1 s -> dest`.
fn transition(file: FileId, toks: &[TokenTree], eof: Loc) -> Result<TransitionAst, PError> {
    let loc = tloc(file, &toks[0]);
    let (cond, then, arrow) = arrow_split(file, toks, eof)?;
    let when = if is_ident(&toks[0], "after") {
        WhenAst::After(quantity(
            file,
            &cond[1..],
            arrow,
            TIME_UNITS,
            "a time in the phase",
        )?)
    } else {
        let (name, hold) = monitor_hold(file, &cond[1..], arrow)?;
        WhenAst::Monitor { name, hold }
    };
    Ok(TransitionAst { when, then, loc })
}

/// `monitor [for 50 ms]` after `when`.
fn monitor_hold(
    file: FileId,
    toks: &[TokenTree],
    eof: Loc,
) -> Result<(Name, Option<Quantity>), PError> {
    match toks {
        [t @ TokenTree::Ident(id), rest @ ..] if !is_ident(t, "for") => {
            let name = Name {
                text: id.unraw().to_string(),
                loc: tloc(file, t),
            };
            let hold = match rest {
                [] => None,
                [f, q @ ..] if is_ident(f, "for") => Some(quantity(
                    file,
                    q,
                    tloc(file, f).after(),
                    TIME_UNITS,
                    "how long the monitor must hold",
                )?),
                [other, ..] => {
                    return Err((
                        tloc(file, other),
                        format!(
                            "expected `for` and a time, or `->`, found `{}`",
                            short(other)
                        ),
                    ));
                }
            };
            Ok((name, hold))
        }
        _ => Err((
            span_loc(file, toks, eof),
            "expected a monitor's name after `when`".to_owned(),
        )),
    }
}

/// `name = value` or `name = value after 5 s`.
fn setting(file: FileId, toks: &[TokenTree]) -> Result<SettingAst, PError> {
    let name_tok = &toks[0];
    let TokenTree::Ident(id) = name_tok else {
        return Err((
            tloc(file, name_tok),
            format!(
                "expected a setting (`name = value`), `when monitor -> ..` or `after 1 s -> ..`, found `{}`",
                short(name_tok)
            ),
        ));
    };
    let name = Name {
        text: id.unraw().to_string(),
        loc: tloc(file, name_tok),
    };
    if !toks.get(1).is_some_and(|t| is_punct(t, '=')) {
        let at = toks.get(1).map_or(name.loc.after(), |t| tloc(file, t));
        return Err((
            at,
            format!("expected `=` and a value after `{}`", name.text),
        ));
    }
    let rest = &toks[2..];
    let (value_toks, after) = match find(rest, |t, k| is_ident(&t[k], "after")) {
        Some(k) => (
            &rest[..k],
            Some(quantity(
                file,
                &rest[k + 1..],
                tloc(file, &rest[k]).after(),
                TIME_UNITS,
                "a time in the phase",
            )?),
        ),
        None => (rest, None),
    };
    let value = parse_expr(file, value_toks, tloc(file, &toks[1]).after())?;
    Ok(SettingAst { name, value, after })
}

/// `phase name { item; item; .. }`
pub(super) fn phase_stmt(c: &mut Cur) -> Result<StmtKind, PError> {
    let name = c.decl_name("the phase's name")?;
    let block = match c.peek() {
        Some(TokenTree::Group(g)) if g.delimiter() == Delimiter::Brace => g.clone(),
        _ => {
            return Err((
                c.here(),
                format!(
                    "expected `{{` and the phase's settings and transitions, {}",
                    c.found()
                ),
            ));
        }
    };
    let close = Loc::of(c.file, block.span_close()).unwrap_or(c.end);
    c.i += 1;
    c.finish()?;
    let inner: Vec<TokenTree> = block.stream().into_iter().collect();
    let (mut settings, mut transitions) = (Vec::new(), Vec::new());
    let mut start = 0;
    for k in 0..=inner.len() {
        let semi = k < inner.len() && is_punct(&inner[k], ';');
        if k < inner.len() && !semi {
            continue;
        }
        let item = &inner[start..k];
        start = k + 1;
        if item.is_empty() {
            continue;
        }
        let eof = if semi { tloc(c.file, &inner[k]) } else { close };
        if k == inner.len() {
            return Err((
                span_loc(c.file, item, eof).after(),
                "expected `;` after the phase's last item".to_owned(),
            ));
        }
        if is_ident(&item[0], "when") || is_ident(&item[0], "after") {
            transitions.push(transition(c.file, item, eof)?);
        } else {
            settings.push(setting(c.file, item)?);
        }
    }
    Ok(StmtKind::Phase {
        name,
        settings,
        transitions,
    })
}

/// `sensor name: force_torque`
pub(super) fn sensor_stmt(c: &mut Cur) -> Result<StmtKind, PError> {
    let name = c.decl_name("the sensor's name")?;
    c.expect_punct(':', "and the sensor's kind after its name (`force_torque`)")?;
    let kind = c.ident("the sensor's kind (`force_torque`)")?;
    let mut frame = None;
    if !c.is_empty() {
        c.expect_punct(',', "or `;` after the sensor's kind")?;
        let key = c.ident("`frame = ..` (the sensor's frame in the robot's base)")?;
        if key.text != "frame" {
            return Err((
                key.loc,
                format!(
                    "unknown option `{}` for a sensor (expected `frame`)",
                    key.text
                ),
            ));
        }
        c.expect_punct('=', "after `frame`")?;
        frame = Some(c.expr_until_comma()?);
        c.finish()?;
    }
    Ok(StmtKind::Sensor { name, kind, frame })
}

/// A monitor's `cond [for 50 ms] => dest` split into the condition's
/// tokens and the action (`None` without `=>`).
pub(super) fn monitor_action(
    file: FileId,
    toks: &[TokenTree],
) -> Result<(&[TokenTree], Option<TransitionAst>), PError> {
    let Some(k) = find(toks, |t, k| is_pair(t, k, '=', '>')) else {
        if let Some(f) = find(toks, |t, k| is_ident(&t[k], "for")) {
            return Err((
                tloc(file, &toks[f]),
                "`for` holds a monitor before its action: `cond for 50 ms => target`".to_owned(),
            ));
        }
        return Ok((toks, None));
    };
    let arrow = tloc(file, &toks[k]);
    let then = dest(file, &toks[k + 2..], arrow.after())?;
    let cond = &toks[..k];
    let (cond, hold) = match find(cond, |t, k| is_ident(&t[k], "for")) {
        Some(f) => (
            &cond[..f],
            Some(quantity(
                file,
                &cond[f + 1..],
                tloc(file, &cond[f]).after(),
                TIME_UNITS,
                "how long the monitor must hold",
            )?),
        ),
        None => (cond, None),
    };
    // The monitor's own name is filled in by the caller.
    let name = Name {
        text: String::new(),
        loc: arrow,
    };
    Ok((
        cond,
        Some(TransitionAst {
            when: WhenAst::Monitor { name, hold },
            then,
            loc: arrow,
        }),
    ))
}

/// An input's default, its signal and its options.
pub(super) type InputRest = (Option<Expr>, Option<Str>, Vec<(Name, OptValue)>);

/// What follows an input's name and type: `= default` or `from signal`,
/// then `, key = value` options.
pub(super) fn input_rest(c: &mut Cur) -> Result<InputRest, PError> {
    let (mut default, mut from) = (None, None);
    if c.eat_punct('=') {
        default = Some(c.expr_until_comma()?);
    } else if c.peek().is_some_and(|t| is_ident(t, "from")) {
        let at = c.here();
        c.i += 1;
        let toks = c.until_comma();
        if toks.is_empty() {
            return Err((
                at.after(),
                "expected a signal after `from` (`robot.analog_in(0)`, `ft.force`, `time`)"
                    .to_owned(),
            ));
        }
        from = Some(Str {
            value: toks.iter().map(ToString::to_string).collect(),
            loc: span_loc(c.file, toks, at),
        });
    } else if !c.is_empty() {
        c.expect_punct(',', "or `= default` or `from signal` after the input")?;
    }
    let allowed = if from.is_some() {
        SIGNAL_OPTIONS
    } else {
        SETPOINT_OPTIONS
    };
    let mut opts: Vec<(Name, OptValue)> = Vec::new();
    while let Some(key) = c.option_key()? {
        if !allowed.contains(&key.text.as_str()) {
            let which = if from.is_some() {
                "an input bound to a signal"
            } else if SIGNAL_OPTIONS.contains(&key.text.as_str()) {
                return Err((
                    key.loc,
                    format!(
                        "`{}` conditions a signal: bind the input first (`from robot.analog_in(0)`)",
                        key.text
                    ),
                ));
            } else {
                "a set-point"
            };
            return Err((
                key.loc,
                format!(
                    "unknown option `{}` for {which} (expected one of: {})",
                    key.text,
                    allowed.join(", ")
                ),
            ));
        }
        if opts.iter().any(|(k, _)| k.text == key.text) {
            return Err((key.loc, format!("`{}` given twice", key.text)));
        }
        c.expect_punct('=', &format!("after `{}`", key.text))?;
        let eof = c.here();
        let toks = c.until_comma();
        let value = match key.text.as_str() {
            "bias" => OptValue::Quantity(quantity(
                c.file,
                toks,
                eof,
                TIME_UNITS,
                "the time the bias is averaged over",
            )?),
            "lowpass" => OptValue::Quantity(quantity(
                c.file,
                toks,
                eof,
                FREQUENCY_UNITS,
                "the low-pass cutoff",
            )?),
            "range" | "valid" => {
                let e = parse_expr(c.file, toks, eof)?;
                match e {
                    Expr::Range(syn::ExprRange {
                        start: Some(lo),
                        end: Some(hi),
                        ..
                    }) => OptValue::Range(*lo, *hi),
                    _ => {
                        return Err((
                            span_loc(c.file, toks, eof),
                            format!("`{}` takes a range: `lo .. hi`", key.text),
                        ));
                    }
                }
            }
            "unit" => {
                let e = parse_expr(c.file, toks, eof)?;
                OptValue::Text(lit_str(c.file, &e, eof, "the unit")?)
            }
            _ => OptValue::Expr(parse_expr(c.file, toks, eof)?),
        };
        opts.push((key, value));
    }
    Ok((default, from, opts))
}
