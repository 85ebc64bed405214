//! LAS 1.4 and LAZ (through the `las` crate, `laz` feature): point format 6, ring as an Extra
//! Bytes dimension, optional OGC WKT coordinate reference system.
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

enum State<W: Write + Seek + Send + Sync + 'static> {
    /// Before the first point (the offset may come from it).
    Pending(W),
    Open(Box<las::Writer<W>>),
    /// Finished; the `las` writer is kept for [`LasWriter::into_inner`].
    Closed(Box<las::Writer<W>>),
    Done,
}

/// Streaming LAS/LAZ writer (constant memory; the `las` crate writes the header's counts and
/// bounds on [`CloudWriter::finish`]).
pub struct LasWriter<W: Write + Seek + Send + Sync + 'static> {
    state: State<W>,
    fields: Fields,
    opts: LasOptions,
    compressed: bool,
    count: u64,
    format: Fmt,
}

impl<W: Write + Seek + Send + Sync + 'static> LasWriter<W> {
    /// A LAS (`compressed` false) or LAZ writer on `w`.
    pub fn new(w: W, fields: Fields, opts: LasOptions, compressed: bool) -> Result<Self> {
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
            count: 0,
            format: if compressed { Fmt::Laz } else { Fmt::Las },
        })
    }

    /// The underlying writer, after [`CloudWriter::finish`] (`None` before).
    pub fn into_inner(self) -> Result<Option<W>> {
        match self.state {
            State::Closed(w) => Ok(Some(w.into_inner()?)),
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
            self.state = State::Open(Box::new(las::Writer::new(w, header)?));
        }
        Ok(())
    }
}

impl<W: Write + Seek + Send + Sync + 'static> CloudWriter for LasWriter<W> {
    fn write_points(&mut self, points: &[CloudPoint]) -> Result<()> {
        if matches!(self.state, State::Done | State::Closed(_)) {
            return Err(CloudError::Finished);
        }
        if points.is_empty() {
            return Ok(());
        }
        self.open(points.first())?;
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
                return Err(CloudError::Unwritable {
                    format: self.format,
                    index,
                    msg: format!(
                        "({}, {}, {}) is not finite or outside the integer range of scale {:?} and offset ({}, {}, {})",
                        p.x, p.y, p.z, self.opts.scale, t.x.offset, t.y.offset, t.z.offset
                    ),
                });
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
        if matches!(self.state, State::Done | State::Closed(_)) {
            return Err(CloudError::Finished);
        }
        self.open(None)?;
        if let State::Open(mut w) = std::mem::replace(&mut self.state, State::Done) {
            if let Err(e) = w.close() {
                // the `las` writer panics when dropped after a failed close: give it up
                std::mem::forget(w);
                return Err(e.into());
            }
            self.state = State::Closed(w);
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
