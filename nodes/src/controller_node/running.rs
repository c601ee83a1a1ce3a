//! The program being run, as the node holds it between the verbs that start it, pause
//! and abort it, and the task that reports its progress ([`super::program`]).

use std::sync::Arc;

use nalgebra::Vector3;
use zenarm_controller::program::Plan;
use zenarm_wire::msg::ProgramStatusMsg;

/// The program being run (or the last one), for its status.
pub(crate) struct Running {
    pub name: String,
    pub plan: Arc<Plan>,
    /// Ideal flange positions of the Cartesian samples (None for joint moves and dwells).
    pub flange: Vec<Option<Vector3<f64>>>,
    pub id: u64,
    pub started_ns: Option<u64>,
    pub max_dev_mm: f64,
    pub aborted: bool,
    pub done: Option<ProgramStatusMsg>,
}
