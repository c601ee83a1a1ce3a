//! Emulated EtherCAT SubDevices: CiA 402 servo drives in software.
//!
//! No open EtherCAT SubDevice emulator exists for testing a MainDevice without hardware;
//! this crate is one, small and sufficient for zenarm's EtherCAT drives
//! (`docs/ethercat.md` says what it implements and what it does not):
//!
//! | module | what |
//! |---|---|
//! | [`bus`] | the frame through a line of SubDevices: datagrams, addressing, working counter |
//! | [`esc`] | one SubDevice controller: registers, SII EEPROM, AL states, sync managers, FMMUs, mailbox, distributed clock |
//! | [`coe`] | the object dictionary and SDO server |
//! | [`cia402`] | the drive profile's state machine around zenarm's simulated servo |
//! | [`link`] | the raw socket it answers on |
//!
//! The binary `zenarm-ecat-emu` runs six of them (an RX60's axes) on a network interface.

pub mod bus;
pub mod cia402;
pub mod cli;
pub mod coe;
pub mod esc;
pub mod link;

pub use bus::Bus;
pub use esc::Esc;

use zenarm_controller::config::DriveConfig;

/// A line of `count` emulated drives whose motors stand at `motor_angles` (rad), with
/// incremental encoders counting from arbitrary offsets.
pub fn drives(count: usize, c: &DriveConfig, motor_angles: &[f64]) -> Bus {
    let escs = (0..count)
        .map(|k| {
            let angle = motor_angles.get(k).copied().unwrap_or(0.0);
            let drive = cia402::Cia402::new(c, angle, 100_003 * (k as i64 + 1));
            Esc::new(k, count, drive, c.encoder_increments)
        })
        .collect();
    Bus::new(escs)
}
