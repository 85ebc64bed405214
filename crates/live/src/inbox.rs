//! The bounded queue from the reader threads to the pipeline, with per-source counts.
use lidarnav_core::HostTime;
use lidarnav_record::{RawMessage, Stream};
use std::fmt;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

/// A sensor of the rover (what the start-up check and the liveness monitor speak of).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Sensor {
    /// The VLP-16 (data and position ports).
    Lidar,
    /// The MicroStrain IMU (MIP over a serial line).
    Imu,
    /// The Piksi RTK receiver (SBP over a serial line).
    Rtk,
    /// The autopilot link (MAVLink).
    Autopilot,
}

impl Sensor {
    /// The sensor whose bytes a stream carries.
    pub fn of_stream(s: &Stream) -> Option<Sensor> {
        match s {
            Stream::VlpData | Stream::VlpPosition => Some(Sensor::Lidar),
            Stream::Mip => Some(Sensor::Imu),
            Stream::Sbp => Some(Sensor::Rtk),
            Stream::Mavlink => Some(Sensor::Autopilot),
            Stream::Other(_) => None,
        }
    }
}

impl fmt::Display for Sensor {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Sensor::Lidar => "LiDAR (VLP-16)",
            Sensor::Imu => "IMU (MIP)",
            Sensor::Rtk => "RTK (SBP)",
            Sensor::Autopilot => "autopilot (MAVLink)",
        })
    }
}

/// Counts of one source (one socket or serial line), shared between its reader thread and
/// whoever reports them.
#[derive(Debug)]
pub struct SourceStats {
    /// The stream this source delivers.
    pub stream: Stream,
    /// Where it reads: `udp 0.0.0.0:2368`, `/dev/ttyACM0 at 921600 Bd`, ….
    pub port: String,
    messages: AtomicU64,
    bytes: AtomicU64,
    dropped_messages: AtomicU64,
    dropped_bytes: AtomicU64,
    read_errors: AtomicU64,
    reopens: AtomicU64,
    last_error: Mutex<Option<String>>,
}

/// A copy of a source's counts at one moment.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct SourceStatsSnapshot {
    pub topic: String,
    pub port: String,
    /// Messages handed to the pipeline.
    pub messages: u64,
    pub bytes: u64,
    /// Messages (and their bytes) dropped because the pipeline's queue was full.
    pub dropped_messages: u64,
    pub dropped_bytes: u64,
    /// Read errors (each logged; a serial line is reopened after one).
    pub read_errors: u64,
    /// Successful reopenings of the device after an error.
    pub reopens: u64,
    pub last_error: Option<String>,
}

impl SourceStats {
    pub fn new(stream: Stream, port: impl Into<String>) -> Self {
        SourceStats {
            stream,
            port: port.into(),
            messages: AtomicU64::new(0),
            bytes: AtomicU64::new(0),
            dropped_messages: AtomicU64::new(0),
            dropped_bytes: AtomicU64::new(0),
            read_errors: AtomicU64::new(0),
            reopens: AtomicU64::new(0),
            last_error: Mutex::new(None),
        }
    }

    /// Counts a read error (and keeps its text).
    pub fn read_error(&self, e: impl fmt::Display) {
        self.read_errors.fetch_add(1, Ordering::Relaxed);
        if let Ok(mut l) = self.last_error.lock() {
            *l = Some(e.to_string());
        }
    }

    /// Counts a successful reopening.
    pub fn reopened(&self) {
        self.reopens.fetch_add(1, Ordering::Relaxed);
    }

    pub fn snapshot(&self) -> SourceStatsSnapshot {
        SourceStatsSnapshot {
            topic: self.stream.topic().to_string(),
            port: self.port.clone(),
            messages: self.messages.load(Ordering::Relaxed),
            bytes: self.bytes.load(Ordering::Relaxed),
            dropped_messages: self.dropped_messages.load(Ordering::Relaxed),
            dropped_bytes: self.dropped_bytes.load(Ordering::Relaxed),
            read_errors: self.read_errors.load(Ordering::Relaxed),
            reopens: self.reopens.load(Ordering::Relaxed),
            last_error: self.last_error.lock().ok().and_then(|l| l.clone()),
        }
    }
}

/// What a reader thread holds: the queue's sending end and its own counts.
#[derive(Clone, Debug)]
pub struct Feed {
    tx: SyncSender<RawMessage>,
    stats: Arc<SourceStats>,
}

impl Feed {
    /// Hands one read to the pipeline without ever blocking: when the queue is full the
    /// message is dropped and counted. Returns `false` when the pipeline is gone (the reader
    /// should stop).
    pub fn push(&self, time: HostTime, bytes: Vec<u8>) -> bool {
        let n = bytes.len() as u64;
        let m = RawMessage {
            stream: self.stats.stream.clone(),
            log_time: time,
            data: bytes,
        };
        match self.tx.try_send(m) {
            Ok(()) => {
                self.stats.messages.fetch_add(1, Ordering::Relaxed);
                self.stats.bytes.fetch_add(n, Ordering::Relaxed);
                true
            }
            Err(TrySendError::Full(_)) => {
                let d = self.stats.dropped_messages.fetch_add(1, Ordering::Relaxed);
                self.stats.dropped_bytes.fetch_add(n, Ordering::Relaxed);
                // the first drop and then every 1000th are logged; all are counted
                if d.is_multiple_of(1000) {
                    tracing::warn!(
                        topic = self.stats.stream.topic(),
                        port = %self.stats.port,
                        dropped = d + 1,
                        "pipeline queue full: message dropped"
                    );
                }
                true
            }
            Err(TrySendError::Disconnected(_)) => false,
        }
    }

    pub fn stats(&self) -> &Arc<SourceStats> {
        &self.stats
    }
}

/// The pipeline's end of the queue.
pub struct Inbox {
    rx: Receiver<RawMessage>,
    tx: SyncSender<RawMessage>,
    sources: Vec<Arc<SourceStats>>,
    last: HostTime,
    raised: u64,
    max_raise_ns: i64,
}

impl Inbox {
    /// A queue holding at most `capacity` messages (4096 ≈ 0.5 s of VLP-16 data plus the
    /// serial reads).
    pub fn new(capacity: usize) -> Self {
        let (tx, rx) = mpsc::sync_channel(capacity.max(1));
        Inbox {
            rx,
            tx,
            sources: Vec::new(),
            last: HostTime(i64::MIN),
            raised: 0,
            max_raise_ns: 0,
        }
    }

    /// A new source delivering `stream`, read at `port` (a description for reports).
    pub fn feed(&mut self, stream: Stream, port: impl Into<String>) -> Feed {
        let stats = Arc::new(SourceStats::new(stream, port));
        self.sources.push(stats.clone());
        Feed {
            tx: self.tx.clone(),
            stats,
        }
    }

    /// The next message in processing order, or `None` when nothing arrived within
    /// `timeout`. Its `log_time` is never earlier than the previous message's: the readers
    /// stamp on their own threads, so two messages can be queued in the other order than
    /// they were stamped by a few µs; such a message takes the previous time (counted in
    /// [`Inbox::raised`]), so the processing order is also the log-time order.
    pub fn recv_timeout(&mut self, timeout: Duration) -> Option<RawMessage> {
        match self.rx.recv_timeout(timeout) {
            Ok(mut m) => {
                if m.log_time < self.last {
                    self.raised += 1;
                    self.max_raise_ns = self.max_raise_ns.max(self.last.0 - m.log_time.0);
                    m.log_time = self.last;
                }
                self.last = m.log_time;
                Some(m)
            }
            Err(RecvTimeoutError::Timeout) | Err(RecvTimeoutError::Disconnected) => None,
        }
    }

    /// Messages whose receive time was raised to the previous message's, and the largest
    /// such correction, ns.
    pub fn raised(&self) -> (u64, i64) {
        (self.raised, self.max_raise_ns)
    }

    /// Every source's counts.
    pub fn sources(&self) -> Vec<SourceStatsSnapshot> {
        self.sources.iter().map(|s| s.snapshot()).collect()
    }
}

/// The reader threads; they stop (within their read timeout, 50 ms) when this is stopped or
/// dropped.
#[derive(Default)]
pub struct Readers {
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

impl Readers {
    pub fn new() -> Self {
        Self::default()
    }

    /// The flag the threads watch.
    pub(crate) fn stop_flag(&self) -> Arc<AtomicBool> {
        self.stop.clone()
    }

    pub(crate) fn add(&mut self, t: JoinHandle<()>) {
        self.threads.push(t);
    }

    /// Stops and joins every reader.
    pub fn stop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Drop for Readers {
    fn drop(&mut self) {
        self.stop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_queue_drops_and_counts_without_blocking() {
        let mut inbox = Inbox::new(2);
        let feed = inbox.feed(Stream::Mip, "test");
        for i in 0..5 {
            assert!(feed.push(HostTime(i), vec![0; 10]));
        }
        let s = &inbox.sources()[0];
        assert_eq!(s.messages, 2);
        assert_eq!(s.dropped_messages, 3);
        assert_eq!(s.dropped_bytes, 30);
        assert!(inbox.recv_timeout(Duration::from_millis(1)).is_some());
        assert!(inbox.recv_timeout(Duration::from_millis(1)).is_some());
        assert!(inbox.recv_timeout(Duration::from_millis(1)).is_none());
    }

    #[test]
    fn processing_order_has_non_decreasing_times() {
        let mut inbox = Inbox::new(8);
        let a = inbox.feed(Stream::Mip, "a");
        let b = inbox.feed(Stream::Sbp, "b");
        a.push(HostTime(100), vec![1]);
        b.push(HostTime(90), vec![2]);
        a.push(HostTime(120), vec![3]);
        let t: Vec<i64> = std::iter::from_fn(|| inbox.recv_timeout(Duration::from_millis(1)))
            .map(|m| m.log_time.0)
            .collect();
        assert_eq!(t, vec![100, 100, 120]);
        assert_eq!(inbox.raised(), (1, 10));
    }

    #[test]
    fn a_gone_pipeline_stops_the_reader() {
        let mut inbox = Inbox::new(2);
        let feed = inbox.feed(Stream::Mip, "a");
        drop(inbox);
        assert!(!feed.push(HostTime(1), vec![1]));
    }

    proptest::proptest! {
        /// Whatever order two readers queue in, the processing order has non-decreasing
        /// times, no message is lost, and each time is raised only to its predecessor's.
        #[test]
        fn processing_times_never_decrease(times in proptest::collection::vec(0i64..1000, 1..200)) {
            let mut inbox = Inbox::new(1000);
            let a = inbox.feed(Stream::Mip, "a");
            let b = inbox.feed(Stream::Sbp, "b");
            for (k, t) in times.iter().enumerate() {
                let f = if k % 2 == 0 { &a } else { &b };
                f.push(HostTime(*t), vec![k as u8]);
            }
            let mut prev = i64::MIN;
            let mut n = 0;
            let mut raised = 0;
            while let Some(m) = inbox.recv_timeout(Duration::from_millis(1)) {
                let orig = times[n];
                proptest::prop_assert!(m.log_time.0 >= prev);
                proptest::prop_assert_eq!(m.log_time.0, orig.max(prev));
                if orig < prev {
                    raised += 1;
                }
                prev = m.log_time.0;
                n += 1;
            }
            proptest::prop_assert_eq!(n, times.len());
            proptest::prop_assert_eq!(inbox.raised().0, raised);
        }
    }
}
