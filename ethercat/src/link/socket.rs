//! A raw Ethernet socket bound to one interface, for EtherCAT frames only (AF_PACKET,
//! SOCK_RAW, EtherType 0x88A4): `send` one frame, `recv` one frame waiting at most a
//! timeout in a sleeping `ppoll` (woken by the kernel when a frame arrives — no busy poll).

// The socket talks to the kernel through libc (socket, bind, setsockopt, ppoll, send,
// recv); each call is a plain syscall wrapper on a descriptor this type owns, commented
// where it is made.
#![allow(unsafe_code)]

use std::ffi::CString;
use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::time::Duration;

use super::Wire;

/// The EtherCAT EtherType (IEEE registry: 0x88A4).
pub const ETHERTYPE_ECAT: u16 = 0x88A4;

/// `PACKET_IGNORE_OUTGOING` (linux/if_packet.h, Linux 4.20): the socket does not see the
/// frames it sends itself.
const PACKET_IGNORE_OUTGOING: libc::c_int = 23;

/// A packet socket on one interface.
pub struct RawSocket {
    fd: OwnedFd,
}

fn last() -> io::Error {
    io::Error::last_os_error()
}

impl RawSocket {
    /// Opens a packet socket for EtherCAT frames on `interface` (needs root or
    /// CAP_NET_RAW).
    pub fn open(interface: &str) -> io::Result<Self> {
        let name = CString::new(interface).map_err(|_| io::Error::other("interface name has a NUL byte"))?;
        // SAFETY: if_nametoindex reads the NUL-terminated string we own.
        let index = unsafe { libc::if_nametoindex(name.as_ptr()) };
        if index == 0 {
            return Err(io::Error::new(io::ErrorKind::NotFound, "no such interface (`ip link` lists them)"));
        }
        let proto = ETHERTYPE_ECAT.to_be();
        // SAFETY: socket takes plain integers and returns a new descriptor or -1.
        let raw =
            unsafe { libc::socket(libc::AF_PACKET, libc::SOCK_RAW | libc::SOCK_CLOEXEC, libc::c_int::from(proto)) };
        if raw < 0 {
            return Err(last());
        }
        // SAFETY: `raw` is a descriptor we just opened and own from here on.
        let fd = unsafe { OwnedFd::from_raw_fd(raw) };
        // SAFETY: sockaddr_ll is plain data; zeroed is a valid value of it.
        let mut addr: libc::sockaddr_ll = unsafe { std::mem::zeroed() };
        addr.sll_family = libc::AF_PACKET as u16;
        addr.sll_protocol = proto;
        addr.sll_ifindex = index as i32;
        // SAFETY: bind reads `size_of::<sockaddr_ll>()` bytes of the address we own.
        let rc = unsafe {
            libc::bind(
                fd.as_raw_fd(),
                (&raw const addr).cast::<libc::sockaddr>(),
                std::mem::size_of::<libc::sockaddr_ll>() as libc::socklen_t,
            )
        };
        if rc < 0 {
            return Err(last());
        }
        let one: libc::c_int = 1;
        // SAFETY: setsockopt reads one c_int we own. Older kernels refuse the option; the
        // MainDevice then sees its own frames and ignores them (their source address).
        let _ = unsafe {
            libc::setsockopt(
                fd.as_raw_fd(),
                libc::SOL_PACKET,
                PACKET_IGNORE_OUTGOING,
                (&raw const one).cast::<libc::c_void>(),
                std::mem::size_of::<libc::c_int>() as libc::socklen_t,
            )
        };
        Ok(Self { fd })
    }

    /// Waits until a frame can be read, at most `timeout`; `true` when one can.
    fn readable(&self, timeout: Duration) -> io::Result<bool> {
        let mut p = libc::pollfd { fd: self.fd.as_raw_fd(), events: libc::POLLIN, revents: 0 };
        let ts = libc::timespec {
            tv_sec: timeout.as_secs() as libc::time_t,
            tv_nsec: libc::c_long::from(timeout.subsec_nanos() as i32),
        };
        // SAFETY: ppoll reads one pollfd and one timespec we own and writes `revents`;
        // the signal mask pointer may be null (the thread's mask is kept).
        let n = unsafe { libc::ppoll(&raw mut p, 1, &raw const ts, std::ptr::null()) };
        match n {
            n if n > 0 => Ok(true),
            0 => Ok(false),
            _ => {
                let e = last();
                if e.kind() == io::ErrorKind::Interrupted { Ok(false) } else { Err(e) }
            }
        }
    }
}

impl Wire for RawSocket {
    fn send(&mut self, frame: &[u8]) -> io::Result<()> {
        // SAFETY: send reads `frame.len()` bytes of the slice we borrow.
        let n = unsafe { libc::send(self.fd.as_raw_fd(), frame.as_ptr().cast(), frame.len(), 0) };
        match n {
            n if n < 0 => Err(last()),
            n if n as usize != frame.len() => Err(io::Error::other(format!("sent {n} of {} bytes", frame.len()))),
            _ => Ok(()),
        }
    }

    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<Option<usize>> {
        if !timeout.is_zero() && !self.readable(timeout)? {
            return Ok(None);
        }
        // SAFETY: recv writes at most `buf.len()` bytes into the slice we borrow mutably.
        let n = unsafe { libc::recv(self.fd.as_raw_fd(), buf.as_mut_ptr().cast(), buf.len(), libc::MSG_DONTWAIT) };
        if n >= 0 {
            return Ok(Some(n as usize));
        }
        let e = last();
        match e.kind() {
            io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted => Ok(None),
            _ => Err(e),
        }
    }
}

/// CPU time of the calling thread so far (ns; CLOCK_THREAD_CPUTIME_ID).
pub fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec into the struct we own.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &raw mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}
