//! What a parsed program is made of — words, commands, blocks — its positioned errors
//! and the bounds of its text.

use std::fmt;

/// A positioned error: line and column (from 1) and what was wrong.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ProgramError {
    /// Line (from 1).
    pub line: usize,
    /// Column (from 1, in characters).
    pub col: usize,
    /// What was expected or what is wrong.
    pub message: String,
}

impl fmt::Display for ProgramError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "line {}, column {}: {}", self.line, self.col, self.message)
    }
}

impl std::error::Error for ProgramError {}

pub(super) fn err(line: usize, col: usize, message: impl Into<String>) -> ProgramError {
    ProgramError { line, col, message: message.into() }
}

/// The longest program accepted (bytes) and the longest line (characters).
pub const MAX_PROGRAM_BYTES: usize = 4 << 20;
/// The longest line accepted (characters).
pub const MAX_LINE_CHARS: usize = 4096;
/// Largest magnitude of a number (a robot program has no business beyond it).
pub const MAX_NUMBER: f64 = 1e7;

/// One word of a block: `X100`, `Q1=45`, `SEG=5`, `BC1`, `D_FULL`.
#[derive(Debug, Clone, PartialEq)]
pub struct Word {
    /// Upper-case name: `X`, `Q1`, `SEG`, `BC1`, `D_FULL`, `G`, `M`, `F`.
    pub name: String,
    /// The number, for words that carry one.
    pub value: Option<f64>,
    /// Column of the word's first character (from 1).
    pub col: usize,
}

/// Which plane G02/G03 arcs lie in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Plane {
    /// G17: the X-Y plane (default).
    #[default]
    Xy,
    /// G18: the Z-X plane.
    Zx,
    /// G19: the Y-Z plane.
    Yz,
}

/// A spline boundary condition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Boundary {
    /// `BC0` or none: natural (second derivative zero).
    Natural,
    /// `BC1 X.. Y.. Z..`: the first derivative (a tangent direction, program frame).
    Tangent([f64; 3]),
}

/// A Cartesian target as written: each coordinate optional (missing ones keep their
/// value). X Y Z in mm, A B C in degrees.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CartWords {
    /// X, Y, Z.
    pub xyz: [Option<f64>; 3],
    /// A, B, C.
    pub abc: [Option<f64>; 3],
}

impl CartWords {
    /// `true` when no coordinate is given.
    pub fn is_empty(&self) -> bool {
        self.xyz.iter().chain(&self.abc).all(Option::is_none)
    }
}

/// What a block does, after the modal state has been applied.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// G00 (rapid) / G01: straight line, orientation by slerp. `seg` from `SEG=`.
    Linear {
        /// G00.
        rapid: bool,
        /// Target.
        to: CartWords,
        /// `SEG=n`: the move is planned as n parts.
        seg: u32,
    },
    /// G00/G01 with Q words, or G100 with Q words: joint-interpolated (synchronised).
    JointMove {
        /// G00/G100.
        rapid: bool,
        /// Q1…Q6 (degrees), missing ones keep their value.
        q: [Option<f64>; 6],
    },
    /// G100/G101 with a Cartesian target: joint-interpolated to the pose's IK solution.
    JointToPose {
        /// G100.
        rapid: bool,
        /// Target.
        to: CartWords,
    },
    /// G02 (clockwise) / G03: arc or helix in the active plane.
    Arc {
        /// G02.
        clockwise: bool,
        /// Plane of the arc.
        plane: Plane,
        /// End point (and orientation at the end).
        to: CartWords,
        /// I J K: centre relative to the start (mm).
        centre: [Option<f64>; 3],
        /// H: total rotation (degrees), for several turns.
        turns_deg: Option<f64>,
    },
    /// G102: arc in any plane, through the via point I J K (program frame, absolute).
    ArcVia {
        /// End point (and orientation at the end).
        to: CartWords,
        /// Via point (mm).
        via: [Option<f64>; 3],
    },
    /// G801: the start of a cubic spline.
    SplineStart {
        /// CE: chord error (mm).
        chord_error_mm: f64,
        /// Start boundary condition.
        boundary: Boundary,
    },
    /// A point of the spline (`G1 X.. Y.. Z..` between G801 and G802).
    SplinePoint {
        /// The point.
        to: CartWords,
    },
    /// G802: the end of the spline.
    SplineEnd {
        /// End boundary condition.
        boundary: Boundary,
    },
    /// G90 (`true`) / G91.
    Absolute(bool),
    /// G17 / G18 / G19.
    SelectPlane(Plane),
    /// G92: program frame origin (mm) and rotation (degrees, A B C) in the base frame.
    Frame {
        /// X Y Z (missing: 0).
        xyz: [f64; 3],
        /// A B C (missing: 0).
        abc: [f64; 3],
    },
    /// D_FULL: the tool frame on the flange: DX DY DZ (mm), PHI THETA PSI (degrees, ZYZ).
    Tool {
        /// DX DY DZ.
        d: [f64; 3],
        /// PHI THETA PSI.
        angles: [f64; 3],
    },
    /// WS_MAIN_DEF: the workspace cuboid (base frame, mm) every TCP position must stay in.
    Workspace {
        /// X1 Y1 Z1.
        a: [f64; 3],
        /// X2 Y2 Z2.
        b: [f64; 3],
    },
    /// F: feed (mm/min), modal.
    Feed(f64),
    /// G04 P: dwell (s).
    Dwell(f64),
    /// M02 / M30: end of program.
    End,
}

/// A parsed block (one line).
#[derive(Debug, Clone, PartialEq)]
pub struct Block {
    /// Line (from 1).
    pub line: usize,
    /// `N` number, if written.
    pub number: Option<u64>,
    /// Column of the block's motion word (or first word), for later errors.
    pub col: usize,
    /// What the block does, in execution order (feed and modes before motion).
    pub commands: Vec<Command>,
}

/// A parsed program.
#[derive(Debug, Clone, PartialEq)]
pub struct Program {
    /// The blocks that do something, in order, up to the program end.
    pub blocks: Vec<Block>,
}

/// A program parsed with recovery: every block that parsed, and an error for every line
/// that did not (those lines are skipped, the rest is parsed under the modal state as it
/// was before them).
#[derive(Debug, Clone, PartialEq)]
pub struct Recovered {
    /// The blocks that parsed.
    pub program: Program,
    /// One error per line that did not parse (and an unclosed spline), in line order.
    pub errors: Vec<ProgramError>,
}
