//! Frame slots of ethercrab's PDU loop: how one leaks when a future is given up while
//! another thread writes its frame (the earlier two-thread link's death after starvation),
//! and that [`zenarm_ethercat::link::Link`] — which sends and receives on the thread that
//! asks — returns every slot through thousands of frames answered late, twice or never.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

#[path = "common/emu_wire.rs"]
mod emu_wire;

use std::future::Future;
use std::pin::Pin;
use std::task::{Context, Poll, Waker};
use std::time::{Duration, Instant};

use emu_wire::{EmuWire, Faults};
use ethercrab::{Command, MainDevice, MainDeviceConfig, PduRx, PduStorage, PduTx, RetryBehaviour, Timeouts};
use zenarm_ethercat::link::Link;

const FRAMES: usize = zenarm_ethercat::link::SLOTS;
const DATA: usize = PduStorage::element_size(1100);

type Read = Pin<Box<dyn Future<Output = Result<u16, ethercrab::error::Error>>>>;

fn main_device() -> (PduTx<'static>, PduRx<'static>, &'static MainDevice<'static>) {
    let storage: &'static PduStorage<FRAMES, DATA> = Box::leak(Box::new(PduStorage::new()));
    let (tx, rx, pdu_loop) = storage.try_split().unwrap();
    let timeouts = Timeouts { pdu: Duration::from_millis(5), ..Timeouts::default() };
    let cfg = MainDeviceConfig { retry_behaviour: RetryBehaviour::None, ..MainDeviceConfig::default() };
    (tx, rx, Box::leak(Box::new(MainDevice::new(pdu_loop, timeouts, cfg))))
}

/// A read of the first SubDevice's AL status (auto-increment address 0).
fn read(md: &'static MainDevice<'static>) -> Read {
    Box::pin(Command::aprd(0, 0x0130).receive::<u16>(md))
}

fn poll(f: &mut Read) -> Poll<Result<u16, ethercrab::error::Error>> {
    f.as_mut().poll(&mut Context::from_waker(Waker::noop()))
}

/// Every read of `reads` at once: each polled until all are done.
async fn all(mut reads: Vec<Read>) -> Vec<Result<u16, ethercrab::error::Error>> {
    let mut out: Vec<Option<Result<u16, ethercrab::error::Error>>> = reads.iter().map(|_| None).collect();
    std::future::poll_fn(|cx| {
        for (r, o) in reads.iter_mut().zip(out.iter_mut()) {
            if o.is_none() {
                if let Poll::Ready(v) = r.as_mut().poll(cx) {
                    *o = Some(v);
                }
            }
        }
        if out.iter().all(Option::is_some) { Poll::Ready(()) } else { Poll::Pending }
    })
    .await;
    out.into_iter().map(|o| o.unwrap()).collect()
}

/// The interleaving a sender thread of its own allows, with ethercrab's types alone: the
/// sender claims a frame (Sending), the cycle gives its future up (the slot back to None),
/// the sender's write returns and marks the frame Sent — a slot nobody owns. Sixteen reads
/// at once then find one slot short. (ethercrab 0.7.1; the fix belongs upstream, in the
/// release of a future whose frame another thread holds — docs/ethercat.md.)
#[test]
fn ethercrab_alone_loses_a_slot_when_a_future_is_given_up_while_its_frame_is_written() {
    let (mut tx, _rx, md) = main_device();
    let mut given_up = read(md);
    assert!(poll(&mut given_up).is_pending(), "the frame is queued");
    let frame = tx.next_sendable_frame().expect("the sender claims it");
    drop(given_up); // the cycle's deadline passed: the future releases its slot
    frame.send_blocking(|b| Ok(b.len())).unwrap(); // … and the sender marks it sent
    let mut reads: Vec<Read> = (0..FRAMES).map(|_| read(md)).collect();
    let refused = reads.iter_mut().map(poll).filter(|p| matches!(p, Poll::Ready(Err(_)))).count();
    assert_eq!(refused, 1, "one of {FRAMES} slots is owned by nobody");
}

/// Without the interleaving, the same sixteen reads all find a slot (the check above is
/// not about sixteen reads being too many).
#[test]
fn sixteen_reads_at_once_find_sixteen_slots() {
    let (_tx, _rx, md) = main_device();
    let mut reads: Vec<Read> = (0..FRAMES).map(|_| read(md)).collect();
    assert!(reads.iter_mut().map(poll).all(|p| p.is_pending()));
}

/// 5 000 reads through the link with their answers dropped (5 %), late beyond the deadline
/// (10 %) or twice (5 %): afterwards, with a clean line, sixteen reads at once are all
/// answered (every slot came back) and 1 000 reads in a row lose none.
#[test]
fn the_link_returns_every_slot_through_lost_late_and_doubled_answers() {
    let wire = EmuWire::new(1, Duration::from_micros(40));
    wire.line().faults = Faults { drop: 0.05, late: 0.10, late_by: Duration::from_micros(1500), duplicate: 0.05 };
    let (tx, rx, md) = main_device();
    let mut link = Link::new(wire.boxed(), tx, rx);
    let (mut ok, mut lost) = (0, 0);
    for _ in 0..5000 {
        match link.run(read(md), Instant::now() + Duration::from_micros(400)) {
            Some(Ok(_)) => ok += 1,
            _ => lost += 1,
        }
    }
    eprintln!("storm: {ok} answered, {lost} given up of 5000");
    assert!(lost > 400 && ok > 3500, "the faults happened: {ok} answered, {lost} lost");
    wire.line().faults = Faults::default();
    let reads: Vec<Read> = (0..FRAMES).map(|_| read(md)).collect();
    let answers = link.run(all(reads), Instant::now() + Duration::from_millis(100)).expect("answered in time");
    assert!(answers.iter().all(Result::is_ok), "every slot came back: {answers:?}");
    let lost = (0..1000)
        .filter(|_| !matches!(link.run(read(md), Instant::now() + Duration::from_millis(20)), Some(Ok(_))))
        .count();
    assert_eq!(lost, 0, "a clean line loses nothing after the storm");
}
