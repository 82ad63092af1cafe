//! Which cache a variant trains on: the sweep's cache when the variant keeps its feature config,
//! otherwise one rebuilt from the same scenario index into `OUT/caches/<hash12>/` (shared by all
//! variants with that feature config). Map packs are copied from the sweep's cache, or compiled
//! again from the GeoPackages when the variant changes what a pack holds
//! (`points_per_element`, `raster_cell_m`).

use anyhow::{Context, Result, bail};
use carp_cache::manifest::config_differences;
use carp_cache::{BuildOptions, Manifest, build_cache};
use carp_features::FeatureConfig;
use carp_ingest::map::{read_map, resolve_map};
use carp_ingest::mappack::{MapPack, write_pack};
use std::path::{Path, PathBuf};

/// Where a variant's batches come from.
#[derive(Debug, Clone, PartialEq)]
pub enum CacheChoice {
    /// The sweep's cache as it is.
    Base,
    /// A cache rebuilt with the variant's feature config.
    Rebuilt {
        /// `OUT/caches/<first 12 hex of the feature config hash>`.
        dir: PathBuf,
        /// The map packs must be compiled again (their resampling or raster differs).
        repack_maps: bool,
    },
}

/// Chooses the cache of a feature config; the error says why no cache can be rebuilt.
pub fn choose(
    cached: &FeatureConfig,
    want: &FeatureConfig,
    out: &Path,
) -> std::result::Result<CacheChoice, String> {
    if config_differences(want, cached).is_empty() {
        return Ok(CacheChoice::Base);
    }
    if want.sample_spacing != cached.sample_spacing {
        return Err(format!(
            "`features.sample_spacing` {} differs from the cache's {}: the scenario index was built \
             with the cache's spacing; run `carp ingest --spacing` and `carp cache build` instead",
            want.sample_spacing, cached.sample_spacing
        ));
    }
    let h = want.hash_hex();
    Ok(CacheChoice::Rebuilt {
        dir: out.join("caches").join(&h[..12.min(h.len())]),
        repack_maps: want.points_per_element != cached.points_per_element
            || want.raster_cell_m != cached.raster_cell_m,
    })
}

/// Builds (or resumes) a rebuilt cache from the sweep cache's `index.arrow`; map packs come
/// from the sweep cache's `maps/` or are compiled from `maps_root` when `repack_maps`.
pub fn build(
    base_cache: &Path,
    maps_root: &Path,
    dir: &Path,
    repack_maps: bool,
    cfg: &FeatureConfig,
) -> Result<()> {
    let index = base_cache.join("index.arrow");
    if !index.exists() {
        bail!(
            "{}: no index.arrow in the sweep's cache (needed to rebuild a cache with another feature config)",
            base_cache.display()
        );
    }
    let maps_dir = if repack_maps {
        let manifest = Manifest::read(base_cache)?;
        let dst = dir.join("maps");
        std::fs::create_dir_all(&dst).with_context(|| format!("creating {}", dst.display()))?;
        for m in &manifest.maps {
            let out = dst.join(format!("{}.arrow", m.location));
            if out.exists() {
                continue;
            }
            let src = resolve_map(maps_root, &m.location)?;
            let bytes = std::fs::read(&src.gpkg)
                .with_context(|| format!("reading {}", src.gpkg.display()))?;
            let hash = blake3::hash(&bytes).to_hex().to_string();
            drop(bytes);
            let model = read_map(&src.gpkg, &src.location, &src.version)?;
            let pack = MapPack::build(&model, cfg.points_per_element, cfg.raster_cell_m, hash);
            write_pack(&pack, &out)?;
        }
        dst
    } else {
        base_cache.join("maps")
    };
    let mut opts = BuildOptions::new(&index, dir, cfg.clone());
    opts.maps_dir = Some(maps_dir);
    let r = build_cache(&opts)?;
    println!(
        "sweep: cache {} ({} samples, {} built / {} resumed logs)",
        dir.display(),
        r.samples,
        r.logs_built,
        r.logs_resumed
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn choice_follows_the_feature_config() {
        let base = FeatureConfig::default();
        let out = Path::new("o");
        assert_eq!(choose(&base, &base.clone(), out), Ok(CacheChoice::Base));
        let mut agents = base.clone();
        agents.num_agents = 8;
        let h = agents.hash_hex();
        assert_eq!(
            choose(&base, &agents, out),
            Ok(CacheChoice::Rebuilt {
                dir: PathBuf::from("o/caches").join(&h[..12]),
                repack_maps: false
            })
        );
        let mut pts = base.clone();
        pts.points_per_element = 10;
        assert!(matches!(
            choose(&base, &pts, out),
            Ok(CacheChoice::Rebuilt {
                repack_maps: true,
                ..
            })
        ));
        let mut sp = base.clone();
        sp.sample_spacing = 20;
        let e = choose(&base, &sp, out).unwrap_err();
        assert!(e.contains("features.sample_spacing"), "{e}");
    }
}
