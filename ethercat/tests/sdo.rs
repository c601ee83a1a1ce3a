//! The SDO checks the SOEM conformance test makes (`clients/cli/tests/ethercat_soem.py`), made
//! through ethercrab — zenarm's MainDevice — on the emulated line in this process: the
//! identity and the device type read, a normal upload, and refused accesses answered with
//! CiA 301's abort codes. Two masters, one set of answers.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)] // test code

#[path = "common/emu_wire.rs"]
mod emu_wire;

use std::time::{Duration, Instant};

use emu_wire::EmuWire;
use ethercrab::error::{CoeAbortCode, Error, MailboxError};
use ethercrab::{EtherCrabWireRead, MainDevice, MainDeviceConfig, PduStorage, RetryBehaviour, Timeouts};
use zenarm_ethercat::link::{Link, SLOTS};

fn abort_code(r: Result<impl Sized, Error>) -> Option<CoeAbortCode> {
    match r {
        Err(Error::Mailbox(MailboxError::Aborted { code, .. })) => Some(code),
        _ => None,
    }
}

fn code(c: u32) -> Option<CoeAbortCode> {
    CoeAbortCode::unpack_from_slice(&c.to_le_bytes()).ok()
}

#[test]
fn sdo_reads_and_refusals_through_ethercrab_match_cia_301() {
    let storage: &'static PduStorage<SLOTS, { PduStorage::element_size(1100) }> =
        Box::leak(Box::new(PduStorage::new()));
    let (tx, rx, pdu_loop) = storage.try_split().unwrap();
    let timeouts = Timeouts { pdu: Duration::from_millis(20), ..Timeouts::default() };
    let cfg = MainDeviceConfig { retry_behaviour: RetryBehaviour::Count(2), ..MainDeviceConfig::default() };
    let md: &'static MainDevice<'static> = Box::leak(Box::new(MainDevice::new(pdu_loop, timeouts, cfg)));
    let wire = EmuWire::new(1, Duration::from_micros(40));
    let mut link = Link::new(wire.boxed(), tx, rx);
    let checks = async {
        let group = md.init_single_group::<16, 512>(ethercrab::std::ethercat_now).await.unwrap();
        let sd = group.subdevice(md, 0).unwrap();
        let vendor: u32 = sd.sdo_read(0x1018, 1).await.unwrap();
        let device: u32 = sd.sdo_read(0x1000, 0).await.unwrap();
        let modes: u32 = sd.sdo_read(0x6502, 0).await.unwrap();
        let name: heapless::String<64> = sd.sdo_read(0x1008, 0).await.unwrap();
        let read_only = abort_code(sd.sdo_write(0x6041, 0, 0u16).await);
        let mode_1 = abort_code(sd.sdo_write(0x6060, 0, 1u8).await);
        let absent = abort_code(sd.sdo_read::<u32>(0x1234, 0).await);
        let absent_sub = abort_code(sd.sdo_read::<u32>(0x1018, 9).await);
        (vendor, device, modes, name, [read_only, mode_1, absent, absent_sub])
    };
    let (vendor, device, modes, name, aborts) =
        link.run(checks, Instant::now() + Duration::from_secs(10)).expect("answered within 10 s");
    assert_eq!(vendor, zenarm_ecat_emu::coe::VENDOR_ID);
    assert_eq!(device & 0xFFFF, 402);
    assert_eq!(modes & 0x180, 0x180, "CSP and CSV");
    assert_eq!(name.as_str(), zenarm_ecat_emu::coe::DEVICE_NAME);
    assert_eq!(aborts, [code(0x0601_0002), code(0x0609_0030), code(0x0602_0000), code(0x0609_0011)]);
}
