//! PCD v0.7 (PCL's point cloud format): read `ascii`, `binary` and `binary_compressed`; write
//! `binary`.
//!
//! Reading maps these fields onto [`CloudPoint`] (any order, any numeric type and size; other
//! fields and fields with `COUNT` > 1 are skipped):
//!
//! | PCD field | `CloudPoint` | rule |
//! |---|---|---|
//! | `x` `y` `z` | `x` `y` `z` | required, `COUNT 1`; F8 is rounded to f32 |
//! | `intensity` | `intensity` | rounded; outside 0–255 saturated and counted (`intensity_saturated`) |
//! | `ring` (or `channel`, as nebula writes it) | `ring` | integer 0–255, else saturated and counted (`ring_saturated`) |
//! | `return_type` | `return_type` | codes 1/2/3; if any point has another code the file uses another coding: the field is ignored (`has_return_type` false) and the points counted (`return_type_invalid`) |
//! | `time`, `timestamp`, `t`, `time_stamp` | `time` | float types: seconds; integer types: nanoseconds (the Ouster / nebula convention), converted to seconds |
//!
//! Points whose x, y or z is not finite (PCL's "invalid" points of organized clouds) are
//! dropped and counted as `non_finite_xyz`, unless [`PcdReadOptions::keep_non_finite`] is set
//! (then the cloud keeps PCL's indexing, `width × height` points).
//!
//! `binary_compressed` (PCL): after the `DATA` line, a little-endian u32 compressed size, a u32
//! uncompressed size, then LZF data that decompresses to the points stored field by field
//! (all x, then all y, …), each field's block `size × count × points` bytes.
use crate::error::{CloudError, Format, Result};
use crate::{CloudWriter, Fields};
use lidarnav_core::{CloudPoint, PointCloud, ReturnType, SkipStats};
use std::io::{BufRead, Read, Seek, SeekFrom, Write};

const FMT: Format = Format::Pcd;
/// Longest header or ASCII data line accepted.
const MAX_LINE: u64 = 1 << 20;
/// Points decoded per block when reading `binary` data (at most [`BLOCK_BYTES`]).
const BLOCK_POINTS: usize = 65_536;
/// Bytes read per block of `binary` data, at most.
const BLOCK_BYTES: usize = 4 << 20;
/// Largest point accepted (Σ size × count); PCL's largest descriptors are a few KiB.
const MAX_POINT_BYTES: usize = 1 << 20;

/// The storage type of a PCD field (`TYPE` letter).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FieldType {
    /// `F`: IEEE float, size 4 or 8.
    Float,
    /// `U`: unsigned integer, size 1, 2, 4 or 8.
    Unsigned,
    /// `I`: signed integer, size 1, 2, 4 or 8.
    Signed,
}

/// One `FIELDS` entry with its `SIZE`, `TYPE` and `COUNT`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PcdField {
    pub name: String,
    pub size: usize,
    pub ty: FieldType,
    pub count: usize,
}

/// The `DATA` kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PcdData {
    Ascii,
    Binary,
    BinaryCompressed,
}

/// A parsed PCD header.
#[derive(Clone, Debug, PartialEq)]
pub struct PcdHeader {
    pub version: Option<String>,
    pub fields: Vec<PcdField>,
    pub width: u64,
    pub height: u64,
    pub viewpoint: Option<[f64; 7]>,
    pub points: u64,
    pub data: PcdData,
    /// Bytes of the header, up to and including the `DATA` line.
    pub header_len: u64,
}

impl PcdHeader {
    /// Bytes of one point (`Σ size × count`).
    pub fn point_step(&self) -> usize {
        self.fields.iter().map(|f| f.size * f.count).sum()
    }
    /// Whether the cloud is organized (`HEIGHT` > 1).
    pub fn is_organized(&self) -> bool {
        self.height > 1
    }
}

/// Options of [`read_pcd`].
#[derive(Clone, Copy, Debug, Default)]
pub struct PcdReadOptions {
    /// Keep points with non-finite x/y/z (default: drop and count them).
    pub keep_non_finite: bool,
}

/// What [`read_pcd`] returns.
#[derive(Clone, Debug)]
pub struct PcdRead {
    pub cloud: PointCloud,
    pub header: PcdHeader,
    /// Dropped points and saturated attributes, by kind; `position` is the point index.
    pub skipped: SkipStats,
}

fn hdr_err(line: usize, msg: impl Into<String>) -> CloudError {
    CloudError::Header {
        format: FMT,
        line,
        msg: msg.into(),
    }
}

/// Reads one line (without the line end), at most [`MAX_LINE`] bytes. `None` at the end.
fn read_line<R: BufRead>(r: &mut R, buf: &mut Vec<u8>, what: &str) -> Result<Option<usize>> {
    buf.clear();
    let n = r
        .by_ref()
        .take(MAX_LINE)
        .read_until(b'\n', buf)
        .map_err(|e| CloudError::io(format!("reading PCD {what}"), e))?;
    if n == 0 {
        return Ok(None);
    }
    if buf.last() != Some(&b'\n') && n as u64 == MAX_LINE {
        return Err(hdr_err(
            0,
            format!("{what} line longer than {MAX_LINE} bytes"),
        ));
    }
    let ended = buf.last() == Some(&b'\n');
    while matches!(buf.last(), Some(b'\n' | b'\r')) {
        buf.pop();
    }
    Ok(Some(if ended { n } else { n | UNTERMINATED }))
}

/// Flag in [`read_line`]'s length: the line had no line end (the input ended).
const UNTERMINATED: usize = 1 << (usize::BITS - 1);

fn line_ended(n: usize) -> bool {
    n & UNTERMINATED == 0
}

/// Parses the header; leaves `r` at the first data byte.
pub fn read_header<R: BufRead>(r: &mut R) -> Result<PcdHeader> {
    let mut buf = Vec::new();
    let mut consumed = 0u64;
    let mut line_no = 0usize;
    let mut version = None;
    let mut names: Option<Vec<String>> = None;
    let mut sizes: Option<Vec<usize>> = None;
    let mut types: Option<Vec<FieldType>> = None;
    let mut counts: Option<Vec<usize>> = None;
    let mut width = None;
    let mut height = None;
    let mut viewpoint = None;
    let mut points = None;
    let data;
    loop {
        let n = read_line(r, &mut buf, "header")?.ok_or_else(|| CloudError::Truncated {
            format: FMT,
            what: "the header (no DATA line)".into(),
            offset: consumed,
        })?;
        if !line_ended(n) {
            return Err(CloudError::Truncated {
                format: FMT,
                what: format!("header line {}", line_no + 1),
                offset: consumed,
            });
        }
        consumed += n as u64;
        line_no += 1;
        let text = std::str::from_utf8(&buf)
            .map_err(|_| hdr_err(line_no, "header line is not UTF-8 text"))?;
        let text = text.trim();
        if text.is_empty() || text.starts_with('#') {
            continue;
        }
        let mut toks = text.split_whitespace();
        let key = toks.next().unwrap_or_default();
        let rest: Vec<&str> = toks.collect();
        let one = |what: &str| -> Result<u64> {
            match rest.as_slice() {
                [v] => v
                    .parse::<u64>()
                    .map_err(|_| hdr_err(line_no, format!("{what}: '{v}' is not a count"))),
                _ => Err(hdr_err(line_no, format!("{what} takes one value"))),
            }
        };
        match key {
            "VERSION" => version = Some(rest.join(" ")),
            "FIELDS" | "COLUMNS" => names = Some(rest.iter().map(|s| s.to_string()).collect()),
            "SIZE" => {
                let v = rest
                    .iter()
                    .map(|s| s.parse::<usize>())
                    .collect::<Result<Vec<_>, _>>()
                    .map_err(|_| hdr_err(line_no, "SIZE values must be integers"))?;
                sizes = Some(v);
            }
            "TYPE" => {
                let v = rest
                    .iter()
                    .map(|s| match *s {
                        "F" => Ok(FieldType::Float),
                        "U" => Ok(FieldType::Unsigned),
                        "I" => Ok(FieldType::Signed),
                        o => Err(hdr_err(line_no, format!("unknown TYPE '{o}'"))),
                    })
                    .collect::<Result<Vec<_>>>()?;
                types = Some(v);
            }
            "COUNT" => {
                let v = rest
                    .iter()
                    .map(|s| s.parse::<usize>())
                    .collect::<Result<Vec<_>, _>>()
                    .map_err(|_| hdr_err(line_no, "COUNT values must be integers"))?;
                counts = Some(v);
            }
            "WIDTH" => width = Some(one("WIDTH")?),
            "HEIGHT" => height = Some(one("HEIGHT")?),
            "POINTS" => points = Some(one("POINTS")?),
            "VIEWPOINT" => {
                let v = rest
                    .iter()
                    .map(|s| s.parse::<f64>())
                    .collect::<Result<Vec<_>, _>>()
                    .map_err(|_| hdr_err(line_no, "VIEWPOINT values must be numbers"))?;
                let arr: [f64; 7] = v
                    .try_into()
                    .map_err(|_| hdr_err(line_no, "VIEWPOINT takes 7 values"))?;
                viewpoint = Some(arr);
            }
            "DATA" => {
                data = match rest.as_slice() {
                    ["ascii"] => PcdData::Ascii,
                    ["binary"] => PcdData::Binary,
                    ["binary_compressed"] => PcdData::BinaryCompressed,
                    _ => {
                        return Err(hdr_err(
                            line_no,
                            format!("unknown DATA '{}'", rest.join(" ")),
                        ))
                    }
                };
                break;
            }
            other => return Err(hdr_err(line_no, format!("unknown header key '{other}'"))),
        }
    }
    let names = names.ok_or_else(|| hdr_err(line_no, "no FIELDS line"))?;
    let sizes = sizes.ok_or_else(|| hdr_err(line_no, "no SIZE line"))?;
    let types = types.ok_or_else(|| hdr_err(line_no, "no TYPE line"))?;
    let counts = counts.unwrap_or_else(|| vec![1; names.len()]);
    if sizes.len() != names.len() || types.len() != names.len() || counts.len() != names.len() {
        return Err(hdr_err(
            line_no,
            format!(
                "{} FIELDS but {} SIZE, {} TYPE, {} COUNT values",
                names.len(),
                sizes.len(),
                types.len(),
                counts.len()
            ),
        ));
    }
    let mut fields = Vec::with_capacity(names.len());
    for (((name, size), ty), count) in names.into_iter().zip(sizes).zip(types).zip(counts) {
        let ok = match ty {
            FieldType::Float => matches!(size, 4 | 8),
            _ => matches!(size, 1 | 2 | 4 | 8),
        };
        if !ok {
            return Err(hdr_err(
                line_no,
                format!("field '{name}': SIZE {size} is not valid for TYPE {ty:?}"),
            ));
        }
        if count == 0 || count > MAX_POINT_BYTES {
            return Err(hdr_err(line_no, format!("field '{name}': COUNT {count}")));
        }
        fields.push(PcdField {
            name,
            size,
            ty,
            count,
        });
    }
    let step: usize = fields.iter().map(|f| f.size * f.count).sum();
    if step > MAX_POINT_BYTES {
        return Err(hdr_err(
            line_no,
            format!("{step} bytes per point (more than {MAX_POINT_BYTES})"),
        ));
    }
    let width = width.ok_or_else(|| hdr_err(line_no, "no WIDTH line"))?;
    let height = height.unwrap_or(1);
    let n = width
        .checked_mul(height)
        .ok_or_else(|| hdr_err(line_no, "WIDTH × HEIGHT overflows"))?;
    let points = points.unwrap_or(n);
    if points != n {
        return Err(hdr_err(
            line_no,
            format!("POINTS {points} but WIDTH × HEIGHT = {width} × {height} = {n}"),
        ));
    }
    Ok(PcdHeader {
        version,
        fields,
        width,
        height,
        viewpoint,
        points,
        data,
        header_len: consumed,
    })
}

/// Where a mapped field lives: its byte offset in a binary point, its first token index in an
/// ASCII line, its type and size.
#[derive(Clone, Copy, Debug)]
struct Slot {
    field: usize,
    byte_off: usize,
    token: usize,
    ty: FieldType,
    size: usize,
}

#[derive(Debug)]
struct Mapping {
    x: Slot,
    y: Slot,
    z: Slot,
    intensity: Option<Slot>,
    ring: Option<Slot>,
    return_type: Option<Slot>,
    time: Option<Slot>,
}

impl Mapping {
    fn new(h: &PcdHeader) -> Result<Mapping> {
        let mut slots: Vec<(String, Slot)> = Vec::new();
        let (mut off, mut tok) = (0usize, 0usize);
        for (i, f) in h.fields.iter().enumerate() {
            if f.count == 1 {
                slots.push((
                    f.name.clone(),
                    Slot {
                        field: i,
                        byte_off: off,
                        token: tok,
                        ty: f.ty,
                        size: f.size,
                    },
                ));
            }
            off += f.size * f.count;
            tok += f.count;
        }
        let find = |names: &[&str]| {
            names
                .iter()
                .find_map(|n| slots.iter().find(|(s, _)| s == n).map(|(_, sl)| *sl))
        };
        let need = |n: &str| {
            find(&[n]).ok_or_else(|| {
                hdr_err(
                    0,
                    format!("no '{n}' field with COUNT 1 (fields: {:?})", field_names(h)),
                )
            })
        };
        Ok(Mapping {
            x: need("x")?,
            y: need("y")?,
            z: need("z")?,
            intensity: find(&["intensity"]),
            ring: find(&["ring", "channel"]),
            return_type: find(&["return_type"]),
            time: find(&["time", "timestamp", "t", "time_stamp"]),
        })
    }
}

fn field_names(h: &PcdHeader) -> Vec<&str> {
    h.fields.iter().map(|f| f.name.as_str()).collect()
}

/// Reads a little-endian value of `ty`/`size` from the start of `b` (len ≥ size, checked by
/// the caller).
fn value_le(b: &[u8], ty: FieldType, size: usize) -> f64 {
    let mut a = [0u8; 8];
    a[..size].copy_from_slice(&b[..size]);
    match (ty, size) {
        (FieldType::Float, 4) => f32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
        (FieldType::Float, _) => f64::from_le_bytes(a),
        (FieldType::Unsigned, _) => u64::from_le_bytes(a) as f64,
        (FieldType::Signed, s) => {
            let v = u64::from_le_bytes(a);
            let shift = 64 - 8 * s as u32;
            (((v << shift) as i64) >> shift) as f64
        }
    }
}

/// Turns the mapped values of one point into a [`CloudPoint`]; `None` if it is dropped.
struct Builder<'a> {
    map: &'a Mapping,
    opts: PcdReadOptions,
    skipped: &'a mut SkipStats,
}

impl Builder<'_> {
    fn build(&mut self, index: u64, get: impl Fn(&Slot) -> f64) -> Option<CloudPoint> {
        let m = self.map;
        let (x, y, z) = (get(&m.x) as f32, get(&m.y) as f32, get(&m.z) as f32);
        let finite = x.is_finite() && y.is_finite() && z.is_finite();
        if !finite && !self.opts.keep_non_finite {
            self.skipped
                .record("non_finite_xyz", index, "x, y or z is not finite");
            return None;
        }
        let mut p = CloudPoint::xyz(x, y, z);
        if let Some(s) = &m.intensity {
            p.intensity = self.saturate_u8(get(s), index, "intensity_saturated");
        }
        if let Some(s) = &m.ring {
            p.ring = self.saturate_u8(get(s), index, "ring_saturated");
        }
        if let Some(s) = &m.return_type {
            let v = get(s);
            match ReturnType::from_code(v as u8).filter(|_| v.fract() == 0.0 && v <= 3.0) {
                Some(r) => p.return_type = r,
                None => self.skipped.record(
                    "return_type_invalid",
                    index,
                    format!("return_type {v} is not 1, 2 or 3"),
                ),
            }
        }
        if let Some(s) = &m.time {
            let v = get(s);
            p.time = match s.ty {
                FieldType::Float => v,
                _ => v * 1e-9,
            };
        }
        Some(p)
    }

    fn saturate_u8(&mut self, v: f64, index: u64, kind: &str) -> u8 {
        let r = v.round();
        if (0.0..=255.0).contains(&r) {
            r as u8
        } else {
            self.skipped
                .record(kind, index, format!("value {v} saturated to 0–255"));
            if r > 255.0 {
                255
            } else {
                0
            }
        }
    }
}

/// Reads a whole PCD file from `r`.
pub fn read_pcd<R: BufRead>(mut r: R, opts: &PcdReadOptions) -> Result<PcdRead> {
    let header = read_header(&mut r)?;
    let map = Mapping::new(&header)?;
    let mut skipped = SkipStats::new();
    let mut cloud = PointCloud {
        has_intensity: map.intensity.is_some(),
        has_ring: map.ring.is_some(),
        has_time: map.time.is_some(),
        has_return_type: map.return_type.is_some(),
        ..Default::default()
    };
    let n = header.points;
    let step = header.point_step();
    let mut b = Builder {
        map: &map,
        opts: *opts,
        skipped: &mut skipped,
    };
    let start = header.header_len;
    match header.data {
        PcdData::Binary => {
            let block = BLOCK_POINTS.min((BLOCK_BYTES / step.max(1)).max(1));
            let mut buf = vec![0u8; step * block.min(n as usize).max(1)];
            let mut done = 0u64;
            while done < n {
                let k = ((n - done) as usize).min(block);
                let bytes = &mut buf[..k * step];
                read_full(&mut r, bytes).map_err(|e| match e {
                    Some(e) => CloudError::io("reading PCD binary data", e),
                    None => CloudError::Truncated {
                        format: FMT,
                        what: format!("the binary data of points {done}..{}", done + k as u64),
                        offset: start + done * step as u64,
                    },
                })?;
                cloud.points.reserve(k);
                for (i, pt) in bytes.chunks_exact(step).enumerate() {
                    let get = |s: &Slot| value_le(&pt[s.byte_off..], s.ty, s.size);
                    if let Some(p) = b.build(done + i as u64, get) {
                        cloud.points.push(p);
                    }
                }
                done += k as u64;
            }
        }
        PcdData::BinaryCompressed => {
            let mut sz = [0u8; 8];
            read_full(&mut r, &mut sz).map_err(|e| match e {
                Some(e) => CloudError::io("reading PCD compressed sizes", e),
                None => CloudError::Truncated {
                    format: FMT,
                    what: "the compressed and uncompressed sizes".into(),
                    offset: start,
                },
            })?;
            let csize = u32::from_le_bytes([sz[0], sz[1], sz[2], sz[3]]) as usize;
            let usize_ = u32::from_le_bytes([sz[4], sz[5], sz[6], sz[7]]) as u64;
            let expect = n
                .checked_mul(step as u64)
                .ok_or_else(|| hdr_err(0, "POINTS × point size overflows"))?;
            if usize_ != expect {
                return Err(CloudError::Data {
                    format: FMT,
                    offset: start + 4,
                    msg: format!(
                        "uncompressed size {usize_} but {n} points × {step} bytes = {expect}"
                    ),
                });
            }
            // LZF expands at most 264 bytes out of a 3-byte back reference: refuse sizes
            // that cannot come from the compressed bytes before allocating for them.
            if expect > (csize as u64) * 89 + 64 {
                return Err(CloudError::Data {
                    format: FMT,
                    offset: start,
                    msg: format!(
                        "uncompressed size {expect} impossible from {csize} compressed bytes"
                    ),
                });
            }
            let mut comp = Vec::new();
            r.by_ref()
                .take(csize as u64)
                .read_to_end(&mut comp)
                .map_err(|e| CloudError::io("reading PCD compressed data", e))?;
            if comp.len() < csize {
                return Err(CloudError::Truncated {
                    format: FMT,
                    what: format!("{csize} bytes of LZF data (only {} present)", comp.len()),
                    offset: start + 8,
                });
            }
            let raw = crate::lzf::decompress(&comp, expect as usize).map_err(|e| match e {
                CloudError::Lzf { offset, msg } => CloudError::Data {
                    format: FMT,
                    offset: start + 8 + offset as u64,
                    msg: format!("corrupt LZF data: {msg}"),
                },
                e => e,
            })?;
            let nu = n as usize;
            // block of field f starts at (byte offset of f in a point) × n
            cloud.points.reserve(nu);
            for i in 0..nu {
                let get = |s: &Slot| {
                    let at = s.byte_off * nu + i * s.size * header.fields[s.field].count;
                    value_le(&raw[at..], s.ty, s.size)
                };
                if let Some(p) = b.build(i as u64, get) {
                    cloud.points.push(p);
                }
            }
        }
        PcdData::Ascii => {
            let mut buf = Vec::new();
            let ntok: usize = header.fields.iter().map(|f| f.count).sum();
            let mut line_no = 0u64;
            let mut offset = start;
            let mut done = 0u64;
            let mut vals: Vec<f64> = Vec::with_capacity(ntok);
            while done < n {
                let Some(len) = read_line(&mut r, &mut buf, "ASCII data")? else {
                    return Err(CloudError::Truncated {
                        format: FMT,
                        what: format!("the ASCII data: {done} of {n} points present"),
                        offset,
                    });
                };
                line_no += 1;
                let line_at = offset;
                offset += (len & !UNTERMINATED) as u64;
                let text = std::str::from_utf8(&buf).map_err(|_| CloudError::Data {
                    format: FMT,
                    offset: line_at,
                    msg: format!("data line {line_no} is not UTF-8 text"),
                })?;
                if text.trim().is_empty() {
                    continue;
                }
                vals.clear();
                for t in text.split_whitespace() {
                    let v = t.parse::<f64>().map_err(|_| CloudError::Data {
                        format: FMT,
                        offset: line_at,
                        msg: format!("data line {line_no}: '{t}' is not a number"),
                    })?;
                    vals.push(v);
                }
                if vals.len() < ntok {
                    return Err(CloudError::Data {
                        format: FMT,
                        offset: line_at,
                        msg: format!(
                            "data line {line_no}: {} values, the fields need {ntok}",
                            vals.len()
                        ),
                    });
                }
                let get = |s: &Slot| {
                    let v = vals[s.token];
                    if s.ty == FieldType::Float && s.size == 4 {
                        v as f32 as f64
                    } else {
                        v
                    }
                };
                if let Some(p) = b.build(done, get) {
                    cloud.points.push(p);
                }
                done += 1;
            }
        }
    }
    if skipped.counts.contains_key("return_type_invalid") {
        // not lidarnav's 1/2/3 coding (nebula, for one, numbers returns its own way): a
        // return type read from this file would be wrong, so the cloud has none
        for p in &mut cloud.points {
            p.return_type = ReturnType::default();
        }
        cloud.has_return_type = false;
    }
    Ok(PcdRead {
        cloud,
        header,
        skipped,
    })
}

/// `read_exact` that tells a clean end of input (`None`) from an I/O error.
fn read_full<R: Read>(
    r: &mut R,
    buf: &mut [u8],
) -> std::result::Result<(), Option<std::io::Error>> {
    r.read_exact(buf).map_err(|e| {
        if e.kind() == std::io::ErrorKind::UnexpectedEof {
            None
        } else {
            Some(e)
        }
    })
}

/// Streaming writer of `DATA binary` PCD files: x y z (F4), then as [`Fields`] says
/// intensity (F4, as PCL's `PointXYZI`), ring (U2, as `velodyne_pointcloud::PointXYZIR`),
/// return_type (U1) and time (F8 seconds). Memory is constant; the header's `WIDTH` and
/// `POINTS` are written with room for 20 digits and filled in by [`CloudWriter::finish`].
pub struct PcdWriter<W: Write + Seek> {
    w: W,
    fields: Fields,
    start: u64,
    count: u64,
    finished: bool,
    buf: Vec<u8>,
}

impl<W: Write + Seek> PcdWriter<W> {
    /// Starts a file at the writer's current position (normally the start).
    pub fn new(mut w: W, fields: Fields) -> Result<Self> {
        let io = |e| CloudError::io("writing the PCD header", e);
        let start = w.stream_position().map_err(io)?;
        w.write_all(Self::header(fields, 0).as_bytes())
            .map_err(io)?;
        Ok(PcdWriter {
            w,
            fields,
            start,
            count: 0,
            finished: false,
            buf: Vec::new(),
        })
    }

    fn header(f: Fields, n: u64) -> String {
        let mut names = vec!["x", "y", "z"];
        let mut sizes = vec!["4", "4", "4"];
        let mut types = vec!["F", "F", "F"];
        let mut add = |on: bool, n, s, t| {
            if on {
                names.push(n);
                sizes.push(s);
                types.push(t);
            }
        };
        add(f.intensity, "intensity", "4", "F");
        add(f.ring, "ring", "2", "U");
        add(f.return_type, "return_type", "1", "U");
        add(f.time, "time", "8", "F");
        let counts = vec!["1"; names.len()];
        format!(
            "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS {}\nSIZE {}\nTYPE {}\nCOUNT {}\nWIDTH {n:<20}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n:<20}\nDATA binary\n",
            names.join(" "),
            sizes.join(" "),
            types.join(" "),
            counts.join(" ")
        )
    }

    /// The underlying writer (call [`CloudWriter::finish`] first).
    pub fn into_inner(self) -> W {
        self.w
    }
}

impl<W: Write + Seek> CloudWriter for PcdWriter<W> {
    fn write_points(&mut self, points: &[CloudPoint]) -> Result<()> {
        let w = &mut self.w;
        if self.finished {
            return Err(CloudError::Finished);
        }
        self.buf.clear();
        let f = self.fields;
        for p in points {
            self.buf.extend_from_slice(&p.x.to_le_bytes());
            self.buf.extend_from_slice(&p.y.to_le_bytes());
            self.buf.extend_from_slice(&p.z.to_le_bytes());
            if f.intensity {
                self.buf
                    .extend_from_slice(&(p.intensity as f32).to_le_bytes());
            }
            if f.ring {
                self.buf.extend_from_slice(&(p.ring as u16).to_le_bytes());
            }
            if f.return_type {
                self.buf.push(p.return_type.code());
            }
            if f.time {
                self.buf.extend_from_slice(&p.time.to_le_bytes());
            }
        }
        w.write_all(&self.buf)
            .map_err(|e| CloudError::io("writing PCD points", e))?;
        self.count += points.len() as u64;
        Ok(())
    }

    fn finish(&mut self) -> Result<u64> {
        let w = &mut self.w;
        if self.finished {
            return Err(CloudError::Finished);
        }
        let io = |e| CloudError::io("finishing the PCD header", e);
        let end = w.stream_position().map_err(io)?;
        let h = Self::header(self.fields, self.count);
        w.seek(SeekFrom::Start(self.start)).map_err(io)?;
        w.write_all(h.as_bytes()).map_err(io)?;
        w.seek(SeekFrom::Start(end)).map_err(io)?;
        w.flush().map_err(io)?;
        self.finished = true;
        Ok(self.count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::io::Cursor;

    /// A field of a synthetic test file: name, type letter, size, count.
    #[derive(Clone, Debug)]
    struct Spec(&'static str, char, usize, usize);

    fn enc(v: f64, t: char, size: usize) -> Vec<u8> {
        match (t, size) {
            ('F', 4) => (v as f32).to_le_bytes().to_vec(),
            ('F', 8) => v.to_le_bytes().to_vec(),
            ('U', 1) => vec![v as u8],
            ('U', 2) => (v as u16).to_le_bytes().to_vec(),
            ('U', 4) => (v as u32).to_le_bytes().to_vec(),
            ('U', 8) => (v as u64).to_le_bytes().to_vec(),
            ('I', 1) => (v as i8).to_le_bytes().to_vec(),
            ('I', 2) => (v as i16).to_le_bytes().to_vec(),
            ('I', 4) => (v as i32).to_le_bytes().to_vec(),
            ('I', 8) => (v as i64).to_le_bytes().to_vec(),
            _ => unreachable!(),
        }
    }

    /// Writes a PCD file independently of [`PcdWriter`]: `rows[i][f]` is the value of field f
    /// of point i (repeated `count` times).
    fn make_pcd(specs: &[Spec], rows: &[Vec<f64>], data: &str, height: usize) -> Vec<u8> {
        let n = rows.len();
        let j = |f: &dyn Fn(&Spec) -> String| specs.iter().map(f).collect::<Vec<_>>().join(" ");
        let mut out = format!(
            "# test\nVERSION 0.7\nFIELDS {}\nSIZE {}\nTYPE {}\nCOUNT {}\nWIDTH {}\nHEIGHT {height}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n",
            j(&|s| s.0.to_string()),
            j(&|s| s.2.to_string()),
            j(&|s| s.1.to_string()),
            j(&|s| s.3.to_string()),
            n / height,
        )
        .into_bytes();
        match data {
            "ascii" => {
                for r in rows {
                    let mut toks = Vec::new();
                    for (s, v) in specs.iter().zip(r) {
                        for _ in 0..s.3 {
                            toks.push(if s.1 == 'F' {
                                format!("{v:?}")
                            } else {
                                format!("{}", *v as i64)
                            });
                        }
                    }
                    out.extend_from_slice(toks.join(" ").as_bytes());
                    out.push(b'\n');
                }
            }
            "binary" => {
                for r in rows {
                    for (s, v) in specs.iter().zip(r) {
                        for _ in 0..s.3 {
                            out.extend(enc(*v, s.1, s.2));
                        }
                    }
                }
            }
            _ => {
                let mut raw = Vec::new();
                for (f, s) in specs.iter().enumerate() {
                    for r in rows {
                        for _ in 0..s.3 {
                            raw.extend(enc(r[f], s.1, s.2));
                        }
                    }
                }
                let c = crate::lzf::compress_literal(&raw);
                out.extend((c.len() as u32).to_le_bytes());
                out.extend((raw.len() as u32).to_le_bytes());
                out.extend(c);
            }
        }
        out
    }

    fn read(bytes: &[u8]) -> Result<PcdRead> {
        read_pcd(Cursor::new(bytes), &PcdReadOptions::default())
    }

    fn spec_strategy() -> impl Strategy<Value = (Vec<Spec>, Vec<usize>)> {
        // x y z as F4 or F8, extras with various types, plus a COUNT 3 field and a padding
        // field; then shuffled
        let xyz = prop_oneof![Just(('F', 4)), Just(('F', 8))];
        (
            xyz.clone(),
            xyz.clone(),
            xyz,
            prop_oneof![Just(('U', 1)), Just(('F', 4)), Just(('U', 2))],
            prop_oneof![Just(('U', 1)), Just(('U', 2)), Just(('I', 4))],
            prop_oneof![Just(('F', 8)), Just(('F', 4))],
            Just((0..8).collect::<Vec<usize>>()).prop_shuffle(),
        )
            .prop_map(|(x, y, z, i, r, t, order)| {
                let specs = [
                    Spec("x", x.0, x.1, 1),
                    Spec("y", y.0, y.1, 1),
                    Spec("z", z.0, z.1, 1),
                    Spec("intensity", i.0, i.1, 1),
                    Spec("ring", r.0, r.1, 1),
                    Spec("time", t.0, t.1, 1),
                    Spec("normal", 'F', 4, 3),
                    Spec("_", 'U', 1, 1),
                ];
                (order.iter().map(|&k| specs[k].clone()).collect(), order)
            })
    }

    proptest! {
        #[test]
        fn any_field_order_type_and_data_kind(
            (specs, order) in spec_strategy(),
            pts in proptest::collection::vec(
                (-1000.0f32..1000.0, -1000.0f32..1000.0, -50.0f32..50.0, 0u8..=255, 0u8..16,
                 0.0f64..1.0e9), 0..40),
            kind in 0usize..3,
        ) {
            // values per canonical field index 0..8
            let rows: Vec<Vec<f64>> = pts.iter().map(|&(x, y, z, i, r, t)| {
                let canon = [x as f64, y as f64, z as f64, i as f64, r as f64, t, 7.5, 0.0];
                order.iter().map(|&k| canon[k]).collect()
            }).collect();
            let data = ["ascii", "binary", "binary_compressed"][kind];
            let file = make_pcd(&specs, &rows, data, 1);
            let got = read(&file).unwrap();
            prop_assert_eq!(got.cloud.len(), pts.len());
            prop_assert!(got.cloud.has_intensity && got.cloud.has_ring && got.cloud.has_time);
            prop_assert!(!got.cloud.has_return_type);
            let tspec = specs.iter().find(|s| s.0 == "time").unwrap();
            for (p, &(x, y, z, i, r, t)) in got.cloud.points.iter().zip(&pts) {
                prop_assert_eq!((p.x, p.y, p.z), (x, y, z));
                prop_assert_eq!(p.intensity, i);
                prop_assert_eq!(p.ring, r);
                let want = if tspec.2 == 4 { t as f32 as f64 } else { t };
                prop_assert_eq!(p.time, want);
            }
        }

        #[test]
        fn writer_round_trip(
            pts in proptest::collection::vec(
                (any::<f32>().prop_filter("finite", |v| v.is_finite()), -1e3f32..1e3, -1e3f32..1e3,
                 any::<u8>(), any::<u8>(), 1u8..=3, any::<f64>().prop_filter("finite", |v| v.is_finite())),
                0..50),
            intensity in any::<bool>(), ring in any::<bool>(), time in any::<bool>(), rt in any::<bool>(),
            split in 0usize..50,
        ) {
            let points: Vec<CloudPoint> = pts.iter().map(|&(x, y, z, i, r, k, t)| CloudPoint {
                x, y, z, intensity: i, ring: r,
                return_type: ReturnType::from_code(k).unwrap(), time: t,
            }).collect();
            let fields = Fields { intensity, ring, time, return_type: rt };
            let mut w = PcdWriter::new(Cursor::new(Vec::new()), fields).unwrap();
            let (a, b) = points.split_at(split.min(points.len()));
            w.write_points(a).unwrap();
            w.write_points(b).unwrap();
            prop_assert_eq!(w.finish().unwrap(), points.len() as u64);
            prop_assert!(matches!(w.write_points(a), Err(CloudError::Finished)));
            let bytes = w.into_inner().into_inner();
            let got = read(&bytes).unwrap();
            prop_assert_eq!(got.header.width, points.len() as u64);
            prop_assert_eq!(Fields::of(&got.cloud), fields);
            for (g, p) in got.cloud.points.iter().zip(&points) {
                prop_assert_eq!((g.x, g.y, g.z), (p.x, p.y, p.z));
                if intensity { prop_assert_eq!(g.intensity, p.intensity); }
                if ring { prop_assert_eq!(g.ring, p.ring); }
                if rt { prop_assert_eq!(g.return_type, p.return_type); }
                if time { prop_assert_eq!(g.time.to_bits(), p.time.to_bits()); }
            }
        }

        #[test]
        fn corrupt_bytes_never_panic(pos in 0usize..400, byte in any::<u8>(), kind in 0usize..3) {
            let specs = [Spec("x", 'F', 4, 1), Spec("y", 'F', 4, 1), Spec("z", 'F', 4, 1), Spec("intensity", 'U', 1, 1)];
            let rows: Vec<Vec<f64>> = (0..10).map(|i| vec![i as f64, 1.0, 2.0, 3.0]).collect();
            let mut file = make_pcd(&specs, &rows, ["ascii", "binary", "binary_compressed"][kind], 1);
            let p = pos % file.len();
            file[p] = byte;
            let _ = read(&file);
        }
    }

    fn xyz_specs() -> Vec<Spec> {
        vec![
            Spec("x", 'F', 4, 1),
            Spec("y", 'F', 4, 1),
            Spec("z", 'F', 4, 1),
        ]
    }

    #[test]
    fn truncation_at_every_offset_is_an_error() {
        let rows: Vec<Vec<f64>> = (0..7).map(|i| vec![i as f64, -1.5, 2.25]).collect();
        for data in ["ascii", "binary", "binary_compressed"] {
            let file = make_pcd(&xyz_specs(), &rows, data, 1);
            assert_eq!(read(&file).unwrap().cloud.len(), 7);
            for cut in 0..file.len() {
                let r = read(&file[..cut]);
                // ASCII cut inside the last line's final token still parses as a number: only
                // then may it succeed, and never with a point count other than 7
                match r {
                    Ok(got) => {
                        assert_eq!(data, "ascii", "cut {cut} of {data} accepted");
                        assert!(cut >= file.len() - 5, "cut {cut} of {data} accepted");
                        assert_eq!(got.cloud.len(), 7);
                    }
                    Err(e) => assert!(
                        matches!(e, CloudError::Truncated { .. } | CloudError::Data { .. }),
                        "{data} cut at {cut}: {e}"
                    ),
                }
            }
        }
    }

    #[test]
    fn organized_cloud_drops_or_keeps_nan() {
        let mut rows: Vec<Vec<f64>> = (0..6).map(|i| vec![i as f64, 0.0, 1.0]).collect();
        rows[2][0] = f64::NAN;
        rows[4][2] = f64::NAN;
        for data in ["ascii", "binary", "binary_compressed"] {
            let file = make_pcd(&xyz_specs(), &rows, data, 2);
            let got = read(&file).unwrap();
            assert!(got.header.is_organized());
            assert_eq!((got.header.width, got.header.height), (3, 2));
            assert_eq!(got.cloud.len(), 4, "{data}");
            assert_eq!(got.skipped.counts["non_finite_xyz"], 2);
            assert_eq!(got.skipped.examples[0].position, 2);
            let xs: Vec<f32> = got.cloud.points.iter().map(|p| p.x).collect();
            assert_eq!(xs, [0.0, 1.0, 3.0, 5.0]);
            let kept = read_pcd(
                Cursor::new(&file),
                &PcdReadOptions {
                    keep_non_finite: true,
                },
            )
            .unwrap();
            assert_eq!(kept.cloud.len(), 6);
            assert!(kept.cloud.points[2].x.is_nan());
        }
    }

    #[test]
    fn integer_times_are_nanoseconds_and_signed_values_sign_extend() {
        let specs = vec![
            Spec("x", 'I', 2, 1),
            Spec("y", 'I', 1, 1),
            Spec("z", 'I', 4, 1),
            Spec("t", 'U', 4, 1),
        ];
        let rows = vec![vec![-300.0, -5.0, -70000.0, 2_500_000.0]];
        for data in ["ascii", "binary", "binary_compressed"] {
            let got = read(&make_pcd(&specs, &rows, data, 1)).unwrap();
            let p = got.cloud.points[0];
            assert_eq!((p.x, p.y, p.z), (-300.0, -5.0, -70000.0));
            assert!((p.time - 0.0025).abs() < 1e-15);
        }
    }

    #[test]
    fn saturation_and_bad_return_types_are_counted() {
        let specs = vec![
            Spec("x", 'F', 4, 1),
            Spec("y", 'F', 4, 1),
            Spec("z", 'F', 4, 1),
            Spec("intensity", 'F', 4, 1),
            Spec("return_type", 'U', 1, 1),
        ];
        let rows = vec![
            vec![0.0, 0.0, 0.0, 300.0, 1.0],
            vec![0.0, 0.0, 0.0, 12.4, 6.0],
        ];
        let got = read(&make_pcd(&specs, &rows, "binary", 1)).unwrap();
        assert_eq!(got.cloud.points[0].intensity, 255);
        assert_eq!(got.cloud.points[1].intensity, 12);
        assert_eq!(got.skipped.counts["intensity_saturated"], 1);
        assert_eq!(got.skipped.counts["return_type_invalid"], 1);
        assert!(!got.cloud.has_return_type);
    }

    #[test]
    fn header_errors_name_the_line() {
        let bad = [
            (
                "VERSION 0.7\nFIELDS x y z\nSIZE 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\nDATA ascii\n",
                7,
            ),
            ("FIELDS x y z\nSIZE 4 4 4\nTYPE F F Q\n", 3),
            (
                "FIELDS x y z\nSIZE 4 4 3\nTYPE F F F\nWIDTH 1\nDATA binary\n",
                5,
            ),
            (
                "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 2\nPOINTS 3\nDATA binary\n",
                7,
            ),
            (
                "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA lzma\n",
                5,
            ),
            ("FIELDS x y z\nBOGUS 1\n", 2),
            (
                "FIELDS x y z\nSIZE 4 4 8\nTYPE F F F\nCOUNT 1 1 99999999999\nWIDTH 1\nDATA binary\n",
                6,
            ),
            (
                "FIELDS x y z h\nSIZE 4 4 4 8\nTYPE F F F F\nCOUNT 1 1 1 200000\nWIDTH 1\nDATA binary\n",
                6,
            ),
        ];
        for (text, line) in bad {
            match read(text.as_bytes()) {
                Err(CloudError::Header { line: l, .. }) => assert_eq!(l, line, "{text}"),
                other => panic!("{text}: {other:?}"),
            }
        }
        // no DATA line
        assert!(matches!(
            read(b"FIELDS x y z\nSIZE 4 4 4\n"),
            Err(CloudError::Truncated { .. })
        ));
        // no x field
        let f = "FIELDS a y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 0\nDATA binary\n";
        assert!(matches!(read(f.as_bytes()), Err(CloudError::Header { .. })));
    }

    #[test]
    fn compressed_size_lies_are_errors() {
        let rows: Vec<Vec<f64>> = (0..4).map(|i| vec![i as f64, 0.0, 0.0]).collect();
        let file = make_pcd(&xyz_specs(), &rows, "binary_compressed", 1);
        let data_at = file.len() - (crate::lzf::compress_literal(&[0u8; 48]).len() + 8);
        // uncompressed size not matching the header
        let mut f = file.clone();
        f[data_at + 4] = 47;
        assert!(matches!(read(&f), Err(CloudError::Data { .. })));
        // compressed size larger than the data
        let mut f = file.clone();
        f[data_at] += 10;
        assert!(matches!(read(&f), Err(CloudError::Truncated { .. })));
        // a huge POINTS count with tiny data is refused before allocating
        let f = b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 4000000000\nDATA binary_compressed\n\x10\x00\x00\x00\x00\x00\x00\x00";
        assert!(read(f).is_err());
    }
}
