//! carp-synth: nuPlan-format logs and maps, generated.
//!
//! [`synth`] writes `OUT/data/<log_name>.db` (the 12 tables of nuplan-format §1.3) and
//! `OUT/maps/nuplan-maps-v1.0.json` + `OUT/maps/<location>/<version>/map.gpkg` (the 16 layers
//! and `meta` of §2.3), and returns what it believes it wrote ([`LogTruth`], [`MapTruth`]) so
//! round-trip tests can compare a reader's view against the generator's.
//!
//! Modules: [`world`] (road network), [`sim`] (traffic + ego), [`tags`] (scenario tags),
//! [`db_write`], [`gpkg_write`], [`wkb_write`], [`pickle`], [`names`], [`geom`], [`rng`].

#![warn(missing_docs)]

pub mod db_write;
pub mod error;
pub mod geom;
pub mod gpkg_write;
pub mod names;
pub mod pickle;
pub mod rng;
pub mod sim;
pub mod tags;
pub mod truth;
pub mod wkb_write;
pub mod world;

use std::path::{Path, PathBuf};

use rayon::prelude::*;

pub use error::SynthError;
pub use truth::{LogTruth, MapTruth};

/// What to generate.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthOptions {
    /// Output folder (gets `data/` and `maps/`).
    pub out: PathBuf,
    /// Seed; the same seed gives byte-identical files.
    pub seed: u64,
    /// Number of log DBs.
    pub logs: usize,
    /// Duration of each log, minutes.
    pub minutes_per_log: f64,
    /// One of the four nuPlan map locations (e.g. `us-nv-las-vegas-strip`).
    pub location: String,
    /// Agent count multiplier; 1.0 is nuPlan-like density.
    pub agent_density: f64,
}

impl Default for SynthOptions {
    fn default() -> Self {
        SynthOptions {
            out: PathBuf::from("out/synth"),
            seed: 0,
            logs: 1,
            minutes_per_log: 1.0,
            location: "us-nv-las-vegas-strip".to_string(),
            agent_density: 1.0,
        }
    }
}

/// What was written.
#[derive(Debug, Clone)]
pub struct SynthReport {
    /// Log DB paths, in log order.
    pub db_paths: Vec<PathBuf>,
    /// The map GeoPackage.
    pub gpkg_path: PathBuf,
    /// Per-log ground truth, in log order.
    pub truth: Vec<LogTruth>,
    /// Map ground truth.
    pub map_truth: MapTruth,
}

/// UTM anchor (metres, rounded) of a location's synthetic map centre.
pub fn map_origin(loc: &names::Location) -> [f64; 2] {
    let (e, n) = carp_ingest::proj::wgs84_to_utm(loc.lon, loc.lat, loc.zone());
    [e.round(), n.round()]
}

/// Generates the map and the logs described by `opts`.
pub fn synth(opts: &SynthOptions) -> Result<SynthReport, SynthError> {
    let loc = names::location(&opts.location).ok_or_else(|| {
        SynthError::Options(format!(
            "unknown location `{}` (expected one of {})",
            opts.location,
            names::LOCATIONS
                .iter()
                .map(|l| l.name)
                .collect::<Vec<_>>()
                .join(", ")
        ))
    })?;
    if !(opts.minutes_per_log > 0.0 && opts.minutes_per_log <= 600.0) {
        return Err(SynthError::Options(format!(
            "minutes_per_log must be in (0, 600], got {}",
            opts.minutes_per_log
        )));
    }
    if opts.logs > 9_999 {
        return Err(SynthError::Options(format!(
            "logs must be at most 9999 (log names carry a 5-digit segment number), got {}",
            opts.logs
        )));
    }
    if !(opts.agent_density >= 0.0 && opts.agent_density <= 10.0) {
        return Err(SynthError::Options(format!(
            "agent_density must be in [0, 10], got {}",
            opts.agent_density
        )));
    }
    let world = world::build::build(&world::layout::plan(), loc.left_hand);
    let origin = map_origin(&loc);

    let maps = opts.out.join("maps");
    let map_dir = maps.join(loc.name).join(loc.version);
    mkdir(&map_dir)?;
    let gpkg_path = map_dir.join("map.gpkg");
    gpkg_write::write_gpkg(&gpkg_path, &world, &loc, origin)?;
    write_versions_json(&maps.join("nuplan-maps-v1.0.json"), &loc)?;

    let data = opts.out.join("data");
    mkdir(&data)?;
    let results: Vec<Result<(PathBuf, LogTruth), SynthError>> = (0..opts.logs)
        .into_par_iter()
        .map(|k| {
            let log = sim::simulate(&world, &loc, opts, k);
            let path = data.join(format!("{}.db", log.name));
            let truth = db_write::write_log_db(&path, &loc, origin, &log)?;
            Ok((path, truth))
        })
        .collect();
    let mut db_paths = vec![];
    let mut truth = vec![];
    for r in results {
        let (p, t) = r?;
        db_paths.push(p);
        truth.push(t);
    }
    Ok(SynthReport {
        db_paths,
        gpkg_path,
        truth,
        map_truth: truth::map_truth(&world, &loc, origin),
    })
}

fn mkdir(p: &Path) -> Result<(), SynthError> {
    std::fs::create_dir_all(p).map_err(|e| SynthError::io(p, e))
}

/// Adds/updates this location in `nuplan-maps-v1.0.json` (keys sorted; other locations kept).
fn write_versions_json(path: &Path, loc: &names::Location) -> Result<(), SynthError> {
    let mut root: serde_json::Map<String, serde_json::Value> = match std::fs::read(path) {
        Ok(bytes) => serde_json::from_slice(&bytes).unwrap_or_default(),
        Err(_) => serde_json::Map::new(),
    };
    root.insert(
        loc.name.to_string(),
        serde_json::json!({ "version": loc.version, "layers": {} }),
    );
    let text = serde_json::to_string_pretty(&serde_json::Value::Object(root)).map_err(|e| {
        SynthError::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    })?;
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, text + "\n").map_err(|e| SynthError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| SynthError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn map_origins_match_pyproj() {
        // python3: Transformer.from_crs(4326, epsg, always_xy=True).transform(lon, lat), rounded
        let want = [
            ("us-nv-las-vegas-strip", [664_509.0, 3_998_007.0]),
            ("us-ma-boston", [331_555.0, 4_690_219.0]),
            ("us-pa-pittsburgh-hazelwood", [589_518.0, 4_473_466.0]),
            ("sg-one-north", [365_048.0, 143_611.0]),
        ];
        for (name, xy) in want {
            let loc = names::location(name).unwrap();
            assert_eq!(map_origin(&loc), xy, "{name}");
        }
    }
}
