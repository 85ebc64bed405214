//! A mission: the waypoints to visit in order.
use serde::{Deserialize, Serialize};

/// Errors of mission files.
#[derive(Debug, thiserror::Error)]
pub enum MissionError {
    #[error("mission line {line}: {msg}")]
    Parse { line: usize, msg: String },
    #[error("mission has no waypoints")]
    Empty,
}

/// Waypoints (local ENU metres) to reach in order, each within `reach_radius_m`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Mission {
    pub waypoints: Vec<[f64; 2]>,
    pub reach_radius_m: f64,
}

impl Mission {
    pub fn new(waypoints: Vec<[f64; 2]>, reach_radius_m: f64) -> Result<Self, MissionError> {
        if waypoints.is_empty() {
            return Err(MissionError::Empty);
        }
        Ok(Mission {
            waypoints,
            reach_radius_m,
        })
    }

    /// Parses a mission file: one waypoint `x y` (or `x,y`) per line, `#` comments.
    pub fn parse(text: &str, reach_radius_m: f64) -> Result<Self, MissionError> {
        let mut wps = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let line = line.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let nums: Result<Vec<f64>, _> = line
                .split(|c: char| c == ',' || c.is_whitespace())
                .filter(|s| !s.is_empty())
                .map(str::parse::<f64>)
                .collect();
            match nums {
                Ok(v) if v.len() == 2 && v.iter().all(|x| x.is_finite()) => wps.push([v[0], v[1]]),
                Ok(v) => {
                    return Err(MissionError::Parse {
                        line: i + 1,
                        msg: format!("expected two finite numbers `x y`, found {}", v.len()),
                    })
                }
                Err(e) => {
                    return Err(MissionError::Parse {
                        line: i + 1,
                        msg: e.to_string(),
                    })
                }
            }
        }
        Mission::new(wps, reach_radius_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn parses_and_rejects() {
        let m = Mission::parse("# start\n1 2\n3,4 # second\n\n", 0.3).unwrap();
        assert_eq!(m.waypoints, vec![[1.0, 2.0], [3.0, 4.0]]);
        assert!(matches!(
            Mission::parse("1 2 3\n", 0.3),
            Err(MissionError::Parse { line: 1, .. })
        ));
        assert!(matches!(
            Mission::parse("1 x\n", 0.3),
            Err(MissionError::Parse { .. })
        ));
        assert!(matches!(
            Mission::parse("1 nan\n", 0.3),
            Err(MissionError::Parse { .. })
        ));
        assert!(matches!(
            Mission::parse("# nothing\n", 0.3),
            Err(MissionError::Empty)
        ));
    }
}
