//! GeoPackage geometry blobs (GP header + ISO WKB).
//!
//! A GeoPackage stores each feature geometry as a small binary header (magic `GP`, version,
//! flags, `srs_id`, optional envelope) followed by a standard WKB geometry with its own byte
//! order (nuplan-format §2.2). [`decode_gpkg`] parses both parts with bounds checks on every
//! read, so truncated or garbage blobs give a [`GeomError`] instead of a panic. Geometries are
//! reduced to 2-D: Z and M ordinates are read and dropped.

mod geometry;
mod header;
mod wkb;

pub use geometry::{Geometry, Ring, XY};
pub use header::{GpkgHeader, parse_header};
pub use wkb::decode_wkb;

/// Why a geometry blob could not be decoded; the map reader adds file, layer and fid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeomError {
    /// The blob ended before a field could be read.
    #[error("truncated: needed {needed} bytes at offset {offset}, blob has {len}")]
    Truncated {
        /// Offset of the read that failed.
        offset: usize,
        /// Bytes the read needed.
        needed: usize,
        /// Total blob length.
        len: usize,
    },
    /// The first two bytes are not `GP`.
    #[error("bad magic {0:02x?}, expected \"GP\" (47 50)")]
    BadMagic([u8; 2]),
    /// GeoPackage binary version other than 0 (= version 1).
    #[error("unsupported GeoPackage binary version {0}")]
    BadVersion(u8),
    /// Envelope contents indicator 5..7.
    #[error("invalid envelope code {0} (0..=4 allowed)")]
    BadEnvelope(u8),
    /// The extended-type flag is set: the body is not standard WKB.
    #[error("extended GeoPackage geometry type is not supported")]
    ExtendedType,
    /// WKB byte-order byte other than 0 or 1.
    #[error("invalid WKB byte order {value} at offset {offset}")]
    BadByteOrder {
        /// Offset of the byte.
        offset: usize,
        /// The byte.
        value: u8,
    },
    /// WKB geometry type code outside the supported set.
    #[error("unsupported WKB geometry type {code} at offset {offset}")]
    BadType {
        /// Offset of the type word.
        offset: usize,
        /// The raw type word.
        code: u32,
    },
    /// A member of a MULTI geometry has the wrong type.
    #[error("{parent} contains a member of type {member}")]
    BadMember {
        /// The collection type.
        parent: &'static str,
        /// The member's type name.
        member: &'static str,
    },
    /// A count is larger than the remaining bytes could possibly hold.
    #[error("count {count} at offset {offset} exceeds the remaining {remaining} bytes")]
    BadCount {
        /// Offset of the count word.
        offset: usize,
        /// The count.
        count: u32,
        /// Bytes left after it.
        remaining: usize,
    },
    /// Geometry collections nested deeper than the limit.
    #[error("geometry nesting deeper than {0}")]
    TooDeep(usize),
    /// Bytes left after the geometry.
    #[error("{0} trailing bytes after the geometry")]
    Trailing(usize),
}

/// A decoded GeoPackage geometry blob.
#[derive(Debug, Clone, PartialEq)]
pub struct GpkgGeometry {
    /// The parsed header.
    pub header: GpkgHeader,
    /// The geometry; `None` when the header's empty flag is set and no WKB follows.
    pub geometry: Option<Geometry>,
}

/// Decodes a full GeoPackage geometry blob (header, envelope skipped, then WKB).
pub fn decode_gpkg(blob: &[u8]) -> Result<GpkgGeometry, GeomError> {
    let header = parse_header(blob)?;
    let body = &blob[header.wkb_offset..];
    if body.is_empty() && header.empty {
        return Ok(GpkgGeometry {
            header,
            geometry: None,
        });
    }
    let geometry = decode_wkb(body).map_err(|e| e.shifted(header.wkb_offset))?;
    Ok(GpkgGeometry {
        header,
        geometry: Some(geometry),
    })
}

impl GeomError {
    /// The same error with every offset moved by `by` (WKB offsets → blob offsets).
    fn shifted(self, by: usize) -> Self {
        match self {
            GeomError::Truncated {
                offset,
                needed,
                len,
            } => GeomError::Truncated {
                offset: offset + by,
                needed,
                len: len + by,
            },
            GeomError::BadByteOrder { offset, value } => GeomError::BadByteOrder {
                offset: offset + by,
                value,
            },
            GeomError::BadType { offset, code } => GeomError::BadType {
                offset: offset + by,
                code,
            },
            GeomError::BadCount {
                offset,
                count,
                remaining,
            } => GeomError::BadCount {
                offset: offset + by,
                count,
                remaining,
            },
            other => other,
        }
    }
}

#[cfg(test)]
mod tests;
