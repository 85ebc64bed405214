//! liboctomap 1.9.7 probes: coordToKey (double and float inputs, checked/unchecked) and
//! computeRayKeys on 194 rays (golden/probe/).
#![allow(clippy::unwrap_used, clippy::expect_used)]
mod common;
use lidarnav_octree::{ray_keys, KeyMap, OcTreeKey};

fn f32_hex(s: &str) -> f32 {
    f32::from_bits(u32::from_str_radix(s, 16).unwrap())
}

fn point(s: &str) -> [f32; 3] {
    let v: Vec<f32> = s.split(',').map(f32_hex).collect();
    [v[0], v[1], v[2]]
}

fn key(s: &str) -> OcTreeKey {
    let v: Vec<u16> = s.split(',').map(|t| t.parse().unwrap()).collect();
    OcTreeKey::new(v[0], v[1], v[2])
}

#[test]
fn coord_to_key_probe() {
    let txt = String::from_utf8(common::read("golden/probe/coord_keys.txt")).unwrap();
    let mut n = 0;
    for line in txt
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
    {
        let parts: Vec<&str> = line.split('|').map(str::trim).collect();
        let res_bits = parts[0].split_whitespace().nth(1).unwrap();
        let res = f64::from_bits(u64::from_str_radix(res_bits, 16).unwrap());
        let km = KeyMap::new(res);
        let d: Vec<&str> = parts[1].split_whitespace().collect();
        let c = f64::from_bits(u64::from_str_radix(d[1], 16).unwrap());
        let k: i64 = d[2].parse().unwrap();
        let checked = d[3] == "1";
        assert_eq!(
            i64::from(km.coord_to_key_unchecked(c)),
            k.rem_euclid(65536),
            "{line}"
        );
        assert_eq!(km.coord_to_key_checked(c).is_some(), checked, "{line}");
        let f: Vec<&str> = parts[2].split_whitespace().collect();
        let cf = f32_hex(f[1]);
        let kf: i64 = f[2].parse().unwrap();
        let checked_f = f[3] == "1";
        assert_eq!(
            i64::from(km.coord_to_key_unchecked(f64::from(cf))),
            kf.rem_euclid(65536),
            "{line}"
        );
        assert_eq!(
            km.coord_to_key_checked(f64::from(cf)).is_some(),
            checked_f,
            "{line}"
        );
        n += 1;
    }
    assert!(n > 50, "only {n} probe lines");
}

#[test]
fn compute_ray_keys_probe() {
    let txt = String::from_utf8(common::read("golden/probe/ray_keys.txt.gz")).unwrap();
    let lines: Vec<&str> = txt.lines().collect();
    let mut i = 0;
    let mut rays = 0;
    let mut buf = Vec::new();
    while i < lines.len() {
        let l = lines[i];
        if !l.starts_with("RAY ") {
            i += 1;
            continue;
        }
        let field = |name: &str| -> &str {
            l.split_whitespace()
                .find_map(|t| t.strip_prefix(name))
                .unwrap_or_else(|| panic!("no {name} in {l}"))
        };
        let res: f64 = field("res=").parse().unwrap();
        let o = point(field("o="));
        let e = point(field("e="));
        let ok = field("ok=") == "1";
        let n: usize = field("n=").parse().unwrap();
        let expect: Vec<OcTreeKey> = lines
            .get(i + 2)
            .map(|kl| kl.split_whitespace().map(key).collect())
            .unwrap_or_default();
        assert_eq!(expect.len(), n, "{l}");
        let km = KeyMap::new(res);
        let got_ok = ray_keys(&km, o, e, &mut buf);
        assert_eq!(got_ok, ok, "{l}");
        assert_eq!(buf, expect, "{l}");
        rays += 1;
        i += 3;
    }
    assert_eq!(rays, 194);
}
