//! CANopen over EtherCAT (ETG.1000.6 §5.6): the object dictionary of an emulated drive and
//! its SDO server (expedited and normal upload, expedited download, abort).

use crate::cia402::Cia402;

/// SDO abort: object does not exist in the object dictionary.
pub const ABORT_NO_OBJECT: u32 = 0x0602_0000;
/// SDO abort: sub-index does not exist.
pub const ABORT_NO_SUBINDEX: u32 = 0x0609_0011;
/// SDO abort: attempt to write a read-only object.
pub const ABORT_READ_ONLY: u32 = 0x0601_0002;
/// SDO abort: data type does not match, length of service parameter does not match.
pub const ABORT_LENGTH: u32 = 0x0607_0010;
/// SDO abort: client/server command specifier not valid or unknown.
pub const ABORT_COMMAND: u32 = 0x0504_0001;
/// SDO abort: unsupported access to an object (complete access is not implemented).
pub const ABORT_UNSUPPORTED: u32 = 0x0601_0000;
/// SDO abort: object cannot be mapped to the PDO.
pub const ABORT_NOT_MAPPABLE: u32 = 0x0604_0041;
/// SDO abort: value range of parameter exceeded (only for write access) — a value the
/// object does not take (CiA 301 table "SDO abort codes").
pub const ABORT_VALUE_RANGE: u32 = 0x0609_0030;
/// SDO abort: data cannot be transferred because of the present device state (PDO
/// mapping written outside PRE-OP).
pub const ABORT_STATE: u32 = 0x0800_0022;

/// Most entries one PDO mapping object takes.
pub const MAX_MAPPED: usize = 16;

/// Identity of the emulated drive (0x1018): not a registered EtherCAT vendor ID.
pub const VENDOR_ID: u32 = 0x0000_0ECA;
/// Product code (0x1018:2): "CiA 402".
pub const PRODUCT_CODE: u32 = 0x0000_0402;
/// Revision (0x1018:3).
pub const REVISION: u32 = 1;

/// The device name (0x1008 and the SII name string).
pub const DEVICE_NAME: &str = "zenarm emulated CiA 402 drive";

/// The objects a PDO may map (index, sub-index, bits); the 32-bit mapping entry is
/// `index << 16 | sub << 8 | bits`.
pub const MAPPABLE: [(u16, u8, u8, bool); 10] = [
    (0x6040, 0, 16, true),  // controlword (RxPDO)
    (0x6060, 0, 8, true),   // modes of operation
    (0x607A, 0, 32, true),  // target position
    (0x60FF, 0, 32, true),  // target velocity
    (0x6041, 0, 16, false), // statusword (TxPDO)
    (0x6061, 0, 8, false),  // modes of operation display
    (0x6064, 0, 32, false), // position actual value
    (0x606C, 0, 32, false), // velocity actual value
    (0x603F, 0, 16, false), // error code
    (0x60FD, 0, 32, false), // digital inputs
];

/// The PDO configuration and communication objects beside the drive profile.
#[derive(Debug, Clone)]
pub struct Dictionary {
    /// RxPDO 0x1600 mapping entries (outputs of the MainDevice).
    pub rx_map: Vec<u32>,
    /// TxPDO 0x1A00 mapping entries (inputs of the MainDevice).
    pub tx_map: Vec<u32>,
    /// 0x1C12: assigned RxPDOs.
    pub rx_assign: Vec<u16>,
    /// 0x1C13: assigned TxPDOs.
    pub tx_assign: Vec<u16>,
    /// 0x1C32:1 / 0x1C33:1 synchronisation type (0 free run, 2 DC SYNC0).
    pub sync_type: [u16; 2],
    /// 0x1C32:2 / 0x1C33:2 cycle time (ns).
    pub cycle_ns: [u32; 2],
    /// 0x1018:4.
    pub serial: u32,
    /// 0x608F:1 encoder increments per motor revolution.
    pub increments: u32,
}

impl Dictionary {
    /// The drive's defaults: CSP mapping of controlword, mode, target position; statusword,
    /// mode display, position actual.
    pub fn new(serial: u32, increments: u32) -> Self {
        Self {
            rx_map: vec![0x6040_0010, 0x6060_0008, 0x607A_0020],
            tx_map: vec![0x6041_0010, 0x6061_0008, 0x6064_0020],
            rx_assign: vec![0x1600],
            tx_assign: vec![0x1A00],
            sync_type: [0, 0],
            cycle_ns: [1_000_000, 1_000_000],
            serial,
            increments,
        }
    }

    /// Bytes of the RxPDO (outputs) image.
    pub fn rx_len(&self) -> usize {
        if self.rx_assign.is_empty() { 0 } else { self.rx_map.iter().map(|e| (e & 0xFF) as usize / 8).sum() }
    }

    /// Bytes of the TxPDO (inputs) image.
    pub fn tx_len(&self) -> usize {
        if self.tx_assign.is_empty() { 0 } else { self.tx_map.iter().map(|e| (e & 0xFF) as usize / 8).sum() }
    }
}

/// Little-endian bytes of a value of `bits` bits.
fn le(v: u64, bits: u8) -> Vec<u8> {
    v.to_le_bytes()[..usize::from(bits / 8)].to_vec()
}

/// Reads object `index:sub`.
pub fn read(d: &Dictionary, drive: &Cia402, index: u16, sub: u8) -> Result<Vec<u8>, u32> {
    let list = |v: &[u32], sub: u8| -> Result<Vec<u8>, u32> {
        match sub {
            0 => Ok(vec![v.len() as u8]),
            s => v.get(usize::from(s) - 1).map(|x| le(u64::from(*x), 32)).ok_or(ABORT_NO_SUBINDEX),
        }
    };
    let assign = |v: &[u16], sub: u8| -> Result<Vec<u8>, u32> {
        match sub {
            0 => Ok(vec![v.len() as u8]),
            s => v.get(usize::from(s) - 1).map(|x| le(u64::from(*x), 16)).ok_or(ABORT_NO_SUBINDEX),
        }
    };
    let only0 = |bytes: Vec<u8>| if sub == 0 { Ok(bytes) } else { Err(ABORT_NO_SUBINDEX) };
    match index {
        0x1000 => only0(le(0x0002_0192, 32)),
        0x1008 => only0(DEVICE_NAME.as_bytes().to_vec()),
        0x1018 => match sub {
            0 => Ok(vec![4]),
            1 => Ok(le(u64::from(VENDOR_ID), 32)),
            2 => Ok(le(u64::from(PRODUCT_CODE), 32)),
            3 => Ok(le(u64::from(REVISION), 32)),
            4 => Ok(le(u64::from(d.serial), 32)),
            _ => Err(ABORT_NO_SUBINDEX),
        },
        0x1600 => list(&d.rx_map, sub),
        0x1A00 => list(&d.tx_map, sub),
        0x1C00 => match sub {
            0 => Ok(vec![4]),
            1..=4 => Ok(vec![sub]),
            _ => Err(ABORT_NO_SUBINDEX),
        },
        0x1C12 => assign(&d.rx_assign, sub),
        0x1C13 => assign(&d.tx_assign, sub),
        0x1C32 | 0x1C33 => {
            let k = usize::from(index - 0x1C32);
            match sub {
                0 => Ok(vec![5]),
                1 => Ok(le(u64::from(d.sync_type[k]), 16)),
                2 => Ok(le(u64::from(d.cycle_ns[k]), 32)),
                4 => Ok(le(0x0005, 16)),  // free run and DC SYNC0 supported
                5 => Ok(le(125_000, 32)), // minimum cycle time (ns)
                _ => Err(ABORT_NO_SUBINDEX),
            }
        }
        0x603F => only0(le(u64::from(drive.error_code), 16)),
        0x6040 => only0(le(u64::from(drive.controlword), 16)),
        0x6041 => only0(le(u64::from(drive.statusword()), 16)),
        0x6060 => only0(vec![drive.mode as u8]),
        0x6061 => only0(vec![drive.mode_display() as u8]),
        0x6064 => only0(le(u64::from(drive.position_actual() as u32), 32)),
        0x606C => only0(le(u64::from(drive.velocity_actual() as u32), 32)),
        0x607A => only0(le(u64::from(drive.target_position as u32), 32)),
        0x60FF => only0(le(u64::from(drive.target_velocity as u32), 32)),
        0x60FD => only0(le(u64::from(drive.digital_inputs()), 32)),
        0x608F => match sub {
            0 => Ok(vec![2]),
            1 => Ok(le(u64::from(d.increments), 32)),
            2 => Ok(le(1, 32)),
            _ => Err(ABORT_NO_SUBINDEX),
        },
        0x6502 => only0(le((1 << 7) | (1 << 8), 32)), // CSP and CSV supported
        _ => Err(ABORT_NO_OBJECT),
    }
}

fn value(data: &[u8], bytes: usize) -> Result<u64, u32> {
    if data.len() != bytes {
        return Err(ABORT_LENGTH);
    }
    let mut b = [0u8; 8];
    b[..bytes].copy_from_slice(data);
    Ok(u64::from_le_bytes(b))
}

fn write_list<T: Copy>(
    v: &mut Vec<T>,
    sub: u8,
    data: &[u8],
    width: usize,
    conv: impl Fn(u64) -> Result<T, u32>,
) -> Result<(), u32> {
    if sub == 0 {
        let n = usize::from(*data.first().ok_or(ABORT_LENGTH)?);
        if data.len() != 1 {
            return Err(ABORT_LENGTH);
        }
        if n > v.len() {
            return Err(ABORT_NOT_MAPPABLE);
        }
        v.truncate(n);
        return Ok(());
    }
    let i = usize::from(sub) - 1;
    if i >= MAX_MAPPED {
        return Err(ABORT_NO_SUBINDEX);
    }
    let x = conv(value(data, width)?)?;
    // Entries beyond the count may be written before the count is raised (the usual order:
    // count 0, entries, count n): keep them as a tail the count then takes in.
    if i < v.len() {
        v[i] = x;
    } else {
        v.resize(i + 1, x);
        v[i] = x;
    }
    Ok(())
}

/// Writes object `index:sub`; `preop`: PDO mapping and assignment may change only in PRE-OP.
pub fn write(d: &mut Dictionary, drive: &mut Cia402, index: u16, sub: u8, data: &[u8], preop: bool) -> Result<(), u32> {
    let entry = |rx: bool| {
        move |v: u64| -> Result<u32, u32> {
            let v = v as u32;
            let (idx, s, bits) = ((v >> 16) as u16, (v >> 8) as u8, v as u8);
            MAPPABLE
                .iter()
                .find(|m| m.0 == idx && m.1 == s && m.2 == bits && m.3 == rx)
                .map(|_| v)
                .ok_or(ABORT_NOT_MAPPABLE)
        }
    };
    match index {
        0x1600 | 0x1A00 | 0x1C12 | 0x1C13 if !preop => Err(ABORT_STATE),
        0x1600 => write_list(&mut d.rx_map, sub, data, 4, entry(true)),
        0x1A00 => write_list(&mut d.tx_map, sub, data, 4, entry(false)),
        0x1C12 | 0x1C13 => {
            let (v, pdo) = if index == 0x1C12 { (&mut d.rx_assign, 0x1600) } else { (&mut d.tx_assign, 0x1A00) };
            write_list(v, sub, data, 2, |x| if x == pdo { Ok(pdo as u16) } else { Err(ABORT_NOT_MAPPABLE) })
        }
        0x1C32 | 0x1C33 => {
            let k = usize::from(index - 0x1C32);
            match sub {
                1 => {
                    let t = value(data, 2)? as u16;
                    if t != 0 && t != 2 {
                        return Err(ABORT_VALUE_RANGE);
                    }
                    d.sync_type[k] = t;
                    Ok(())
                }
                2 => {
                    d.cycle_ns[k] = value(data, 4)? as u32;
                    Ok(())
                }
                0 | 4 | 5 => Err(ABORT_READ_ONLY),
                _ => Err(ABORT_NO_SUBINDEX),
            }
        }
        0x6040 if sub == 0 => {
            drive.controlword = value(data, 2)? as u16;
            Ok(())
        }
        0x6060 if sub == 0 => {
            let m = value(data, 1)? as u8 as i8;
            if m != crate::cia402::MODE_CSP && m != crate::cia402::MODE_CSV {
                return Err(ABORT_VALUE_RANGE);
            }
            drive.mode = m;
            Ok(())
        }
        0x607A if sub == 0 => {
            drive.target_position = value(data, 4)? as u32 as i32;
            Ok(())
        }
        0x60FF if sub == 0 => {
            drive.target_velocity = value(data, 4)? as u32 as i32;
            Ok(())
        }
        _ => match read(d, drive, index, sub) {
            Ok(_) => Err(ABORT_READ_ONLY),
            Err(e) => Err(e),
        },
    }
}

/// CoE services (ETG.1000.6 §5.6.1, the CoE header's top four bits).
const SERVICE_SDO_REQUEST: u8 = 0x02;
const SERVICE_SDO_INFO: u8 = 0x08;

/// Answers one CoE mailbox request (the mailbox payload after the 6-byte mailbox header);
/// returns the CoE payload of the response.
pub fn serve(d: &mut Dictionary, drive: &mut Cia402, req: &[u8], preop: bool) -> Vec<u8> {
    // CoE header (2 bytes: number, service in the top 4 bits), SDO command, index, sub.
    // An abort is an SDO *request* (service 2) with command specifier 4 (ETG.1000.6
    // 5.6.2.7.1), not a response (3).
    let abort = |index: u16, sub: u8, code: u32| {
        let mut r = vec![0x00, SERVICE_SDO_REQUEST << 4, 0x80];
        r.extend_from_slice(&index.to_le_bytes());
        r.push(sub);
        r.extend_from_slice(&code.to_le_bytes());
        r
    };
    if req.len() < 10 {
        return abort(0, 0, ABORT_COMMAND);
    }
    let service = req[1] >> 4;
    let cmd = req[2];
    let index = u16::from_le_bytes([req[3], req[4]]);
    let sub = req[5];
    if service == SERVICE_SDO_INFO {
        // SDO information is not implemented (nor advertised in the SII): an SDO info
        // error request (opcode 7) with the abort code, as ETG.1000.6 5.6.3.9 codes it.
        let mut r = vec![0x00, SERVICE_SDO_INFO << 4, 0x07, 0x00, 0x00, 0x00];
        r.extend_from_slice(&ABORT_COMMAND.to_le_bytes());
        return r;
    }
    if service != SERVICE_SDO_REQUEST {
        return abort(index, sub, ABORT_COMMAND);
    }
    if cmd & 0x10 != 0 {
        return abort(index, sub, ABORT_UNSUPPORTED);
    }
    match cmd >> 5 {
        // Initiate download (write).
        1 => {
            if cmd & 0x02 == 0 {
                return abort(index, sub, ABORT_COMMAND);
            }
            let n = if cmd & 0x01 != 0 { 4 - usize::from((cmd >> 2) & 0x03) } else { 4 };
            match write(d, drive, index, sub, &req[6..(6 + n).min(req.len())], preop) {
                Ok(()) => {
                    let mut r = vec![0x00, 0x30, 0x60];
                    r.extend_from_slice(&index.to_le_bytes());
                    r.push(sub);
                    r.extend_from_slice(&[0; 4]);
                    r
                }
                Err(code) => abort(index, sub, code),
            }
        }
        // Initiate upload (read).
        2 => match read(d, drive, index, sub) {
            Ok(bytes) if bytes.len() <= 4 => {
                let mut r = vec![0x00, 0x30, 0x43 | (((4 - bytes.len()) as u8) << 2)];
                r.extend_from_slice(&index.to_le_bytes());
                r.push(sub);
                let mut data = [0u8; 4];
                data[..bytes.len()].copy_from_slice(&bytes);
                r.extend_from_slice(&data);
                r
            }
            Ok(bytes) => {
                // Normal transfer: the complete size, then the data in this one mailbox.
                let mut r = vec![0x00, 0x30, 0x41];
                r.extend_from_slice(&index.to_le_bytes());
                r.push(sub);
                r.extend_from_slice(&(bytes.len() as u32).to_le_bytes());
                r.extend_from_slice(&bytes);
                r
            }
            Err(code) => abort(index, sub, code),
        },
        _ => abort(index, sub, ABORT_COMMAND),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use zenarm_controller::config::DriveConfig;

    #[test]
    fn pdo_mapping_is_written_in_preop_only_and_checked() {
        let mut d = Dictionary::new(1, 16384);
        let mut drive = Cia402::new(&DriveConfig::default(), 0.0, 0);
        write(&mut d, &mut drive, 0x1600, 0, &[0], true).unwrap();
        write(&mut d, &mut drive, 0x1600, 1, &0x6040_0010u32.to_le_bytes(), true).unwrap();
        write(&mut d, &mut drive, 0x1600, 2, &0x607A_0020u32.to_le_bytes(), true).unwrap();
        write(&mut d, &mut drive, 0x1600, 0, &[2], true).unwrap();
        assert_eq!(d.rx_map, vec![0x6040_0010, 0x607A_0020]);
        assert_eq!(d.rx_len(), 6);
        // The statusword is an input: it cannot be an output of the MainDevice.
        assert_eq!(write(&mut d, &mut drive, 0x1600, 1, &0x6041_0010u32.to_le_bytes(), true), Err(ABORT_NOT_MAPPABLE));
        assert_eq!(write(&mut d, &mut drive, 0x1600, 0, &[0], false), Err(ABORT_STATE));
        assert_eq!(write(&mut d, &mut drive, 0x6041, 0, &[0, 0], true), Err(ABORT_READ_ONLY));
        assert_eq!(read(&d, &drive, 0x1234, 0), Err(ABORT_NO_OBJECT));
    }

    #[test]
    fn an_abort_is_an_sdo_request_with_the_cia301_code() {
        let mut d = Dictionary::new(1, 16384);
        let mut drive = Cia402::new(&DriveConfig::default(), 0.0, 0);
        // Download 0x6060 = 1 (profile position: not supported).
        let req = [0x00, 0x20, 0x2F, 0x60, 0x60, 0x00, 1, 0, 0, 0];
        let r = serve(&mut d, &mut drive, &req, true);
        assert_eq!(r[1] >> 4, 2, "an abort is coded as an SDO request (ETG.1000.6 5.6.2.7.1)");
        assert_eq!(r[2], 0x80, "command specifier 4: abort");
        assert_eq!(u32::from_le_bytes([r[6], r[7], r[8], r[9]]), ABORT_VALUE_RANGE);
        // An upload's answer stays a response (service 3).
        let req = [0x00, 0x20, 0x40, 0x60, 0x60, 0x00, 0, 0, 0, 0];
        assert_eq!(serve(&mut d, &mut drive, &req, true)[1] >> 4, 3);
        // SDO information (not implemented, not advertised): an SDO info error.
        let r = serve(&mut d, &mut drive, &[0x00, 0x80, 0x01, 0x00, 0x00, 0x00, 0, 0, 0, 0], true);
        assert_eq!((r[1] >> 4, r[2]), (8, 0x07));
    }

    #[test]
    fn an_expedited_upload_answers_with_its_size() {
        let mut d = Dictionary::new(7, 16384);
        let mut drive = Cia402::new(&DriveConfig::default(), 0.0, 0);
        let req = [0x00, 0x20, 0x40, 0x18, 0x10, 0x04, 0, 0, 0, 0];
        let r = serve(&mut d, &mut drive, &req, true);
        assert_eq!(r[2], 0x43, "expedited, size indicated, 4 bytes");
        assert_eq!(u32::from_le_bytes([r[6], r[7], r[8], r[9]]), 7);
        let req = [0x00, 0x20, 0x40, 0x08, 0x10, 0x00, 0, 0, 0, 0];
        let r = serve(&mut d, &mut drive, &req, true);
        assert_eq!(r[2], 0x41, "normal upload for the name");
        assert_eq!(&r[10..], DEVICE_NAME.as_bytes());
    }
}
