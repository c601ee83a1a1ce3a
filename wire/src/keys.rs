//! Key expressions. Everything of one robot lives under `zenarm/<robot>/`.
//!
//! | key | kind | what |
//! |---|---|---|
//! | `zenarm/<robot>/state` | publication | controller state (`StateMsg`) |
//! | `zenarm/<robot>/cmd/<verb>` | queryable | commands, answered ok or a typed error |
//! | `zenarm/<robot>/stream/joints` | publication by the control holder | joint set-points |
//! | `zenarm/<robot>/stream/pose` | publication by the control holder | Cartesian set-points |
//! | `zenarm/<robot>/io/safety` | publication by the safety I/O | safety inputs (and their heartbeat) |
//! | `zenarm/<robot>/io/sim` | queryable of the simulated safety I/O | change its inputs |
//! | `zenarm/<robot>/kin/<solver>/fk` | queryable | forward kinematics |
//! | `zenarm/<robot>/kin/<solver>/ik` | queryable | inverse kinematics, all solutions |
//! | `zenarm/<robot>/kin/<solver>/ik_batch` | queryable | many poses in one request |
//! | `zenarm/<robot>/bridge/udp/<port>/status` | publication | the counters of the legacy UDP bridge on `port` |
//! | `zenarm/<robot>/alive/<node>` | liveliness token | who is up |
//!
//! Ask every solver at once with `zenarm/<robot>/kin/*/ik`.

/// The root of all keys.
pub const ROOT: &str = "zenarm";

/// Checks a robot, solver or node name: non-empty ASCII letters, digits, `-`, `_`
/// (so it is one key-expression chunk without wildcards).
///
/// # Example
/// ```
/// use zenarm_wire::keys::valid_name;
/// assert!(valid_name("rx60"));
/// assert!(!valid_name("a/b") && !valid_name("*") && !valid_name(""));
/// ```
pub fn valid_name(s: &str) -> bool {
    !s.is_empty() && s.len() <= 64 && s.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
}

/// The kinematics queryables a solver serves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KinService {
    /// Forward kinematics.
    Fk,
    /// Inverse kinematics of one pose.
    Ik,
    /// Inverse kinematics of many poses.
    IkBatch,
}

impl KinService {
    fn chunk(self) -> &'static str {
        match self {
            KinService::Fk => "fk",
            KinService::Ik => "ik",
            KinService::IkBatch => "ik_batch",
        }
    }
}

/// `zenarm/<robot>/kin/<solver>/<service>`; `solver = "*"` addresses every solver.
///
/// # Example
/// ```
/// use zenarm_wire::keys::{kin, KinService};
/// assert_eq!(kin("rx60", "analytic", KinService::Ik), "zenarm/rx60/kin/analytic/ik");
/// assert_eq!(kin("rx60", "*", KinService::Fk), "zenarm/rx60/kin/*/fk");
/// ```
pub fn kin(robot: &str, solver: &str, service: KinService) -> String {
    format!("{ROOT}/{robot}/kin/{solver}/{}", service.chunk())
}

/// The solver name in a kinematics key (`zenarm/<robot>/kin/<solver>/…`).
///
/// # Example
/// ```
/// use zenarm_wire::keys::solver_of;
/// assert_eq!(solver_of("zenarm/rx60/kin/jacobian/ik"), Some("jacobian"));
/// assert_eq!(solver_of("zenarm/rx60/state"), None);
/// ```
pub fn solver_of(key: &str) -> Option<&str> {
    let mut it = key.split('/');
    match (it.next(), it.next(), it.next(), it.next()) {
        (Some(ROOT), Some(_), Some("kin"), Some(s)) => Some(s),
        _ => None,
    }
}

/// `zenarm/<robot>/state`.
pub fn state(robot: &str) -> String {
    format!("{ROOT}/{robot}/state")
}

/// `zenarm/<robot>/cmd/<verb>`.
pub fn cmd(robot: &str, verb: &str) -> String {
    format!("{ROOT}/{robot}/cmd/{verb}")
}

/// `zenarm/<robot>/io/safety`: the safety inputs.
pub fn io_safety(robot: &str) -> String {
    format!("{ROOT}/{robot}/io/safety")
}

/// `zenarm/<robot>/io/sim`: the simulated safety I/O's inputs (a queryable).
pub fn io_sim(robot: &str) -> String {
    format!("{ROOT}/{robot}/io/sim")
}

/// `zenarm/<robot>/stream/joints`.
pub fn stream_joints(robot: &str) -> String {
    format!("{ROOT}/{robot}/stream/joints")
}

/// `zenarm/<robot>/stream/pose`.
pub fn stream_pose(robot: &str) -> String {
    format!("{ROOT}/{robot}/stream/pose")
}

/// `zenarm/<robot>/teleop/twist`: Cartesian velocities for jogging and teleoperation.
pub fn teleop_twist(robot: &str) -> String {
    format!("{ROOT}/{robot}/teleop/twist")
}

/// `zenarm/<robot>/events`: every command the controller answered.
pub fn events(robot: &str) -> String {
    format!("{ROOT}/{robot}/events")
}

/// `zenarm/<robot>/program`: the status of the running program.
pub fn program(robot: &str) -> String {
    format!("{ROOT}/{robot}/program")
}

/// `zenarm/<robot>/bridge/udp/<port>/status`: the counters of the legacy UDP bridge that
/// listens on `port` (one key per bridge, so that two bridges of one robot are told apart).
pub fn bridge_status(robot: &str, port: u16) -> String {
    format!("{ROOT}/{robot}/bridge/udp/{port}/status")
}

/// `zenarm/<robot>/bridge/udp/*/status`: every legacy bridge's counters.
pub fn bridge_status_all(robot: &str) -> String {
    format!("{ROOT}/{robot}/bridge/udp/*/status")
}

/// The liveliness name of the legacy UDP bridge listening on `port` (`bridge-udp-<port>`).
pub fn bridge_node(port: u16) -> String {
    format!("bridge-udp-{port}")
}

/// `zenarm/<robot>/alive/<node>`.
pub fn alive(robot: &str, node: &str) -> String {
    format!("{ROOT}/{robot}/alive/{node}")
}

/// `zenarm/<robot>/alive/**`: every node's liveliness token (a kinematics replica's has
/// two chunks, `kin-<solver>/<instance>`).
pub fn alive_all(robot: &str) -> String {
    format!("{ROOT}/{robot}/alive/**")
}

/// `zenarm/<robot>/kin/<solver>/ik_batch/<instance>`: one replica's own batch IK, so that a
/// request can be sent to a replica chosen by name (and to another when it does not answer).
///
/// # Example
/// ```
/// use zenarm_wire::keys::kin_replica;
/// assert_eq!(kin_replica("rx60", "analytic", "a"), "zenarm/rx60/kin/analytic/ik_batch/a");
/// ```
pub fn kin_replica(robot: &str, solver: &str, instance: &str) -> String {
    format!("{}/{instance}", kin(robot, solver, KinService::IkBatch))
}

/// `zenarm/<robot>/alive/kin-<solver>/<instance>`: a kinematics replica's liveliness token.
pub fn kin_alive(robot: &str, solver: &str, instance: &str) -> String {
    alive(robot, &format!("kin-{solver}/{instance}"))
}

/// The solver and instance of a kinematics replica's liveliness token.
///
/// # Example
/// ```
/// use zenarm_wire::keys::replica_of;
/// assert_eq!(replica_of("zenarm/rx60/alive/kin-analytic/a"), Some(("analytic", "a")));
/// assert_eq!(replica_of("zenarm/rx60/alive/controller"), None);
/// ```
pub fn replica_of(key: &str) -> Option<(&str, &str)> {
    let mut it = key.split('/');
    match (it.next(), it.next(), it.next(), it.next(), it.next(), it.next()) {
        (Some(ROOT), Some(_), Some("alive"), Some(kin), Some(instance), None) => {
            kin.strip_prefix("kin-").filter(|s| !s.is_empty()).map(|s| (s, instance))
        }
        _ => None,
    }
}
