//! PLY: read `ascii`, `binary_little_endian` (and `binary_big_endian`); write the first two.
//!
//! Reading takes the `vertex` element (elements before it, lists included, are skipped; those
//! after it are not read) and maps its properties `x y z` (required), `intensity`, `ring`,
//! `return_type` and `time` / `timestamp` (seconds) with the same rules as [`crate::pcd`].
//! Writing stores `x y z` as float, then as [`Fields`] says `intensity` (uchar), `ring`
//! (uchar), `return_type` (uchar), `time` (double); the vertex count is written with room for
//! 20 digits and filled in by [`CloudWriter::finish`].
use crate::error::{CloudError, Format, Result};
use crate::{CloudWriter, Fields};
use lidarnav_core::{CloudPoint, PointCloud, ReturnType, SkipStats};
use std::io::{BufRead, Read, Seek, SeekFrom, Write};

const FMT: Format = Format::Ply;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Ty {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Ty {
    fn parse(s: &str) -> Option<Ty> {
        Some(match s {
            "char" | "int8" => Ty::I8,
            "uchar" | "uint8" => Ty::U8,
            "short" | "int16" => Ty::I16,
            "ushort" | "uint16" => Ty::U16,
            "int" | "int32" => Ty::I32,
            "uint" | "uint32" => Ty::U32,
            "float" | "float32" => Ty::F32,
            "double" | "float64" => Ty::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Ty::I8 | Ty::U8 => 1,
            Ty::I16 | Ty::U16 => 2,
            Ty::I32 | Ty::U32 | Ty::F32 => 4,
            Ty::F64 => 8,
        }
    }
    fn is_float(self) -> bool {
        matches!(self, Ty::F32 | Ty::F64)
    }
    fn decode(self, b: &[u8], le: bool) -> f64 {
        let mut a = [0u8; 8];
        let n = self.size();
        a[..n].copy_from_slice(&b[..n]);
        if !le {
            a[..n].reverse();
        }
        match self {
            Ty::I8 => a[0] as i8 as f64,
            Ty::U8 => a[0] as f64,
            Ty::I16 => i16::from_le_bytes([a[0], a[1]]) as f64,
            Ty::U16 => u16::from_le_bytes([a[0], a[1]]) as f64,
            Ty::I32 => i32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Ty::U32 => u32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Ty::F32 => f32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Ty::F64 => f64::from_le_bytes(a),
        }
    }
}

#[derive(Clone, Debug)]
enum Prop {
    Scalar(String, Ty),
    /// A list property: count type, item type (its name is not needed).
    List(Ty, Ty),
}

#[derive(Clone, Debug)]
struct Element {
    name: String,
    count: u64,
    props: Vec<Prop>,
}

/// The encoding of a PLY file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlyEncoding {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

/// What [`read_ply`] returns.
#[derive(Clone, Debug)]
pub struct PlyRead {
    pub cloud: PointCloud,
    pub encoding: PlyEncoding,
    /// Saturated attributes and dropped non-finite points, as for PCD.
    pub skipped: SkipStats,
}

fn hdr(line: usize, msg: impl Into<String>) -> CloudError {
    CloudError::Header {
        format: FMT,
        line,
        msg: msg.into(),
    }
}

/// Reads the vertices of a PLY file.
pub fn read_ply<R: BufRead>(mut r: R) -> Result<PlyRead> {
    let mut line = Vec::new();
    let mut line_no = 0;
    let mut consumed = 0u64;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        line.clear();
        let n = r
            .by_ref()
            .take(1 << 16)
            .read_until(b'\n', &mut line)
            .map_err(|e| CloudError::io("reading the PLY header", e))?;
        if n == 0 || line.last() != Some(&b'\n') {
            return Err(CloudError::Truncated {
                format: FMT,
                what: "the header (no end_header line)".into(),
                offset: consumed,
            });
        }
        consumed += n as u64;
        line_no += 1;
        let text = std::str::from_utf8(&line).map_err(|_| hdr(line_no, "not UTF-8 text"))?;
        let t: Vec<&str> = text.split_whitespace().collect();
        if line_no == 1 {
            if t != ["ply"] {
                return Err(hdr(1, "the file does not start with 'ply'"));
            }
            continue;
        }
        match t.as_slice() {
            [] => {}
            ["comment", ..] | ["obj_info", ..] => {}
            ["format", f, "1.0"] => {
                encoding = Some(match *f {
                    "ascii" => PlyEncoding::Ascii,
                    "binary_little_endian" => PlyEncoding::BinaryLittleEndian,
                    "binary_big_endian" => PlyEncoding::BinaryBigEndian,
                    o => return Err(hdr(line_no, format!("unknown format '{o}'"))),
                })
            }
            ["element", name, count] => elements.push(Element {
                name: name.to_string(),
                count: count
                    .parse()
                    .map_err(|_| hdr(line_no, format!("element count '{count}'")))?,
                props: Vec::new(),
            }),
            ["property", "list", ct, it, _name] => {
                let ct = Ty::parse(ct).ok_or_else(|| hdr(line_no, format!("type '{ct}'")))?;
                let it = Ty::parse(it).ok_or_else(|| hdr(line_no, format!("type '{it}'")))?;
                if ct.is_float() {
                    return Err(hdr(line_no, "list count type must be an integer"));
                }
                elements
                    .last_mut()
                    .ok_or_else(|| hdr(line_no, "property before any element"))?
                    .props
                    .push(Prop::List(ct, it));
            }
            ["property", ty, name] => {
                let ty = Ty::parse(ty).ok_or_else(|| hdr(line_no, format!("type '{ty}'")))?;
                elements
                    .last_mut()
                    .ok_or_else(|| hdr(line_no, "property before any element"))?
                    .props
                    .push(Prop::Scalar(name.to_string(), ty));
            }
            ["end_header"] => break,
            _ => return Err(hdr(line_no, format!("cannot parse '{}'", text.trim()))),
        }
    }
    let encoding = encoding.ok_or_else(|| hdr(line_no, "no format line"))?;
    let vi = elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or_else(|| hdr(line_no, "no vertex element"))?;
    let vertex = elements[vi].clone();
    let slot = |names: &[&str]| -> Option<(usize, Ty)> {
        names.iter().find_map(|n| {
            vertex.props.iter().enumerate().find_map(|(i, p)| match p {
                Prop::Scalar(s, t) if s == n => Some((i, *t)),
                _ => None,
            })
        })
    };
    let need =
        |n: &str| slot(&[n]).ok_or_else(|| hdr(line_no, format!("vertex has no scalar '{n}'")));
    let (x, y, z) = (need("x")?, need("y")?, need("z")?);
    let intensity = slot(&["intensity"]);
    let ring = slot(&["ring"]);
    let return_type = slot(&["return_type"]);
    let time = slot(&["time", "timestamp"]);
    let mut cloud = PointCloud {
        has_intensity: intensity.is_some(),
        has_ring: ring.is_some(),
        has_time: time.is_some(),
        has_return_type: return_type.is_some(),
        ..Default::default()
    };
    let mut skipped = SkipStats::new();
    let mut rd = ValueReader {
        r,
        encoding,
        offset: consumed,
        tokens: Vec::new(),
        tok_pos: 0,
    };
    // skip the elements before the vertices
    for e in &elements[..vi] {
        for _ in 0..e.count {
            for p in &e.props {
                match p {
                    Prop::Scalar(_, t) => {
                        rd.value(*t, &e.name)?;
                    }
                    Prop::List(ct, it) => {
                        let n = rd.value(*ct, &e.name)?;
                        if !(0.0..=1e7).contains(&n) {
                            return Err(rd.data_err(format!("list of {n} items in {}", e.name)));
                        }
                        for _ in 0..n as u64 {
                            rd.value(*it, &e.name)?;
                        }
                    }
                }
            }
        }
    }
    let mut vals = vec![0f64; vertex.props.len()];
    cloud.points.reserve(vertex.count.min(1 << 20) as usize);
    let mut bad_rt = false;
    for index in 0..vertex.count {
        for (i, p) in vertex.props.iter().enumerate() {
            match p {
                Prop::Scalar(_, t) => {
                    let v = rd.value(*t, "vertex")?;
                    vals[i] = if *t == Ty::F32 { v as f32 as f64 } else { v };
                }
                Prop::List(ct, it) => {
                    let n = rd.value(*ct, "vertex")?;
                    if !(0.0..=1e7).contains(&n) {
                        return Err(rd.data_err(format!("list of {n} items in vertex {index}")));
                    }
                    for _ in 0..n as u64 {
                        rd.value(*it, "vertex")?;
                    }
                }
            }
        }
        let (px, py, pz) = (vals[x.0] as f32, vals[y.0] as f32, vals[z.0] as f32);
        if !(px.is_finite() && py.is_finite() && pz.is_finite()) {
            skipped.record("non_finite_xyz", index, "x, y or z is not finite");
            continue;
        }
        let mut p = CloudPoint::xyz(px, py, pz);
        let mut sat = |v: f64, kind: &str| -> u8 {
            let r = v.round();
            if (0.0..=255.0).contains(&r) {
                r as u8
            } else {
                skipped.record(kind, index, format!("value {v} saturated to 0–255"));
                if r > 255.0 {
                    255
                } else {
                    0
                }
            }
        };
        if let Some((i, _)) = intensity {
            p.intensity = sat(vals[i], "intensity_saturated");
        }
        if let Some((i, _)) = ring {
            p.ring = sat(vals[i], "ring_saturated");
        }
        if let Some((i, _)) = return_type {
            let v = vals[i];
            match ReturnType::from_code(v as u8).filter(|_| v.fract() == 0.0 && v <= 3.0) {
                Some(r) => p.return_type = r,
                None => {
                    bad_rt = true;
                    skipped.record("return_type_invalid", index, format!("return_type {v}"));
                }
            }
        }
        if let Some((i, t)) = time {
            p.time = if t.is_float() {
                vals[i]
            } else {
                vals[i] * 1e-9
            };
        }
        cloud.points.push(p);
    }
    if bad_rt {
        cloud.has_return_type = false;
        for p in &mut cloud.points {
            p.return_type = ReturnType::default();
        }
    }
    Ok(PlyRead {
        cloud,
        encoding,
        skipped,
    })
}

struct ValueReader<R> {
    r: R,
    encoding: PlyEncoding,
    offset: u64,
    tokens: Vec<String>,
    tok_pos: usize,
}

impl<R: BufRead> ValueReader<R> {
    fn data_err(&self, msg: String) -> CloudError {
        CloudError::Data {
            format: FMT,
            offset: self.offset,
            msg,
        }
    }

    fn value(&mut self, t: Ty, element: &str) -> Result<f64> {
        match self.encoding {
            PlyEncoding::Ascii => {
                while self.tok_pos >= self.tokens.len() {
                    let mut line = String::new();
                    let n = self
                        .r
                        .by_ref()
                        .take(1 << 20)
                        .read_line(&mut line)
                        .map_err(|e| CloudError::io("reading PLY data", e))?;
                    if n == 0 {
                        return Err(CloudError::Truncated {
                            format: FMT,
                            what: format!("the {element} data"),
                            offset: self.offset,
                        });
                    }
                    self.offset += n as u64;
                    self.tokens = line.split_whitespace().map(str::to_string).collect();
                    self.tok_pos = 0;
                }
                let tok = &self.tokens[self.tok_pos];
                self.tok_pos += 1;
                let v: f64 = tok.parse().map_err(|_| {
                    self.data_err(format!("'{tok}' in the {element} data is not a number"))
                })?;
                if !t.is_float() && v.fract() != 0.0 {
                    return Err(self.data_err(format!("'{v}' is not an integer")));
                }
                Ok(v)
            }
            enc => {
                let mut b = [0u8; 8];
                let n = t.size();
                self.r.read_exact(&mut b[..n]).map_err(|e| {
                    if e.kind() == std::io::ErrorKind::UnexpectedEof {
                        CloudError::Truncated {
                            format: FMT,
                            what: format!("the {element} data"),
                            offset: self.offset,
                        }
                    } else {
                        CloudError::io("reading PLY data", e)
                    }
                })?;
                self.offset += n as u64;
                Ok(t.decode(&b, enc == PlyEncoding::BinaryLittleEndian))
            }
        }
    }
}

/// Streaming PLY writer (ascii or binary little endian).
pub struct PlyWriter<W: Write + Seek> {
    w: W,
    fields: Fields,
    ascii: bool,
    start: u64,
    count: u64,
    finished: bool,
    buf: Vec<u8>,
}

impl<W: Write + Seek> PlyWriter<W> {
    /// Starts a file at the writer's current position.
    pub fn new(mut w: W, fields: Fields, ascii: bool) -> Result<Self> {
        let io = |e| CloudError::io("writing the PLY header", e);
        let start = w.stream_position().map_err(io)?;
        w.write_all(Self::header(fields, ascii, 0).as_bytes())
            .map_err(io)?;
        Ok(PlyWriter {
            w,
            fields,
            ascii,
            start,
            count: 0,
            finished: false,
            buf: Vec::new(),
        })
    }

    fn header(f: Fields, ascii: bool, n: u64) -> String {
        let mut h = format!(
            "ply\nformat {} 1.0\ncomment lidarnav-cloudio\nelement vertex {n:<20}\nproperty float x\nproperty float y\nproperty float z\n",
            if ascii { "ascii" } else { "binary_little_endian" }
        );
        if f.intensity {
            h.push_str("property uchar intensity\n");
        }
        if f.ring {
            h.push_str("property uchar ring\n");
        }
        if f.return_type {
            h.push_str("property uchar return_type\n");
        }
        if f.time {
            h.push_str("property double time\n");
        }
        h.push_str("end_header\n");
        h
    }

    /// The underlying writer (call [`CloudWriter::finish`] first).
    pub fn into_inner(self) -> W {
        self.w
    }
}

impl<W: Write + Seek> CloudWriter for PlyWriter<W> {
    fn write_points(&mut self, points: &[CloudPoint]) -> Result<()> {
        if self.finished {
            return Err(CloudError::Finished);
        }
        self.buf.clear();
        let f = self.fields;
        for p in points {
            if self.ascii {
                use std::fmt::Write as _;
                let mut s = format!("{:?} {:?} {:?}", p.x, p.y, p.z);
                if f.intensity {
                    let _ = write!(s, " {}", p.intensity);
                }
                if f.ring {
                    let _ = write!(s, " {}", p.ring);
                }
                if f.return_type {
                    let _ = write!(s, " {}", p.return_type.code());
                }
                if f.time {
                    let _ = write!(s, " {:?}", p.time);
                }
                s.push('\n');
                self.buf.extend_from_slice(s.as_bytes());
            } else {
                self.buf.extend_from_slice(&p.x.to_le_bytes());
                self.buf.extend_from_slice(&p.y.to_le_bytes());
                self.buf.extend_from_slice(&p.z.to_le_bytes());
                if f.intensity {
                    self.buf.push(p.intensity);
                }
                if f.ring {
                    self.buf.push(p.ring);
                }
                if f.return_type {
                    self.buf.push(p.return_type.code());
                }
                if f.time {
                    self.buf.extend_from_slice(&p.time.to_le_bytes());
                }
            }
        }
        self.w
            .write_all(&self.buf)
            .map_err(|e| CloudError::io("writing PLY points", e))?;
        self.count += points.len() as u64;
        Ok(())
    }

    fn finish(&mut self) -> Result<u64> {
        if self.finished {
            return Err(CloudError::Finished);
        }
        let io = |e| CloudError::io("finishing the PLY header", e);
        let end = self.w.stream_position().map_err(io)?;
        self.w.seek(SeekFrom::Start(self.start)).map_err(io)?;
        self.w
            .write_all(Self::header(self.fields, self.ascii, self.count).as_bytes())
            .map_err(io)?;
        self.w.seek(SeekFrom::Start(end)).map_err(io)?;
        self.w.flush().map_err(io)?;
        self.finished = true;
        Ok(self.count)
    }
}
