//! The lexer: one line of a program → its words, comments removed; every error with its
//! line and column.

use super::ast::*;

/// Splits one line into words (comments removed). `line` is 1-based.
pub fn lex(text: &str, line: usize) -> Result<Vec<Word>, ProgramError> {
    let chars: Vec<char> = text.chars().collect();
    if chars.len() > MAX_LINE_CHARS {
        return Err(err(line, MAX_LINE_CHARS + 1, format!("line longer than {MAX_LINE_CHARS} characters")));
    }
    let mut words = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let col = i + 1;
        if c == ' ' || c == '\t' || c == '\r' {
            i += 1;
        } else if c == '(' {
            match chars[i + 1..].iter().position(|&x| x == ')') {
                Some(k) => {
                    if chars[i + 1..i + 1 + k].contains(&'(') {
                        return Err(err(line, col, "comments do not nest: `(` inside a comment"));
                    }
                    i += k + 2;
                }
                None => return Err(err(line, col, "comment opened here is not closed with `)`")),
            }
        } else if c == ';' {
            break;
        } else if c == ')' {
            return Err(err(line, col, "`)` without an opening `(`"));
        } else if c.is_ascii_alphabetic() || c == '_' {
            let start = i;
            while i < chars.len() && (chars[i].is_ascii_alphabetic() || chars[i] == '_') {
                i += 1;
            }
            let letters: String = chars[start..i].iter().collect::<String>().to_ascii_uppercase();
            // Digits glued to the letters: an index (Q1=, X1=, BC1) or the number itself (X100).
            let digits_start = i;
            while i < chars.len() && chars[i].is_ascii_digit() {
                i += 1;
            }
            let mut j = i;
            while j < chars.len() && (chars[j] == ' ' || chars[j] == '\t') {
                j += 1;
            }
            let has_eq = j < chars.len() && chars[j] == '=';
            let digits: String = chars[digits_start..i].iter().collect();
            if has_eq {
                // NAME=number or Xn=number.
                let name = format!("{letters}{digits}");
                let (v, next) = number(&chars, j + 1, line, &name)?;
                words.push(Word { name, value: Some(v), col });
                i = next;
            } else if letters.len() == 1 {
                // Address word: the letter and its number (X100, X-1, X.5, G01).
                let (v, next) = number(&chars, digits_start, line, &letters)?;
                words.push(Word { name: letters, value: Some(v), col });
                i = next;
            } else {
                // A keyword (D_FULL, WS_MAIN_DEF) or a flag with an index (BC1).
                words.push(Word { name: format!("{letters}{digits}"), value: None, col });
            }
        } else if c == '%' && words.is_empty() && chars[i + 1..].iter().all(|x| x.is_whitespace()) {
            // Tape marker at the start or end of a file.
            i = chars.len();
        } else {
            return Err(err(line, col, format!("unexpected `{c}`: expected a word such as G01, X100 or Q1=45")));
        }
    }
    Ok(words)
}

/// Reads a number at `chars[from..]` (spaces allowed before it). Returns it and the
/// index after it.
fn number(chars: &[char], from: usize, line: usize, what: &str) -> Result<(f64, usize), ProgramError> {
    let mut i = from;
    while i < chars.len() && (chars[i] == ' ' || chars[i] == '\t') {
        i += 1;
    }
    let start = i;
    if i < chars.len() && (chars[i] == '+' || chars[i] == '-') {
        i += 1;
    }
    let (mut int, mut frac, mut dot) = (0, 0, false);
    while i < chars.len() {
        if chars[i].is_ascii_digit() {
            if dot {
                frac += 1;
            } else {
                int += 1;
            }
        } else if chars[i] == '.' && !dot {
            dot = true;
        } else {
            break;
        }
        i += 1;
    }
    if int + frac == 0 {
        let found = chars.get(start).map_or("the end of the line".to_string(), |c| format!("`{c}`"));
        return Err(err(line, start + 1, format!("expected a number after `{what}`, found {found}")));
    }
    let s: String = chars[start..i].iter().collect();
    let v: f64 = s.parse().map_err(|_| err(line, start + 1, format!("`{s}` is not a number")))?;
    if v.is_nan() || v.abs() > MAX_NUMBER {
        return Err(err(line, start + 1, format!("`{s}` is out of range (|value| ≤ {MAX_NUMBER})")));
    }
    Ok((v, i))
}
