//! Live UDP source: the sensor's data (2368) and position (8308) ports.
//!
//! Each socket is read by its own thread, which stamps every datagram with the host clock right
//! after `recv_from` returns and hands it to [`UdpSource::recv_timeout`] through a channel. The
//! threads stop when the source is dropped.
use crate::packet::{DATA_PORT, POSITION_PORT};
use crate::pcap::Datagram;
use lidarnav_core::HostTime;
use std::net::{IpAddr, Ipv4Addr, SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;
use thiserror::Error;

/// Where to listen.
#[derive(Clone, Debug, PartialEq)]
pub struct UdpConfig {
    /// Local address to bind (default 0.0.0.0: every interface).
    pub bind: IpAddr,
    /// Data port (default 2368; 0 picks a free port, see [`UdpSource::local_addrs`]).
    pub data_port: u16,
    /// Position port (default 8308); `None` listens for data only.
    pub position_port: Option<u16>,
    /// Datagrams buffered before the reader threads block (default 4096 ≈ 0.5 s of data).
    pub queue: usize,
}

impl Default for UdpConfig {
    fn default() -> Self {
        UdpConfig {
            bind: IpAddr::V4(Ipv4Addr::UNSPECIFIED),
            data_port: DATA_PORT,
            position_port: Some(POSITION_PORT),
            queue: 4096,
        }
    }
}

/// Failure of the UDP source.
#[derive(Debug, Error)]
pub enum UdpError {
    #[error("cannot bind UDP {addr}")]
    Bind {
        addr: SocketAddr,
        source: std::io::Error,
    },
    #[error("UDP socket setup failed")]
    Setup(#[source] std::io::Error),
    #[error("UDP receive on port {port} failed")]
    Recv { port: u16, source: std::io::Error },
    #[error("UDP source stopped: every reader thread has ended")]
    Closed,
}

/// Receives Velodyne datagrams from the network.
pub struct UdpSource {
    rx: Receiver<Result<Datagram, UdpError>>,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    addrs: Vec<SocketAddr>,
}

impl UdpSource {
    /// Binds the sockets and starts the reader threads.
    pub fn bind(config: &UdpConfig) -> Result<Self, UdpError> {
        let (tx, rx) = mpsc::sync_channel(config.queue.max(1));
        let stop = Arc::new(AtomicBool::new(false));
        let mut threads = Vec::new();
        let mut addrs = Vec::new();
        let ports = std::iter::once(config.data_port).chain(config.position_port);
        for port in ports {
            let addr = SocketAddr::new(config.bind, port);
            let sock = UdpSocket::bind(addr).map_err(|source| UdpError::Bind { addr, source })?;
            sock.set_read_timeout(Some(Duration::from_millis(50)))
                .map_err(UdpError::Setup)?;
            let local = sock.local_addr().map_err(UdpError::Setup)?;
            addrs.push(local);
            let tx = tx.clone();
            let stop = stop.clone();
            let t = std::thread::Builder::new()
                .name(format!("velodyne-udp-{}", local.port()))
                .spawn(move || {
                    let mut buf = vec![0u8; 65536];
                    while !stop.load(Ordering::Relaxed) {
                        match sock.recv_from(&mut buf) {
                            Ok((n, from)) => {
                                let time = HostTime::now();
                                let d = Datagram {
                                    time,
                                    src: from.ip(),
                                    src_port: from.port(),
                                    dst_port: local.port(),
                                    payload: buf[..n].to_vec(),
                                };
                                if tx.send(Ok(d)).is_err() {
                                    return;
                                }
                            }
                            Err(e)
                                if matches!(
                                    e.kind(),
                                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                                ) => {}
                            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                            Err(source) => {
                                let _ = tx.send(Err(UdpError::Recv {
                                    port: local.port(),
                                    source,
                                }));
                                return;
                            }
                        }
                    }
                })
                .map_err(UdpError::Setup)?;
            threads.push(t);
        }
        Ok(UdpSource {
            rx,
            stop,
            threads,
            addrs,
        })
    }

    /// The bound addresses: data socket first, then the position socket if any.
    pub fn local_addrs(&self) -> &[SocketAddr] {
        &self.addrs
    }

    /// The next datagram (data or position; tell them apart by `dst_port` or size), or `None`
    /// when nothing arrived within `timeout`.
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<Datagram>, UdpError> {
        match self.rx.recv_timeout(timeout) {
            Ok(Ok(d)) => Ok(Some(d)),
            Ok(Err(e)) => Err(e),
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => Err(UdpError::Closed),
        }
    }
}

impl Drop for UdpSource {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        // unblock senders stuck on a full queue
        while self.rx.try_recv().is_ok() {}
        for t in self.threads.drain(..) {
            while !t.is_finished() {
                while self.rx.try_recv().is_ok() {}
                std::thread::sleep(Duration::from_millis(5));
            }
            let _ = t.join();
        }
    }
}
