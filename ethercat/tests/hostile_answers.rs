//! The MainDevice against a careless or hostile bus: answers to its frames with every
//! header, length, index and working counter wrong, cut short or padded, from a seeded
//! generator. The frame intake (ethercrab's, fed as `zenarm-ethercat`'s receiver feeds it)
//! must refuse each with an error or take it as an answer — never panic — and the next
//! frame must be answered as usual. No socket: the frames go through the PDU loop in memory.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

use std::pin::pin;
use std::time::Duration;

use ethercrab::{Command, MainDevice, MainDeviceConfig, PduRx, PduStorage, PduTx, RetryBehaviour, Timeouts};

const FRAMES: usize = 16;
const DATA: usize = PduStorage::element_size(1100);

/// One BRD of the AL status (0x0130) in flight: its sent frame.
fn in_flight<'a>(tx: &mut PduTx<'a>) -> Vec<u8> {
    let frame = tx.next_sendable_frame().expect("a frame to send");
    let mut sent = Vec::new();
    frame
        .send_blocking(|b| {
            sent = b.to_vec();
            Ok(b.len())
        })
        .unwrap();
    sent
}

/// The answer a SubDevice in OP gives: the frame with the "passed" bit in the source
/// address, AL status 0x0008 and a working counter of one.
fn answer(sent: &[u8]) -> Vec<u8> {
    let mut a = sent.to_vec();
    a[6] |= 0x02;
    let n = a.len();
    // Ethernet 14, EtherCAT header 2, PDU header 10, data 2, working counter 2 (then padding).
    a[26..28].copy_from_slice(&0x0008u16.to_le_bytes());
    a[28..30].copy_from_slice(&1u16.to_le_bytes());
    assert!(n >= 30);
    a
}

/// The answer made hostile: bytes flipped in the headers, lengths that lie, another index,
/// a wrong working counter, cut or padded.
fn hostile(r: &mut fastrand::Rng, good: &[u8]) -> Vec<u8> {
    let mut a = good.to_vec();
    match r.u8(0..8) {
        0 => {
            let n = r.usize(1..6);
            for _ in 0..n {
                let i = r.usize(14..a.len().min(32));
                a[i] = r.u8(..);
            }
        }
        1 => {
            // The EtherCAT header's length: any 11 bits.
            let len = r.u16(0..0x800) | 0x1000;
            a[14..16].copy_from_slice(&len.to_le_bytes());
        }
        2 => {
            // The PDU's length field (with or without "more PDUs follow").
            let len = r.u16(..);
            a[22..24].copy_from_slice(&len.to_le_bytes());
        }
        3 => a[17] = r.u8(..), // another PDU index
        4 => {
            let w = r.u16(..);
            a[28..30].copy_from_slice(&w.to_le_bytes());
        }
        5 => a.truncate(r.usize(0..a.len())),
        6 => a.extend((0..r.usize(1..2000)).map(|_| r.u8(..))),
        _ => {
            for b in a.iter_mut().skip(14) {
                *b = r.u8(..);
            }
        }
    }
    a
}

fn main_device(
    storage: &'static PduStorage<FRAMES, DATA>,
) -> (PduTx<'static>, PduRx<'static>, &'static MainDevice<'static>) {
    let (tx, rx, pdu_loop) = storage.try_split().unwrap();
    let timeouts = Timeouts { pdu: Duration::from_millis(10), ..Timeouts::default() };
    let cfg = MainDeviceConfig { retry_behaviour: RetryBehaviour::None, ..MainDeviceConfig::default() };
    (tx, rx, Box::leak(Box::new(MainDevice::new(pdu_loop, timeouts, cfg))))
}

#[test]
fn hostile_answers_are_refused_or_taken_never_a_panic_and_the_next_frame_is_answered() {
    let storage: &'static PduStorage<FRAMES, DATA> = Box::leak(Box::new(PduStorage::new()));
    let (mut tx, mut rx, md) = main_device(storage);
    let mut r = fastrand::Rng::with_seed(0xECA7);
    let (mut refused, mut taken, mut timed_out) = (0, 0, 0);
    for i in 0..2000 {
        let mut read = pin!(Command::brd(0x0130).receive::<u16>(md));
        assert!(futures_lite::future::block_on(futures_lite::future::poll_once(&mut read)).is_none());
        let sent = in_flight(&mut tx);
        let bad = hostile(&mut r, &answer(&sent));
        let carried = bad.get(26..28).map(|b| u16::from_le_bytes([b[0], b[1]]));
        match rx.receive_frame(&bad) {
            Ok(ethercrab::ReceiveAction::Processed) => {
                taken += 1;
                // Taken: the read returns what the frame carried, or an error (a working
                // counter or length that does not fit) — never another value.
                if let Ok(v) = async_io::block_on(read) {
                    assert_eq!(Some(v), carried, "frame {i}: {bad:02x?}");
                }
            }
            Ok(_) | Err(_) => {
                refused += 1;
                // Refused: the read still waits for its answer, unharmed — a good one is
                // read as usual, none times out.
                if r.bool() {
                    assert_eq!(rx.receive_frame(&answer(&sent)).unwrap(), ethercrab::ReceiveAction::Processed);
                    assert_eq!(async_io::block_on(read).unwrap(), 0x0008, "frame {i} after {bad:02x?}");
                } else {
                    timed_out += 1;
                    let e = async_io::block_on(read).unwrap_err();
                    assert!(matches!(e, ethercrab::error::Error::Timeout(_)), "frame {i}: {e}");
                }
            }
        }
        if i % 100 == 0 {
            // A clean exchange still reads the AL status.
            let mut read = pin!(Command::brd(0x0130).receive::<u16>(md));
            assert!(futures_lite::future::block_on(futures_lite::future::poll_once(&mut read)).is_none());
            let sent = in_flight(&mut tx);
            assert_eq!(rx.receive_frame(&answer(&sent)).unwrap(), ethercrab::ReceiveAction::Processed);
            assert_eq!(async_io::block_on(read).unwrap(), 0x0008, "frame {i}: a good answer after hostile ones");
        }
    }
    eprintln!("2000 hostile answers: {refused} refused ({timed_out} of them left to time out), {taken} taken");
    assert!(refused > 600 && taken > 100 && timed_out > 100, "refused {refused}, taken {taken}, timed out {timed_out}");
}
