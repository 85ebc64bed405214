//! OctoMap `.bt` (binary, maximum likelihood) and `.ot` (full log-odds) files.
//!
//! Readers take any [`std::io::Read`], writers any [`std::io::Write`]; the bytes written are
//! identical to OctoMap 1.9.7's `writeBinary`/`write`. A reader either returns a complete
//! tree or an [`OctreeError`] naming what was wrong and at which byte of the data section.
use crate::error::{OctreeError, Result};
use crate::key::TREE_DEPTH;
use crate::tree::{OcTree, OccupancyParams, NONE};
use std::io::{Read, Write};

const BT_HEADER: &str = "# Octomap OcTree binary file";
const OT_HEADER: &str = "# Octomap OcTree file";
const COMMENT: &str =
    "\n# (feel free to add / change comments, but leave the first line as it is!)\n#\n";

fn io_err(context: &str) -> impl FnOnce(std::io::Error) -> OctreeError + '_ {
    move |source| OctreeError::Io {
        context: context.to_string(),
        source,
    }
}

/// Formats a double like C++'s default `ostream << double` (`%g`, 6 significant digits).
pub fn format_g(x: f64) -> String {
    if x == 0.0 {
        return if x.is_sign_negative() { "-0" } else { "0" }.to_string();
    }
    if !x.is_finite() {
        return if x.is_nan() {
            "nan".into()
        } else if x > 0.0 {
            "inf".into()
        } else {
            "-inf".into()
        };
    }
    // exponent after rounding to 6 significant digits
    let e = format!("{:.5e}", x);
    let (mant, exp) = e.split_once('e').unwrap_or((&e, "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    if !(-4..6).contains(&exp) {
        let m = strip_zeros(mant);
        let sign = if exp < 0 { '-' } else { '+' };
        format!("{m}e{sign}{:02}", exp.abs())
    } else {
        let decimals = (5 - exp).max(0) as usize;
        strip_zeros(&format!("{:.*}", decimals, x)).to_string()
    }
}

fn strip_zeros(s: &str) -> &str {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.')
    } else {
        s
    }
}

fn write_header<W: Write>(w: &mut W, first: &str, tree: &OcTree) -> Result<()> {
    let h = format!(
        "{first}{COMMENT}id OcTree\nsize {}\nres {}\ndata\n",
        tree.size(),
        format_g(tree.resolution())
    );
    w.write_all(h.as_bytes())
        .map_err(io_err("writing the header"))
}

/// Parsed text header.
struct Header {
    size: u64,
    res: f64,
    /// Offset of the first data byte.
    data_start: usize,
}

/// Parses the header after the first line the way `AbstractOcTree::readHeader` does:
/// whitespace-separated tokens, `#` lines skipped, `id`/`size`/`res` keywords, up to `data`.
fn parse_header(buf: &[u8], mut pos: usize, first_line_no: usize) -> Result<Header> {
    let mut line = first_line_no;
    let mut id: Option<String> = None;
    let mut size: Option<u64> = None;
    let mut res: Option<f64> = None;
    let skip_ws = |pos: &mut usize, line: &mut usize| {
        while *pos < buf.len() && buf[*pos].is_ascii_whitespace() {
            if buf[*pos] == b'\n' {
                *line += 1;
            }
            *pos += 1;
        }
    };
    let token = |pos: &mut usize| -> String {
        let s = *pos;
        while *pos < buf.len() && !buf[*pos].is_ascii_whitespace() {
            *pos += 1;
        }
        String::from_utf8_lossy(&buf[s..*pos]).into_owned()
    };
    let skip_line = |pos: &mut usize, line: &mut usize| {
        while *pos < buf.len() && buf[*pos] != b'\n' {
            *pos += 1;
        }
        if *pos < buf.len() {
            *pos += 1;
            *line += 1;
        }
    };
    loop {
        skip_ws(&mut pos, &mut line);
        if pos >= buf.len() {
            return Err(OctreeError::Header {
                line,
                detail: "file ends before the `data` line".into(),
            });
        }
        let t = token(&mut pos);
        match t.as_str() {
            "data" => {
                skip_line(&mut pos, &mut line);
                break;
            }
            _ if t.starts_with('#') => skip_line(&mut pos, &mut line),
            "id" | "size" | "res" => {
                skip_ws(&mut pos, &mut line);
                let v = token(&mut pos);
                match t.as_str() {
                    "id" => id = Some(v),
                    "size" => {
                        size = Some(v.parse().map_err(|_| OctreeError::Header {
                            line,
                            detail: format!("size `{v}` is not a non-negative integer"),
                        })?)
                    }
                    _ => {
                        res = Some(v.parse().map_err(|_| OctreeError::Header {
                            line,
                            detail: format!("res `{v}` is not a number"),
                        })?)
                    }
                }
            }
            _ => skip_line(&mut pos, &mut line), // unknown keyword: skipped, like OctoMap
        }
    }
    let id = id.ok_or(OctreeError::Header {
        line,
        detail: "no `id` line".into(),
    })?;
    if id != "OcTree" && id != "1" {
        return Err(OctreeError::Header {
            line,
            detail: format!("tree type `{id}` is not OcTree"),
        });
    }
    let res = res.ok_or(OctreeError::Header {
        line,
        detail: "no `res` line".into(),
    })?;
    if !(res.is_finite() && res > 0.0) {
        return Err(OctreeError::Header {
            line,
            detail: format!("resolution {res} is not positive"),
        });
    }
    let size = size.unwrap_or(0);
    if size > u64::from(u32::MAX) {
        return Err(OctreeError::Header {
            line,
            detail: format!("size {size} exceeds 32 bits"),
        });
    }
    Ok(Header {
        size,
        res,
        data_start: pos,
    })
}

fn read_all<R: Read>(mut r: R) -> Result<Vec<u8>> {
    let mut buf = Vec::new();
    r.read_to_end(&mut buf)
        .map_err(io_err("reading the file"))?;
    Ok(buf)
}

fn first_line(buf: &[u8]) -> (&[u8], usize) {
    match buf.iter().position(|&b| b == b'\n') {
        Some(i) => (&buf[..i], i + 1),
        None => (buf, buf.len()),
    }
}

struct Cursor<'a> {
    buf: &'a [u8],
    pos: usize,
    start: usize,
}

impl Cursor<'_> {
    #[inline]
    fn take<const N: usize>(&mut self, what: &'static str) -> Result<[u8; N]> {
        match self.buf.get(self.pos..self.pos + N) {
            Some(s) => {
                self.pos += N;
                let mut a = [0u8; N];
                a.copy_from_slice(s);
                Ok(a)
            }
            None => Err(OctreeError::Truncated {
                what,
                offset: (self.buf.len() - self.start) as u64,
            }),
        }
    }
    fn offset(&self) -> u64 {
        (self.pos - self.start) as u64
    }
}

impl OcTree {
    /// Reads a `.bt` file with OctoMap's default sensor model (leaves get its clamping
    /// thresholds 0.1192 / 0.971 as log-odds).
    ///
    /// # Errors
    /// On a malformed header, truncated or inconsistent data, or an I/O failure.
    pub fn read_bt<R: Read>(r: R) -> Result<OcTree> {
        Self::read_bt_with_params(r, OccupancyParams::default())
    }

    /// Reads a `.bt` file; free leaves get `params.clamp_min`, occupied ones
    /// `params.clamp_max`, inner nodes the max of their children and the root `clamp_max`
    /// (as `OccupancyOcTreeBase::readBinaryNode` does).
    ///
    /// # Errors
    /// On a malformed header, truncated or inconsistent data, or an I/O failure.
    pub fn read_bt_with_params<R: Read>(r: R, params: OccupancyParams) -> Result<OcTree> {
        let buf = read_all(r)?;
        Self::parse_bt(&buf, params)
    }

    /// Parses `.bt` bytes (see [`OcTree::read_bt_with_params`]).
    ///
    /// # Errors
    /// On a malformed header, truncated or inconsistent data.
    pub fn parse_bt(buf: &[u8], params: OccupancyParams) -> Result<OcTree> {
        let (line, next) = first_line(buf);
        let header = if line.starts_with(BT_HEADER.as_bytes()) {
            parse_header(buf, next, 2)?
        } else {
            // legacy binary header: int32 3, f64 res, u32 size
            if buf.len() < 16 {
                return Err(OctreeError::Header {
                    line: 1,
                    detail: format!("first line does not start with `{BT_HEADER}`"),
                });
            }
            let ty = i32::from_le_bytes([buf[0], buf[1], buf[2], buf[3]]);
            if ty != 3 {
                return Err(OctreeError::Header {
                    line: 1,
                    detail: format!(
                        "first line does not start with `{BT_HEADER}` (and no legacy header)"
                    ),
                });
            }
            let mut r8 = [0u8; 8];
            r8.copy_from_slice(&buf[4..12]);
            let res = f64::from_le_bytes(r8);
            let size = u32::from_le_bytes([buf[12], buf[13], buf[14], buf[15]]);
            if !(res.is_finite() && res > 0.0) {
                return Err(OctreeError::Header {
                    line: 1,
                    detail: format!("legacy header: resolution {res} is not positive"),
                });
            }
            Header {
                size: u64::from(size),
                res,
                data_start: 16,
            }
        };
        let mut tree = OcTree::with_params(header.res, params)?;
        if header.size == 0 {
            return Ok(tree);
        }
        let mut cur = Cursor {
            buf,
            pos: header.data_start,
            start: header.data_start,
        };
        tree.ensure_root();
        tree.read_bt_node(&mut cur, crate::tree::ROOT, 0)?;
        // root value: readBinaryNode sets inner nodes to clamp_max first and only fixes the
        // children it recursed into, so the root keeps clamp_max.
        tree.node_mut(crate::tree::ROOT).value = tree.params.clamp_max;
        if tree.size() as u64 != header.size {
            return Err(OctreeError::Corrupt {
                what: ".bt data",
                offset: cur.offset(),
                detail: format!(
                    "header says {} nodes but the data holds {}",
                    header.size,
                    tree.size()
                ),
            });
        }
        Ok(tree)
    }

    fn read_bt_node(&mut self, cur: &mut Cursor<'_>, id: u32, depth: u8) -> Result<()> {
        let at = cur.offset();
        let b = cur.take::<2>(".bt node")?;
        let bits = u16::from_le_bytes(b);
        if bits == 0 && depth > 0 {
            return Err(OctreeError::Corrupt {
                what: ".bt node",
                offset: at,
                detail: "a node marked as having children has none".into(),
            });
        }
        if depth >= TREE_DEPTH {
            return Err(OctreeError::Corrupt {
                what: ".bt node",
                offset: at,
                detail: format!("children below depth {TREE_DEPTH}"),
            });
        }
        let (cmin, cmax) = (self.params.clamp_min, self.params.clamp_max);
        let mut inner = [false; 8];
        for (i, inner_i) in inner.iter_mut().enumerate() {
            let code = (bits >> (2 * i)) & 3;
            if code == 0 {
                continue;
            }
            let c = self.create_child(id, i);
            match code {
                1 => self.node_mut(c).value = cmin,
                2 => self.node_mut(c).value = cmax,
                _ => *inner_i = true,
            }
        }
        for (i, &is_inner) in inner.iter().enumerate() {
            if is_inner {
                let c = self.child(id, i).ok_or(OctreeError::Corrupt {
                    what: ".bt node",
                    offset: at,
                    detail: "internal: child vanished".into(),
                })?;
                self.read_bt_node(cur, c, depth + 1)?;
                self.update_from_children(c);
            }
        }
        Ok(())
    }

    /// `writeBinary`: converts the tree to maximum likelihood, prunes it (both mutate the
    /// tree, as in OctoMap) and writes the `.bt` bytes.
    ///
    /// # Errors
    /// When the writer fails.
    pub fn write_bt<W: Write>(&mut self, w: W) -> Result<()> {
        self.to_max_likelihood();
        self.prune();
        self.write_bt_const(w)
    }

    /// `writeBinaryConst`: writes the tree as it is (inner nodes are written from their
    /// children's occupancy; values are thresholded).
    ///
    /// # Errors
    /// When the writer fails.
    pub fn write_bt_const<W: Write>(&self, mut w: W) -> Result<()> {
        let mut out = Vec::with_capacity(self.size() / 4 + 256);
        write_header(&mut out, BT_HEADER, self)?;
        if let Some(r) = self.root() {
            // explicit stack: pre-order over nodes with children
            let mut stack = vec![r];
            let thres = self.params.occ_thres;
            while let Some(id) = stack.pop() {
                let c = self.node(id).children;
                if c == NONE {
                    // only the root can get here (a childless root writes two zero bytes)
                    out.extend_from_slice(&[0, 0]);
                    continue;
                }
                let blk = &self.blocks[c as usize];
                let blk_mask = self.masks[c as usize];
                let mut bits = 0u16;
                for i in 0..8 {
                    if blk_mask >> i & 1 == 0 {
                        continue;
                    }
                    let n = &blk.nodes[i];
                    let code: u16 = if n.children != NONE {
                        3
                    } else if n.value >= thres {
                        2
                    } else {
                        1
                    };
                    bits |= code << (2 * i);
                }
                out.extend_from_slice(&bits.to_le_bytes());
                for i in (0..8u32).rev() {
                    if blk_mask >> i & 1 == 1 && blk.nodes[i as usize].children != NONE {
                        stack.push(c * 8 + i);
                    }
                }
            }
        }
        w.write_all(&out).map_err(io_err("writing .bt data"))?;
        w.flush().map_err(io_err("flushing .bt data"))
    }

    /// Reads an `.ot` file (full log-odds tree) with OctoMap's default sensor model.
    ///
    /// # Errors
    /// On a malformed header, truncated or inconsistent data, or an I/O failure.
    pub fn read_ot<R: Read>(r: R) -> Result<OcTree> {
        Self::read_ot_with_params(r, OccupancyParams::default())
    }

    /// Reads an `.ot` file; `params` become the tree's sensor model (the file stores none).
    ///
    /// # Errors
    /// On a malformed header, truncated or inconsistent data, or an I/O failure.
    pub fn read_ot_with_params<R: Read>(r: R, params: OccupancyParams) -> Result<OcTree> {
        let buf = read_all(r)?;
        Self::parse_ot(&buf, params)
    }

    /// Parses `.ot` bytes (see [`OcTree::read_ot_with_params`]).
    ///
    /// # Errors
    /// On a malformed header, truncated or inconsistent data.
    pub fn parse_ot(buf: &[u8], params: OccupancyParams) -> Result<OcTree> {
        let (line, next) = first_line(buf);
        if !line.starts_with(OT_HEADER.as_bytes()) {
            return Err(OctreeError::Header {
                line: 1,
                detail: format!("first line does not start with `{OT_HEADER}`"),
            });
        }
        let header = parse_header(buf, next, 2)?;
        let mut tree = OcTree::with_params(header.res, params)?;
        if header.size == 0 {
            return Ok(tree);
        }
        let mut cur = Cursor {
            buf,
            pos: header.data_start,
            start: header.data_start,
        };
        tree.ensure_root();
        // explicit stack of (node id, depth)
        let mut stack = vec![(crate::tree::ROOT, 0u8)];
        while let Some((id, depth)) = stack.pop() {
            let at = cur.offset();
            let v = f32::from_le_bytes(cur.take::<4>(".ot node value")?);
            let mask = cur.take::<1>(".ot child mask")?[0];
            if mask != 0 && depth >= TREE_DEPTH {
                return Err(OctreeError::Corrupt {
                    what: ".ot node",
                    offset: at,
                    detail: format!("children below depth {TREE_DEPTH}"),
                });
            }
            if tree.size() as u64 + u64::from(mask.count_ones()) > header.size {
                return Err(OctreeError::Corrupt {
                    what: ".ot node",
                    offset: at,
                    detail: format!("more nodes than the {} the header announces", header.size),
                });
            }
            tree.node_mut(id).value = v;
            let mut kids = [0u32; 8];
            let mut n = 0;
            for i in 0..8 {
                if mask >> i & 1 == 1 {
                    kids[n] = tree.create_child(id, i);
                    n += 1;
                }
            }
            for &k in kids[..n].iter().rev() {
                stack.push((k, depth + 1));
            }
        }
        if tree.size() as u64 != header.size {
            return Err(OctreeError::Corrupt {
                what: ".ot data",
                offset: cur.offset(),
                detail: format!(
                    "header says {} nodes but the data holds {}",
                    header.size,
                    tree.size()
                ),
            });
        }
        Ok(tree)
    }

    /// `write`: the full tree as `.ot` (pre-order: `f32` log-odds + child mask per node).
    ///
    /// # Errors
    /// When the writer fails.
    pub fn write_ot<W: Write>(&self, mut w: W) -> Result<()> {
        let mut out = Vec::with_capacity(self.size() * 5 + 256);
        write_header(&mut out, OT_HEADER, self)?;
        if let Some(r) = self.root() {
            let mut stack = vec![r];
            while let Some(id) = stack.pop() {
                let n = *self.node(id);
                out.extend_from_slice(&n.value.to_le_bytes());
                if n.children == NONE {
                    out.push(0);
                    continue;
                }
                let mask = self.masks[n.children as usize];
                out.push(mask);
                for i in (0..8u32).rev() {
                    if mask >> i & 1 == 1 {
                        stack.push(n.children * 8 + i);
                    }
                }
            }
        }
        w.write_all(&out).map_err(io_err("writing .ot data"))?;
        w.flush().map_err(io_err("flushing .ot data"))
    }
}

#[cfg(test)]
mod tests {
    use super::format_g;

    #[test]
    fn g_format_like_cpp() {
        assert_eq!(format_g(0.05), "0.05");
        assert_eq!(format_g(0.2), "0.2");
        assert_eq!(format_g(0.1), "0.1");
        assert_eq!(format_g(0.08), "0.08");
        assert_eq!(format_g(0.123456789), "0.123457");
        assert_eq!(format_g(1.0), "1");
        assert_eq!(format_g(0.00001), "1e-05");
        assert_eq!(format_g(1234567.0), "1.23457e+06");
        assert_eq!(format_g(100000.0), "100000");
    }
}
