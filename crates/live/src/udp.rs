//! UDP readers: one thread per socket (the VLP-16's data port 2368 and position port 8308).
use crate::inbox::{Inbox, Readers};
use lidarnav_core::HostTime;
use lidarnav_record::Stream;
use std::net::{IpAddr, SocketAddr, UdpSocket};
use std::sync::atomic::Ordering;
use std::time::Duration;

/// Failure to start a UDP reader.
#[derive(Debug, thiserror::Error)]
pub enum UdpError {
    #[error("cannot bind UDP {addr} for {topic}: {source}")]
    Bind {
        addr: SocketAddr,
        topic: String,
        source: std::io::Error,
    },
    #[error("UDP socket {addr}: {source}")]
    Setup {
        addr: SocketAddr,
        source: std::io::Error,
    },
}

/// Binds `bind:port` and starts a thread that hands every datagram to the inbox as one
/// message of `stream`, stamped with the host clock right after `recv_from` returns. Returns
/// the bound address (port 0 picks a free port).
pub fn spawn_udp(
    readers: &mut Readers,
    inbox: &mut Inbox,
    bind: IpAddr,
    port: u16,
    stream: Stream,
) -> Result<SocketAddr, UdpError> {
    let addr = SocketAddr::new(bind, port);
    let sock = UdpSocket::bind(addr).map_err(|source| UdpError::Bind {
        addr,
        topic: stream.topic().to_string(),
        source,
    })?;
    sock.set_read_timeout(Some(Duration::from_millis(50)))
        .map_err(|source| UdpError::Setup { addr, source })?;
    let local = sock
        .local_addr()
        .map_err(|source| UdpError::Setup { addr, source })?;
    let feed = inbox.feed(stream, format!("udp {local}"));
    let stop = readers.stop_flag();
    let t = std::thread::Builder::new()
        .name(format!("udp-{}", local.port()))
        .spawn(move || {
            let mut buf = vec![0u8; 65536];
            while !stop.load(Ordering::Relaxed) {
                match sock.recv_from(&mut buf) {
                    Ok((n, _from)) => {
                        let time = HostTime::now();
                        if !feed.push(time, buf[..n].to_vec()) {
                            return;
                        }
                    }
                    Err(e)
                        if matches!(
                            e.kind(),
                            std::io::ErrorKind::WouldBlock
                                | std::io::ErrorKind::TimedOut
                                | std::io::ErrorKind::Interrupted
                        ) => {}
                    Err(e) => {
                        // e.g. ICMP errors surfacing on the socket: counted, logged, go on
                        tracing::warn!(port = local.port(), error = %e, "UDP receive error");
                        feed.stats().read_error(&e);
                        std::thread::sleep(Duration::from_millis(10));
                    }
                }
            }
        })
        .map_err(|source| UdpError::Setup { addr, source })?;
    readers.add(t);
    Ok(local)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::net::Ipv4Addr;

    #[test]
    fn datagrams_arrive_stamped_in_order() {
        let mut readers = Readers::new();
        let mut inbox = Inbox::new(64);
        let lo = IpAddr::V4(Ipv4Addr::LOCALHOST);
        let addr = spawn_udp(&mut readers, &mut inbox, lo, 0, Stream::VlpData).unwrap();
        let tx = UdpSocket::bind((lo, 0)).unwrap();
        let before = HostTime::now();
        for i in 0..10u8 {
            tx.send_to(&[i; 100], addr).unwrap();
        }
        let mut got = Vec::new();
        while got.len() < 10 {
            let m = inbox
                .recv_timeout(Duration::from_secs(5))
                .expect("datagram");
            assert_eq!(m.stream, Stream::VlpData);
            assert!(m.log_time >= before);
            got.push(m.data[0]);
        }
        assert_eq!(got, (0..10).collect::<Vec<u8>>());
        readers.stop();
        assert_eq!(inbox.sources()[0].messages, 10);
    }
}
