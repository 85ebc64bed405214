//! LAS 1.4 and LAZ (through the `las` crate, `laz` feature): point format 6, ring as an Extra
//! Bytes dimension, optional OGC WKT coordinate reference system. LAS point records are encoded
//! here (the `las` crate's per-point path cost ~1 300 instructions a point); the tests hold them
//! byte for byte to the `las` crate's writer.
//!
//! Mapping of [`CloudPoint`] onto a format 6 point:
//!
//! | `CloudPoint` | LAS | rule |
//! |---|---|---|
//! | x y z | X Y Z | integers with scale 0.001 (default) and the options' offset, or one chosen from the first point (rounded down to whole metres) |
//! | `intensity` | Intensity | scaled to 16 bits as LAS 1.4 asks (× 256); read back as the rounded quotient |
//! | `time` | GPS Time | written as given: the producer gives adjusted standard GPS time (GPS seconds − 10⁹, the default [`GpsTimeType::Standard`]) or GPS week seconds ([`GpsTimeType::Week`]) |
//! | `return_type` | return number / number of returns | dual-return data: strongest = 1 of 2, last = 2 of 2, both = 1 of 1; without return types every point is 1 of 1 |
//! | `ring` | extra bytes dimension `ring` (unsigned char) | described by an Extra Bytes VLR (`LASF_Spec`/4), so laspy and PDAL see a `ring` dimension |
//!
//! Reading sets `has_intensity` / `has_time` only when some point has a non-zero value (format 6
//! always stores both), `has_ring` when the file has an extra bytes dimension named `ring`, and
//! `has_return_type` only when every point is 1 of 1, 1 of 2 or 2 of 2 and some point is of 2.
use crate::error::{CloudError, Format as Fmt, Result};
use crate::{CloudWriter, Fields};
use las::point::Format;
use las::{Builder, GpsTimeType, Point, Transform, Vector, Version, Vlr};
use lidarnav_core::{CloudPoint, PointCloud, ReturnType};
use std::io::{Read, Seek, Write};

/// Options of LAS/LAZ writing.
#[derive(Clone, Debug, PartialEq)]
pub struct LasOptions {
    /// Coordinate scale (default 0.001 m on every axis).
    pub scale: [f64; 3],
    /// Coordinate offset; `None`: the first point's coordinates rounded down to whole metres.
    pub offset: Option<[f64; 3]>,
    /// Coordinate reference system as OGC WKT (stored as the `LASF_Projection`/2112 VLR).
    pub wkt: Option<String>,
    /// What the `time` values are (default: adjusted standard GPS time).
    pub gps_time_type: GpsTimeType,
    /// `generating software` of the header.
    pub software: String,
}

impl Default for LasOptions {
    fn default() -> Self {
        LasOptions {
            scale: [0.001; 3],
            offset: None,
            wkt: None,
            gps_time_type: GpsTimeType::Standard,
            software: format!("lidarnav-cloudio {}", env!("CARGO_PKG_VERSION")),
        }
    }
}

/// Size of one Extra Bytes descriptor (LAS 1.4 R15, table 24).
const EXTRA_BYTES_DESCRIPTOR: usize = 192;

/// The Extra Bytes VLR describing one unsigned char dimension `name`.
fn extra_bytes_vlr(name: &str, description: &str) -> Vlr {
    let mut d = vec![0u8; EXTRA_BYTES_DESCRIPTOR];
    d[2] = 1; // data type 1: unsigned char
    d[3] = 0; // options: no no_data, min, max, scale, offset
    let n = name.as_bytes();
    d[4..4 + n.len().min(32)].copy_from_slice(&n[..n.len().min(32)]);
    let s = description.as_bytes();
    d[160..160 + s.len().min(32)].copy_from_slice(&s[..s.len().min(32)]);
    Vlr {
        user_id: "LASF_Spec".into(),
        record_id: 4,
        description: "Extra Bytes".into(),
        data: d,
    }
}

/// The byte offset (within a point's extra bytes) of the unsigned char dimension `name`, from
/// the Extra Bytes VLR.
fn extra_bytes_offset(header: &las::Header, name: &str) -> Option<usize> {
    let vlr = header
        .all_vlrs()
        .find(|v| v.user_id.trim_end_matches('\0') == "LASF_Spec" && v.record_id == 4)?;
    let mut offset = 0usize;
    for d in vlr.data.chunks_exact(EXTRA_BYTES_DESCRIPTOR) {
        let ty = d[2];
        let options = d[3];
        let size = match ty {
            0 => options as usize, // undocumented extra bytes: "options" holds the size
            1 | 2 => 1,
            3 | 4 => 2,
            5..=6 => 4,
            7..=10 => 8,
            // deprecated multi-value types (11..=30): sizes of 2 or 3 of the base types
            t @ 11..=30 => {
                let base = [1, 1, 2, 2, 4, 4, 8, 8, 4, 8][((t - 11) % 10) as usize];
                base * (2 + ((t - 11) / 10) as usize)
            }
            _ => return None,
        };
        let dname = String::from_utf8_lossy(&d[4..36]);
        if dname.trim_end_matches('\0') == name && ty == 1 {
            return Some(offset);
        }
        offset += size;
    }
    None
}

fn return_fields(rt: ReturnType, dual: bool) -> (u8, u8) {
    if !dual {
        return (1, 1);
    }
    match rt {
        ReturnType::Strongest => (1, 2),
        ReturnType::Last => (2, 2),
        ReturnType::Both => (1, 1),
    }
}

/// Length of a point format 6 record without extra bytes.
const FORMAT6_LEN: usize = 30;

/// Points encoded per buffer fill of the direct LAS writer (≈ 250 KiB of records).
const DIRECT_BATCH: usize = 8192;

/// `round()` of `n` (half away from zero, as [`f64::round`]) as an `i32`, or `None` when that
/// is outside the `i32` range or `n` is NaN: the same decision and value as the `las` crate's
/// `Transform::inverse`, without the (software, on x86-64 without SSE4.1) `round` call.
#[inline]
fn round_to_i32(n: f64) -> Option<i32> {
    // round(n) is within i32 exactly when n is in (i32::MIN − 0.5, i32::MAX + 0.5); both bounds
    // are exact in f64, and NaN fails both comparisons
    if !(n > -2_147_483_648.5 && n < 2_147_483_647.5) {
        return None;
    }
    // truncation toward zero, then the exact fractional part decides the rounding
    let t = n as i64;
    let frac = n - t as f64;
    let r = if frac >= 0.5 {
        t + 1
    } else if frac <= -0.5 {
        t - 1
    } else {
        t
    };
    i32::try_from(r).ok()
}

/// Header statistics of the direct writer: what `las::Header::add_point` gathers, in plain
/// arrays.
#[derive(Clone, Copy, Debug)]
struct Stats {
    count: u64,
    /// Points by return number (index 1..=15; index 0 is never counted, as in `las`).
    by_return: [u64; 16],
    /// Bounds of the unquantized coordinates (as `las::Bounds::grow` keeps them).
    min: [f64; 3],
    max: [f64; 3],
}

impl Default for Stats {
    fn default() -> Self {
        Stats {
            count: 0,
            by_return: [0; 16],
            min: [f64::INFINITY; 3],
            max: [f64::NEG_INFINITY; 3],
        }
    }
}

/// The uncompressed LAS writer: format 6 records are encoded straight into a reusable buffer;
/// the `las` crate only builds and writes the header and (E)VLRs.
struct DirectWriter<W: Write + Seek> {
    w: W,
    /// The header as written at the start (cleared counts and bounds).
    header: las::Header,
    /// Stream position of the header.
    start: u64,
    stats: Stats,
    buf: Vec<u8>,
    record_len: usize,
    scale: [f64; 3],
    offset: [f64; 3],
}

impl<W: Write + Seek> DirectWriter<W> {
    fn new(mut w: W, mut header: las::Header) -> Result<Self> {
        let start = w
            .stream_position()
            .map_err(|e| CloudError::io("finding the start of the LAS file", e))?;
        // what `las::Writer::new` does for an uncompressed file
        header.clear();
        header.write_to(&mut w)?;
        let record_len = header.point_format().len() as usize;
        let t = *header.transforms();
        Ok(DirectWriter {
            w,
            header,
            start,
            stats: Stats::default(),
            buf: Vec::new(),
            record_len,
            scale: [t.x.scale, t.y.scale, t.z.scale],
            offset: [t.x.offset, t.y.offset, t.z.offset],
        })
    }

    /// Encodes `points` into the buffer and adds them to the statistics. `Err(i)`: point `i`
    /// does not fit the scale and offset (the points before it are encoded).
    fn encode(&mut self, points: &[CloudPoint], f: Fields) -> std::result::Result<(), usize> {
        // a record length known at compile time lets the field stores go unchecked
        if self.record_len == FORMAT6_LEN + 1 {
            self.encode_records::<{ FORMAT6_LEN + 1 }>(points, f)
        } else {
            self.encode_records::<FORMAT6_LEN>(points, f)
        }
    }

    /// [`Self::encode`] for records of `LEN` bytes (30: no extra bytes, 31: the ring).
    fn encode_records<const LEN: usize>(
        &mut self,
        points: &[CloudPoint],
        f: Fields,
    ) -> std::result::Result<(), usize> {
        let len = LEN;
        let base = self.buf.len();
        // zeroed: flags, classification, user data, scan angle and point source id stay 0
        self.buf.resize(base + points.len() * len, 0);
        let out = &mut self.buf[base..];
        let (scale, offset) = (self.scale, self.offset);
        let st = &mut self.stats;
        let q = |v: f32, k: usize| round_to_i32((v as f64 - offset[k]) / scale[k]);
        for (i, (p, rec)) in points.iter().zip(out.chunks_exact_mut(len)).enumerate() {
            let (Some(x), Some(y), Some(z)) = (q(p.x, 0), q(p.y, 1), q(p.z, 2)) else {
                self.buf.truncate(base + i * len);
                return Err(i);
            };
            let (rn, nr) = return_fields(p.return_type, f.return_type);
            rec[0..4].copy_from_slice(&x.to_le_bytes());
            rec[4..8].copy_from_slice(&y.to_le_bytes());
            rec[8..12].copy_from_slice(&z.to_le_bytes());
            let intensity = if f.intensity {
                p.intensity as u16 * 256
            } else {
                0
            };
            rec[12..14].copy_from_slice(&intensity.to_le_bytes());
            rec[14] = (nr << 4) | rn;
            let t = if f.time { p.time } else { 0.0 };
            rec[22..30].copy_from_slice(&t.to_le_bytes());
            if LEN > FORMAT6_LEN {
                rec[FORMAT6_LEN] = p.ring;
            }
            st.count += 1;
            st.by_return[rn as usize] += 1;
            let v = [p.x as f64, p.y as f64, p.z as f64];
            for ((v, lo), hi) in v.into_iter().zip(&mut st.min).zip(&mut st.max) {
                // the comparisons of `las::Bounds::grow`
                if v < *lo {
                    *lo = v;
                }
                if v > *hi {
                    *hi = v;
                }
            }
        }
        Ok(())
    }

    /// Writes the buffered records.
    fn flush_buf(&mut self) -> Result<()> {
        let r = self
            .w
            .write_all(&self.buf)
            .map_err(|e| CloudError::io("writing LAS points", e));
        self.buf.clear();
        r
    }

    /// Completes the file as `las::Writer::close` does: point padding, EVLRs, then the header
    /// with counts and bounds, and leaves the stream at the start of the file.
    fn close(&mut self) -> Result<()> {
        let io = |e| CloudError::io("completing the LAS file", e);
        let padding = self.header.point_padding().clone();
        self.w.write_all(&padding).map_err(io)?;
        let start_of_first_evlr = self.w.stream_position().map_err(io)?;
        for evlr in self.header.evlrs() {
            evlr.clone().into_raw(true)?.write_to(&mut self.w)?;
        }
        let s = &self.stats;
        let mut h = self.header.clone();
        if s.count > 0 {
            // the bounds go through `las` (it rounds them outwards onto the scale grid)
            for v in [s.min, s.max] {
                h.add_point(&Point {
                    x: v[0],
                    y: v[1],
                    z: v[2],
                    return_number: 0,
                    ..Default::default()
                });
            }
        }
        let mut raw = h.into_raw()?;
        // counts as `las::Header::into_raw` derives them (LAS 1.4: large-file fields always,
        // legacy fields zero when they overflow 32 bits)
        raw.number_of_point_records = u32::try_from(s.count).unwrap_or(0);
        let mut legacy = [0u32; 5];
        for (l, n) in legacy.iter_mut().zip(&s.by_return[1..]) {
            *l = u32::try_from(*n).unwrap_or(0);
        }
        raw.number_of_points_by_return = legacy;
        let mut large = [0u64; 15];
        large.copy_from_slice(&s.by_return[1..]);
        raw.large_file = Some(las::raw::header::LargeFile {
            number_of_point_records: s.count,
            number_of_points_by_return: large,
        });
        if let Some(e) = raw.evlr.as_mut() {
            e.start_of_first_evlr = start_of_first_evlr;
        }
        self.w
            .seek(std::io::SeekFrom::Start(self.start))
            .map_err(io)?;
        raw.write_to(&mut self.w)?;
        self.w
            .seek(std::io::SeekFrom::Start(self.start))
            .map_err(io)?;
        self.w.flush().map_err(io)
    }
}

enum State<W: Write + Seek + Send + Sync + 'static> {
    /// Before the first point (the offset may come from it).
    Pending(W),
    /// LAZ (and the reference path): points go through the `las` crate one by one.
    Open(Box<las::Writer<W>>),
    /// LAS: records encoded here, header through the `las` crate.
    Direct(Box<DirectWriter<W>>),
    /// Finished; the `las` writer is kept for [`LasWriter::into_inner`].
    Closed(Box<las::Writer<W>>),
    /// Finished direct writer, kept for [`LasWriter::into_inner`].
    DirectClosed(Box<DirectWriter<W>>),
    Done,
}

/// Streaming LAS/LAZ writer (constant memory; header counts and bounds are written on
/// [`CloudWriter::finish`]).
///
/// LAS records are encoded directly (format 6, little endian) into a reusable buffer, with the
/// header statistics kept in plain arrays; the `las` crate writes the header and VLRs. LAZ goes
/// point by point through the `las` crate (compression dominates its cost). Both give the same
/// bytes as the `las` crate's own writer.
pub struct LasWriter<W: Write + Seek + Send + Sync + 'static> {
    state: State<W>,
    fields: Fields,
    opts: LasOptions,
    compressed: bool,
    /// Points through `las::Writer::write_point` even for LAS (the reference path of tests).
    per_point: bool,
    count: u64,
    format: Fmt,
}

impl<W: Write + Seek + Send + Sync + 'static> LasWriter<W> {
    /// A LAS (`compressed` false) or LAZ writer on `w`.
    pub fn new(w: W, fields: Fields, opts: LasOptions, compressed: bool) -> Result<Self> {
        Self::with_path(w, fields, opts, compressed, compressed)
    }

    fn with_path(
        w: W,
        fields: Fields,
        opts: LasOptions,
        compressed: bool,
        per_point: bool,
    ) -> Result<Self> {
        if opts.scale.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(CloudError::Options(format!(
                "LAS scale {:?} must be positive",
                opts.scale
            )));
        }
        if let Some(o) = opts.offset {
            if o.iter().any(|v| !v.is_finite()) {
                return Err(CloudError::Options(format!(
                    "LAS offset {o:?} is not finite"
                )));
            }
        }
        Ok(LasWriter {
            state: State::Pending(w),
            fields,
            opts,
            compressed,
            per_point,
            count: 0,
            format: if compressed { Fmt::Laz } else { Fmt::Las },
        })
    }

    /// The underlying writer, after [`CloudWriter::finish`] (`None` before).
    pub fn into_inner(self) -> Result<Option<W>> {
        match self.state {
            State::Closed(w) => Ok(Some(w.into_inner()?)),
            State::DirectClosed(d) => Ok(Some(d.w)),
            _ => Ok(None),
        }
    }

    fn header(&self, offset: [f64; 3]) -> Result<las::Header> {
        let mut b = Builder::from(Version::new(1, 4));
        let mut pf = Format::new(6)?;
        pf.is_compressed = self.compressed;
        if self.fields.ring {
            pf.extra_bytes = 1;
            b.vlrs.push(extra_bytes_vlr("ring", "laser index"));
        }
        b.point_format = pf;
        b.gps_time_type = self.opts.gps_time_type;
        b.generating_software = self.opts.software.clone();
        b.system_identifier = "lidarnav".into();
        // point formats 6-10 require the WKT bit of the global encoding
        b.has_wkt_crs = true;
        b.transforms = Vector {
            x: Transform {
                scale: self.opts.scale[0],
                offset: offset[0],
            },
            y: Transform {
                scale: self.opts.scale[1],
                offset: offset[1],
            },
            z: Transform {
                scale: self.opts.scale[2],
                offset: offset[2],
            },
        };
        let mut h = b.into_header()?;
        if let Some(wkt) = &self.opts.wkt {
            h.set_wkt_crs(wkt.as_bytes().to_vec())?;
        }
        Ok(h)
    }

    fn open(&mut self, first: Option<&CloudPoint>) -> Result<()> {
        if let State::Pending(_) = self.state {
            let offset = self.opts.offset.unwrap_or_else(|| match first {
                Some(p) => [
                    (p.x as f64).floor(),
                    (p.y as f64).floor(),
                    (p.z as f64).floor(),
                ],
                None => [0.0; 3],
            });
            let header = self.header(offset)?;
            let State::Pending(w) = std::mem::replace(&mut self.state, State::Done) else {
                return Err(CloudError::Finished);
            };
            self.state = if self.per_point {
                State::Open(Box::new(las::Writer::new(w, header)?))
            } else {
                State::Direct(Box::new(DirectWriter::new(w, header)?))
            };
        }
        Ok(())
    }

    /// The error for a point whose coordinates do not fit the scale and offset.
    fn unwritable(&self, p: &CloudPoint, index: u64) -> CloudError {
        let o = match &self.state {
            State::Open(w) => {
                let t = w.header().transforms();
                [t.x.offset, t.y.offset, t.z.offset]
            }
            State::Direct(d) => d.offset,
            _ => [f64::NAN; 3],
        };
        CloudError::Unwritable {
            format: self.format,
            index,
            msg: format!(
                "({}, {}, {}) is not finite or outside the integer range of scale {:?} and offset ({}, {}, {})",
                p.x, p.y, p.z, self.opts.scale, o[0], o[1], o[2]
            ),
        }
    }
}

impl<W: Write + Seek + Send + Sync + 'static> CloudWriter for LasWriter<W> {
    fn write_points(&mut self, points: &[CloudPoint]) -> Result<()> {
        if matches!(
            self.state,
            State::Done | State::Closed(_) | State::DirectClosed(_)
        ) {
            return Err(CloudError::Finished);
        }
        if points.is_empty() {
            return Ok(());
        }
        self.open(points.first())?;
        if let State::Direct(d) = &mut self.state {
            // batches keep the buffer small whatever the caller passes
            for batch in points.chunks(DIRECT_BATCH) {
                let encoded = d.encode(batch, self.fields);
                let written = encoded.err().unwrap_or(batch.len());
                self.count += written as u64;
                if let Err(e) = d.flush_buf() {
                    self.state = State::Done;
                    return Err(e);
                }
                if let Err(i) = encoded {
                    return Err(self.unwritable(&batch[i], self.count));
                }
            }
            return Ok(());
        }
        let State::Open(w) = &mut self.state else {
            return Err(CloudError::Finished);
        };
        let f = self.fields;
        let t = *w.header().transforms();
        let mut failed = None;
        for (i, p) in points.iter().enumerate() {
            let index = self.count + i as u64;
            // checked here, not by the `las` writer: it would already have counted the point
            // in the header's bounds, and then fail (and panic when dropped) on close
            let fits = |v: f32, t: &Transform| {
                let n = ((v as f64 - t.offset) / t.scale).round();
                v.is_finite() && n >= i32::MIN as f64 && n <= i32::MAX as f64
            };
            if !(fits(p.x, &t.x) && fits(p.y, &t.y) && fits(p.z, &t.z)) {
                self.count += i as u64;
                return Err(self.unwritable(p, index));
            }
            let (return_number, number_of_returns) = return_fields(p.return_type, f.return_type);
            let pt = Point {
                x: p.x as f64,
                y: p.y as f64,
                z: p.z as f64,
                intensity: if f.intensity {
                    p.intensity as u16 * 256
                } else {
                    0
                },
                return_number,
                number_of_returns,
                gps_time: Some(if f.time { p.time } else { 0.0 }),
                extra_bytes: if f.ring { vec![p.ring] } else { Vec::new() },
                ..Default::default()
            };
            if let Err(e) = w.write_point(pt) {
                failed = Some(e);
                break;
            }
        }
        if let Some(e) = failed {
            // the `las` writer panics when dropped after a failed close: give it up
            if let State::Open(w) = std::mem::replace(&mut self.state, State::Done) {
                std::mem::forget(w);
            }
            return Err(CloudError::Las(e));
        }
        self.count += points.len() as u64;
        Ok(())
    }

    fn finish(&mut self) -> Result<u64> {
        if matches!(
            self.state,
            State::Done | State::Closed(_) | State::DirectClosed(_)
        ) {
            return Err(CloudError::Finished);
        }
        self.open(None)?;
        match std::mem::replace(&mut self.state, State::Done) {
            State::Direct(mut d) => {
                d.close()?;
                self.state = State::DirectClosed(d);
            }
            State::Open(mut w) => {
                if let Err(e) = w.close() {
                    // the `las` writer panics when dropped after a failed close: give it up
                    std::mem::forget(w);
                    return Err(e.into());
                }
                self.state = State::Closed(w);
            }
            other => self.state = other,
        }
        Ok(self.count)
    }
}

/// Reads a whole LAS or LAZ file (the format is in the header).
pub fn read_las<R: Read + Seek + Send + Sync + 'static>(mut r: R) -> Result<PointCloud> {
    let io = |e| CloudError::io("measuring the LAS file", e);
    let file_len = r.seek(std::io::SeekFrom::End(0)).map_err(io)?;
    r.seek(std::io::SeekFrom::Start(0)).map_err(io)?;
    // the `las` crate multiplies header fields unchecked (a panic with overflow checks on):
    // check the raw header first
    let raw = las::raw::Header::read_from(&mut r)?;
    let n_raw = raw
        .large_file
        .map_or(raw.number_of_point_records as u64, |l| {
            l.number_of_point_records
        });
    if n_raw
        .checked_mul(raw.point_data_record_length as u64)
        .and_then(|b| b.checked_add(raw.offset_to_point_data as u64))
        .is_none()
    {
        return Err(CloudError::Data {
            format: Fmt::Las,
            offset: 0,
            msg: format!("header announces {n_raw} points: the file size overflows"),
        });
    }
    r.seek(std::io::SeekFrom::Start(0)).map_err(io)?;
    // and a last guard against other panics of the third-party decoders on corrupt input
    let guarded = std::panic::catch_unwind(std::panic::AssertUnwindSafe(move || {
        read_points(r, file_len)
    }));
    guarded.unwrap_or_else(|_| {
        Err(CloudError::Data {
            format: Fmt::Las,
            offset: 0,
            msg: "the LAS/LAZ decoder failed on corrupt data".into(),
        })
    })
}

fn read_points<R: Read + Seek + Send + Sync + 'static>(r: R, file_len: u64) -> Result<PointCloud> {
    let mut reader = las::Reader::new(r)?;
    let header = reader.header().clone();
    let ring_at = extra_bytes_offset(&header, "ring");
    let n = header.number_of_points();
    let record_len = header.point_format().len() as u64;
    if !header.point_format().is_compressed && n.saturating_mul(record_len) > file_len {
        return Err(CloudError::Truncated {
            format: Fmt::Las,
            what: format!(
                "the points: the header announces {n} points of {record_len} bytes, the file has {file_len} bytes"
            ),
            offset: file_len,
        });
    }
    let mut cloud = PointCloud {
        has_ring: ring_at.is_some(),
        ..Default::default()
    };
    cloud.points.reserve(n.min(1 << 20) as usize);
    let mut dual_ok = true;
    let mut dual_seen = false;
    let fmt = if header.point_format().is_compressed {
        Fmt::Laz
    } else {
        Fmt::Las
    };
    let mut pd = las::PointDataBuilder::new().for_header(&header).build();
    // batches of at most 16 MiB whatever the (possibly corrupt) record length says
    let batch = (16usize << 20) / pd.record_len().max(1);
    let batch = batch.clamp(1, 65_536) as u64;
    let mut index = 0u64;
    loop {
        let got = reader
            .fill_points(batch, &mut pd)
            .map_err(|e| CloudError::Data {
                format: fmt,
                offset: index,
                msg: format!("reading points from point {index} on: {e}"),
            })?;
        if got == 0 {
            break;
        }
        for p in pd.points() {
            let p = p.map_err(|e| CloudError::Data {
                format: fmt,
                offset: index,
                msg: format!("point {index}: {e}"),
            })?;
            index += 1;
            let return_type = match (p.return_number, p.number_of_returns) {
                (1, 2) => {
                    dual_seen = true;
                    ReturnType::Strongest
                }
                (2, 2) => {
                    dual_seen = true;
                    ReturnType::Last
                }
                (1, 1) => ReturnType::Both,
                _ => {
                    dual_ok = false;
                    ReturnType::default()
                }
            };
            let intensity = ((p.intensity as u32 + 128) >> 8).min(255) as u8;
            let time = p.gps_time.unwrap_or(0.0);
            cloud.has_intensity |= p.intensity != 0;
            cloud.has_time |= time != 0.0;
            cloud.points.push(CloudPoint {
                x: p.x as f32,
                y: p.y as f32,
                z: p.z as f32,
                intensity,
                ring: ring_at
                    .and_then(|o| p.extra_bytes.get(o).copied())
                    .unwrap_or(0),
                return_type,
                time,
            });
        }
    }
    cloud.has_return_type = dual_ok && dual_seen;
    if !cloud.has_return_type {
        for p in &mut cloud.points {
            p.return_type = ReturnType::default();
        }
    }
    Ok(cloud)
}

/// The WKT coordinate reference system of a LAS/LAZ file, if it has one.
pub fn read_wkt<R: Read + Seek + Send + Sync + 'static>(r: R) -> Result<Option<String>> {
    let reader = las::Reader::new(r)?;
    Ok(reader.header().get_wkt_crs_bytes().map(|b| {
        String::from_utf8_lossy(b)
            .trim_end_matches('\0')
            .to_string()
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::io::Cursor;

    /// The topocentric CRS `lidarnav cloud` writes (shortened; only its bytes matter here).
    const WKT: &str = r#"ENGCRS["lidarnav topocentric ENU",EDATUM["origin 47.0 8.0 500.0"],CS[Cartesian,3],AXIS["easting (E)",east],AXIS["northing (N)",north],AXIS["ellipsoidal height (h)",up],LENGTHUNIT["metre",1]]"#;

    /// What a writer produced: the error messages of its calls (in order) and, when finish
    /// succeeded, the file's bytes.
    #[derive(Debug, PartialEq)]
    struct Outcome {
        errors: Vec<String>,
        count: Option<u64>,
        bytes: Option<Vec<u8>>,
    }

    fn write(
        points: &[CloudPoint],
        fields: Fields,
        opts: &LasOptions,
        chunk: usize,
        per_point: bool,
    ) -> Outcome {
        let mut w = LasWriter::with_path(
            Cursor::new(Vec::new()),
            fields,
            opts.clone(),
            false,
            per_point,
        )
        .unwrap();
        let mut errors = Vec::new();
        for c in points.chunks(chunk.max(1)) {
            if let Err(e) = w.write_points(c) {
                errors.push(e.to_string());
            }
        }
        match w.finish() {
            Ok(n) => Outcome {
                errors,
                count: Some(n),
                bytes: Some(w.into_inner().unwrap().unwrap().into_inner()),
            },
            Err(e) => {
                errors.push(e.to_string());
                Outcome {
                    errors,
                    count: None,
                    bytes: None,
                }
            }
        }
    }

    /// The direct encoder against the `las` crate's per-point writer.
    fn same_bytes(points: &[CloudPoint], fields: Fields, opts: &LasOptions, chunk: usize) {
        let reference = write(points, fields, opts, chunk, true);
        let direct = write(points, fields, opts, chunk, false);
        assert_eq!(direct, reference);
    }

    fn varied_cloud() -> Vec<CloudPoint> {
        let rts = [ReturnType::Strongest, ReturnType::Last, ReturnType::Both];
        let mut v: Vec<CloudPoint> = (0..20_000)
            .map(|i| {
                let a = i as f32 * 0.0137;
                CloudPoint {
                    x: 312.25 + 40.0 * a.cos() * (i % 13) as f32,
                    y: -87.5 + 35.0 * a.sin(),
                    z: -2.0 + (i % 17) as f32 * 0.37,
                    intensity: (i * 7 % 256) as u8,
                    ring: (i % 16) as u8,
                    return_type: rts[i % 3],
                    time: 1.3e9 - 1e9 + i as f64 * 5.5e-5,
                }
            })
            .collect();
        // (more than one direct batch) exact ties at the 1 mm grid (x.0005 is not exact in f32; these are), extremes
        for x in [0.5f32, -0.5, 1.5, -1.5, 2.5, 1024.25, -1024.75, 0.0, -0.0] {
            v.push(CloudPoint {
                x,
                y: -x,
                z: x * 2.0,
                intensity: 255,
                ring: 255,
                return_type: ReturnType::Last,
                time: -0.0,
            });
        }
        v.push(CloudPoint {
            time: f64::MAX,
            ..CloudPoint::xyz(1e5, -1e5, 2e5)
        });
        v
    }

    #[test]
    fn direct_las_bytes_equal_las_crate_writer_on_a_varied_cloud() {
        let cloud = varied_cloud();
        let topo = LasOptions {
            wkt: Some(WKT.into()),
            ..Default::default()
        };
        let fields = [
            Fields::ALL,
            Fields::default(),
            Fields {
                intensity: true,
                time: true,
                ..Default::default()
            },
            Fields {
                ring: true,
                return_type: true,
                ..Default::default()
            },
        ];
        for f in fields {
            for chunk in [1, 777, 65_536] {
                same_bytes(&cloud, f, &topo, chunk);
            }
        }
        // ties at coarse scales, an explicit offset, a huge WKT stored as an EVLR
        let coarse = LasOptions {
            scale: [0.5, 1.0, 0.25],
            offset: Some([0.0, 0.5, -3.0]),
            ..Default::default()
        };
        same_bytes(&cloud, Fields::ALL, &coarse, 1000);
        let evlr = LasOptions {
            wkt: Some("X".repeat(70_000)),
            ..Default::default()
        };
        same_bytes(&cloud, Fields::ALL, &evlr, 1000);
        // no points at all
        same_bytes(&[], Fields::ALL, &topo, 10);
        // the file is non-trivial and reads back
        let out = write(&cloud, Fields::ALL, &topo, 777, false);
        let bytes = out.bytes.unwrap();
        assert!(out.errors.is_empty());
        let back = read_las(Cursor::new(bytes)).unwrap();
        assert_eq!(back.points.len(), cloud.len());
        assert!(back.has_ring && back.has_time && back.has_intensity && back.has_return_type);
    }

    #[test]
    fn direct_las_rejects_like_the_las_crate_writer() {
        let mut cloud = varied_cloud();
        cloud.truncate(100);
        let limits = LasOptions {
            offset: Some([0.0; 3]),
            ..Default::default()
        };
        // in range by a hair, then out of range, NaN, infinity
        for bad in [
            2_147_483.5f32,
            2_147_484.0,
            -2_147_484.0,
            f32::NAN,
            f32::INFINITY,
            f32::MAX,
        ] {
            let mut c = cloud.clone();
            c[40].y = bad;
            same_bytes(&c, Fields::ALL, &limits, 30);
            same_bytes(&c, Fields::ALL, &limits, 1);
        }
        let out = write(
            &[CloudPoint::xyz(0.0, f32::NAN, 0.0)],
            Fields::ALL,
            &limits,
            1,
            false,
        );
        assert_eq!(out.errors.len(), 1, "{out:?}");
    }

    #[test]
    fn round_to_i32_matches_f64_round_at_the_edges() {
        let reference = |n: f64| {
            let r = n.round();
            (r >= i32::MIN as f64 && r <= i32::MAX as f64).then_some(r as i32)
        };
        let edges = [
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.5,
            -1.5,
            2.5,
            0.5f64.next_down(),
            (-0.5f64).next_up(),
            4_503_599_627_370_495.5,
            2_147_483_647.0,
            2_147_483_647.5f64.next_down(),
            2_147_483_647.5,
            -2_147_483_648.0,
            (-2_147_483_648.5f64).next_up(),
            -2_147_483_648.5,
            1e300,
            -1e300,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
        ];
        for n in edges {
            assert_eq!(round_to_i32(n), reference(n), "{n}");
            assert_eq!(round_to_i32(-n), reference(-n), "{}", -n);
        }
    }

    fn coord() -> impl Strategy<Value = f32> {
        prop_oneof![
            8 => -5000.0f32..5000.0,
            1 => (-4_000_000i32..4_000_000).prop_map(|k| k as f32 * 0.0005),
            1 => prop::sample::select(vec![
                2_147_483.5f32,
                -2_147_483.5,
                2_147_484.0,
                f32::MAX,
                f32::MIN,
                f32::NAN,
                f32::INFINITY,
                -0.0,
            ]),
            1 => any::<f32>(),
        ]
    }

    fn point() -> impl Strategy<Value = CloudPoint> {
        (
            (coord(), coord(), coord()),
            any::<u8>(),
            any::<u8>(),
            0usize..3,
            prop_oneof![3 => -1e9f64..1e9, 1 => any::<f64>()],
        )
            .prop_map(|((x, y, z), intensity, ring, rt, time)| CloudPoint {
                x,
                y,
                z,
                intensity,
                ring,
                return_type: [ReturnType::Strongest, ReturnType::Last, ReturnType::Both][rt],
                time,
            })
    }

    proptest! {
        #[test]
        fn round_to_i32_matches_f64_round(n in prop_oneof![
            any::<f64>(),
            -3e9f64..3e9,
            (-2_147_483_650i64..2_147_483_650).prop_map(|k| k as f64 + 0.5),
        ]) {
            let r = n.round();
            let reference = (r >= i32::MIN as f64 && r <= i32::MAX as f64).then_some(r as i32);
            prop_assert_eq!(round_to_i32(n), reference);
        }

        #[test]
        fn direct_las_bytes_equal_las_crate_writer(
            points in prop::collection::vec(point(), 0..60),
            flags in any::<[bool; 4]>(),
            offset in prop::option::of(prop::array::uniform3(-1e4f64..1e4)),
            scale in prop::sample::select(vec![0.001, 0.01, 0.5, 1.0, 1e-7]),
            wkt in any::<bool>(),
            chunk in 1usize..25,
        ) {
            let fields = Fields {
                intensity: flags[0],
                ring: flags[1],
                time: flags[2],
                return_type: flags[3],
            };
            let opts = LasOptions {
                scale: [scale; 3],
                offset,
                wkt: wkt.then(|| WKT.to_string()),
                ..Default::default()
            };
            let reference = write(&points, fields, &opts, chunk, true);
            let direct = write(&points, fields, &opts, chunk, false);
            prop_assert_eq!(direct, reference);
        }
    }
}
