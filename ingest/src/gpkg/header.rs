//! The GeoPackage binary header that precedes the WKB (GeoPackage 1.x, §2.1.3).

use super::GeomError;

/// Parsed GeoPackage binary header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GpkgHeader {
    /// Binary version byte (0 = version 1).
    pub version: u8,
    /// True if the header's own integers are little endian (flags bit 0).
    pub little_endian: bool,
    /// Envelope contents indicator 0..=4 (none, xy, xyz, xym, xyzm).
    pub envelope_code: u8,
    /// Empty-geometry flag (flags bit 4).
    pub empty: bool,
    /// Spatial reference system id of the geometry.
    pub srs_id: i32,
    /// Byte offset of the WKB inside the blob (8 + envelope length).
    pub wkb_offset: usize,
}

/// Envelope length in bytes for an envelope contents indicator.
fn envelope_len(code: u8) -> Result<usize, GeomError> {
    match code {
        0 => Ok(0),
        1 => Ok(32),
        2 | 3 => Ok(48),
        4 => Ok(64),
        c => Err(GeomError::BadEnvelope(c)),
    }
}

/// Parses and validates the header; the envelope is skipped, not checked.
pub fn parse_header(blob: &[u8]) -> Result<GpkgHeader, GeomError> {
    let truncated = |offset: usize, needed: usize| GeomError::Truncated {
        offset,
        needed,
        len: blob.len(),
    };
    if blob.len() < 8 {
        return Err(truncated(0, 8));
    }
    if &blob[0..2] != b"GP" {
        return Err(GeomError::BadMagic([blob[0], blob[1]]));
    }
    let version = blob[2];
    if version != 0 {
        return Err(GeomError::BadVersion(version));
    }
    let flags = blob[3];
    if flags & 0b0010_0000 != 0 {
        return Err(GeomError::ExtendedType);
    }
    let little_endian = flags & 1 == 1;
    let envelope_code = (flags >> 1) & 0b111;
    let empty = flags & 0b0001_0000 != 0;
    let srs_bytes = [blob[4], blob[5], blob[6], blob[7]];
    let srs_id = if little_endian {
        i32::from_le_bytes(srs_bytes)
    } else {
        i32::from_be_bytes(srs_bytes)
    };
    let wkb_offset = 8 + envelope_len(envelope_code)?;
    if blob.len() < wkb_offset {
        return Err(truncated(8, wkb_offset - 8));
    }
    Ok(GpkgHeader {
        version,
        little_endian,
        envelope_code,
        empty,
        srs_id,
        wkb_offset,
    })
}
