//! GeoPackage geometry blobs (GP header + ISO WKB).
