//! The recording survives a failing disk: the writer fails after N bytes, the callers are never
//! blocked, the failure is reported, and what was written before stays readable.
#![allow(clippy::unwrap_used)]
use lidarnav_core::HostTime;
use lidarnav_live::{Recorder, Stream};
use lidarnav_record::{McapReader, RecordWriter, WriterOptions};
use std::io::{Cursor, Seek, SeekFrom, Write};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A file that takes `limit` bytes and then fails every write, like a full disk.
#[derive(Clone)]
struct FullDisk {
    buf: Arc<Mutex<Cursor<Vec<u8>>>>,
    limit: u64,
}

impl Write for FullDisk {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        let mut c = self.buf.lock().unwrap();
        let room = self.limit.saturating_sub(c.position()) as usize;
        if room == 0 {
            return Err(std::io::Error::other("No space left on device (simulated)"));
        }
        let n = room.min(b.len());
        c.write(&b[..n])
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Seek for FullDisk {
    fn seek(&mut self, p: SeekFrom) -> std::io::Result<u64> {
        self.buf.lock().unwrap().seek(p)
    }
}

fn packet(i: u64) -> Vec<u8> {
    (0..1206).map(|k| ((i * 7 + k) % 251) as u8).collect()
}

#[test]
fn a_full_disk_is_survived_and_the_prefix_stays_readable() {
    let disk = FullDisk {
        buf: Arc::new(Mutex::new(Cursor::new(Vec::new()))),
        limit: 600_000,
    };
    // small chunks (0.05 s of log time), so several close before the disk is full
    let opts = WriterOptions {
        max_chunk_duration: Duration::from_millis(50),
        compression: None,
        ..Default::default()
    };
    let w = RecordWriter::new(disk.clone(), opts).unwrap();
    let rec = Recorder::start(w, 64);
    let t0 = HostTime(1_781_517_600_000_000_000);
    let n = 3000u64;
    let started = Instant::now();
    let mut worst = Duration::ZERO;
    for i in 0..n {
        let c = Instant::now();
        rec.record(
            &Stream::VlpData,
            t0.add_secs(i as f64 * 0.001326),
            &packet(i),
        );
        worst = worst.max(c.elapsed());
        // paced a little so the writer keeps up until the disk is full
        if i % 50 == 0 {
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    let report = rec.finish();
    assert!(report.failed, "{report:?}");
    assert!(report.errors >= 1);
    assert!(
        report
            .last_error
            .as_deref()
            .unwrap_or("")
            .contains("No space left"),
        "{report:?}"
    );
    // every message is accounted for
    assert_eq!(
        report.written + report.dropped + report.lost,
        n,
        "{report:?}"
    );
    assert!(report.lost > 0, "{report:?}");
    // the callers never waited for the disk
    assert!(worst < Duration::from_millis(50), "record() took {worst:?}");
    assert!(started.elapsed() < Duration::from_secs(20));
    // the prefix decodes: whole chunks, every message as written
    let bytes = disk.buf.lock().unwrap().get_ref().clone();
    assert!(bytes.len() as u64 <= 600_000);
    let mut r = McapReader::new(Cursor::new(bytes)).unwrap();
    let mut got = 0u64;
    let mut last = None;
    while let Some(m) = r.next_message() {
        let m = m.unwrap();
        assert_eq!(m.stream(), Stream::VlpData);
        let i = (m.log_time.secs_since(t0) / 0.001326).round() as u64;
        assert_eq!(m.data, packet(i), "message {i} differs");
        assert!(last.is_none_or(|l| i > l));
        last = Some(i);
        got += 1;
    }
    assert!(got > 100, "only {got} messages readable");
    assert!(got <= report.written);
    assert!(r.report().loss.is_some(), "a cut file must report its loss");
}

#[test]
fn a_healthy_recording_is_complete() {
    let disk = FullDisk {
        buf: Arc::new(Mutex::new(Cursor::new(Vec::new()))),
        limit: u64::MAX,
    };
    let w = RecordWriter::new(disk.clone(), WriterOptions::default()).unwrap();
    let rec = Recorder::start(w, 10_000);
    let t0 = HostTime(1_781_517_600_000_000_000);
    for i in 0..500 {
        rec.record(&Stream::Mip, t0.add_secs(i as f64 * 0.01), &[i as u8; 40]);
    }
    let report = rec.finish();
    assert_eq!((report.written, report.dropped, report.lost), (500, 0, 0));
    assert!(report.finished && !report.failed);
    let bytes = disk.buf.lock().unwrap().get_ref().clone();
    let mut r = McapReader::new(Cursor::new(bytes)).unwrap();
    let mut got = 0;
    while let Some(m) = r.next_message() {
        assert_eq!(m.unwrap().data, vec![got as u8; 40]);
        got += 1;
    }
    assert_eq!(got, 500);
    assert!(r.report().complete);
}
