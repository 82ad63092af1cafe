//! Finding map GeoPackages under a maps root via `nuplan-maps-v1.0.json` (nuplan-format §2.1).

use std::path::{Path, PathBuf};

use crate::error::{IngestError, Result};

/// Name of the version file at the maps root.
pub const MAPS_VERSION_FILE: &str = "nuplan-maps-v1.0.json";

/// One location's map package on disk.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MapSource {
    /// Location name, e.g. `us-nv-las-vegas-strip`.
    pub location: String,
    /// Map version folder, e.g. `9.15.1915`.
    pub version: String,
    /// `<root>/<location>/<version>/map.gpkg`.
    pub gpkg: PathBuf,
}

/// Reads `(location, version)` pairs from the version file, sorted by location.
fn read_versions(maps_root: &Path) -> Result<(PathBuf, Vec<(String, String)>)> {
    let file = maps_root.join(MAPS_VERSION_FILE);
    let text = std::fs::read_to_string(&file).map_err(|e| IngestError::Io {
        path: file.clone(),
        message: e.to_string(),
    })?;
    let invalid = |message: String| IngestError::Invalid {
        path: file.clone(),
        message,
    };
    let json: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| invalid(format!("not valid JSON: {e}")))?;
    let obj = json
        .as_object()
        .ok_or_else(|| invalid("top level is not an object keyed by location".into()))?;
    let mut out = Vec::new();
    for (location, entry) in obj {
        let version = entry
            .get("version")
            .and_then(|v| v.as_str())
            .ok_or_else(|| invalid(format!("location `{location}` has no string \"version\"")))?;
        if version.is_empty() || version.contains(['/', '\\']) || version == ".." {
            return Err(invalid(format!(
                "location `{location}` has an unusable version `{version}`"
            )));
        }
        out.push((location.clone(), version.to_string()));
    }
    out.sort();
    Ok((file, out))
}

/// Every location listed in the version file whose `map.gpkg` exists, sorted by location.
/// Listed locations without a file are skipped (the devkit insists on all four; we do not).
pub fn discover_maps(maps_root: &Path) -> Result<Vec<MapSource>> {
    let (_, versions) = read_versions(maps_root)?;
    Ok(versions
        .into_iter()
        .map(|(location, version)| MapSource {
            gpkg: maps_root.join(&location).join(&version).join("map.gpkg"),
            location,
            version,
        })
        .filter(|m| m.gpkg.is_file())
        .collect())
}

/// The map of one location; an error names the version file when the location is not listed,
/// or the missing GeoPackage path when it is listed but absent.
pub fn resolve_map(maps_root: &Path, location: &str) -> Result<MapSource> {
    let (file, versions) = read_versions(maps_root)?;
    let location = location.strip_suffix(".gpkg").unwrap_or(location);
    let (_, version) = versions
        .into_iter()
        .find(|(l, _)| l == location)
        .ok_or_else(|| IngestError::Invalid {
            path: file,
            message: format!("unknown map location `{location}`"),
        })?;
    let gpkg = maps_root.join(location).join(&version).join("map.gpkg");
    if !gpkg.is_file() {
        return Err(IngestError::Io {
            path: gpkg,
            message: format!("map of `{location}` version {version} is not on disk"),
        });
    }
    Ok(MapSource {
        location: location.to_string(),
        version,
        gpkg,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn discovers_only_present_maps() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path();
        std::fs::write(
            root.join(MAPS_VERSION_FILE),
            r#"{"us-ma-boston": {"version": "9.12.1817", "layers": {}},
                "sg-one-north": {"version": "9.17.1964"}}"#,
        )
        .unwrap();
        let p = root.join("sg-one-north/9.17.1964");
        std::fs::create_dir_all(&p).unwrap();
        std::fs::write(p.join("map.gpkg"), b"x").unwrap();
        let maps = discover_maps(root).unwrap();
        assert_eq!(
            maps,
            vec![MapSource {
                location: "sg-one-north".into(),
                version: "9.17.1964".into(),
                gpkg: p.join("map.gpkg"),
            }]
        );
        assert_eq!(resolve_map(root, "sg-one-north.gpkg").unwrap(), maps[0]);
        let e = resolve_map(root, "us-nv-las-vegas-strip")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(MAPS_VERSION_FILE) && e.contains("us-nv-las-vegas-strip"),
            "{e}"
        );
        let e = resolve_map(root, "us-ma-boston").unwrap_err().to_string();
        assert!(e.contains("9.12.1817"), "{e}");
    }

    #[test]
    fn bad_version_file_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join(MAPS_VERSION_FILE), r#"{"x": {"v": 1}}"#).unwrap();
        let e = discover_maps(dir.path()).unwrap_err().to_string();
        assert!(e.contains(MAPS_VERSION_FILE) && e.contains("`x`"), "{e}");
    }
}
