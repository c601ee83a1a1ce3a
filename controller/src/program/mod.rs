//! Motion programs: the G-code dialect of the B&R robotic project (thesis 5.1.1), the
//! path planner and the check that runs before anything moves (`docs/programs.md`).
//!
//! | module | what |
//! |---|---|
//! | [`gcode`] | lexer and parser: words, blocks, positioned errors |
//! | [`path`] | path geometry: lines, arcs, helices, circles through three points, cubic splines |
//! | [`plan`] | interpretation, IK along the path, the check, velocity profiles, set-points |

pub mod gcode;
pub mod path;
pub mod plan;

pub use gcode::{Program, ProgramError, Recovered};
pub use plan::{Context, Limits, LocalIk, PathIk, Plan, Problem, ProblemKind, Reach, check, plan};
