//! Physics → SITL: the JSON state line of ArduPilot's JSON SITL interface.
//!
//! One JSON object per line, sent in one UDP datagram to the port the servo packet came from,
//! preceded and ended by a newline (ArduPilot parses the text between the last two line
//! ends). Fields: `timestamp` (s of physics time, increasing), `imu.gyro` (rad/s, body FRD),
//! `imu.accel_body` (m/s², body FRD, gravity included: level at rest is `[0,0,-9.81]`),
//! `position` (m, NED from home), `velocity` (m/s, NED), and `quaternion` (w, x, y, z, body to
//! NED) or `attitude` (roll, pitch, yaw rad; yaw clockwise from north). ArduPilot's parser is
//! strict: it looks for `"key":` with no space, so the line is written with compact
//! separators, without whitespace, and a boolean would be `1`/`0` (none is written here).
//! [`PhysicsState::parse`] applies the same strictness, so what it accepts SITL reads the same.
use std::fmt::Write as _;

#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum JsonError {
    #[error(
        "state line is not compact JSON: whitespace at byte {0} (ArduPilot expects \"key\":value)"
    )]
    NotCompact(usize),
    #[error(
        "state line has a JSON {0} at byte {1}: ArduPilot reads booleans as 1/0 and has no null"
    )]
    Literal(&'static str, usize),
    #[error("state line is not a JSON object: {0}")]
    Syntax(String),
    #[error("state line lacks {0}")]
    Missing(&'static str),
    #[error("state field {0} must be an array of {1} numbers")]
    Shape(&'static str, usize),
    #[error("state field {0} is not a finite number")]
    NotFinite(&'static str),
    #[error("state line has neither quaternion nor attitude")]
    NoAttitude,
}

/// How the attitude is given.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AttitudeField {
    /// w, x, y, z (body → NED).
    Quaternion([f64; 4]),
    /// roll, pitch, yaw (rad, yaw clockwise from north).
    Euler([f64; 3]),
}

/// One physics state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhysicsState {
    pub timestamp: f64,
    pub gyro: [f64; 3],
    pub accel_body: [f64; 3],
    pub position: [f64; 3],
    pub velocity: [f64; 3],
    pub attitude: AttitudeField,
}

fn push_num(out: &mut String, v: f64, name: &'static str) -> Result<(), JsonError> {
    if !v.is_finite() {
        return Err(JsonError::NotFinite(name));
    }
    // Rust's shortest round-trip form, never an exponent: strtod/atof read it exactly
    let _ = write!(out, "{v}");
    Ok(())
}

fn push_arr(out: &mut String, v: &[f64], name: &'static str) -> Result<(), JsonError> {
    out.push('[');
    for (i, x) in v.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        push_num(out, *x, name)?;
    }
    out.push(']');
    Ok(())
}

impl PhysicsState {
    /// The compact JSON object (no newline).
    pub fn to_json(&self) -> Result<String, JsonError> {
        let mut s = String::with_capacity(256);
        s.push_str("{\"timestamp\":");
        push_num(&mut s, self.timestamp, "timestamp")?;
        s.push_str(",\"imu\":{\"gyro\":");
        push_arr(&mut s, &self.gyro, "imu.gyro")?;
        s.push_str(",\"accel_body\":");
        push_arr(&mut s, &self.accel_body, "imu.accel_body")?;
        s.push_str("},\"position\":");
        push_arr(&mut s, &self.position, "position")?;
        s.push_str(",\"velocity\":");
        push_arr(&mut s, &self.velocity, "velocity")?;
        match &self.attitude {
            AttitudeField::Quaternion(q) => {
                s.push_str(",\"quaternion\":");
                push_arr(&mut s, q, "quaternion")?;
            }
            AttitudeField::Euler(e) => {
                s.push_str(",\"attitude\":");
                push_arr(&mut s, e, "attitude")?;
            }
        }
        s.push('}');
        Ok(s)
    }

    /// The datagram: newline, object, newline.
    pub fn to_datagram(&self) -> Result<Vec<u8>, JsonError> {
        let mut s = String::with_capacity(260);
        s.push('\n');
        s.push_str(&self.to_json()?);
        s.push('\n');
        Ok(s.into_bytes())
    }

    /// Parses one line (without its newline) as strictly as ArduPilot reads it. Numbers are
    /// read with Rust's exact `f64` parser, so a written line reads back bit for bit.
    pub fn parse(line: &str) -> Result<PhysicsState, JsonError> {
        check_compact(line)?;
        let mut p = Parser {
            s: line.as_bytes(),
            i: 0,
        };
        let v = p.value()?;
        if p.i != p.s.len() {
            return Err(JsonError::Syntax(format!("trailing bytes at {}", p.i)));
        }
        let J::Obj(obj) = v else {
            return Err(JsonError::Syntax("not an object".into()));
        };
        let get =
            |o: &[(String, J)], k: &str| o.iter().find(|(n, _)| n == k).map(|(_, v)| v.clone());
        let timestamp = match get(&obj, "timestamp") {
            Some(J::Num(t)) => t,
            Some(_) => return Err(JsonError::NotFinite("timestamp")),
            None => return Err(JsonError::Missing("timestamp")),
        };
        let imu = match get(&obj, "imu") {
            Some(J::Obj(o)) => o,
            _ => return Err(JsonError::Missing("imu")),
        };
        let gyro = arr::<3>(get(&imu, "gyro"), "imu.gyro")?;
        let accel_body = arr::<3>(get(&imu, "accel_body"), "imu.accel_body")?;
        let position = arr::<3>(get(&obj, "position"), "position")?;
        let velocity = arr::<3>(get(&obj, "velocity"), "velocity")?;
        // as ArduPilot: the quaternion wins when both are given
        let attitude = if let Some(q) = get(&obj, "quaternion") {
            AttitudeField::Quaternion(arr::<4>(Some(q), "quaternion")?)
        } else if let Some(e) = get(&obj, "attitude") {
            AttitudeField::Euler(arr::<3>(Some(e), "attitude")?)
        } else {
            return Err(JsonError::NoAttitude);
        };
        Ok(PhysicsState {
            timestamp,
            gyro,
            accel_body,
            position,
            velocity,
            attitude,
        })
    }

    /// The last complete line of a datagram (what ArduPilot takes), parsed.
    pub fn parse_datagram(d: &[u8]) -> Result<PhysicsState, JsonError> {
        let text = std::str::from_utf8(d).map_err(|e| JsonError::Syntax(e.to_string()))?;
        let line = text
            .split('\n')
            .rev()
            .find(|l| !l.is_empty())
            .ok_or_else(|| JsonError::Syntax("empty datagram".into()))?;
        PhysicsState::parse(line)
    }

    /// Roll, pitch, yaw (rad, NED) of either attitude form.
    pub fn euler(&self) -> [f64; 3] {
        match self.attitude {
            AttitudeField::Euler(e) => e,
            AttitudeField::Quaternion([w, x, y, z]) => {
                let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
                let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
                let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
                [roll, pitch, yaw]
            }
        }
    }
}

/// The JSON subset of a state line: objects, arrays, numbers, strings without escapes.
#[derive(Clone, Debug, PartialEq)]
enum J {
    Num(f64),
    Str,
    Arr(Vec<J>),
    Obj(Vec<(String, J)>),
}

/// Nesting deeper than this is refused (a state line has two levels).
const MAX_DEPTH: usize = 16;

struct Parser<'a> {
    s: &'a [u8],
    i: usize,
}

impl Parser<'_> {
    fn err<T>(&self, what: &str) -> Result<T, JsonError> {
        Err(JsonError::Syntax(format!("{what} at byte {}", self.i)))
    }

    fn value(&mut self) -> Result<J, JsonError> {
        self.value_at(0)
    }

    fn value_at(&mut self, depth: usize) -> Result<J, JsonError> {
        if depth > MAX_DEPTH {
            return self.err("nested too deep");
        }
        match self.s.get(self.i) {
            Some(b'{') => {
                self.i += 1;
                let mut out = Vec::new();
                if self.s.get(self.i) == Some(&b'}') {
                    self.i += 1;
                    return Ok(J::Obj(out));
                }
                loop {
                    let key = self.string()?;
                    if self.s.get(self.i) != Some(&b':') {
                        return self.err("expected ':'");
                    }
                    self.i += 1;
                    let v = self.value_at(depth + 1)?;
                    out.push((key, v));
                    match self.s.get(self.i) {
                        Some(b',') => self.i += 1,
                        Some(b'}') => {
                            self.i += 1;
                            return Ok(J::Obj(out));
                        }
                        _ => return self.err("expected ',' or '}'"),
                    }
                }
            }
            Some(b'[') => {
                self.i += 1;
                let mut out = Vec::new();
                if self.s.get(self.i) == Some(&b']') {
                    self.i += 1;
                    return Ok(J::Arr(out));
                }
                loop {
                    out.push(self.value_at(depth + 1)?);
                    match self.s.get(self.i) {
                        Some(b',') => self.i += 1,
                        Some(b']') => {
                            self.i += 1;
                            return Ok(J::Arr(out));
                        }
                        _ => return self.err("expected ',' or ']'"),
                    }
                }
            }
            Some(b'"') => self.string().map(|_| J::Str),
            Some(c) if c.is_ascii_digit() || *c == b'-' => {
                let start = self.i;
                while self.s.get(self.i).is_some_and(|c| {
                    c.is_ascii_digit() || matches!(c, b'-' | b'+' | b'.' | b'e' | b'E')
                }) {
                    self.i += 1;
                }
                let text = std::str::from_utf8(&self.s[start..self.i]).unwrap_or("");
                match text.parse::<f64>() {
                    Ok(v) if v.is_finite() => Ok(J::Num(v)),
                    _ => {
                        self.i = start;
                        self.err("not a finite number")
                    }
                }
            }
            Some(_) => self.err("unexpected byte"),
            None => self.err("unexpected end"),
        }
    }

    fn string(&mut self) -> Result<String, JsonError> {
        if self.s.get(self.i) != Some(&b'"') {
            return self.err("expected a string");
        }
        let start = self.i + 1;
        let Some(len) = self.s[start..].iter().position(|&c| c == b'"') else {
            return self.err("unterminated string");
        };
        let raw = &self.s[start..start + len];
        if raw.contains(&b'\\') {
            return self.err("escapes are not supported");
        }
        self.i = start + len + 1;
        String::from_utf8(raw.to_vec()).or_else(|_| self.err("not UTF-8"))
    }
}

fn arr<const N: usize>(v: Option<J>, name: &'static str) -> Result<[f64; N], JsonError> {
    let J::Arr(a) = v.ok_or(JsonError::Missing(name))? else {
        return Err(JsonError::Shape(name, N));
    };
    if a.len() != N {
        return Err(JsonError::Shape(name, N));
    }
    let mut out = [0.0; N];
    for (o, x) in out.iter_mut().zip(a) {
        let J::Num(x) = x else {
            return Err(JsonError::Shape(name, N));
        };
        *o = x;
    }
    Ok(out)
}

/// No whitespace and no `true`/`false`/`null` outside strings.
fn check_compact(line: &str) -> Result<(), JsonError> {
    let b = line.as_bytes();
    let mut in_str = false;
    let mut esc = false;
    let mut i = 0;
    while i < b.len() {
        let c = b[i];
        if in_str {
            if esc {
                esc = false;
            } else if c == b'\\' {
                esc = true;
            } else if c == b'"' {
                in_str = false;
            }
        } else {
            match c {
                b'"' => in_str = true,
                b' ' | b'\t' | b'\r' | b'\n' => return Err(JsonError::NotCompact(i)),
                b't' if b[i..].starts_with(b"true") => return Err(JsonError::Literal("true", i)),
                b'f' if b[i..].starts_with(b"false") => return Err(JsonError::Literal("false", i)),
                b'n' if b[i..].starts_with(b"null") => return Err(JsonError::Literal("null", i)),
                _ => {}
            }
        }
        i += 1;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn at_rest() -> PhysicsState {
        PhysicsState {
            timestamp: 2.5,
            gyro: [0.0; 3],
            accel_body: [0.0, 0.0, -9.81],
            position: [1.0, -2.0, 0.0],
            velocity: [0.0; 3],
            attitude: AttitudeField::Euler([0.0, 0.0, 1.5]),
        }
    }

    #[test]
    fn the_line_is_compact_and_in_the_documented_shape() {
        let s = at_rest().to_json().unwrap();
        assert_eq!(
            s,
            "{\"timestamp\":2.5,\"imu\":{\"gyro\":[0,0,0],\"accel_body\":[0,0,-9.81]},\
             \"position\":[1,-2,0],\"velocity\":[0,0,0],\"attitude\":[0,0,1.5]}"
        );
        let d = at_rest().to_datagram().unwrap();
        assert_eq!(d.first(), Some(&b'\n'));
        assert_eq!(d.last(), Some(&b'\n'));
        assert_eq!(PhysicsState::parse_datagram(&d).unwrap(), at_rest());
    }

    #[test]
    fn the_documented_example_parses() {
        let ex = "{\"timestamp\":2500,\"imu\":{\"gyro\":[0,0,0],\"accel_body\":[0,0,0]},\"position\":[0,0,0],\"attitude\":[0,0,0],\"velocity\":[0,0,0]}";
        let p = PhysicsState::parse(ex).unwrap();
        assert_eq!(p.timestamp, 2500.0);
        assert_eq!(p.attitude, AttitudeField::Euler([0.0; 3]));
    }

    #[test]
    fn what_arducopter_would_misread_is_refused() {
        let ok = at_rest().to_json().unwrap();
        let spaced = ok.replace(":", ": ");
        assert!(matches!(
            PhysicsState::parse(&spaced),
            Err(JsonError::NotCompact(_))
        ));
        let with_bool = ok.replace("}", ",\"no_time_sync\":true}");
        assert!(matches!(
            PhysicsState::parse(&with_bool),
            Err(JsonError::Literal("true", _))
        ));
        let as_int = ok.replacen("}", ",\"no_time_sync\":1}", 1);
        assert!(PhysicsState::parse(&as_int).is_ok());
        assert_eq!(
            PhysicsState::parse(&ok.replace("\"velocity\"", "\"v\"")),
            Err(JsonError::Missing("velocity"))
        );
        let short = ok.replace("[1,-2,0]", "[1,-2]");
        assert_eq!(
            PhysicsState::parse(&short),
            Err(JsonError::Shape("position", 3))
        );
        let no_att = ok.replace(",\"attitude\":[0,0,1.5]", "");
        assert_eq!(PhysicsState::parse(&no_att), Err(JsonError::NoAttitude));
        let mut bad = at_rest();
        bad.gyro[1] = f64::NAN;
        assert_eq!(bad.to_json(), Err(JsonError::NotFinite("imu.gyro")));
    }

    #[test]
    fn quaternion_gives_the_same_euler() {
        let (r, p, y) = (0.1f64, -0.2f64, 2.0f64);
        let (cr, sr) = ((r / 2.0).cos(), (r / 2.0).sin());
        let (cp, sp) = ((p / 2.0).cos(), (p / 2.0).sin());
        let (cy, sy) = ((y / 2.0).cos(), (y / 2.0).sin());
        let q = [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ];
        let mut s = at_rest();
        s.attitude = AttitudeField::Quaternion(q);
        let e = s.euler();
        for (a, b) in e.iter().zip([r, p, y]) {
            assert!((a - b).abs() < 1e-12);
        }
    }

    fn finite() -> impl Strategy<Value = f64> {
        prop_oneof![
            -1e6..1e6f64,
            Just(0.0),
            Just(-0.0),
            Just(1e-9),
            Just(-123456.789)
        ]
    }

    proptest! {
        #[test]
        fn round_trip_is_exact(t in 0.0..1e6f64, g in [finite(), finite(), finite()],
                               a in [finite(), finite(), finite()], p in [finite(), finite(), finite()],
                               v in [finite(), finite(), finite()], q in [finite(), finite(), finite(), finite()],
                               quat in any::<bool>()) {
            let s = PhysicsState {
                timestamp: t, gyro: g, accel_body: a, position: p, velocity: v,
                attitude: if quat { AttitudeField::Quaternion(q) } else { AttitudeField::Euler([q[0], q[1], q[2]]) },
            };
            let line = s.to_json().unwrap();
            prop_assert!(check_compact(&line).is_ok());
            prop_assert_eq!(PhysicsState::parse(&line).unwrap(), s);
        }

        #[test]
        fn arbitrary_text_never_panics(b in proptest::collection::vec(any::<u8>(), 0..300)) {
            let _ = PhysicsState::parse_datagram(&b);
        }
    }
}
