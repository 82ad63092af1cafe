//! MapPack::build on the GeoPackage fixture, Arrow round trip and determinism.

#[path = "common/mapgpkg.rs"]
mod mapgpkg;

use carp_ingest::IngestError;
use carp_ingest::map::read_map;
use carp_ingest::mappack::{ElementKind, MapPack, read_pack, write_pack};
use mapgpkg::*;

fn pack(n: usize, cell: f64) -> MapPack {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("map.gpkg");
    write_fixture(&path);
    let model = read_map(&path, "us-nv-las-vegas-strip", "9.15.1915").unwrap();
    MapPack::build(&model, n, cell, "abc123".into())
}

/// Location-frame point of a relative fixture coordinate.
fn loc(p: &MapPack, rel: [f64; 2]) -> [f64; 2] {
    let u = utm(rel);
    [u[0] - p.origin[0], u[1] - p.origin[1]]
}

fn assert_near(got: [f32; 2], want: [f64; 2]) {
    let d = ((got[0] as f64 - want[0]).powi(2) + (got[1] as f64 - want[1]).powi(2)).sqrt();
    assert!(d < 2e-3, "{got:?} vs {want:?}");
}

#[test]
fn ids_graph_and_geometry() {
    let p = pack(5, 1.0);
    // Origin: the minimum vertex (664700, 3999400) floored to 100 m; projection noise of a few
    // nanometres may put it one grid step lower.
    assert!(
        [664_600.0, 664_700.0].contains(&p.origin[0]),
        "{:?}",
        p.origin
    );
    assert!(
        [3_999_300.0, 3_999_400.0].contains(&p.origin[1]),
        "{:?}",
        p.origin
    );
    let summary: Vec<_> = p.elements.iter().map(|e| (e.id, e.kind, e.fid)).collect();
    assert_eq!(
        summary,
        vec![
            (0, ElementKind::Lane, 1),
            (1, ElementKind::Lane, 2),
            (2, ElementKind::Lane, 3),
            (3, ElementKind::LaneConnector, 100),
            (4, ElementKind::LaneConnector, 101),
            (5, ElementKind::Crosswalk, 40),
            (6, ElementKind::StopLine, 60),
            (7, ElementKind::Intersection, 50),
        ]
    );
    let e = &p.elements;
    assert_eq!(
        (e[0].successors.clone(), e[0].predecessors.clone()),
        (vec![3], vec![])
    );
    assert_eq!(
        (e[1].successors.clone(), e[1].predecessors.clone()),
        (vec![4], vec![])
    );
    assert_eq!(
        (e[2].successors.clone(), e[2].predecessors.clone()),
        (vec![], vec![3, 4])
    );
    assert_eq!(
        (e[3].successors.clone(), e[3].predecessors.clone()),
        (vec![2], vec![0])
    );
    assert_eq!(
        (e[4].successors.clone(), e[4].predecessors.clone()),
        (vec![2], vec![1])
    );
    assert_eq!((e[0].left_neighbor, e[0].right_neighbor), (None, Some(1)));
    assert_eq!((e[1].left_neighbor, e[1].right_neighbor), (Some(0), None));
    assert_eq!(e[0].speed_limit_mps, Some(13.41f32));
    assert_eq!(e[1].speed_limit_mps, None);
    assert!(e[3].has_traffic_light && !e[4].has_traffic_light);
    assert_eq!(
        (e[0].roadblock_fid, e[3].roadblock_fid, e[5].roadblock_fid),
        (10, 30, -1)
    );

    // Centre of lane 1 every 25 m; its stored-reversed left boundary is flipped to run with it.
    for (k, pt) in e[0].center.iter().enumerate() {
        assert_near(*pt, loc(&p, [25.0 * k as f64, 6.0]));
    }
    assert_near(e[0].left[0], loc(&p, [0.0, 8.0]));
    assert_near(e[0].left[4], loc(&p, [100.0, 8.0]));
    assert_near(e[0].right[0], loc(&p, [0.0, 4.0]));
    assert!(e[2].left.is_empty(), "lane 3 has no left boundary");
    // Crosswalk ring x 50..54, y 0..8 (perimeter 24): 5 points every 4.8 m from (50, 0).
    let cw = &e[5].center;
    assert_eq!(cw.len(), 5);
    assert!(e[5].left.is_empty() && e[5].right.is_empty());
    assert_near(cw[0], loc(&p, [50.0, 0.0]));
    assert_near(cw[1], loc(&p, [54.0, 0.8]));
}

#[test]
fn drivable_raster_of_the_fixture() {
    // Lanes (x 0..100 and 120..220), connector 100 and intersection 50 (x 100..120) cover the
    // 220 m x 8 m strip exactly: 1760 cells of 1 m; the crosswalk is not drivable area.
    let p = pack(5, 1.0);
    let ones: u32 = p.raster.bits.iter().map(|b| b.count_ones()).sum();
    assert_eq!(ones, 220 * 8);
    let at = |rel: [f64; 2]| {
        let q = loc(&p, rel);
        p.raster.is_drivable(q[0], q[1])
    };
    assert!(at([110.5, 1.5]) && at([0.5, 7.5]) && at([219.5, 0.5]));
    assert!(!at([110.5, 8.5]) && !at([220.5, 4.0]) && !at([-0.5, 4.0]));
}

#[test]
fn arrow_round_trip_is_exact_and_deterministic() {
    let p = pack(20, 0.5);
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.arrow");
    let b = dir.path().join("b.arrow");
    write_pack(&p, &a).unwrap();
    write_pack(&p.clone(), &b).unwrap();
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let back = read_pack(&a).unwrap();
    assert_eq!(back, p);
    // Overwriting an existing pack replaces it and leaves no temp file behind.
    write_pack(&p, &a).unwrap();
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
}

#[test]
fn empty_pack_round_trips() {
    let p = MapPack {
        location: "x".into(),
        points_per_element: 3,
        raster: carp_ingest::mappack::DrivableRaster {
            cell_m: 0.5,
            ..Default::default()
        },
        ..Default::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("e.arrow");
    write_pack(&p, &a).unwrap();
    assert_eq!(read_pack(&a).unwrap(), p);
}

#[test]
fn bad_files_are_typed_errors() {
    let dir = tempfile::tempdir().unwrap();
    let g = dir.path().join("garbage.arrow");
    std::fs::write(&g, b"ARROW1 not really").unwrap();
    assert!(matches!(read_pack(&g), Err(IngestError::Arrow { .. })));
    assert!(matches!(
        read_pack(&dir.path().join("missing.arrow")),
        Err(IngestError::Io { .. })
    ));
    // A pack whose polyline length disagrees with N_p is refused at write time.
    let mut p = pack(5, 1.0);
    p.elements[0].center.pop();
    let e = write_pack(&p, &dir.path().join("p.arrow")).unwrap_err();
    assert!(
        e.to_string().contains("element 0 `center` has 4 points"),
        "{e}"
    );
    // A truncated pack file is refused at read time.
    let ok = dir.path().join("ok.arrow");
    write_pack(&pack(5, 1.0), &ok).unwrap();
    let bytes = std::fs::read(&ok).unwrap();
    let t = dir.path().join("t.arrow");
    std::fs::write(&t, &bytes[..bytes.len() / 2]).unwrap();
    assert!(read_pack(&t).is_err());
}
