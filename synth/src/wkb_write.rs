//! GeoPackage geometry blobs: the GP binary header (little-endian, xy envelope) followed by
//! ISO WKB (little-endian), written by hand so the independent reader is really tested.

/// WKB type code of a Point.
pub const WKB_POINT: u32 = 1;
/// WKB type code of a LineString.
pub const WKB_LINESTRING: u32 = 2;
/// WKB type code of a Polygon.
pub const WKB_POLYGON: u32 = 3;

fn put_f64(out: &mut Vec<u8>, v: f64) {
    out.extend_from_slice(&v.to_le_bytes());
}

fn put_u32(out: &mut Vec<u8>, v: u32) {
    out.extend_from_slice(&v.to_le_bytes());
}

/// The GP header: magic "GP", version 0, flags 0b0000_0011 (little-endian, envelope xy),
/// srs_id, then minx, maxx, miny, maxy of `pts`.
fn header(srs_id: i32, pts: &[[f64; 2]]) -> Vec<u8> {
    let mut out = Vec::with_capacity(40);
    out.extend_from_slice(b"GP");
    out.push(0);
    out.push(0b0000_0011);
    out.extend_from_slice(&srs_id.to_le_bytes());
    let (mut minx, mut maxx, mut miny, mut maxy) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in pts {
        minx = minx.min(p[0]);
        maxx = maxx.max(p[0]);
        miny = miny.min(p[1]);
        maxy = maxy.max(p[1]);
    }
    for v in [minx, maxx, miny, maxy] {
        put_f64(&mut out, v);
    }
    out
}

/// GP blob of a Point.
pub fn gp_point(srs_id: i32, p: [f64; 2]) -> Vec<u8> {
    let mut out = header(srs_id, &[p]);
    out.push(1);
    put_u32(&mut out, WKB_POINT);
    put_f64(&mut out, p[0]);
    put_f64(&mut out, p[1]);
    out
}

/// GP blob of a LineString.
pub fn gp_linestring(srs_id: i32, pts: &[[f64; 2]]) -> Vec<u8> {
    let mut out = header(srs_id, pts);
    out.push(1);
    put_u32(&mut out, WKB_LINESTRING);
    put_u32(&mut out, pts.len() as u32);
    for p in pts {
        put_f64(&mut out, p[0]);
        put_f64(&mut out, p[1]);
    }
    out
}

/// GP blob of a single-ring Polygon; the ring is closed (first vertex repeated) as WKB
/// requires.
pub fn gp_polygon(srs_id: i32, ring: &[[f64; 2]]) -> Vec<u8> {
    let mut out = header(srs_id, ring);
    out.push(1);
    put_u32(&mut out, WKB_POLYGON);
    put_u32(&mut out, 1);
    let closed = ring.first() != ring.last() || ring.len() < 2;
    put_u32(
        &mut out,
        ring.len() as u32 + u32::from(closed && !ring.is_empty()),
    );
    for p in ring {
        put_f64(&mut out, p[0]);
        put_f64(&mut out, p[1]);
    }
    if closed && let Some(p) = ring.first() {
        put_f64(&mut out, p[0]);
        put_f64(&mut out, p[1]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn point_blob_bytes_by_hand() {
        let b = gp_point(4326, [1.0, -2.0]);
        // 8 header bytes + 32 envelope + 1 order + 4 type + 16 coords
        assert_eq!(b.len(), 61);
        assert_eq!(&b[..4], &[0x47, 0x50, 0x00, 0x03]);
        assert_eq!(&b[4..8], &[0xe6, 0x10, 0x00, 0x00]); // 4326 = 0x10e6
        // envelope minx = 1.0 = 0x3ff0000000000000 little-endian
        assert_eq!(&b[8..16], &[0, 0, 0, 0, 0, 0, 0xf0, 0x3f]);
        assert_eq!(&b[40..45], &[0x01, 0x01, 0x00, 0x00, 0x00]);
        // y = -2.0 = 0xc000000000000000
        assert_eq!(&b[53..61], &[0, 0, 0, 0, 0, 0, 0, 0xc0]);
    }

    #[test]
    fn polygon_ring_is_closed() {
        let b = gp_polygon(4326, &[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]);
        assert_eq!(u32::from_le_bytes(b[41..45].try_into().unwrap()), 3);
        assert_eq!(u32::from_le_bytes(b[45..49].try_into().unwrap()), 1);
        assert_eq!(u32::from_le_bytes(b[49..53].try_into().unwrap()), 4);
        assert_eq!(b.len(), 40 + 1 + 4 + 4 + 4 + 4 * 16);
        assert_eq!(&b[53..69], &b[53 + 48..53 + 64]);
    }
}
