//! What kind of file an input is: by its content first, the extension only as a hint.
//!
//! - MCAP and pcap / pcapng files start with magic bytes ([`MCAP_MAGIC`], the pcap and pcapng
//!   magic numbers in either byte order, µs or ns);
//! - raw serial logs have none: the first [`SNIFF_BYTES`] bytes are run through both framers
//!   (`lidarnav-sbp`'s, CRC-16, and `lidarnav-mip`'s, Fletcher-16 with fields that must tile
//!   the payload), and the framing whose checksummed frames cover more of those bytes wins if
//!   it found at least [`MIN_FRAMES`] frames (or, in a shorter file, frames covering half of
//!   it). One random candidate in 65 536 passes either checksum, so three good frames never
//!   happen by chance;
//! - the extension decides only when the content says nothing (a serial log of garbage or an
//!   empty one); a forced format (`--format`) always wins.
//!
//! Every disagreement between what was chosen, the content and the extension is kept in the
//! [`Detection`] so that the caller can say it ([`Detection::notes`]).
use crate::{RecordError, Result};
use std::fmt;
use std::io::Read;
use std::path::Path;

/// The first bytes of every MCAP file.
pub const MCAP_MAGIC: [u8; 8] = *b"\x89MCAP0\r\n";
/// How many bytes of a file the serial framers look at.
pub const SNIFF_BYTES: usize = 64 * 1024;
/// Checksummed frames a serial framing must find to recognise a file.
pub const MIN_FRAMES: u64 = 3;

const PCAP_MAGICS: [[u8; 4]; 4] = [
    [0xd4, 0xc3, 0xb2, 0xa1],
    [0xa1, 0xb2, 0xc3, 0xd4],
    [0x4d, 0x3c, 0xb2, 0xa1],
    [0xa1, 0xb2, 0x3c, 0x4d],
];
const PCAPNG_MAGIC: [u8; 4] = [0x0a, 0x0d, 0x0d, 0x0a];
const GZIP_MAGIC: [u8; 2] = [0x1f, 0x8b];

/// What kind of file a source reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SourceKind {
    /// A lidarnav (or any) MCAP recording.
    Mcap,
    /// A pcap or pcapng capture of UDP datagrams.
    Pcap,
    /// A raw SBP serial log.
    #[serde(rename = "sbp")]
    SbpLog,
    /// A raw MIP serial log.
    #[serde(rename = "mip")]
    MipLog,
}

impl SourceKind {
    /// Every kind.
    pub const ALL: [SourceKind; 4] = [
        SourceKind::Mcap,
        SourceKind::Pcap,
        SourceKind::SbpLog,
        SourceKind::MipLog,
    ];

    /// Short name, as `--format` takes it: `mcap`, `pcap`, `sbp`, `mip`.
    pub fn short_name(self) -> &'static str {
        match self {
            SourceKind::Mcap => "mcap",
            SourceKind::Pcap => "pcap",
            SourceKind::SbpLog => "sbp",
            SourceKind::MipLog => "mip",
        }
    }

    /// The kind of a short name (see [`SourceKind::short_name`]).
    pub fn from_short_name(s: &str) -> Option<SourceKind> {
        SourceKind::ALL.into_iter().find(|k| k.short_name() == s)
    }

    /// The kind a file extension stands for: `.mcap`; `.pcap`, `.pcapng`; `.sbp`; `.bin`,
    /// `.mip` (case-insensitive).
    pub fn from_extension(ext: &str) -> Option<SourceKind> {
        match ext.to_ascii_lowercase().as_str() {
            "mcap" => Some(SourceKind::Mcap),
            "pcap" | "pcapng" => Some(SourceKind::Pcap),
            "sbp" => Some(SourceKind::SbpLog),
            "bin" | "mip" => Some(SourceKind::MipLog),
            _ => None,
        }
    }

    /// The name with its indefinite article: "an SBP serial log".
    pub fn with_article(self) -> &'static str {
        match self {
            SourceKind::Mcap => "an MCAP recording",
            SourceKind::Pcap => "a pcap/pcapng capture",
            SourceKind::SbpLog => "an SBP serial log",
            SourceKind::MipLog => "a MIP serial log",
        }
    }

    /// Whether files of this kind start with magic bytes.
    pub fn has_magic(self) -> bool {
        matches!(self, SourceKind::Mcap | SourceKind::Pcap)
    }
}

impl fmt::Display for SourceKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            SourceKind::Mcap => "MCAP recording",
            SourceKind::Pcap => "pcap/pcapng capture",
            SourceKind::SbpLog => "SBP serial log",
            SourceKind::MipLog => "MIP serial log",
        })
    }
}

/// What the content of a file says it is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(tag = "by", rename_all = "snake_case")]
pub enum Evidence {
    /// The file starts with the format's magic bytes.
    Magic { kind: SourceKind },
    /// A serial framing found `frames` checksummed frames covering `bytes` of the first
    /// `sniffed` bytes; the other framing found `other_frames`.
    Frames {
        kind: SourceKind,
        frames: u64,
        bytes: u64,
        sniffed: u64,
        other_frames: u64,
    },
}

impl Evidence {
    /// The kind the content shows.
    pub fn kind(&self) -> SourceKind {
        match *self {
            Evidence::Magic { kind } | Evidence::Frames { kind, .. } => kind,
        }
    }
}

impl fmt::Display for Evidence {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Evidence::Magic { kind } => write!(f, "it starts with the {kind} magic bytes"),
            Evidence::Frames {
                kind,
                frames,
                bytes,
                sniffed,
                ..
            } => {
                let what = if kind == SourceKind::SbpLog {
                    "SBP frames with a good CRC"
                } else {
                    "MIP packets with a good checksum"
                };
                write!(
                    f,
                    "{frames} {what} in its first {sniffed} bytes, covering {bytes} of them"
                )
            }
        }
    }
}

/// How the format was chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Basis {
    /// Given by the caller (`--format`).
    Forced,
    /// Recognised by the content.
    Content,
    /// The content says nothing; the extension decided.
    Extension,
}

/// The format of a file and why.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Detection {
    /// The kind the file is read as.
    pub kind: SourceKind,
    pub basis: Basis,
    /// What the content showed, if anything.
    pub content: Option<Evidence>,
    /// The file's extension (lower case, without the dot), if it has one.
    pub extension: Option<String>,
    /// The kind the extension stands for, if it stands for one.
    pub extension_kind: Option<SourceKind>,
}

impl Detection {
    /// What the user should be told: disagreements between the choice, the content and the
    /// extension, and a choice made on the extension alone. Empty when all agree.
    pub fn notes(&self) -> Vec<String> {
        let mut v = Vec::new();
        let ext = self.extension.as_deref().unwrap_or("");
        match (self.basis, self.content) {
            (Basis::Forced, Some(c)) if c.kind() != self.kind => v.push(format!(
                "the content looks like {} ({c}), but it is read as {} as --format says",
                c.kind().with_article(),
                self.kind.with_article()
            )),
            (Basis::Content, Some(c)) => {
                if let Some(e) = self.extension_kind.filter(|e| *e != c.kind()) {
                    v.push(format!(
                        "the extension .{ext} stands for {}, but the content is {} ({c}); \
                         reading it as {} (give --format {} to override)",
                        e.with_article(),
                        c.kind().with_article(),
                        self.kind.with_article(),
                        e.short_name()
                    ));
                }
            }
            (Basis::Extension, _) => v.push(format!(
                "no valid SBP frames or MIP packets in its first {SNIFF_BYTES} bytes; reading it \
                 as {} because of its extension .{ext}",
                self.kind.with_article()
            )),
            _ => {}
        }
        v
    }

    /// One line for a report: `SBP serial log (by content: …)`.
    pub fn describe(&self) -> String {
        match (self.basis, self.content) {
            (Basis::Forced, _) => format!("{}, as --format says", self.kind),
            (Basis::Content, Some(c)) => format!("{}, recognised by its content: {c}", self.kind),
            _ => format!(
                "{}, by its extension .{} (the content says nothing)",
                self.kind,
                self.extension.as_deref().unwrap_or("")
            ),
        }
    }
}

/// What the content of `head` (the first bytes of a file; `whole` when that is all of it)
/// shows, if anything.
pub fn sniff(head: &[u8], whole: bool) -> Option<Evidence> {
    if head.starts_with(&MCAP_MAGIC) {
        return Some(Evidence::Magic {
            kind: SourceKind::Mcap,
        });
    }
    if head.len() >= 4 {
        let m = [head[0], head[1], head[2], head[3]];
        if PCAP_MAGICS.contains(&m) || m == PCAPNG_MAGIC {
            return Some(Evidence::Magic {
                kind: SourceKind::Pcap,
            });
        }
    }
    let head = &head[..head.len().min(SNIFF_BYTES)];
    let (sbp_frames, sbp_bytes) = sbp_coverage(head);
    let (mip_frames, mip_bytes) = mip_coverage(head);
    let enough = |frames: u64, bytes: u64| {
        frames >= MIN_FRAMES || (whole && frames > 0 && 2 * bytes >= head.len() as u64)
    };
    let sniffed = head.len() as u64;
    let sbp = enough(sbp_frames, sbp_bytes).then_some(Evidence::Frames {
        kind: SourceKind::SbpLog,
        frames: sbp_frames,
        bytes: sbp_bytes,
        sniffed,
        other_frames: mip_frames,
    });
    let mip = enough(mip_frames, mip_bytes).then_some(Evidence::Frames {
        kind: SourceKind::MipLog,
        frames: mip_frames,
        bytes: mip_bytes,
        sniffed,
        other_frames: sbp_frames,
    });
    match (sbp, mip) {
        (Some(s), Some(m)) => Some(if mip_bytes > sbp_bytes { m } else { s }),
        (s, m) => s.or(m),
    }
}

/// Checksummed SBP frames in `bytes` and the bytes they cover.
fn sbp_coverage(bytes: &[u8]) -> (u64, u64) {
    let mut f = lidarnav_sbp::Framer::new();
    f.push(bytes);
    f.finish();
    let (mut n, mut covered) = (0u64, 0u64);
    while let Some(fr) = f.next_frame() {
        n += 1;
        // preamble, type, sender, length (6) + payload + CRC (2)
        covered += 8 + fr.payload.len() as u64;
    }
    (n, covered)
}

/// Checksummed MIP packets whose fields tile their payload, and the bytes they cover.
fn mip_coverage(bytes: &[u8]) -> (u64, u64) {
    let mut f = lidarnav_mip::Framer::new();
    f.push(bytes);
    f.finish();
    let (mut n, mut covered) = (0u64, 0u64);
    while let Some(p) = f.next_packet() {
        if p.fields().all(|x| x.is_ok()) {
            n += 1;
            // sync (2), set, length (4) + payload + checksum (2)
            covered += 6 + p.payload.len() as u64;
        }
    }
    (n, covered)
}

/// The first bytes as hex, for messages.
fn hex_head(head: &[u8]) -> String {
    head.iter()
        .take(8)
        .map(|b| format!("{b:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Decides the format of the file at `path` (see the module docs); `forced` is `--format`.
pub fn detect(path: &Path, forced: Option<SourceKind>) -> Result<Detection> {
    let f =
        std::fs::File::open(path).map_err(|e| RecordError::io("opening the file", e).at(path))?;
    let mut head = Vec::with_capacity(SNIFF_BYTES);
    f.take(SNIFF_BYTES as u64 + 1)
        .read_to_end(&mut head)
        .map_err(|e| RecordError::io("reading the start of the file", e).at(path))?;
    let whole = head.len() <= SNIFF_BYTES;
    head.truncate(SNIFF_BYTES);
    detect_bytes(path, &head, whole, forced)
}

/// [`detect`] on the first bytes of the file at `path` (`whole`: they are all of it).
pub fn detect_bytes(
    path: &Path,
    head: &[u8],
    whole: bool,
    forced: Option<SourceKind>,
) -> Result<Detection> {
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    let extension_kind = extension.as_deref().and_then(SourceKind::from_extension);
    let content = sniff(head, whole);
    let (kind, basis) = match (forced, content, extension_kind) {
        (Some(k), _, _) => (k, Basis::Forced),
        (None, Some(c), _) => (c.kind(), Basis::Content),
        (None, None, Some(e)) if !e.has_magic() => (e, Basis::Extension),
        (None, None, claimed) => {
            return Err(RecordError::Unrecognised {
                claimed,
                head: hex_head(head),
                empty: head.is_empty(),
                gzip: head.starts_with(&GZIP_MAGIC),
            }
            .at(path))
        }
    };
    Ok(Detection {
        kind,
        basis,
        content,
        extension,
        extension_kind,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn sbp_frames(n: usize) -> Vec<u8> {
        let mut v = Vec::new();
        for i in 0..n {
            v.extend(lidarnav_sbp::build_frame(0x0102, 1, &[i as u8; 11]).unwrap());
        }
        v
    }

    fn mip_packets(n: usize) -> Vec<u8> {
        let mut v = Vec::new();
        for i in 0..n {
            v.extend(lidarnav_mip::build_packet(0x80, &[(0x05, &[i as u8; 12][..])]).unwrap());
        }
        v
    }

    #[test]
    fn magic_bytes_decide() {
        let mut m = MCAP_MAGIC.to_vec();
        m.extend(sbp_frames(5));
        assert_eq!(sniff(&m, true).unwrap().kind(), SourceKind::Mcap);
        for magic in PCAP_MAGICS.iter().chain([&PCAPNG_MAGIC]) {
            let mut p = magic.to_vec();
            p.extend(mip_packets(5));
            assert_eq!(sniff(&p, true).unwrap().kind(), SourceKind::Pcap);
        }
    }

    #[test]
    fn serial_framings_are_told_apart() {
        assert_eq!(
            sniff(&sbp_frames(5), true).unwrap().kind(),
            SourceKind::SbpLog
        );
        assert_eq!(
            sniff(&mip_packets(5), true).unwrap().kind(),
            SourceKind::MipLog
        );
        // a log that starts inside a frame and has some noise is still recognised
        let mut v = vec![0x13, 0x55, 0x02];
        v.extend(sbp_frames(4));
        assert_eq!(sniff(&v, false).unwrap().kind(), SourceKind::SbpLog);
        // one frame in a long stream is not enough; one frame that is the whole file is
        assert_eq!(
            sniff(&sbp_frames(1), true).unwrap().kind(),
            SourceKind::SbpLog
        );
        let mut long = sbp_frames(1);
        long.extend(vec![0u8; 1000]);
        assert_eq!(sniff(&long, true), None);
        assert_eq!(sniff(b"hello world, not a sensor log\n", true), None);
        assert_eq!(sniff(b"", true), None);
    }

    #[test]
    fn content_wins_over_the_extension_and_says_so() {
        let d = detect_bytes(Path::new("x.bin"), &sbp_frames(5), true, None).unwrap();
        assert_eq!((d.kind, d.basis), (SourceKind::SbpLog, Basis::Content));
        let notes = d.notes();
        assert_eq!(notes.len(), 1);
        assert!(notes[0].contains("MIP serial log") && notes[0].contains("SBP serial log"));
        let d = detect_bytes(Path::new("x.sbp"), &sbp_frames(5), true, None).unwrap();
        assert!(d.notes().is_empty());
        let d = detect_bytes(Path::new("x"), &mip_packets(5), true, None).unwrap();
        assert_eq!(d.kind, SourceKind::MipLog);
        assert!(d.notes().is_empty());
    }

    #[test]
    fn forced_format_wins_and_a_disagreeing_content_is_noted() {
        let d = detect_bytes(
            Path::new("x.sbp"),
            &sbp_frames(5),
            true,
            Some(SourceKind::MipLog),
        )
        .unwrap();
        assert_eq!((d.kind, d.basis), (SourceKind::MipLog, Basis::Forced));
        assert_eq!(d.notes().len(), 1);
    }

    #[test]
    fn unknown_content_falls_back_to_serial_extensions_only() {
        let d = detect_bytes(Path::new("x.sbp"), b"garbage", true, None).unwrap();
        assert_eq!((d.kind, d.basis), (SourceKind::SbpLog, Basis::Extension));
        assert_eq!(d.notes().len(), 1);
        for name in ["x.pcap", "x.mcap", "x.txt", "x"] {
            let e = detect_bytes(Path::new(name), b"garbage!", true, None).unwrap_err();
            assert!(matches!(e, RecordError::AtPath { .. }), "{name}: {e}");
        }
    }
}
