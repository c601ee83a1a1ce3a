//! The parser: the words of one line → the block's commands, under the modal state
//! (motion mode, plane, an open spline); a word in the wrong block says what it is for.

use super::ast::*;

/// Motion modes (modal group 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Motion {
    G0,
    G1,
    G2,
    G3,
    G100,
    G101,
    G102,
}

impl Motion {
    fn name(self) -> &'static str {
        match self {
            Motion::G0 => "G00",
            Motion::G1 => "G01",
            Motion::G2 => "G02",
            Motion::G3 => "G03",
            Motion::G100 => "G100",
            Motion::G101 => "G101",
            Motion::G102 => "G102",
        }
    }
}

const SUPPORTED_G: &str = "G00 G01 G02 G03 G04 G17 G18 G19 G90 G91 G92 G100 G101 G102 G801 G802";

/// The modal state the parser needs to turn words into commands.
#[derive(Debug, Clone, Copy)]
pub(super) struct Modal {
    pub(super) motion: Option<Motion>,
    pub(super) plane: Plane,
    pub(super) in_spline: Option<usize>,
}

/// Words each command takes (besides G/M/N/F).
const CART: [&str; 6] = ["X", "Y", "Z", "A", "B", "C"];

pub(super) fn parse_block(words: &[Word], line: usize, m: &mut Modal) -> Result<Block, ProgramError> {
    // 1. Line number, duplicates.
    let mut number = None;
    let mut rest: Vec<&Word> = Vec::new();
    for (k, w) in words.iter().enumerate() {
        if w.name == "N" {
            if k != 0 {
                return Err(err(line, w.col, "the block number `N` must be the first word of the line"));
            }
            let v = w.value.unwrap_or(-1.0);
            if v < 0.0 || v.fract() != 0.0 {
                return Err(err(line, w.col, "a block number is a whole number ≥ 0 (N10)"));
            }
            number = Some(v as u64);
            continue;
        }
        if w.name != "G" && w.name != "M" {
            if let Some(first) = rest.iter().find(|x| x.name == w.name) {
                return Err(err(
                    line,
                    w.col,
                    format!("`{}` appears twice in this block (first at column {})", w.name, first.col),
                ));
            }
        }
        rest.push(w);
    }
    // 2. G and M codes.
    let mut motion: Option<(Motion, usize)> = None;
    let mut commands = Vec::new();
    let mut spline: Option<(bool, usize)> = None; // (start?, col)
    let mut frame = None;
    let mut dwell = None;
    let mut keyword: Option<&Word> = None;
    let mut end = false;
    for w in &rest {
        match w.name.as_str() {
            "G" => {
                let v = w.value.unwrap_or(-1.0);
                if v.fract() != 0.0 || v < 0.0 {
                    return Err(err(line, w.col, format!("unknown G code G{v}: supported are {SUPPORTED_G}")));
                }
                let mut set_motion = |mo: Motion| {
                    if let Some((prev, c)) = motion {
                        return Err(err(
                            line,
                            w.col,
                            format!(
                                "{} and {} in one block (column {c}): one motion per block",
                                prev.name(),
                                mo.name()
                            ),
                        ));
                    }
                    motion = Some((mo, w.col));
                    Ok(())
                };
                match v as u32 {
                    0 => set_motion(Motion::G0)?,
                    1 => set_motion(Motion::G1)?,
                    2 => set_motion(Motion::G2)?,
                    3 => set_motion(Motion::G3)?,
                    100 => set_motion(Motion::G100)?,
                    101 => set_motion(Motion::G101)?,
                    102 => set_motion(Motion::G102)?,
                    4 => dwell = Some(w.col),
                    17 => commands.push(Command::SelectPlane(Plane::Xy)),
                    18 => commands.push(Command::SelectPlane(Plane::Zx)),
                    19 => commands.push(Command::SelectPlane(Plane::Yz)),
                    90 => commands.push(Command::Absolute(true)),
                    91 => commands.push(Command::Absolute(false)),
                    92 => frame = Some(w.col),
                    801 => spline = Some((true, w.col)),
                    802 => spline = Some((false, w.col)),
                    n => return Err(err(line, w.col, format!("unknown G code G{n}: supported are {SUPPORTED_G}"))),
                }
            }
            "M" => match w.value.map(|v| v as i64) {
                Some(2) | Some(30) if w.value.is_some_and(|v| v.fract() == 0.0) => end = true,
                _ => {
                    return Err(err(
                        line,
                        w.col,
                        format!("unknown M code M{}: supported are M02 and M30 (program end)", w.value.unwrap_or(0.0)),
                    ));
                }
            },
            "D_FULL" | "WS_MAIN_DEF" => {
                if let Some(k) = keyword {
                    return Err(err(
                        line,
                        w.col,
                        format!("{} and {} in one block: one definition per block", k.name, w.name),
                    ));
                }
                keyword = Some(w);
            }
            _ => {}
        }
    }
    for c in &commands {
        if let Command::SelectPlane(p) = c {
            m.plane = *p;
        }
    }
    let operands: Vec<&Word> =
        rest.iter().copied().filter(|w| !matches!(w.name.as_str(), "G" | "M" | "D_FULL" | "WS_MAIN_DEF")).collect();
    let get = |name: &str| operands.iter().find(|w| w.name == name).and_then(|w| w.value);
    let col0 = motion.map(|(_, c)| c).or(keyword.map(|k| k.col)).unwrap_or_else(|| words[0].col);
    // Which words this block may carry; anything else is an error saying what it is for.
    let mut allowed: Vec<&str> = vec!["F"];
    let exclusive = [frame.is_some(), keyword.is_some(), spline.is_some(), dwell.is_some()];
    if exclusive.iter().filter(|x| **x).count() > 1 || (exclusive.iter().any(|x| *x) && motion.is_some()) {
        return Err(err(
            line,
            col0,
            "G92, G04, G801/G802, D_FULL and WS_MAIN_DEF each go in a block of their own, without a motion",
        ));
    }
    if let Some(v) = get("F") {
        if v.is_nan() || v <= 0.0 {
            let c = operands.iter().find(|w| w.name == "F").map_or(col0, |w| w.col);
            return Err(err(line, c, "the feed F must be > 0 (mm/min)"));
        }
        commands.insert(0, Command::Feed(v));
    }
    let cart = |ops: &[&Word]| CartWords {
        xyz: [ops_get(ops, "X"), ops_get(ops, "Y"), ops_get(ops, "Z")],
        abc: [ops_get(ops, "A"), ops_get(ops, "B"), ops_get(ops, "C")],
    };
    if frame.is_some() {
        allowed.extend(CART);
        check_words(&operands, &allowed, line, "G92 (program frame: X Y Z A B C)")?;
        let w = cart(&operands);
        commands.push(Command::Frame { xyz: w.xyz.map(|v| v.unwrap_or(0.0)), abc: w.abc.map(|v| v.unwrap_or(0.0)) });
    } else if let Some(c) = dwell {
        allowed.push("P");
        check_words(&operands, &allowed, line, "G04 (dwell: P seconds)")?;
        match get("P") {
            Some(p) if (0.0..=3600.0).contains(&p) => commands.push(Command::Dwell(p)),
            _ => return Err(err(line, c, "G04 needs P, the dwell in seconds (0 to 3600)")),
        }
    } else if let Some(k) = keyword {
        if k.name == "D_FULL" {
            allowed.extend(["DX", "DY", "DZ", "PHI", "THETA", "PSI"]);
            check_words(&operands, &allowed, line, "D_FULL (tool: DX DY DZ PHI THETA PSI)")?;
            let g = |n: &str| get(n).unwrap_or(0.0);
            commands.push(Command::Tool { d: [g("DX"), g("DY"), g("DZ")], angles: [g("PHI"), g("THETA"), g("PSI")] });
        } else {
            allowed.extend(["X1", "Y1", "Z1", "X2", "Y2", "Z2"]);
            check_words(&operands, &allowed, line, "WS_MAIN_DEF (workspace: X1 Y1 Z1 X2 Y2 Z2)")?;
            let mut a = [0.0; 3];
            let mut b = [0.0; 3];
            for (i, axis) in ["X", "Y", "Z"].iter().enumerate() {
                match (get(&format!("{axis}1")), get(&format!("{axis}2"))) {
                    (Some(x), Some(y)) => {
                        a[i] = x.min(y);
                        b[i] = x.max(y);
                    }
                    _ => return Err(err(line, k.col, format!("WS_MAIN_DEF needs {axis}1 and {axis}2"))),
                }
                if b[i] - a[i] <= 0.0 {
                    return Err(err(line, k.col, format!("WS_MAIN_DEF: {axis}1 and {axis}2 must differ")));
                }
            }
            commands.push(Command::Workspace { a, b });
        }
    } else if let Some((start, c)) = spline {
        allowed.extend(["X", "Y", "Z", "BC0", "BC1"]);
        if start {
            allowed.push("CE");
        }
        let what = if start { "G801 (spline start: CE BC1 X Y Z)" } else { "G802 (spline end: BC1 X Y Z)" };
        check_words(&operands, &allowed, line, what)?;
        let bc1 = operands.iter().any(|w| w.name == "BC1");
        let has_xyz = ["X", "Y", "Z"].iter().any(|n| get(n).is_some());
        if operands.iter().any(|w| w.name == "BC0") && (bc1 || has_xyz) {
            return Err(err(line, c, "BC0 (natural end) takes no X Y Z and excludes BC1"));
        }
        if has_xyz && !bc1 {
            return Err(err(line, c, "X Y Z in a spline start or end give the tangent: write BC1 before them"));
        }
        let boundary = if bc1 {
            let t = [get("X").unwrap_or(0.0), get("Y").unwrap_or(0.0), get("Z").unwrap_or(0.0)];
            if t.iter().map(|v| v * v).sum::<f64>().sqrt() < 1e-9 {
                return Err(err(line, c, "BC1 needs a non-zero tangent X Y Z"));
            }
            Boundary::Tangent(t)
        } else {
            Boundary::Natural
        };
        if start {
            if let Some(l) = m.in_spline {
                return Err(err(
                    line,
                    c,
                    format!("G801 inside the spline opened at line {l}: close it with G802 first"),
                ));
            }
            let ce = match get("CE") {
                Some(v) if v > 0.0 && v <= 100.0 => v,
                Some(_) => {
                    let cc = operands.iter().find(|w| w.name == "CE").map_or(c, |w| w.col);
                    return Err(err(line, cc, "CE (chord error, mm) must be in (0, 100]"));
                }
                None => 0.01,
            };
            m.in_spline = Some(line);
            commands.push(Command::SplineStart { chord_error_mm: ce, boundary });
        } else {
            if m.in_spline.is_none() {
                return Err(err(line, c, "G802 without a spline: open one with G801"));
            }
            m.in_spline = None;
            commands.push(Command::SplineEnd { boundary });
        }
    } else {
        // Motion (explicit or modal).
        let has_operands = operands.iter().any(|w| w.name != "F");
        let mo = match motion {
            Some((mo, _)) => Some(mo),
            None if has_operands => match m.motion {
                Some(mo) => Some(mo),
                None => {
                    let w = operands.iter().find(|w| w.name != "F").map_or(col0, |w| w.col);
                    return Err(err(
                        line,
                        w,
                        "coordinates without a motion: start the block with G00, G01, G02, G03, G100, G101 or G102",
                    ));
                }
            },
            None => None,
        };
        if let Some(mo) = mo {
            m.motion = Some(mo);
            let qs = ["Q1", "Q2", "Q3", "Q4", "Q5", "Q6"];
            let has_q = operands.iter().any(|w| qs.contains(&w.name.as_str()));
            if let Some(l) = m.in_spline {
                if mo != Motion::G1 {
                    return Err(err(line, col0, format!("only G01 points go inside the spline opened at line {l}")));
                }
                allowed.extend(["X", "Y", "Z"]);
                check_words(&operands, &allowed, line, "a spline point (G01 X Y Z)")?;
                let to = cart(&operands);
                commands.push(Command::SplinePoint { to });
            } else if has_q {
                if !matches!(mo, Motion::G0 | Motion::G1 | Motion::G100) {
                    return Err(err(line, col0, format!("Q1…Q6 go with G00, G01 or G100, not {}", mo.name())));
                }
                allowed.extend(qs);
                check_words(&operands, &allowed, line, "a joint move (Q1=… Q6=, degrees)")?;
                let q = std::array::from_fn(|i| get(qs[i]));
                commands.push(Command::JointMove { rapid: mo != Motion::G1, q });
            } else {
                match mo {
                    Motion::G0 | Motion::G1 => {
                        allowed.extend(CART);
                        allowed.push("SEG");
                        check_words(
                            &operands,
                            &allowed,
                            line,
                            &format!("{} (X Y Z A B C SEG=, or Q1=…Q6=)", mo.name()),
                        )?;
                        let seg = match get("SEG") {
                            None => 1,
                            Some(s) if s.fract() == 0.0 && (1.0..=1000.0).contains(&s) => s as u32,
                            Some(_) => {
                                let c = operands.iter().find(|w| w.name == "SEG").map_or(col0, |w| w.col);
                                return Err(err(line, c, "SEG= is a whole number of parts, 1 to 1000"));
                            }
                        };
                        commands.push(Command::Linear { rapid: mo == Motion::G0, to: cart(&operands), seg });
                    }
                    Motion::G100 | Motion::G101 => {
                        allowed.extend(CART);
                        check_words(&operands, &allowed, line, &format!("{} (X Y Z A B C, or Q1=…Q6=)", mo.name()))?;
                        commands.push(Command::JointToPose { rapid: mo == Motion::G100, to: cart(&operands) });
                    }
                    Motion::G2 | Motion::G3 => {
                        allowed.extend(CART);
                        allowed.extend(["I", "J", "K", "H"]);
                        check_words(&operands, &allowed, line, &format!("{} (X Y Z A B C I J K H)", mo.name()))?;
                        let centre = [get("I"), get("J"), get("K")];
                        let (u, v) = match m.plane {
                            Plane::Xy => (0, 1),
                            Plane::Zx => (2, 0),
                            Plane::Yz => (1, 2),
                        };
                        if centre[u].is_none() && centre[v].is_none() {
                            let names = ["I", "J", "K"];
                            return Err(err(
                                line,
                                col0,
                                format!(
                                    "{} needs the centre: {} and/or {} (relative to the start)",
                                    mo.name(),
                                    names[u],
                                    names[v]
                                ),
                            ));
                        }
                        let normal = 3 - u - v;
                        if centre[normal].is_some() {
                            let names = ["I", "J", "K"];
                            let c = operands.iter().find(|w| w.name == names[normal]).map_or(col0, |w| w.col);
                            return Err(err(
                                line,
                                c,
                                format!(
                                    "{} is normal to the arc's plane: select another plane (G17/G18/G19)",
                                    names[normal]
                                ),
                            ));
                        }
                        let turns_deg = get("H");
                        if let Some(h) = turns_deg {
                            let c = operands.iter().find(|w| w.name == "H").map_or(col0, |w| w.col);
                            if h <= 0.0 {
                                return Err(err(
                                    line,
                                    c,
                                    "H is the total rotation in degrees, > 0 (the direction is G02/G03)",
                                ));
                            }
                            let to = cart(&operands);
                            if to.xyz[u].is_some() || to.xyz[v].is_some() {
                                return Err(err(
                                    line,
                                    c,
                                    "give either the end point in the plane or the rotation H, not both",
                                ));
                            }
                        }
                        commands.push(Command::Arc {
                            clockwise: mo == Motion::G2,
                            plane: m.plane,
                            to: cart(&operands),
                            centre,
                            turns_deg,
                        });
                    }
                    Motion::G102 => {
                        allowed.extend(CART);
                        allowed.extend(["I", "J", "K"]);
                        check_words(&operands, &allowed, line, "G102 (X Y Z A B C, via point I J K)")?;
                        let via = [get("I"), get("J"), get("K")];
                        if via.iter().all(Option::is_none) {
                            return Err(err(line, col0, "G102 needs the via point I J K (program frame)"));
                        }
                        commands.push(Command::ArcVia { to: cart(&operands), via });
                    }
                }
            }
        } else {
            check_words(&operands, &allowed, line, "this block")?;
        }
    }
    if end {
        if let Some(l) = m.in_spline {
            return Err(err(
                line,
                col0,
                format!("program end inside the spline opened at line {l}: close it with G802"),
            ));
        }
        commands.push(Command::End);
    }
    Ok(Block { line, number, col: col0, commands })
}

fn ops_get(ops: &[&Word], name: &str) -> Option<f64> {
    ops.iter().find(|w| w.name == name).and_then(|w| w.value)
}

/// What each word is for, for the error of a word in the wrong block.
fn purpose(name: &str) -> Option<&'static str> {
    Some(match name {
        "X" | "Y" | "Z" => "a coordinate (mm)",
        "A" | "B" | "C" => "an orientation angle (degrees)",
        "I" | "J" | "K" => "the centre of G02/G03 or the via point of G102",
        "H" => "the rotation of a G02/G03 helix",
        "SEG" => "the segmentation of G00/G01",
        "Q1" | "Q2" | "Q3" | "Q4" | "Q5" | "Q6" => "a joint angle of G00/G01/G100",
        "CE" => "the chord error of G801",
        "BC0" | "BC1" => "a spline boundary condition of G801/G802",
        "DX" | "DY" | "DZ" | "PHI" | "THETA" | "PSI" => "the tool of D_FULL",
        "X1" | "Y1" | "Z1" | "X2" | "Y2" | "Z2" => "the workspace of WS_MAIN_DEF",
        "P" => "the dwell time of G04",
        "F" => "the feed",
        _ => return None,
    })
}

fn check_words(ops: &[&Word], allowed: &[&str], line: usize, what: &str) -> Result<(), ProgramError> {
    for w in ops {
        if !allowed.contains(&w.name.as_str()) {
            let shown = match w.value {
                Some(v) if w.name.len() == 1 => format!("{}{}", w.name, v),
                Some(v) => format!("{}={}", w.name, v),
                None => w.name.clone(),
            };
            let msg = match purpose(&w.name) {
                Some(p) => format!("`{shown}` ({p}) has no place in {what}"),
                None => format!("unknown word `{shown}` (expected words of {what})"),
            };
            return Err(err(line, w.col, msg));
        }
        let needs_value = !matches!(w.name.as_str(), "BC0" | "BC1");
        if needs_value && w.value.is_none() {
            return Err(err(line, w.col, format!("`{}` needs a value (`{}=…`)", w.name, w.name)));
        }
        if !needs_value && w.value.is_some() {
            return Err(err(line, w.col, format!("`{}` takes no value", w.name)));
        }
    }
    Ok(())
}
