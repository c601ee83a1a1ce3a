//! The G-code dialect of the B&R robotic project (thesis 5.1.1, table 5.1): lexer and
//! parser. A program is parsed completely before anything is planned; every error says
//! where (line and column, both from 1) and what was expected. Unknown words are errors.
//!
//! The words, their units and their meaning are in `docs/programs.md`.
//!
//! | module | what |
//! |---|---|
//! | this file | [`Program::parse`] |
//! | `ast` | the program's types (words, commands, blocks), its errors, the bounds |
//! | `lex` | one line → words (comments removed, numbers read with their column) |
//! | `parse` | words → a block's commands, under the modal state (motion, plane, spline) |

mod ast;
mod lex;
mod parse;

pub use ast::*;
pub use lex::lex;
use parse::{Modal, parse_block};

impl Program {
    /// Parses a whole program; the first error is returned ([`Program::parse_recovering`]
    /// reports them all).
    ///
    /// # Example
    /// ```
    /// use zenarm_controller::program::gcode::{Command, Program};
    /// let p = Program::parse("G90\nG01 X100 Y300 Z30 A30 B40 C00 SEG=5 F6000\nM30\n").unwrap();
    /// assert_eq!(p.blocks.len(), 3); // G90, the move, the end
    /// let e = Program::parse("G01 X100 R5\n").unwrap_err();
    /// assert_eq!((e.line, e.col), (1, 10));
    /// ```
    pub fn parse(text: &str) -> Result<Self, ProgramError> {
        let r = Self::parse_recovering(text);
        match r.errors.into_iter().next() {
            Some(e) => Err(e),
            None => Ok(r.program),
        }
    }

    /// Parses a whole program the way a compiler does: a line that does not lex or parse
    /// gives its error and is skipped (the modal state stays as it was before it), and the
    /// parse goes on at the next line, so that every syntax error is reported.
    ///
    /// # Example
    /// ```
    /// use zenarm_controller::program::gcode::Program;
    /// let r = Program::parse_recovering("G01 X100 R5\nG01 X100\nG07\n");
    /// assert_eq!(r.errors.iter().map(|e| e.line).collect::<Vec<_>>(), [1, 3]);
    /// assert_eq!(r.program.blocks.len(), 1); // line 2
    /// ```
    pub fn parse_recovering(text: &str) -> Recovered {
        if text.len() > MAX_PROGRAM_BYTES {
            return Recovered {
                program: Self { blocks: Vec::new() },
                errors: vec![err(1, 1, format!("program larger than {} MiB", MAX_PROGRAM_BYTES >> 20))],
            };
        }
        let mut m = Modal { motion: None, plane: Plane::Xy, in_spline: None };
        let mut blocks = Vec::new();
        let mut errors = Vec::new();
        let mut ended = false;
        let mut last_line = 1;
        for (k, raw) in text.split('\n').enumerate() {
            let line = k + 1;
            last_line = line;
            let words = match lex(raw, line) {
                Ok(w) => w,
                Err(e) => {
                    errors.push(e);
                    continue;
                }
            };
            if words.is_empty() || ended {
                continue; // blank, comment-only, or after the program end (still lexed)
            }
            // The modal state is only taken from a block that parsed.
            let mut next = m;
            match parse_block(&words, line, &mut next) {
                Ok(block) => {
                    m = next;
                    if block.commands.contains(&Command::End) {
                        ended = true;
                    }
                    if !block.commands.is_empty() {
                        blocks.push(block);
                    }
                }
                Err(e) => errors.push(e),
            }
        }
        if let Some(l) = m.in_spline {
            errors.push(err(
                l,
                1,
                format!("the spline opened here with G801 is not closed with G802 (program ends at line {last_line})"),
            ));
        }
        errors.sort_by_key(|e| (e.line, e.col));
        Recovered { program: Self { blocks }, errors }
    }
}
