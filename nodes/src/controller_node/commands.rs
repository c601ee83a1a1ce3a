//! The verbs: `cmd/lease` and every `cmd/<verb>` (decoded once by the wire), routed to the
//! control thread in the order they came, to the node itself (`select_solver`), to a line
//! ([`super::linear`]) or a program ([`super::program`]). What takes longer than a cycle
//! (planning a line or a program, waiting for the core's answer) runs in a task of its own,
//! so the dispatcher never waits. The context they act on is [`super::context`]; the
//! streams are [`super::streams`].

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Instant;

use zenarm_controller::group::GroupState;
use zenarm_controller::program::Reach;
use zenarm_controller::safety::Mode;
use zenarm_wire::codec::decode;
use zenarm_wire::keys;
use zenarm_wire::msg::*;
use zenoh::query::Query;

use super::context::{CONTROL_ANSWER, Node, RESET_ANSWER, payload_of, reply, tag_of};
use super::control_loop::Cmd;
use super::inbox::Arrived;
use super::lease::Refuse;
use super::pipeline::{batch_request, start_path};
use super::{linear, program};

/// Where a decoded verb goes: the control thread, the node itself, or a refusal.
#[derive(Debug, PartialEq)]
pub(crate) enum Routed {
    /// A command for the core, in order, on the control thread.
    Core(Cmd),
    /// The solver of the next motion (the node's own state).
    SelectSolver(String),
    /// A line planned by the node, then streamed through the remote-IK pipeline.
    MoveLinear {
        /// Target flange pose, base frame.
        pose: PoseMsg,
        /// Path speed (mm/s), bounded by the wire.
        speed_mm_s: f64,
    },
    /// Refused before it reaches anything.
    Refused(CommandReply),
}

/// What `select_solver` says about `solver`: for `analytic`, the closed-form family
/// detected (`closed form: spherical wrist`, `… three parallel axes`), or why the arm has
/// none (then it is refused: the remote pipeline would get no answers).
pub(crate) fn solver_family(
    closed_form: &Result<&'static str, String>,
    solver: &str,
) -> Result<Option<String>, String> {
    if solver != "analytic" {
        return Ok(None);
    }
    match closed_form {
        Ok(f) => Ok(Some(format!("closed form: {f}"))),
        Err(e) => Err(format!("{e}; select `jacobian`")),
    }
}

/// The default `move_joint` speed fraction when the request names none.
pub(crate) const DEFAULT_SPEED_FRACTION: f64 = 0.5;

/// Routes a typed verb (decoded once by the wire, bounds checked there) to who carries it
/// out. Pure, so the mapping is unit-tested without zenoh.
pub(crate) fn route(c: Command) -> Routed {
    Routed::Core(match c {
        Command::SelectSolver { solver } => return Routed::SelectSolver(solver),
        Command::MoveLinear { pose, speed_mm_s } => return Routed::MoveLinear { pose, speed_mm_s },
        Command::Power { on } => Cmd::Power(on),
        Command::Home => Cmd::Home,
        Command::Reset => Cmd::Reset,
        Command::Mode { mode } => Cmd::Mode(match mode {
            ModeMsg::T1 => Mode::T1,
            ModeMsg::Auto => Mode::Auto,
        }),
        Command::MoveJoint { target, speed_fraction } => match <[f64; 6]>::try_from(target.as_slice()) {
            Ok(t) => Cmd::MoveJoint(t, speed_fraction.unwrap_or(DEFAULT_SPEED_FRACTION)),
            Err(_) => {
                return Routed::Refused(CommandReply::err(
                    ReplyCode::InvalidValue,
                    format!("`target` needs 6 joint values, got {}", target.len()),
                ));
            }
        },
        Command::Stop => Cmd::Stop,
        Command::Pause => Cmd::Feed(0.0),
        Command::Resume => Cmd::Feed(1.0),
        Command::Abort => Cmd::Abort,
        other => {
            return Routed::Refused(CommandReply::err(
                ReplyCode::UnknownVerb,
                format!("no command `{}`", other.verb()),
            ));
        }
    })
}

fn refusal(e: &Refuse) -> CommandReply {
    let (code, words) = e.reply();
    CommandReply::err(code, words)
}

impl Node {
    /// `cmd/lease`.
    pub async fn lease(self: &Arc<Self>, a: Arrived<Query>) {
        let q = a.item;
        let key = q.key_expr().as_str().to_string();
        let bytes = payload_of(&q);
        let tag = tag_of(&q);
        let r = match decode::<LeaseRequest>(&bytes) {
            Err(e) => Err(CommandReply::of_decode(&e)),
            Ok(r) => {
                let signed = (key.as_str(), &bytes[..], tag.as_deref());
                let (id, seq) = (r.lease.as_deref().unwrap_or_default(), r.seq.unwrap_or_default());
                match self.lease.lock() {
                    Err(_) => Err(CommandReply::err(ReplyCode::Internal, "lease lock")),
                    Ok(mut l) => match r.action {
                        LeaseAction::Acquire => {
                            l.acquire(r.client.as_deref().unwrap_or_default(), r.ttl_ms, r.ticket.as_deref(), a.at_ns)
                        }
                        LeaseAction::Heartbeat => l.heartbeat(id, seq, r.ttl_ms, signed, a.at_ns),
                        LeaseAction::Release => l.release(id, seq, signed, a.at_ns),
                        LeaseAction::HandOver => l.hand_over(id, seq, signed, a.at_ns),
                    }
                    .map_err(|e| refusal(&e)),
                }
                .map(|reply| (r.action, reply))
            }
        };
        match r {
            Ok((action, m)) => {
                reply(&q, &m).await;
                if action != LeaseAction::Heartbeat {
                    self.event(&format!("lease/{}", action.as_str()), true, None, Some(m.holder.clone())).await;
                }
            }
            Err(e) => self.answer("lease", &q, &e).await,
        }
    }

    /// `cmd/<verb>`.
    pub async fn command(self: &Arc<Self>, a: Arrived<Query>) {
        let q = a.item;
        let key = q.key_expr().as_str().to_string();
        let verb: String = key.rsplit('/').next().unwrap_or("").chars().take(64).collect();
        let bytes = payload_of(&q);
        let tag = tag_of(&q);
        if verb == "program" {
            return self.program(q, &key, &bytes, tag.as_deref(), a.at_ns).await;
        }
        let req = match CommandRequest::decode(&verb, &bytes) {
            Ok(r) => r,
            Err(CommandDecodeError::UnknownVerb(v)) => {
                return self
                    .answer(&verb, &q, &CommandReply::err(ReplyCode::UnknownVerb, format!("no command `{v}`")))
                    .await;
            }
            Err(CommandDecodeError::Decode(e)) => return self.answer(&verb, &q, &CommandReply::of_decode(&e)).await,
            Err(e) => return self.answer(&verb, &q, &CommandReply::err(ReplyCode::Malformed, e.to_string())).await,
        };
        // Everything but `stop` needs the holder's signed lease.
        if req.command != Command::Stop {
            let auth = match self.lease.lock() {
                Ok(mut l) => l.authorize(req.lease.as_deref(), req.seq, (&key, &bytes, tag.as_deref()), a.at_ns),
                Err(_) => Err(Refuse::NoLease),
            };
            if let Err(e) = auth {
                return self.answer(&verb, &q, &refusal(&e)).await;
            }
        }
        let cmd = match route(req.command) {
            Routed::SelectSolver(solver) => {
                let moving = self.shared.snapshot().map(|s| s.group) == Some(GroupState::Moving);
                let r = if moving {
                    CommandReply::err(ReplyCode::Refused, "switch solvers between motions, not during one")
                } else {
                    match solver_family(&self.closed_form, &solver) {
                        Ok(family) => {
                            if let Ok(mut g) = self.solver.lock() {
                                *g = solver;
                            }
                            CommandReply { message: family, ..CommandReply::ok() }
                        }
                        Err(why) => CommandReply::err(ReplyCode::Refused, why),
                    }
                };
                return self.answer(&verb, &q, &r).await;
            }
            Routed::MoveLinear { pose, speed_mm_s } => {
                if self.planning.swap(true, Ordering::AcqRel) {
                    let r = CommandReply::err(ReplyCode::Refused, "a program or a line is being planned");
                    return self.answer(&verb, &q, &r).await;
                }
                let node = self.clone();
                tokio::spawn(async move {
                    let r = node.start_linear(pose, speed_mm_s, a.at_ns).await;
                    node.planning.store(false, Ordering::Release);
                    node.answer("move_linear", &q, &r).await;
                });
                return;
            }
            Routed::Refused(r) => return self.answer(&verb, &q, &r).await,
            Routed::Core(cmd) => cmd,
        };
        if cmd == Cmd::Stop {
            // Stops are served by the inbox's callback (`inbox::serve_stop`); one that came
            // this way is served the same way.
            let r = super::inbox::stop_reply(&self.shared, a.at_ns);
            return self.answer(&verb, &q, &r).await;
        }
        let abort = cmd == Cmd::Abort;
        let wait = if cmd == Cmd::Reset { RESET_ANSWER } else { CONTROL_ANSWER };
        // Sent now, in order; answered when the control thread has taken it.
        let Some(rx) = self.send(cmd, a.at_ns) else {
            self.counters.busy.fetch_add(1, Ordering::Relaxed);
            let r = CommandReply::err(ReplyCode::Busy, "the control thread has too many commands queued: ask again");
            return self.answer(&verb, &q, &r).await;
        };
        let node = self.clone();
        tokio::spawn(async move {
            let r = match Node::answer_within(rx, wait).await {
                Ok(()) => {
                    if abort {
                        program::note_abort(&node);
                    }
                    CommandReply::ok()
                }
                Err(e) => CommandReply::err(e.code, e.message),
            };
            node.answer(&verb, &q, &r).await;
        });
    }

    /// `cmd/program`: a check (anyone) or a check and a run (the holder).
    async fn program(self: &Arc<Self>, q: Query, key: &str, bytes: &[u8], tag: Option<&[u8]>, at_ns: u64) {
        let req = match decode::<ProgramRequest>(bytes) {
            Ok(r) => r,
            Err(e) => {
                let r = ProgramReply::err(ReplyCode::of(&e), e.to_string());
                reply(&q, &r).await;
                return self.event("program", false, r.code, r.message).await;
            }
        };
        // The holder's requests (signed) plan in the motion slot; an unsigned check in a
        // slot of its own, so that nobody's checks can keep the holder from moving.
        let signed = req.lease.is_some();
        if !req.check_only || signed {
            let auth = match self.lease.lock() {
                Ok(mut l) => l.authorize(req.lease.as_deref(), req.seq, (key, bytes, tag), at_ns),
                Err(_) => Err(Refuse::NoLease),
            };
            if let Err(e) = auth {
                let (code, words) = e.reply();
                let r = ProgramReply::err(code, words);
                reply(&q, &r).await;
                return self.event("program", false, r.code, r.message).await;
            }
        }
        let slot = if signed { &self.planning } else { &self.checking };
        if slot.swap(true, Ordering::AcqRel) {
            let r = ProgramReply::err(ReplyCode::Busy, "another program or line is being planned: ask again");
            reply(&q, &r).await;
            return self.event("program", false, r.code, r.message).await;
        }
        let id = self.next_motion_id();
        let node = self.clone();
        tokio::spawn(async move {
            let r = program::check_and_start(&node, &req, (id, at_ns)).await;
            let slot = if signed { &node.planning } else { &node.checking };
            slot.store(false, Ordering::Release);
            reply(&q, &r).await;
            node.event("program", r.ok, r.code.clone(), r.message.clone()).await;
        });
    }

    /// Plans a straight line to `pose` at `speed_mm_s` and streams it through the selected
    /// kinematics node (at most the look-ahead buffered). The whole line must be reachable
    /// before anything moves: its end is asked for first.
    async fn start_linear(&self, pose: PoseMsg, speed_mm_s: f64, at_ns: u64) -> CommandReply {
        let target = match pose.to_pose() {
            Ok(t) => t,
            Err(e) => return CommandReply::of_decode(&e),
        };
        let Some(snap) = self.shared.snapshot() else {
            return CommandReply::err(ReplyCode::Refused, "the controller has not started yet");
        };
        if let Err(r) = linear::startable(snap.homed, snap.group) {
            return r;
        }
        // In T1 the interpolation holds the TCP under the limit: a faster line would lag
        // behind its own path. Refused, with the speed that runs.
        let t1_cap = 0.96 * self.cfg.t1_tcp_speed_mm_s;
        if snap.mode == Mode::T1 && speed_mm_s > t1_cap {
            return CommandReply::err(
                ReplyCode::InvalidValue,
                format!(
                    "in T1 a line runs at most {t1_cap:.0} mm/s (96 % of the T1 limit of {:.0} mm/s); switch to AUTO for faster lines",
                    self.cfg.t1_tcp_speed_mm_s
                ),
            );
        }
        let Ok(start) = self.model.fk(&snap.joints) else {
            return CommandReply::err(ReplyCode::Refused, "the current joints have no forward kinematics");
        };
        let line = match linear::Line::plan(&start, &target, speed_mm_s, self.dt) {
            Ok(l) => l,
            Err(e) => return linear::line_refusal(e),
        };
        let solver = self.solver_name();
        let key = keys::kin(&self.robot, &solver, keys::KinService::IkBatch);
        let end = batch_request(vec![PoseMsg::from_pose(&line.at(line.steps))], snap.joints);
        let producer = self.producer(&key);
        let asked = Instant::now();
        let reply = self.replicas.ask(&self.session, &key, &end, producer.timeout()).await;
        let rtt0 = asked.elapsed();
        let Some(reply) = reply else {
            return CommandReply::err(ReplyCode::Refused, format!("no kinematics node `{solver}` answered"));
        };
        let reach = reply.results.first().map_or(Reach::Failed, |i| program::reach_of(&i.status, i.joints.as_deref()));
        if !matches!(reach, Reach::Solved(_)) {
            return linear::refusal(&target, reach);
        }
        let id = self.next_motion_id();
        if !start_path(producer, (id, at_ns), linear::path(line), snap.joints, rtt0).await {
            return CommandReply::err(ReplyCode::Refused, "the control thread has stopped");
        }
        CommandReply::ok()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code
mod tests {
    use super::*;
    use crate::controller_node::context::closed_form_of;
    use zenarm_kinematics::RobotModel;

    /// The bytes a client sends for `verb`, decoded as the node decodes them, then routed.
    fn routed(verb: &str, json: &str) -> Result<Routed, CommandDecodeError> {
        CommandRequest::decode(verb, json.as_bytes()).map(|r| route(r.command))
    }

    #[test]
    fn select_solver_names_the_closed_form_family_or_says_why_there_is_none() {
        use zenarm_kinematics::model::presets;
        let f = |m: &RobotModel, s: &str| solver_family(&closed_form_of(m), s);
        assert_eq!(f(&presets::rx60(), "analytic"), Ok(Some("closed form: spherical wrist".into())));
        assert_eq!(f(&presets::ur5e(), "analytic"), Ok(Some("closed form: three parallel axes".into())));
        assert_eq!(f(&presets::ur5e(), "jacobian"), Ok(None));
        // A chain of neither family: refused with both reasons.
        let chain = zenarm_kinematics::model::Chain::Dh(
            (0..6)
                .map(|i| zenarm_kinematics::model::DhLink { d: 0.1, a: 0.2, alpha: 0.3 * i as f64, theta_offset: 0.0 })
                .collect(),
        );
        let joints = presets::rx60().joints().to_vec();
        let odd = RobotModel::new("odd", chain, joints, Default::default(), Default::default()).unwrap();
        let e = f(&odd, "analytic").unwrap_err();
        assert!(
            e.contains("not a spherical wrist") && e.contains("not three parallel axes") && e.contains("jacobian"),
            "{e}"
        );
    }

    #[test]
    fn every_verb_decodes_to_its_own_command_and_goes_where_it_belongs() {
        let l = r#""v":2,"lease":"00112233aabbccdd","seq":1"#;
        let cases: [(&str, String, Cmd); 9] = [
            ("power", format!(r#"{{{l},"on":true}}"#), Cmd::Power(true)),
            ("power", format!(r#"{{{l},"on":false}}"#), Cmd::Power(false)),
            ("home", format!("{{{l}}}"), Cmd::Home),
            ("reset", format!("{{{l}}}"), Cmd::Reset),
            ("mode", format!(r#"{{{l},"mode":"t1"}}"#), Cmd::Mode(Mode::T1)),
            ("stop", r#"{"v":2}"#.to_string(), Cmd::Stop),
            ("pause", format!("{{{l}}}"), Cmd::Feed(0.0)),
            ("resume", format!("{{{l}}}"), Cmd::Feed(1.0)),
            ("abort", format!("{{{l}}}"), Cmd::Abort),
        ];
        for (verb, json, want) in cases {
            assert_eq!(routed(verb, &json).unwrap(), Routed::Core(want), "{verb} {json}");
        }
        let mj = format!(r#"{{{l},"target":[0.1,0.2,0.3,0.4,0.5,0.6]}}"#);
        assert_eq!(
            routed("move_joint", &mj).unwrap(),
            Routed::Core(Cmd::MoveJoint([0.1, 0.2, 0.3, 0.4, 0.5, 0.6], DEFAULT_SPEED_FRACTION))
        );
        let ss = format!(r#"{{{l},"solver":"jacobian"}}"#);
        assert_eq!(routed("select_solver", &ss).unwrap(), Routed::SelectSolver("jacobian".into()));
        let ml = format!(
            r#"{{{l},"pose":{{"position_m":[0.3,0.0,0.4],"quaternion_wxyz":[0.0,1.0,0.0,0.0]}},"speed_mm_s":100.0}}"#
        );
        assert!(
            matches!(routed("move_linear", &ml).unwrap(), Routed::MoveLinear { speed_mm_s, .. } if speed_mm_s == 100.0)
        );
    }

    #[test]
    fn a_field_of_another_verb_or_a_short_target_never_reaches_the_core() {
        let l = r#""v":2,"lease":"00112233aabbccdd","seq":1"#;
        // The issue's `cmd/home {"on": true}` homed; now it is malformed.
        assert!(routed("home", &format!(r#"{{{l},"on":true}}"#)).is_err());
        assert!(routed("power", &format!(r#"{{{l},"mode":"t1"}}"#)).is_err());
        assert!(matches!(routed("launch", "{}"), Err(CommandDecodeError::UnknownVerb(_))));
        let five = format!(r#"{{{l},"target":[0.1,0.2,0.3,0.4,0.5]}}"#);
        match routed("move_joint", &five) {
            Ok(Routed::Refused(r)) => assert_eq!(r.code.as_deref(), Some("invalid-value"), "{r:?}"),
            Err(_) => {} // refused by the wire already: also never reaches the core
            other => panic!("a 5-joint target reached {other:?}"),
        }
    }
}
