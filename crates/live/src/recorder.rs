//! The raw recording of a live run: a bounded writer thread that never stalls its callers.
//!
//! [`Recorder::record`] queues a copy of the message and returns at once; when the queue is
//! full (the disk is slower than the sensors) the message is dropped from the recording and
//! counted. The writer thread closes a chunk at least every second (also when the inputs
//! pause: an idle flush), so a crash or a full disk loses at most the open chunk. The first
//! write error is logged and counted, the file is left as it is (every closed chunk stays
//! readable), and every later message is counted as lost; [`Recorder::health`] tells the
//! pipeline, which continues or holds as configured ([`OnError`]).
use lidarnav_core::HostTime;
use lidarnav_record::{RecordWriter, Stream};
use std::io::{Seek, Write};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// What the process does when the recording fails (`[record] on_error`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OnError {
    /// Go on (driving, mapping) without the recording; the loss is reported.
    #[default]
    Continue,
    /// Hold: stop the vehicle (a survey ends and writes its outputs).
    Hold,
}

enum Cmd {
    Write(Stream, HostTime, Vec<u8>),
    Finish,
}

#[derive(Default)]
struct Shared {
    written: AtomicU64,
    written_bytes: AtomicU64,
    dropped: AtomicU64,
    lost: AtomicU64,
    errors: AtomicU64,
    failed: AtomicBool,
    last_error: Mutex<Option<String>>,
}

/// An error and its causes, each once (a cause already in its parent's text is left out).
fn chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(c) = src {
        let t = c.to_string();
        if !s.contains(&t) {
            s.push_str(": ");
            s.push_str(&t);
        }
        src = c.source();
    }
    s
}

/// The recording's counts.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct RecorderReport {
    /// Messages written.
    pub written: u64,
    /// Payload bytes written.
    pub written_bytes: u64,
    /// Messages dropped because the writer's queue was full.
    pub dropped: u64,
    /// Messages not written because the recording had failed.
    pub lost: u64,
    /// Write errors (the first one ends writing).
    pub errors: u64,
    /// The recording failed (see `last_error`).
    pub failed: bool,
    pub last_error: Option<String>,
    /// The summary and footer were written (the file is complete).
    pub finished: bool,
}

/// The writer thread and its queue.
pub struct Recorder {
    tx: Option<SyncSender<Cmd>>,
    thread: Option<JoinHandle<bool>>,
    shared: Arc<Shared>,
}

impl Recorder {
    /// Starts the writer thread on `writer` with a queue of `queue` messages.
    pub fn start<W: Write + Seek + Send + 'static>(writer: RecordWriter<W>, queue: usize) -> Self {
        let (tx, rx) = mpsc::sync_channel::<Cmd>(queue.max(1));
        let shared = Arc::new(Shared::default());
        let sh = shared.clone();
        let thread = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || {
                let mut w = Some(writer);
                let mut dirty = false;
                let mut last_flush = Instant::now();
                let fail = |w: &mut Option<RecordWriter<W>>, e: &lidarnav_record::RecordError| {
                    sh.errors.fetch_add(1, Ordering::Relaxed);
                    if !sh.failed.swap(true, Ordering::Relaxed) {
                        tracing::error!(error = %e, "the recording failed; going on without it");
                    }
                    if let Ok(mut l) = sh.last_error.lock() {
                        *l = Some(chain(e));
                    }
                    // leave the file as it is: every closed chunk stays readable
                    *w = None;
                };
                loop {
                    match rx.recv_timeout(Duration::from_millis(200)) {
                        Ok(Cmd::Write(stream, t, data)) => {
                            let Some(wr) = w.as_mut() else {
                                sh.lost.fetch_add(1, Ordering::Relaxed);
                                continue;
                            };
                            match wr.write_raw(&stream, t, &data) {
                                Ok(()) => {
                                    sh.written.fetch_add(1, Ordering::Relaxed);
                                    sh.written_bytes
                                        .fetch_add(data.len() as u64, Ordering::Relaxed);
                                    dirty = true;
                                }
                                Err(e) => {
                                    sh.lost.fetch_add(1, Ordering::Relaxed);
                                    fail(&mut w, &e);
                                }
                            }
                        }
                        Ok(Cmd::Finish) | Err(RecvTimeoutError::Disconnected) => break,
                        Err(RecvTimeoutError::Timeout) => {}
                    }
                    // idle flush: the open chunk is closed within a second also when the
                    // inputs pause
                    if dirty && last_flush.elapsed() >= Duration::from_millis(900) {
                        if let Some(wr) = w.as_mut() {
                            if let Err(e) = wr.flush() {
                                fail(&mut w, &e);
                            }
                        }
                        dirty = false;
                        last_flush = Instant::now();
                    }
                }
                match w.as_mut().map(|wr| wr.finish()) {
                    Some(Ok(_)) => {
                        // the writer goes out of scope here and flushes its buffer
                        drop(w);
                        true
                    }
                    Some(Err(e)) => {
                        fail(&mut w, &e);
                        false
                    }
                    None => false,
                }
            })
            .ok();
        Recorder {
            tx: Some(tx),
            thread,
            shared,
        }
    }

    /// Queues one message without blocking (a full queue drops it, counted).
    pub fn record(&self, stream: &Stream, time: HostTime, bytes: &[u8]) {
        let Some(tx) = &self.tx else { return };
        match tx.try_send(Cmd::Write(stream.clone(), time, bytes.to_vec())) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => {
                let d = self.shared.dropped.fetch_add(1, Ordering::Relaxed);
                if d.is_multiple_of(1000) {
                    tracing::warn!(dropped = d + 1, "recording queue full: message dropped");
                }
            }
            Err(TrySendError::Disconnected(_)) => {
                self.shared.lost.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// The counts so far.
    pub fn health(&self) -> RecorderReport {
        let s = &self.shared;
        RecorderReport {
            written: s.written.load(Ordering::Relaxed),
            written_bytes: s.written_bytes.load(Ordering::Relaxed),
            dropped: s.dropped.load(Ordering::Relaxed),
            lost: s.lost.load(Ordering::Relaxed),
            errors: s.errors.load(Ordering::Relaxed),
            failed: s.failed.load(Ordering::Relaxed),
            last_error: s.last_error.lock().ok().and_then(|l| l.clone()),
            finished: false,
        }
    }

    /// Writes what is queued, finishes the file (summary and footer) and stops the thread.
    pub fn finish(mut self) -> RecorderReport {
        self.stop()
    }

    fn stop(&mut self) -> RecorderReport {
        if let Some(tx) = self.tx.take() {
            // blocks until the queue has room: the writer drains it
            let _ = tx.send(Cmd::Finish);
        }
        let finished = self
            .thread
            .take()
            .map(|t| t.join().unwrap_or(false))
            .unwrap_or(false);
        RecorderReport {
            finished,
            ..self.health()
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if self.tx.is_some() {
            self.stop();
        }
    }
}
