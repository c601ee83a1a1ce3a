//! The raw Ethernet link the emulated SubDevices answer on (a packet socket on one
//! interface, through `pnet_datalink`).

use std::io;
use std::time::Duration;

use pnet_datalink::{Channel, Config, DataLinkReceiver, DataLinkSender};

/// Sender and receiver on one interface.
pub struct Link {
    tx: Box<dyn DataLinkSender>,
    rx: Box<dyn DataLinkReceiver>,
}

impl Link {
    /// Opens interface `name`; receives wait at most `timeout`.
    pub fn open(name: &str, timeout: Duration) -> io::Result<Self> {
        let iface = pnet_datalink::interfaces()
            .into_iter()
            .find(|i| i.name == name)
            .ok_or_else(|| io::Error::new(io::ErrorKind::NotFound, format!("no interface {name}")))?;
        let cfg = Config { read_timeout: Some(timeout), ..Config::default() };
        match pnet_datalink::channel(&iface, cfg)? {
            Channel::Ethernet(tx, rx) => Ok(Self { tx, rx }),
            _ => Err(io::Error::other("not an Ethernet channel")),
        }
    }

    /// The next frame, or `None` on timeout.
    pub fn recv(&mut self) -> io::Result<Option<Vec<u8>>> {
        match self.rx.next() {
            Ok(f) => Ok(Some(f.to_vec())),
            Err(e) if matches!(e.kind(), io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock) => Ok(None),
            Err(e) => Err(e),
        }
    }

    /// Sends one frame.
    pub fn send(&mut self, frame: &[u8]) -> io::Result<()> {
        self.tx.send_to(frame, None).unwrap_or_else(|| Err(io::Error::other("send failed")))
    }
}
