//! Round trips of every writable format, streaming writers, and bad files.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use lidarnav_cloudio::las::{read_las, read_wkt, LasOptions, LasWriter};
use lidarnav_cloudio::ply::{read_ply, PlyEncoding, PlyWriter};
use lidarnav_cloudio::{
    create_writer, read_cloud, write_cloud, CloudError, CloudWriter, Fields, WriteOptions,
};
use lidarnav_core::{CloudPoint, PointCloud, ReturnType};
use proptest::prelude::*;
use std::io::Cursor;

fn point() -> impl Strategy<Value = CloudPoint> {
    (
        -500.0f32..500.0,
        -500.0f32..500.0,
        -50.0f32..50.0,
        any::<u8>(),
        0u8..16,
        1u8..=3,
        0.0f64..1.0e6,
    )
        .prop_map(|(x, y, z, i, r, k, t)| CloudPoint {
            x,
            y,
            z,
            intensity: i,
            ring: r,
            return_type: ReturnType::from_code(k).unwrap(),
            time: t,
        })
}

fn las_bytes(
    points: &[CloudPoint],
    fields: Fields,
    opts: LasOptions,
    laz: bool,
    split: usize,
) -> Vec<u8> {
    let mut w = LasWriter::new(Cursor::new(Vec::new()), fields, opts, laz).unwrap();
    let (a, b) = points.split_at(split.min(points.len()));
    w.write_points(a).unwrap();
    w.write_points(b).unwrap();
    assert_eq!(w.finish().unwrap(), points.len() as u64);
    assert!(matches!(w.write_points(a), Err(CloudError::Finished)));
    w.into_inner().unwrap().unwrap().into_inner()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn las_and_laz_round_trip(points in proptest::collection::vec(point(), 1..60),
                              laz in any::<bool>(), split in 0usize..60) {
        let bytes = las_bytes(&points, Fields::ALL, LasOptions::default(), laz, split);
        let got = read_las(Cursor::new(bytes)).unwrap();
        prop_assert_eq!(got.len(), points.len());
        prop_assert!(got.has_ring);
        for (g, p) in got.points.iter().zip(&points) {
            // scale 0.001, offset = first point floored: within half a millimetre
            prop_assert!((g.x - p.x).abs() <= 0.0005 + p.x.abs() * 1e-6);
            prop_assert!((g.y - p.y).abs() <= 0.0005 + p.y.abs() * 1e-6);
            prop_assert!((g.z - p.z).abs() <= 0.0005 + p.z.abs() * 1e-6);
            prop_assert_eq!(g.intensity, p.intensity);
            prop_assert_eq!(g.ring, p.ring);
            prop_assert_eq!(g.time.to_bits(), p.time.to_bits());
            if got.has_return_type {
                prop_assert_eq!(g.return_type, p.return_type);
            }
        }
        // return types survive whenever one of them makes the data dual-return
        let dual = points.iter().any(|p| p.return_type != ReturnType::Both);
        prop_assert_eq!(got.has_return_type, dual);
    }

    #[test]
    fn ply_round_trip(points in proptest::collection::vec(point(), 0..60), ascii in any::<bool>(),
                      intensity in any::<bool>(), ring in any::<bool>(), time in any::<bool>(), rt in any::<bool>()) {
        let fields = Fields { intensity, ring, time, return_type: rt };
        let mut w = PlyWriter::new(Cursor::new(Vec::new()), fields, ascii).unwrap();
        w.write_points(&points).unwrap();
        w.finish().unwrap();
        let got = read_ply(Cursor::new(w.into_inner().into_inner())).unwrap();
        prop_assert_eq!(got.encoding, if ascii { PlyEncoding::Ascii } else { PlyEncoding::BinaryLittleEndian });
        prop_assert_eq!(Fields::of(&got.cloud), fields);
        prop_assert_eq!(got.cloud.len(), points.len());
        for (g, p) in got.cloud.points.iter().zip(&points) {
            prop_assert_eq!((g.x, g.y, g.z), (p.x, p.y, p.z));
            if intensity { prop_assert_eq!(g.intensity, p.intensity); }
            if ring { prop_assert_eq!(g.ring, p.ring); }
            if rt { prop_assert_eq!(g.return_type, p.return_type); }
            if time { prop_assert_eq!(g.time.to_bits(), p.time.to_bits()); }
        }
    }
}

#[test]
fn las_has_extra_bytes_vlr_wkt_and_given_offset() {
    let points: Vec<CloudPoint> = (0..10)
        .map(|i| CloudPoint {
            x: 500_000.0 + i as f32,
            y: 10.0,
            z: 1.0,
            ring: i as u8,
            ..Default::default()
        })
        .collect();
    let wkt = r#"PROJCS["WGS 84 / UTM zone 32N",GEOGCS["WGS 84"]]"#;
    let opts = LasOptions {
        offset: Some([500_000.0, 0.0, 0.0]),
        wkt: Some(wkt.into()),
        ..Default::default()
    };
    let fields = Fields {
        ring: true,
        ..Default::default()
    };
    let bytes = las_bytes(&points, fields, opts, false, 3);
    let reader = las::Reader::new(Cursor::new(bytes.clone())).unwrap();
    let h = reader.header();
    assert_eq!(h.version(), las::Version::new(1, 4));
    assert_eq!(h.point_format().to_u8().unwrap(), 6);
    assert_eq!(h.point_format().extra_bytes, 1);
    assert_eq!(h.transforms().x.offset, 500_000.0);
    assert_eq!(h.transforms().x.scale, 0.001);
    assert!(h.has_wkt_crs());
    let eb = h
        .vlrs()
        .iter()
        .find(|v| v.user_id == "LASF_Spec" && v.record_id == 4)
        .unwrap();
    assert_eq!(eb.data.len(), 192);
    assert_eq!(eb.data[2], 1);
    assert_eq!(&eb.data[4..8], b"ring");
    assert_eq!(
        read_wkt(Cursor::new(bytes.clone())).unwrap().as_deref(),
        Some(wkt)
    );
    let b = h.bounds();
    assert_eq!((b.min.x, b.max.x), (500_000.0, 500_009.0));
    let got = read_las(Cursor::new(bytes)).unwrap();
    assert!(got.has_ring && !got.has_intensity && !got.has_time && !got.has_return_type);
    assert_eq!(got.points[7].ring, 7);
}

#[test]
fn las_rejects_points_outside_the_integer_range() {
    let opts = LasOptions {
        offset: Some([0.0; 3]),
        ..Default::default()
    };
    let mut w = LasWriter::new(Cursor::new(Vec::new()), Fields::default(), opts, false).unwrap();
    let far = CloudPoint::xyz(3.0e6, 0.0, 0.0);
    match w.write_points(&[CloudPoint::xyz(1.0, 2.0, 3.0), far]) {
        Err(CloudError::Unwritable { index: 1, .. }) => {}
        other => panic!("{other:?}"),
    }
}

#[test]
fn truncated_and_corrupt_files_are_errors() {
    let points: Vec<CloudPoint> = (0..200)
        .map(|i| CloudPoint::xyz(i as f32, 0.5, -1.0))
        .collect();
    for laz in [false, true] {
        let bytes = las_bytes(&points, Fields::ALL, LasOptions::default(), laz, 50);
        for cut in [0, 10, 200, bytes.len() / 2, bytes.len() - 3] {
            assert!(
                read_las(Cursor::new(bytes[..cut].to_vec())).is_err(),
                "laz {laz} cut {cut}"
            );
        }
    }
    let mut w = PlyWriter::new(Cursor::new(Vec::new()), Fields::ALL, false).unwrap();
    w.write_points(&points).unwrap();
    w.finish().unwrap();
    let bytes = w.into_inner().into_inner();
    for cut in (0..bytes.len()).step_by(37) {
        assert!(
            read_ply(Cursor::new(&bytes[..cut])).is_err(),
            "ply cut {cut}"
        );
    }
    for bad in [
        &b"plx\nformat ascii 1.0\nend_header\n"[..],
        b"ply\nformat ascii 2.0\nelement vertex 1\nproperty float x\nend_header\n",
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n",
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 zz\n",
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty quux x\nend_header\n",
    ] {
        assert!(read_ply(Cursor::new(bad)).is_err(), "{}", String::from_utf8_lossy(bad));
    }
}

#[test]
fn ply_skips_faces_before_vertices_and_reads_big_endian() {
    // an element with a list before the vertices, big-endian doubles
    let mut f = b"ply\nformat binary_big_endian 1.0\nelement face 2\nproperty list uchar int vertex_indices\nelement vertex 2\nproperty double x\nproperty double y\nproperty double z\nproperty ushort intensity\nend_header\n".to_vec();
    for face in [[0i32, 1, 2], [2, 1, 0]] {
        f.push(face.len() as u8);
        for k in face {
            f.extend(k.to_be_bytes());
        }
    }
    for (x, i) in [(1.5f64, 7u16), (-2.25, 300)] {
        f.extend(x.to_be_bytes());
        f.extend(0.0f64.to_be_bytes());
        f.extend(4.0f64.to_be_bytes());
        f.extend(i.to_be_bytes());
    }
    let got = read_ply(Cursor::new(f)).unwrap();
    assert_eq!(got.encoding, PlyEncoding::BinaryBigEndian);
    let xs: Vec<f32> = got.cloud.points.iter().map(|p| p.x).collect();
    assert_eq!(xs, [1.5, -2.25]);
    assert_eq!(got.cloud.points[0].intensity, 7);
    assert_eq!(got.cloud.points[1].intensity, 255);
    assert_eq!(got.skipped.counts["intensity_saturated"], 1);
}

#[test]
fn path_api_by_extension() {
    let dir = std::env::temp_dir().join(format!("lidarnav-cloudio-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cloud = PointCloud {
        points: (0..1000)
            .map(|i| CloudPoint {
                x: (i % 37) as f32 * 0.25,
                y: (i / 37) as f32 * 0.5,
                z: 1.0,
                intensity: (i % 251) as u8,
                ring: (i % 16) as u8,
                return_type: if i % 2 == 0 {
                    ReturnType::Strongest
                } else {
                    ReturnType::Last
                },
                time: 1000.0 + i as f64 * 1e-4,
            })
            .collect(),
        has_intensity: true,
        has_ring: true,
        has_time: true,
        has_return_type: true,
    };
    for ext in ["pcd", "ply", "las", "laz"] {
        let path = dir.join(format!("c.{ext}"));
        assert_eq!(write_cloud(&path, &cloud, None).unwrap(), 1000);
        let got = read_cloud(&path).unwrap();
        assert_eq!(got.len(), 1000, "{ext}");
        assert_eq!(Fields::of(&got), Fields::of(&cloud), "{ext}");
        for (g, p) in got.points.iter().zip(&cloud.points) {
            assert!(
                (g.x - p.x).abs() < 1e-3 && (g.y - p.y).abs() < 1e-3,
                "{ext}"
            );
            assert_eq!(
                (g.intensity, g.ring, g.return_type),
                (p.intensity, p.ring, p.return_type),
                "{ext}"
            );
            assert_eq!(g.time, p.time, "{ext}");
        }
    }
    assert!(matches!(
        create_writer(dir.join("c.xyz"), &WriteOptions::default()),
        Err(CloudError::UnknownExtension(_))
    ));
    let e = read_cloud(dir.join("missing.pcd")).unwrap_err();
    assert!(e.to_string().contains("missing.pcd"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn las_header_lies_are_errors_not_panics_or_huge_allocations() {
    let points: Vec<CloudPoint> = (0..20)
        .map(|i| CloudPoint::xyz(i as f32, 0.0, 0.0))
        .collect();
    let good = las_bytes(&points, Fields::ALL, LasOptions::default(), false, 5);
    // LAS 1.4 header: legacy point count (u32) at byte 107, point record length (u16) at 105,
    // 64-bit point count at byte 247
    for (at, bytes) in [
        (247usize, (u64::MAX / 3).to_le_bytes().to_vec()),
        (107, 1_000_000_000u32.to_le_bytes().to_vec()),
        (105, 65_535u16.to_le_bytes().to_vec()),
    ] {
        let mut f = good.clone();
        f[at..at + bytes.len()].copy_from_slice(&bytes);
        let r = read_las(Cursor::new(f));
        assert!(
            r.is_err(),
            "patch at {at} {bytes:?}: {:?}",
            r.map(|c| c.len())
        );
    }
}
