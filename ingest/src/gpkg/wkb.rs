//! ISO / extended WKB decoding to 2-D [`Geometry`].
//!
//! Type words accepted: ISO 1..=7 plus 1000 (Z), 2000 (M) and 3000 (ZM) offsets, and the
//! PostGIS EWKB flags `0x80000000` (Z), `0x40000000` (M) and `0x20000000` (an SRID word
//! follows the type and is skipped). Every member of a collection carries its own byte order.
//! Counts are checked against the bytes left before anything is allocated, so a garbage count
//! cannot cause a huge allocation.

use super::{GeomError, Geometry, XY};

/// Maximum nesting of geometry collections accepted.
const MAX_DEPTH: usize = 16;

/// Decodes one WKB geometry that must span the whole slice.
pub fn decode_wkb(bytes: &[u8]) -> Result<Geometry, GeomError> {
    let mut cur = Cursor { bytes, pos: 0 };
    let g = read_geometry(&mut cur, 0)?;
    let rest = bytes.len() - cur.pos;
    if rest != 0 {
        return Err(GeomError::Trailing(rest));
    }
    Ok(g)
}

/// A bounds-checked reader over the WKB bytes.
struct Cursor<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl Cursor<'_> {
    fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }

    fn take<const N: usize>(&mut self) -> Result<[u8; N], GeomError> {
        if self.remaining() < N {
            return Err(GeomError::Truncated {
                offset: self.pos,
                needed: N,
                len: self.bytes.len(),
            });
        }
        let mut out = [0u8; N];
        out.copy_from_slice(&self.bytes[self.pos..self.pos + N]);
        self.pos += N;
        Ok(out)
    }

    fn u8(&mut self) -> Result<u8, GeomError> {
        Ok(self.take::<1>()?[0])
    }

    fn u32(&mut self, le: bool) -> Result<u32, GeomError> {
        let b = self.take::<4>()?;
        Ok(if le {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        })
    }

    fn f64(&mut self, le: bool) -> Result<f64, GeomError> {
        let b = self.take::<8>()?;
        Ok(if le {
            f64::from_le_bytes(b)
        } else {
            f64::from_be_bytes(b)
        })
    }

    /// Reads a count whose items need at least `min_item_len` bytes each.
    fn count(&mut self, le: bool, min_item_len: usize) -> Result<usize, GeomError> {
        let offset = self.pos;
        let count = self.u32(le)?;
        let remaining = self.remaining();
        if (count as usize).saturating_mul(min_item_len) > remaining {
            return Err(GeomError::BadCount {
                offset,
                count,
                remaining,
            });
        }
        Ok(count as usize)
    }
}

/// Base type (1..=7) and the number of ordinates per vertex.
#[derive(Clone, Copy)]
struct TypeInfo {
    base: u32,
    dims: usize,
}

fn read_type(cur: &mut Cursor<'_>, le: bool) -> Result<TypeInfo, GeomError> {
    let offset = cur.pos;
    let raw = cur.u32(le)?;
    let bad = GeomError::BadType { offset, code: raw };
    let ewkb_z = raw & 0x8000_0000 != 0;
    let ewkb_m = raw & 0x4000_0000 != 0;
    let ewkb_srid = raw & 0x2000_0000 != 0;
    let code = raw & 0x0FFF_FFFF;
    if raw & 0x1000_0000 != 0 {
        return Err(bad);
    }
    let (base, iso_z, iso_m) = match code / 1000 {
        0 => (code, false, false),
        1 => (code - 1000, true, false),
        2 => (code - 2000, false, true),
        3 => (code - 3000, true, true),
        _ => return Err(bad),
    };
    if !(1..=7).contains(&base) || ((ewkb_z || ewkb_m) && code >= 1000) {
        return Err(bad);
    }
    if ewkb_srid {
        cur.u32(le)?;
    }
    let dims = 2 + usize::from(iso_z || ewkb_z) + usize::from(iso_m || ewkb_m);
    Ok(TypeInfo { base, dims })
}

fn read_xy(cur: &mut Cursor<'_>, le: bool, dims: usize) -> Result<XY, GeomError> {
    let x = cur.f64(le)?;
    let y = cur.f64(le)?;
    for _ in 2..dims {
        cur.f64(le)?;
    }
    Ok([x, y])
}

fn read_points(cur: &mut Cursor<'_>, le: bool, dims: usize) -> Result<Vec<XY>, GeomError> {
    let n = cur.count(le, 8 * dims)?;
    (0..n).map(|_| read_xy(cur, le, dims)).collect()
}

fn read_rings(cur: &mut Cursor<'_>, le: bool, dims: usize) -> Result<Vec<Vec<XY>>, GeomError> {
    let n = cur.count(le, 4)?;
    (0..n).map(|_| read_points(cur, le, dims)).collect()
}

fn type_name(base: u32) -> &'static str {
    match base {
        1 => "Point",
        2 => "LineString",
        3 => "Polygon",
        4 => "MultiPoint",
        5 => "MultiLineString",
        6 => "MultiPolygon",
        _ => "GeometryCollection",
    }
}

fn read_geometry(cur: &mut Cursor<'_>, depth: usize) -> Result<Geometry, GeomError> {
    if depth > MAX_DEPTH {
        return Err(GeomError::TooDeep(MAX_DEPTH));
    }
    let offset = cur.pos;
    let le = match cur.u8()? {
        0 => false,
        1 => true,
        value => return Err(GeomError::BadByteOrder { offset, value }),
    };
    let t = read_type(cur, le)?;
    let member_of = |parent: u32, want: u32, cur: &mut Cursor<'_>| -> Result<Geometry, GeomError> {
        let g = read_geometry(cur, depth + 1)?;
        let got = match &g {
            Geometry::Point(_) => 1,
            Geometry::LineString(_) => 2,
            Geometry::Polygon(_) => 3,
            _ => 0,
        };
        if got != want {
            return Err(GeomError::BadMember {
                parent: type_name(parent),
                member: g.type_name(),
            });
        }
        Ok(g)
    };
    // Smallest possible member: byte order + type word.
    const MIN_MEMBER: usize = 5;
    Ok(match t.base {
        1 => {
            let p = read_xy(cur, le, t.dims)?;
            Geometry::Point((!(p[0].is_nan() && p[1].is_nan())).then_some(p))
        }
        2 => Geometry::LineString(read_points(cur, le, t.dims)?),
        3 => Geometry::Polygon(read_rings(cur, le, t.dims)?),
        4 => {
            let n = cur.count(le, MIN_MEMBER)?;
            let mut pts = Vec::with_capacity(n);
            for _ in 0..n {
                if let Geometry::Point(Some(p)) = member_of(4, 1, cur)? {
                    pts.push(p);
                }
            }
            Geometry::MultiPoint(pts)
        }
        5 => {
            let n = cur.count(le, MIN_MEMBER)?;
            let mut lines = Vec::with_capacity(n);
            for _ in 0..n {
                if let Geometry::LineString(l) = member_of(5, 2, cur)? {
                    lines.push(l);
                }
            }
            Geometry::MultiLineString(lines)
        }
        6 => {
            let n = cur.count(le, MIN_MEMBER)?;
            let mut polys = Vec::with_capacity(n);
            for _ in 0..n {
                if let Geometry::Polygon(p) = member_of(6, 3, cur)? {
                    polys.push(p);
                }
            }
            Geometry::MultiPolygon(polys)
        }
        _ => {
            let n = cur.count(le, MIN_MEMBER)?;
            let mut members = Vec::with_capacity(n);
            for _ in 0..n {
                members.push(read_geometry(cur, depth + 1)?);
            }
            Geometry::GeometryCollection(members)
        }
    })
}
