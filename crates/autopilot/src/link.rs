//! The byte link to an autopilot: a serial line (pseudo-terminals work the same), UDP or TCP.
//!
//! Addresses follow MAVProxy's (pymavlink's) spelling, so an operator can use what they know:
//! - `udpin:HOST:PORT` (and plain `udp:HOST:PORT`, as in MAVProxy): bind there and listen;
//!   replies go to whoever sent the last datagram;
//! - `udpout:HOST:PORT`: send to HOST:PORT from an ephemeral port and read the replies there;
//! - `tcp:HOST:PORT` (or `tcpout:`): connect (ArduPilot SITL serves MAVLink on TCP 5760);
//! - `tcpin:HOST:PORT`: listen and serve one client at a time;
//! - `serial:PATH:BAUD`, `PATH:BAUD` or `PATH,BAUD` (MAVProxy's form): a serial device.
use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, ToSocketAddrs, UdpSocket};
use std::sync::Mutex;
use std::time::Duration;

/// How long a read waits before it reports `Idle`, so reader threads can notice a stop.
pub const READ_TIMEOUT: Duration = Duration::from_millis(100);

/// Where the autopilot is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum LinkAddress {
    Serial { path: String, baud: u32 },
    UdpIn(SocketAddr),
    UdpOut(SocketAddr),
    TcpOut(SocketAddr),
    TcpIn(SocketAddr),
}

#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("link address {0:?}: expected udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or serial:PATH:BAUD")]
    BadAddress(String),
    #[error("link address {addr:?}: host does not resolve: {source}")]
    Resolve { addr: String, source: io::Error },
    #[error("cannot open {addr}: {source}")]
    Open { addr: String, source: io::Error },
    #[error("cannot open serial device {path} at {baud} baud: {source}")]
    Serial {
        path: String,
        baud: u32,
        source: serialport::Error,
    },
}

impl std::fmt::Display for LinkAddress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LinkAddress::Serial { path, baud } => write!(f, "serial:{path}:{baud}"),
            LinkAddress::UdpIn(a) => write!(f, "udpin:{a}"),
            LinkAddress::UdpOut(a) => write!(f, "udpout:{a}"),
            LinkAddress::TcpOut(a) => write!(f, "tcp:{a}"),
            LinkAddress::TcpIn(a) => write!(f, "tcpin:{a}"),
        }
    }
}

impl std::str::FromStr for LinkAddress {
    type Err = LinkError;
    fn from_str(s: &str) -> Result<Self, LinkError> {
        let bad = || LinkError::BadAddress(s.to_string());
        let resolve = |hp: &str| -> Result<SocketAddr, LinkError> {
            if hp
                .rsplit_once(':')
                .is_none_or(|(h, p)| h.is_empty() || p.parse::<u16>().is_err())
            {
                return Err(bad());
            }
            hp.to_socket_addrs()
                .map_err(|source| LinkError::Resolve {
                    addr: s.to_string(),
                    source,
                })?
                .find(|a| a.is_ipv4())
                .ok_or_else(bad)
        };
        let serial = |rest: &str| -> Result<LinkAddress, LinkError> {
            let (path, baud) = rest.rsplit_once([':', ',']).ok_or_else(bad)?;
            let baud = baud.parse::<u32>().map_err(|_| bad())?;
            if path.is_empty() || baud == 0 {
                return Err(bad());
            }
            Ok(LinkAddress::Serial {
                path: path.to_string(),
                baud,
            })
        };
        if let Some(rest) = s.strip_prefix("udpin:").or_else(|| s.strip_prefix("udp:")) {
            Ok(LinkAddress::UdpIn(resolve(rest)?))
        } else if let Some(rest) = s.strip_prefix("udpout:") {
            Ok(LinkAddress::UdpOut(resolve(rest)?))
        } else if let Some(rest) = s.strip_prefix("tcpout:").or_else(|| s.strip_prefix("tcp:")) {
            Ok(LinkAddress::TcpOut(resolve(rest)?))
        } else if let Some(rest) = s.strip_prefix("tcpin:") {
            Ok(LinkAddress::TcpIn(resolve(rest)?))
        } else if let Some(rest) = s.strip_prefix("serial:") {
            serial(rest)
        } else if s.starts_with('/') || s.starts_with("COM") {
            serial(s)
        } else {
            Err(bad())
        }
    }
}

/// What a read gave.
#[derive(Debug, PartialEq, Eq)]
pub enum ReadOutcome {
    /// `n` bytes were read into the buffer.
    Data(usize),
    /// Nothing arrived within [`READ_TIMEOUT`].
    Idle,
    /// The other end closed the connection (TCP) or the device went away.
    Closed,
}

/// An open link. Reads and writes may come from different threads (`&self` for both).
pub struct Link {
    address: LinkAddress,
    io: LinkIo,
}

enum LinkIo {
    Serial {
        reader: Mutex<Box<dyn serialport::SerialPort>>,
        writer: Mutex<Box<dyn serialport::SerialPort>>,
    },
    Udp {
        socket: UdpSocket,
        peer: Mutex<Option<SocketAddr>>,
        /// `udpout`: replies are taken from this peer only.
        fixed: bool,
    },
    Tcp {
        listener: Option<TcpListener>,
        reader: Mutex<Option<TcpStream>>,
        writer: Mutex<Option<TcpStream>>,
    },
}

fn open_err(addr: &LinkAddress) -> impl FnOnce(io::Error) -> LinkError + '_ {
    move |source| LinkError::Open {
        addr: addr.to_string(),
        source,
    }
}

impl Link {
    /// Opens the link (binds, connects or opens the device).
    pub fn open(address: &LinkAddress) -> Result<Link, LinkError> {
        let io = match address {
            LinkAddress::Serial { path, baud } => {
                let serr = |source| LinkError::Serial {
                    path: path.clone(),
                    baud: *baud,
                    source,
                };
                let port = serialport::new(path, *baud)
                    .timeout(READ_TIMEOUT)
                    .open()
                    .map_err(serr)?;
                let writer = port.try_clone().map_err(serr)?;
                LinkIo::Serial {
                    reader: Mutex::new(port),
                    writer: Mutex::new(writer),
                }
            }
            LinkAddress::UdpIn(a) => {
                let socket = UdpSocket::bind(a).map_err(open_err(address))?;
                socket
                    .set_read_timeout(Some(READ_TIMEOUT))
                    .map_err(open_err(address))?;
                LinkIo::Udp {
                    socket,
                    peer: Mutex::new(None),
                    fixed: false,
                }
            }
            LinkAddress::UdpOut(a) => {
                let socket = UdpSocket::bind("0.0.0.0:0").map_err(open_err(address))?;
                socket
                    .set_read_timeout(Some(READ_TIMEOUT))
                    .map_err(open_err(address))?;
                LinkIo::Udp {
                    socket,
                    peer: Mutex::new(Some(*a)),
                    fixed: true,
                }
            }
            LinkAddress::TcpOut(a) => {
                let s = TcpStream::connect_timeout(a, Duration::from_secs(3))
                    .map_err(open_err(address))?;
                s.set_read_timeout(Some(READ_TIMEOUT))
                    .map_err(open_err(address))?;
                let _ = s.set_nodelay(true);
                let w = s.try_clone().map_err(open_err(address))?;
                LinkIo::Tcp {
                    listener: None,
                    reader: Mutex::new(Some(s)),
                    writer: Mutex::new(Some(w)),
                }
            }
            LinkAddress::TcpIn(a) => {
                let l = TcpListener::bind(a).map_err(open_err(address))?;
                l.set_nonblocking(true).map_err(open_err(address))?;
                LinkIo::Tcp {
                    listener: Some(l),
                    reader: Mutex::new(None),
                    writer: Mutex::new(None),
                }
            }
        };
        Ok(Link {
            address: address.clone(),
            io,
        })
    }

    pub fn address(&self) -> &LinkAddress {
        &self.address
    }

    /// The local socket address (UDP and TCP listeners), e.g. after binding port 0.
    pub fn local_addr(&self) -> Option<SocketAddr> {
        match &self.io {
            LinkIo::Udp { socket, .. } => socket.local_addr().ok(),
            LinkIo::Tcp {
                listener: Some(l), ..
            } => l.local_addr().ok(),
            LinkIo::Tcp { reader, .. } => lock(reader).as_ref().and_then(|s| s.local_addr().ok()),
            LinkIo::Serial { .. } => None,
        }
    }

    /// Reads what arrived (one datagram for UDP), waiting at most [`READ_TIMEOUT`].
    pub fn read(&self, buf: &mut [u8]) -> io::Result<ReadOutcome> {
        match &self.io {
            LinkIo::Serial { reader, .. } => match lock(reader).read(buf) {
                Ok(0) => Ok(ReadOutcome::Idle),
                Ok(n) => Ok(ReadOutcome::Data(n)),
                Err(e) if is_timeout(&e) => Ok(ReadOutcome::Idle),
                Err(e) if e.kind() == io::ErrorKind::BrokenPipe => Ok(ReadOutcome::Closed),
                Err(e) => Err(e),
            },
            LinkIo::Udp {
                socket,
                peer,
                fixed,
            } => match socket.recv_from(buf) {
                Ok((n, from)) => {
                    let mut p = lock(peer);
                    if *fixed && p.is_some_and(|p| p != from) {
                        return Ok(ReadOutcome::Idle);
                    }
                    *p = Some(from);
                    Ok(ReadOutcome::Data(n))
                }
                Err(e) if is_timeout(&e) => Ok(ReadOutcome::Idle),
                // ICMP port unreachable from a peer that is not (yet) listening
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => {
                    std::thread::sleep(READ_TIMEOUT);
                    Ok(ReadOutcome::Idle)
                }
                Err(e) => Err(e),
            },
            LinkIo::Tcp {
                listener,
                reader,
                writer,
            } => {
                let mut r = lock(reader);
                if r.is_none() {
                    let Some(l) = listener else {
                        return Ok(ReadOutcome::Closed);
                    };
                    match l.accept() {
                        Ok((s, _)) => {
                            s.set_nonblocking(false)?;
                            s.set_read_timeout(Some(READ_TIMEOUT))?;
                            let _ = s.set_nodelay(true);
                            *lock(writer) = Some(s.try_clone()?);
                            *r = Some(s);
                        }
                        Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                            drop(r);
                            std::thread::sleep(READ_TIMEOUT);
                            return Ok(ReadOutcome::Idle);
                        }
                        Err(e) => return Err(e),
                    }
                }
                let Some(s) = r.as_mut() else {
                    return Ok(ReadOutcome::Idle);
                };
                match s.read(buf) {
                    Ok(0) => {
                        // closed: a listener serves the next client
                        *r = None;
                        *lock(writer) = None;
                        Ok(ReadOutcome::Closed)
                    }
                    Ok(n) => Ok(ReadOutcome::Data(n)),
                    Err(e) if is_timeout(&e) => Ok(ReadOutcome::Idle),
                    Err(e) => Err(e),
                }
            }
        }
    }

    /// Writes one frame. Over `udpin` before anyone has sent a datagram there is no peer
    /// yet: the frame is dropped and `Ok(false)` returned (as for a TCP listener without
    /// client).
    pub fn write(&self, bytes: &[u8]) -> io::Result<bool> {
        match &self.io {
            LinkIo::Serial { writer, .. } => {
                let mut w = lock(writer);
                w.write_all(bytes)?;
                w.flush()?;
                Ok(true)
            }
            LinkIo::Udp { socket, peer, .. } => {
                let p = *lock(peer);
                match p {
                    Some(p) => match socket.send_to(bytes, p) {
                        Ok(_) => Ok(true),
                        Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => Ok(false),
                        Err(e) => Err(e),
                    },
                    None => Ok(false),
                }
            }
            LinkIo::Tcp { writer, .. } => match lock(writer).as_mut() {
                Some(s) => {
                    s.write_all(bytes)?;
                    Ok(true)
                }
                None => Ok(false),
            },
        }
    }
}

fn is_timeout(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut | io::ErrorKind::Interrupted
    )
}

/// Locks a mutex, carrying on with the data if another thread panicked while holding it.
pub(crate) fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_parse_as_mavproxy_spells_them() {
        let a = |s: &str| s.parse::<LinkAddress>();
        assert_eq!(
            a("udp:127.0.0.1:14550").unwrap(),
            LinkAddress::UdpIn("127.0.0.1:14550".parse().unwrap())
        );
        assert_eq!(
            a("udpout:127.0.0.1:14550").unwrap(),
            LinkAddress::UdpOut("127.0.0.1:14550".parse().unwrap())
        );
        assert_eq!(
            a("tcp:127.0.0.1:5760").unwrap(),
            LinkAddress::TcpOut("127.0.0.1:5760".parse().unwrap())
        );
        assert_eq!(
            a("tcpin:127.0.0.1:5760").unwrap(),
            LinkAddress::TcpIn("127.0.0.1:5760".parse().unwrap())
        );
        let serial = LinkAddress::Serial {
            path: "/dev/ttyACM0".into(),
            baud: 115200,
        };
        assert_eq!(a("/dev/ttyACM0:115200").unwrap(), serial);
        assert_eq!(a("/dev/ttyACM0,115200").unwrap(), serial);
        assert_eq!(a("serial:/dev/ttyACM0:115200").unwrap(), serial);
        for bad in [
            "",
            "udp:",
            "udp:1.2.3.4",
            "udp:1.2.3.4:x",
            "/dev/tty",
            "/dev/tty:0",
            "x:1",
        ] {
            assert!(a(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn udp_in_replies_to_the_last_sender() {
        let server = Link::open(&"udpin:127.0.0.1:0".parse().unwrap()).unwrap();
        let port = server.local_addr().unwrap().port();
        assert!(!server.write(b"nobody yet").unwrap());
        let client = Link::open(&format!("udpout:127.0.0.1:{port}").parse().unwrap()).unwrap();
        assert!(client.write(b"hello").unwrap());
        let mut buf = [0u8; 64];
        assert_eq!(server.read(&mut buf).unwrap(), ReadOutcome::Data(5));
        assert!(server.write(b"back").unwrap());
        assert_eq!(client.read(&mut buf).unwrap(), ReadOutcome::Data(4));
        assert_eq!(&buf[..4], b"back");
    }

    #[test]
    fn tcp_in_serves_a_client_and_the_next_one_after_a_close() {
        let server = Link::open(&"tcpin:127.0.0.1:0".parse().unwrap()).unwrap();
        let port = server.local_addr().unwrap().port();
        let mut buf = [0u8; 64];
        assert_eq!(server.read(&mut buf).unwrap(), ReadOutcome::Idle);
        assert!(!server.write(b"no client").unwrap());
        for round in 0..2u8 {
            let client = Link::open(&format!("tcp:127.0.0.1:{port}").parse().unwrap()).unwrap();
            assert!(client.write(&[round; 3]).unwrap());
            let mut got = Vec::new();
            let t0 = std::time::Instant::now();
            while got.len() < 3 && t0.elapsed() < Duration::from_secs(2) {
                if let ReadOutcome::Data(n) = server.read(&mut buf).unwrap() {
                    got.extend_from_slice(&buf[..n]);
                }
            }
            assert_eq!(got, vec![round; 3]);
            assert!(server.write(b"ok").unwrap());
            let mut back = ReadOutcome::Idle;
            while back == ReadOutcome::Idle {
                back = client.read(&mut buf).unwrap();
            }
            assert_eq!(back, ReadOutcome::Data(2));
            drop(client);
            let mut r = ReadOutcome::Idle;
            while r == ReadOutcome::Idle {
                r = server.read(&mut buf).unwrap();
            }
            assert_eq!(r, ReadOutcome::Closed);
        }
    }
}
