//! Every bound the wire puts on what a peer may ask, in one place (`docs/reliability.md`
//! lists them with their reasons). A request beyond one is refused before anything is
//! allocated or solved, with a typed error that names the bound:
//! sizes and durations with [`crate::msg::ReplyCode::TooLarge`], values out of range
//! with [`crate::msg::ReplyCode::InvalidValue`].

/// Longest name (client, solver, program, robot), in bytes.
pub const MAX_NAME_BYTES: usize = 64;

/// Largest payload of a command, lease request, set-point, twist or safety message (bytes).
pub const MAX_REQUEST_BYTES: usize = 64 * 1024;

/// Largest program text of `cmd/program` (bytes).
pub const MAX_PROGRAM_BYTES: usize = 1024 * 1024;

/// Largest payload of any message (bytes): a full [`MAX_BATCH`] batch and its reply fit.
pub const MAX_MESSAGE_BYTES: usize = 4 * 1024 * 1024;

/// zenoh's own limit on a defragmented message (bytes), set in every configuration zenarm
/// builds (zenoh's default is 1 GiB, which a peer could make it allocate).
pub const ZENOH_MAX_MESSAGE_BYTES: usize = 8 * 1024 * 1024;

/// Most poses in one batch request.
pub const MAX_BATCH: usize = 10_000;

/// Most joints of a joint vector (a 6-axis arm uses 6; models may have more).
pub const MAX_JOINTS: usize = 16;

/// Largest time budget of one iterative IK solve (ms).
pub const MAX_TIME_BUDGET_MS: f64 = 50.0;

/// Wall time after which a batch stops solving and answers the poses solved so far (ms):
/// the reply is then `partial` and the client asks again from where it ended.
pub const MAX_BATCH_SOLVE_MS: f64 = 500.0;

/// Largest coordinate of a position on the wire (m): no arm reaches further, and a
/// bound keeps every distance and duration derived from a pose finite.
pub const MAX_POSITION_M: f64 = 100.0;

/// Largest (and smallest) joint value on the wire (rad, or m for prismatic joints).
pub const MAX_JOINT_VALUE: f64 = 1000.0;

/// Longest control lease time to live (ms).
pub const MAX_LEASE_TTL_MS: f64 = 5000.0;

/// Shortest control lease time to live (ms): a shorter one would lapse between two
/// heartbeats of any real link.
pub const MIN_LEASE_TTL_MS: f64 = 20.0;

/// Longest hold of the simulated enabling device (`SimIoRequest.hold_ms`, ms): a pendant
/// renews its hold every 150 ms and asks 600; past the hold without a renewal the
/// simulated I/O releases the device itself.
pub const MAX_ENABLING_HOLD_MS: u32 = 5000;

/// Shortest hold of the simulated enabling device (ms).
pub const MIN_ENABLING_HOLD_MS: u32 = 50;

/// How long a hand-over ticket may be redeemed (ms).
pub const HAND_OVER_TICKET_MS: f64 = 10_000.0;

/// Fastest path speed of `move_linear` (mm/s).
pub const MAX_SPEED_MM_S: f64 = 2000.0;

/// Slowest path speed of `move_linear` (mm/s): slower motions are programs of dwells.
pub const MIN_SPEED_MM_S: f64 = 0.1;

/// Smallest `speed_fraction` of `move_joint` (of the joint speeds).
pub const MIN_SPEED_FRACTION: f64 = 0.001;

/// Longest planned motion: a `move_linear` or a program (s).
pub const MAX_MOTION_S: f64 = 600.0;

/// Largest twist of `teleop/twist`: linear (m/s); the controller caps it lower.
pub const MAX_TWIST_M_S: f64 = 10.0;

/// Largest twist of `teleop/twist`: angular (rad/s); the controller caps it lower.
pub const MAX_TWIST_RAD_S: f64 = 10.0;

/// Largest joint velocity of a joint jog on `teleop/twist` (rad/s per joint); the
/// controller caps it lower (each joint's speed limit, the T1 TCP speed).
pub const MAX_JOG_JOINT_RAD_S: f64 = 10.0;

/// Most weights of an IK request (one per joint).
pub const MAX_WEIGHT: f64 = 1e6;

/// Largest IK tolerance a client may ask (position m, orientation rad): a looser answer
/// is not a solution of the pose.
pub const MAX_TOLERANCE: f64 = 1e-3;

/// How many signed command sequence numbers below the highest one are still accepted
/// (concurrent commands of one holder may arrive out of order); each only once.
pub const REPLAY_WINDOW: u64 = 256;
