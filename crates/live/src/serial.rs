//! Serial readers (the IMU's MIP line, the RTK receiver's SBP line): one thread per line.
//!
//! Lines are opened with the `serialport` crate (8N1, no flow control, without libudev), so
//! pseudo-terminals work exactly like USB or UART devices. Each read returns what has arrived
//! (packets may be split or joined) and becomes one message, stamped with the host clock right
//! after the read returns — the recording format's definition of `/imu/mip` and `/gnss/sbp`.
//! A read error (cable pulled, the device gone) is counted and logged, and the line is
//! reopened every 0.5 s until it is back.
use crate::inbox::{Feed, Inbox, Readers};
use lidarnav_core::HostTime;
use lidarnav_record::Stream;
use std::io::Read;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Failure to open a serial line.
#[derive(Debug, thiserror::Error)]
#[error("cannot open {device} at {baud} Bd for {topic}: {source}")]
pub struct SerialError {
    pub device: String,
    pub baud: u32,
    pub topic: String,
    #[source]
    pub source: serialport::Error,
}

const READ_TIMEOUT: Duration = Duration::from_millis(50);
const REOPEN_EVERY: Duration = Duration::from_millis(500);

fn open(device: &str, baud: u32) -> Result<Box<dyn serialport::SerialPort>, serialport::Error> {
    let port = serialport::new(device, baud)
        .data_bits(serialport::DataBits::Eight)
        .parity(serialport::Parity::None)
        .stop_bits(serialport::StopBits::One)
        .flow_control(serialport::FlowControl::None)
        .timeout(READ_TIMEOUT)
        .open()?;
    // bytes queued before we opened the line are of unknown age: not ours
    let _ = port.clear(serialport::ClearBuffer::Input);
    Ok(port)
}

/// Opens `device` at `baud` (an error names the device) and starts its reader thread.
pub fn spawn_serial(
    readers: &mut Readers,
    inbox: &mut Inbox,
    device: &str,
    baud: u32,
    stream: Stream,
) -> Result<(), SerialError> {
    let port = open(device, baud).map_err(|source| SerialError {
        device: device.to_string(),
        baud,
        topic: stream.topic().to_string(),
        source,
    })?;
    let feed = inbox.feed(stream, format!("{device} at {baud} Bd"));
    let stop = readers.stop_flag();
    let device = device.to_string();
    let t = std::thread::Builder::new()
        .name(format!(
            "serial-{}",
            device.rsplit('/').next().unwrap_or("line")
        ))
        .spawn(move || read_loop(port, &device, baud, &feed, &stop))
        .map_err(|e| SerialError {
            device: "(thread)".into(),
            baud,
            topic: String::new(),
            source: serialport::Error::from(e),
        })?;
    readers.add(t);
    Ok(())
}

fn read_loop(
    mut port: Box<dyn serialport::SerialPort>,
    device: &str,
    baud: u32,
    feed: &Feed,
    stop: &Arc<AtomicBool>,
) {
    let mut buf = vec![0u8; 4096];
    while !stop.load(Ordering::Relaxed) {
        match port.read(&mut buf) {
            Ok(0) => std::thread::sleep(Duration::from_millis(5)),
            Ok(n) => {
                let time = HostTime::now();
                if !feed.push(time, buf[..n].to_vec()) {
                    return;
                }
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::Interrupted
                ) => {}
            Err(e) => {
                tracing::warn!(device, error = %e, "serial read failed; reopening the line");
                feed.stats().read_error(&e);
                // reopen until it works or we are told to stop
                loop {
                    if stop.load(Ordering::Relaxed) {
                        return;
                    }
                    std::thread::sleep(REOPEN_EVERY);
                    match open(device, baud) {
                        Ok(p) => {
                            port = p;
                            feed.stats().reopened();
                            tracing::info!(device, "serial line reopened");
                            break;
                        }
                        Err(e) => tracing::debug!(device, error = %e, "serial line still gone"),
                    }
                }
            }
        }
    }
}

#[cfg(all(test, unix))]
mod tests {
    use super::*;
    use std::io::Write;

    #[test]
    fn a_pseudo_terminal_reads_like_a_serial_line() {
        let (mut master, slave) = serialport::TTYPort::pair().unwrap();
        let path = serialport::SerialPort::name(&slave).unwrap();
        let mut readers = Readers::new();
        let mut inbox = Inbox::new(64);
        spawn_serial(&mut readers, &mut inbox, &path, 115_200, Stream::Mip).unwrap();
        std::thread::sleep(Duration::from_millis(100));
        let data: Vec<u8> = (0..=255u8).cycle().take(3000).collect();
        master.write_all(&data).unwrap();
        let mut got = Vec::new();
        let deadline = std::time::Instant::now() + Duration::from_secs(5);
        while got.len() < data.len() && std::time::Instant::now() < deadline {
            if let Some(m) = inbox.recv_timeout(Duration::from_millis(100)) {
                assert_eq!(m.stream, Stream::Mip);
                got.extend_from_slice(&m.data);
            }
        }
        assert_eq!(got, data);
        readers.stop();
        drop(slave);
    }

    #[test]
    fn a_missing_device_is_named() {
        let mut readers = Readers::new();
        let mut inbox = Inbox::new(4);
        let e = spawn_serial(
            &mut readers,
            &mut inbox,
            "/nonexistent/ttyX",
            921_600,
            Stream::Sbp,
        )
        .unwrap_err();
        let s = e.to_string();
        assert!(
            s.contains("/nonexistent/ttyX") && s.contains("/gnss/sbp"),
            "{s}"
        );
    }
}
