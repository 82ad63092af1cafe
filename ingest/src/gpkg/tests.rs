//! WKB / GP-header tests against byte strings written out from the specs.

use super::*;

/// Parses a hex string (spaces allowed) into bytes.
fn hx(s: &str) -> Vec<u8> {
    let s: String = s.chars().filter(|c| !c.is_whitespace()).collect();
    hex::decode(s).unwrap()
}

/// GP header, little endian, no envelope, srs 4326 (0x10E6).
const GP_LE_4326: &str = "47 50 00 01 E6 10 00 00";

#[test]
fn point_little_and_big_endian() {
    // POINT(1 2): the canonical WKB examples (1.0 = 3FF0..., 2.0 = 4000...).
    let le = hx("01 01000000 000000000000F03F 0000000000000040");
    let be = hx("00 00000001 3FF0000000000000 4000000000000000");
    assert_eq!(decode_wkb(&le).unwrap(), Geometry::Point(Some([1.0, 2.0])));
    assert_eq!(decode_wkb(&be).unwrap(), Geometry::Point(Some([1.0, 2.0])));
}

#[test]
fn gp_header_le_and_be_with_envelope() {
    let blob = hx(&format!(
        "{GP_LE_4326} 01 01000000 000000000000F03F 0000000000000040"
    ));
    let g = decode_gpkg(&blob).unwrap();
    assert_eq!(g.header.srs_id, 4326);
    assert_eq!(g.header.wkb_offset, 8);
    assert_eq!(g.geometry, Some(Geometry::Point(Some([1.0, 2.0]))));

    // Big-endian header (flags 0b0000_0010: envelope xy, BE), srs 32611 = 0x00007F63,
    // 32 envelope bytes of garbage that must be skipped, then LE WKB.
    let env = "AA".repeat(32);
    let blob = hx(&format!(
        "47 50 00 02 00 00 7F 63 {env} 01 01000000 000000000000F03F 0000000000000040"
    ));
    let g = decode_gpkg(&blob).unwrap();
    assert_eq!(g.header.srs_id, 32611);
    assert_eq!(g.header.envelope_code, 1);
    assert_eq!(g.header.wkb_offset, 40);
    assert!(!g.header.little_endian);
    assert_eq!(g.geometry, Some(Geometry::Point(Some([1.0, 2.0]))));
}

#[test]
fn envelope_codes_2_to_4_lengths() {
    for (code, len) in [(2u8, 48usize), (3, 48), (4, 64)] {
        let flags = 1 | (code << 1);
        let mut blob = vec![b'G', b'P', 0, flags, 0xE6, 0x10, 0, 0];
        blob.extend(std::iter::repeat_n(0u8, len));
        blob.extend(hx("01 01000000 000000000000F03F 0000000000000040"));
        let g = decode_gpkg(&blob).unwrap();
        assert_eq!(g.header.wkb_offset, 8 + len, "code {code}");
    }
    let blob = [b'G', b'P', 0, 1 | (5 << 1), 0, 0, 0, 0];
    assert_eq!(decode_gpkg(&blob), Err(GeomError::BadEnvelope(5)));
}

#[test]
fn linestring_z_iso_and_ewkb() {
    // LINESTRING Z (1 2 9, 3 4 9) as ISO 1002 (0x3EA) and as EWKB 0x80000002.
    let pts = "000000000000F03F 0000000000000040 0000000000002240 \
               0000000000000840 0000000000001040 0000000000002240";
    let iso = hx(&format!("01 EA030000 02000000 {pts}"));
    let ewkb = hx(&format!("01 02000080 02000000 {pts}"));
    let want = Geometry::LineString(vec![[1.0, 2.0], [3.0, 4.0]]);
    assert_eq!(decode_wkb(&iso).unwrap(), want);
    assert_eq!(decode_wkb(&ewkb).unwrap(), want);
}

#[test]
fn point_m_and_zm() {
    // POINT M (1 2 7): ISO 2001 = 0x7D1; POINT ZM (1 2 7 8): ISO 3001 = 0xBB9;
    // EWKB M flag 0x40000001; EWKB ZM 0xC0000001.
    let m = "0000000000001C40";
    let zm = "0000000000001C40 0000000000002040";
    let xy = "000000000000F03F 0000000000000040";
    let want = Geometry::Point(Some([1.0, 2.0]));
    for w in [
        format!("01 D1070000 {xy} {m}"),
        format!("01 B90B0000 {xy} {zm}"),
        format!("01 01000040 {xy} {m}"),
        format!("01 010000C0 {xy} {zm}"),
    ] {
        assert_eq!(decode_wkb(&hx(&w)).unwrap(), want, "{w}");
    }
    // Wrong dimensionality: a ZM type word with only XYZ ordinates is truncated.
    assert!(matches!(
        decode_wkb(&hx(&format!("01 B90B0000 {xy} {m}"))),
        Err(GeomError::Truncated { .. })
    ));
}

#[test]
fn polygon_with_hole_big_endian() {
    // POLYGON((0 0,4 0,4 4,0 0),(1 1,2 1,1 2,1 1)) big endian.
    let f = |v: f64| hex::encode_upper(v.to_be_bytes());
    let ring = |pts: &[(f64, f64)]| {
        let mut s = format!("{:08X}", pts.len());
        for (x, y) in pts {
            s += &f(*x);
            s += &f(*y);
        }
        s
    };
    let outer = [(0.0, 0.0), (4.0, 0.0), (4.0, 4.0), (0.0, 0.0)];
    let hole = [(1.0, 1.0), (2.0, 1.0), (1.0, 2.0), (1.0, 1.0)];
    let w = hx(&format!(
        "00 00000003 00000002 {} {}",
        ring(&outer),
        ring(&hole)
    ));
    // Spot-check the hand encoding: 4.0 is 0x4010000000000000.
    assert_eq!(f(4.0), "4010000000000000");
    let g = decode_wkb(&w).unwrap();
    let Geometry::Polygon(rings) = g else {
        panic!("not a polygon: {g:?}")
    };
    assert_eq!(rings.len(), 2);
    assert_eq!(rings[0][2], [4.0, 4.0]);
    assert_eq!(rings[1][1], [2.0, 1.0]);
}

#[test]
fn multi_geometries_with_mixed_member_byte_order() {
    let p_le = "01 01000000 000000000000F03F 0000000000000040"; // POINT(1 2)
    let p_be = "00 00000001 4008000000000000 4010000000000000"; // POINT(3 4)
    let mp = hx(&format!("01 04000000 02000000 {p_le} {p_be}"));
    assert_eq!(
        decode_wkb(&mp).unwrap(),
        Geometry::MultiPoint(vec![[1.0, 2.0], [3.0, 4.0]])
    );
    let l1 = "01 02000000 01000000 000000000000F03F 0000000000000040";
    let mls = hx(&format!("00 00000005 00000002 {l1} {l1}"));
    assert_eq!(
        decode_wkb(&mls).unwrap(),
        Geometry::MultiLineString(vec![vec![[1.0, 2.0]], vec![[1.0, 2.0]]])
    );
    let poly = "01 03000000 01000000 01000000 000000000000F03F 0000000000000040";
    let mpoly = hx(&format!("01 06000000 01000000 {poly}"));
    assert_eq!(
        decode_wkb(&mpoly).unwrap(),
        Geometry::MultiPolygon(vec![vec![vec![[1.0, 2.0]]]])
    );
    let gc = hx(&format!("01 07000000 02000000 {p_le} {l1}"));
    assert_eq!(
        decode_wkb(&gc).unwrap(),
        Geometry::GeometryCollection(vec![
            Geometry::Point(Some([1.0, 2.0])),
            Geometry::LineString(vec![[1.0, 2.0]])
        ])
    );
    // A LineString inside a MultiPoint is refused.
    let bad = hx(&format!("01 04000000 01000000 {l1}"));
    assert_eq!(
        decode_wkb(&bad),
        Err(GeomError::BadMember {
            parent: "MultiPoint",
            member: "LineString"
        })
    );
}

#[test]
fn empty_geometries() {
    // POINT EMPTY = NaN ordinates (0x7FF8000000000000).
    let w = hx("01 01000000 000000000000F87F 000000000000F87F");
    assert_eq!(decode_wkb(&w).unwrap(), Geometry::Point(None));
    let w = hx("01 03000000 00000000");
    let g = decode_wkb(&w).unwrap();
    assert_eq!(g, Geometry::Polygon(vec![]));
    assert!(g.is_empty());
    // GP empty flag (bit 4) with no WKB body.
    let blob = hx("47 50 00 11 E6 10 00 00");
    let g = decode_gpkg(&blob).unwrap();
    assert!(g.header.empty);
    assert_eq!(g.geometry, None);
}

#[test]
fn truncated_and_garbage_are_errors() {
    let full = hx(&format!(
        "{GP_LE_4326} 01 02000000 02000000 {}",
        "00".repeat(32)
    ));
    assert!(decode_gpkg(&full).is_ok());
    for cut in 0..full.len() {
        assert!(
            decode_gpkg(&full[..cut]).is_err(),
            "prefix of {cut} bytes decoded"
        );
    }
    assert_eq!(
        decode_gpkg(&hx("47 51 00 01 E6 10 00 00")),
        Err(GeomError::BadMagic([0x47, 0x51]))
    );
    assert_eq!(
        decode_gpkg(&hx("47 50 01 01 E6 10 00 00")),
        Err(GeomError::BadVersion(1))
    );
    assert_eq!(
        decode_gpkg(&hx("47 50 00 21 E6 10 00 00")),
        Err(GeomError::ExtendedType)
    );
    // Bad byte order byte at blob offset 8.
    assert_eq!(
        decode_gpkg(&hx(&format!("{GP_LE_4326} 02 01000000"))),
        Err(GeomError::BadByteOrder {
            offset: 8,
            value: 2
        })
    );
    // Unknown type 8 and 4001.
    for t in ["08000000", "A10F0000"] {
        assert!(matches!(
            decode_wkb(&hx(&format!("01 {t}"))),
            Err(GeomError::BadType { .. })
        ));
    }
    // A huge count fails fast instead of allocating.
    assert!(matches!(
        decode_wkb(&hx("01 02000000 FFFFFFFF 00")),
        Err(GeomError::BadCount {
            count: u32::MAX,
            ..
        })
    ));
    // Trailing garbage.
    assert_eq!(
        decode_wkb(&hx("01 01000000 000000000000F03F 0000000000000040 FF")),
        Err(GeomError::Trailing(1))
    );
}

#[test]
fn deep_nesting_is_refused() {
    let mut w = hx("01 01000000 000000000000F03F 0000000000000040");
    for _ in 0..40 {
        let mut outer = hx("01 07000000 01000000");
        outer.extend(w);
        w = outer;
    }
    assert_eq!(decode_wkb(&w), Err(GeomError::TooDeep(MAX_DEPTH_FOR_TEST)));
}

const MAX_DEPTH_FOR_TEST: usize = 16;

#[test]
fn ewkb_srid_word_is_skipped() {
    // EWKB POINT with the SRID flag 0x20000000 and SRID 4326 (0x10E6) before the ordinates.
    let w = hx("01 01000020 E6100000 000000000000F03F 0000000000000040");
    assert_eq!(decode_wkb(&w).unwrap(), Geometry::Point(Some([1.0, 2.0])));
}
