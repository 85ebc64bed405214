//! Paced emitters: raw messages (time, stream, bytes) out on the wire in real time (or
//! faster), the way the hardware sends them — VLP-16 data and position packets as UDP
//! datagrams, MIP and SBP bytes through pseudo-terminals that `lidarnav run` opens like serial
//! devices. Generic: the simulator on the wire feeds it, and so can a recording.
use lidarnav_core::HostTime;
use lidarnav_record::Stream;
use serialport::{SerialPort, TTYPort};
use std::collections::BTreeMap;
use std::io::Write;
use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Failure to set up an emitter.
#[derive(Debug, thiserror::Error)]
pub enum EmitError {
    #[error("cannot create a pseudo-terminal: {0}")]
    Pty(#[source] serialport::Error),
    #[error("cannot link {link} to the pseudo-terminal {pty}: {source}")]
    Link {
        link: PathBuf,
        pty: String,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot open a UDP socket to send from: {0}")]
    Udp(#[source] std::io::Error),
}

/// A pseudo-terminal pair: we write the master, the reader opens the slave (its path, or a
/// symbolic link to it) like a serial device.
pub struct PtyLine {
    master: TTYPort,
    /// Kept open so that writes do not fail while no reader has the line open; what nobody
    /// reads fills the terminal's buffer and is then dropped (counted), like a serial line
    /// nobody listens to.
    _slave: TTYPort,
    slave_path: String,
    link: Option<PathBuf>,
}

impl PtyLine {
    /// Creates a pseudo-terminal; with `link`, also a symbolic link at that path (an old
    /// link there is replaced; a file that is not a link is not touched: error).
    pub fn open(link: Option<&Path>) -> Result<Self, EmitError> {
        let (mut master, slave) = TTYPort::pair().map_err(EmitError::Pty)?;
        // never wait for a reader: a full buffer drops bytes
        master
            .set_timeout(Duration::from_millis(0))
            .map_err(EmitError::Pty)?;
        let slave_path = slave.name().unwrap_or_default();
        if let Some(l) = link {
            if std::fs::symlink_metadata(l).is_ok_and(|m| m.file_type().is_symlink()) {
                let _ = std::fs::remove_file(l);
            }
            #[cfg(unix)]
            std::os::unix::fs::symlink(&slave_path, l).map_err(|source| EmitError::Link {
                link: l.to_path_buf(),
                pty: slave_path.clone(),
                source,
            })?;
        }
        Ok(PtyLine {
            master,
            _slave: slave,
            slave_path,
            link: link.map(Path::to_path_buf),
        })
    }

    /// The device path a reader opens (the link when one was made).
    pub fn path(&self) -> String {
        self.link
            .as_ref()
            .map_or_else(|| self.slave_path.clone(), |l| l.display().to_string())
    }

    /// The pseudo-terminal's own path (`/dev/pts/N`).
    pub fn slave_path(&self) -> &str {
        &self.slave_path
    }

    /// Writes what fits now; returns the bytes written.
    fn write(&mut self, bytes: &[u8]) -> usize {
        let mut done = 0;
        while done < bytes.len() {
            match self.master.write(&bytes[done..]) {
                Ok(0) => break,
                Ok(n) => done += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(_) => break,
            }
        }
        done
    }
}

impl Drop for PtyLine {
    fn drop(&mut self) {
        if let Some(l) = &self.link {
            if std::fs::symlink_metadata(l).is_ok_and(|m| m.file_type().is_symlink()) {
                let _ = std::fs::remove_file(l);
            }
        }
    }
}

/// Where each stream goes.
#[derive(Default)]
pub struct Routes {
    pub lidar_data: Option<SocketAddr>,
    pub lidar_position: Option<SocketAddr>,
    pub imu: Option<PtyLine>,
    pub rtk: Option<PtyLine>,
}

/// Per-stream counts of an emitter.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct EmitCounts {
    pub messages: u64,
    pub bytes: u64,
    /// Messages not delivered (UDP errors such as nobody listening), or serial bytes the
    /// terminal could not take because nobody read them.
    pub dropped_messages: u64,
    pub dropped_bytes: u64,
    /// Messages of a stream without a route.
    pub unrouted: u64,
}

/// Sends messages at the pace of their times.
pub struct Emitter {
    sock: UdpSocket,
    routes: Routes,
    speed: f64,
    start: Option<(Instant, HostTime)>,
    counts: BTreeMap<String, EmitCounts>,
    /// Largest lateness of a message behind its due time, s.
    max_late_s: f64,
}

impl Emitter {
    /// `speed` 1.0 is real time, 2.0 twice as fast; 0 or less (or not finite) sends as fast
    /// as possible.
    pub fn new(routes: Routes, speed: f64) -> Result<Self, EmitError> {
        let sock = UdpSocket::bind("0.0.0.0:0").map_err(EmitError::Udp)?;
        Ok(Emitter {
            sock,
            routes,
            speed,
            start: None,
            counts: BTreeMap::new(),
            max_late_s: 0.0,
        })
    }

    pub fn routes(&self) -> &Routes {
        &self.routes
    }

    /// Waits until `t` is due (the first message is due at once) and sends `bytes` of
    /// `stream` on its route.
    pub fn emit(&mut self, t: HostTime, stream: &Stream, bytes: &[u8]) {
        self.wait(t);
        let c = self.counts.entry(stream.topic().to_string()).or_default();
        let n = bytes.len() as u64;
        let udp = match stream {
            Stream::VlpData => Some(self.routes.lidar_data),
            Stream::VlpPosition => Some(self.routes.lidar_position),
            _ => None,
        };
        let delivered = match (udp, stream) {
            (Some(Some(addr)), _) => {
                if self.sock.send_to(bytes, addr).is_ok() {
                    n
                } else {
                    0
                }
            }
            (None, Stream::Mip) | (None, Stream::Sbp) => {
                let line = if *stream == Stream::Mip {
                    self.routes.imu.as_mut()
                } else {
                    self.routes.rtk.as_mut()
                };
                match line {
                    Some(l) => l.write(bytes) as u64,
                    None => {
                        c.unrouted += 1;
                        return;
                    }
                }
            }
            _ => {
                c.unrouted += 1;
                return;
            }
        };
        c.messages += 1;
        c.bytes += delivered;
        if delivered < n {
            c.dropped_messages += 1;
            c.dropped_bytes += n - delivered;
        }
    }

    fn wait(&mut self, t: HostTime) {
        if !(self.speed.is_finite() && self.speed > 0.0) {
            return;
        }
        let (w0, t0) = *self.start.get_or_insert((Instant::now(), t));
        let due_s = t.secs_since(t0).max(0.0) / self.speed;
        let due = w0 + Duration::from_secs_f64(due_s);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        } else {
            self.max_late_s = self.max_late_s.max((now - due).as_secs_f64());
        }
    }

    /// Counts per topic.
    pub fn counts(&self) -> &BTreeMap<String, EmitCounts> {
        &self.counts
    }

    /// The largest lateness of a message behind its due time, s.
    pub fn max_late_s(&self) -> f64 {
        self.max_late_s
    }
}

#[cfg(all(test, unix))]
mod tests {
    use super::*;
    use std::io::Read;

    #[test]
    fn messages_go_to_their_routes_at_their_pace() {
        let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
        rx.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
        let dir = std::env::temp_dir().join(format!("lidarnav-emit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let link = dir.join("imu");
        let imu = PtyLine::open(Some(&link)).unwrap();
        assert!(std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink());
        let mut reader = serialport::new(imu.path(), 921_600)
            .timeout(Duration::from_secs(2))
            .open()
            .unwrap();
        let routes = Routes {
            lidar_data: Some(rx.local_addr().unwrap()),
            imu: Some(imu),
            ..Default::default()
        };
        let mut em = Emitter::new(routes, 1.0).unwrap();
        let t0 = HostTime(1_000_000_000_000);
        let w0 = Instant::now();
        em.emit(t0, &Stream::VlpData, &[1; 1206]);
        em.emit(t0.add_secs(0.05), &Stream::Mip, b"abc");
        em.emit(t0.add_secs(0.1), &Stream::VlpData, &[2; 1206]);
        // paced: the last one went out 0.1 s after the first
        assert!(w0.elapsed() >= Duration::from_millis(95));
        let mut buf = [0u8; 2000];
        let (n, _) = rx.recv_from(&mut buf).unwrap();
        assert_eq!((n, buf[0]), (1206, 1));
        let (n, _) = rx.recv_from(&mut buf).unwrap();
        assert_eq!((n, buf[0]), (1206, 2));
        let mut s = [0u8; 3];
        reader.read_exact(&mut s).unwrap();
        assert_eq!(&s, b"abc");
        // no route for SBP: counted, not sent
        em.emit(t0.add_secs(0.1), &Stream::Sbp, b"x");
        assert_eq!(em.counts()["/gnss/sbp"].unrouted, 1);
        assert_eq!(em.counts()["/vlp16/data"].messages, 2);
        drop(em);
        // the link goes with the emitter
        assert!(std::fs::symlink_metadata(&link).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_line_nobody_reads_drops_and_counts_instead_of_blocking() {
        let mut em = Emitter::new(
            Routes {
                rtk: Some(PtyLine::open(None).unwrap()),
                ..Default::default()
            },
            0.0,
        )
        .unwrap();
        let w0 = Instant::now();
        for i in 0..200 {
            em.emit(HostTime(i), &Stream::Sbp, &[0x55; 1000]);
        }
        assert!(w0.elapsed() < Duration::from_secs(5));
        let c = &em.counts()["/gnss/sbp"];
        assert_eq!(c.messages, 200);
        assert!(c.dropped_bytes > 0, "{c:?}");
        assert_eq!(c.bytes + c.dropped_bytes, 200_000);
    }
}
