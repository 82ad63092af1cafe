//! `verify`: integrity of a cache. Every problem names the file and, for row checks, the row
//! and column. An empty `problems` list means the cache is intact.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::Path;

use arrow_array::RecordBatch;
use carp_features::Sample;
use carp_features::sample::NO_ELEMENT;
use carp_ingest::mappack::MapPack;
use serde::Serialize;

use crate::encode::{decode_batch, encode_samples};
use crate::manifest::{
    FailureGroup, MANIFEST_FILE, MAPS_DIR, Manifest, SHARDS_DIR, failures_by_reason,
};
use crate::rng::Rng;
use crate::schema::{Layout, SCHEMA_VERSION, SCHEMA_VERSION_KEY, col};
use crate::shard::{TMP_SUFFIX, blake3_hex, read_ipc};
use crate::source::{SampleSource, UpstreamSource};

/// Options of [`verify`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct VerifyOptions {
    /// Recompute this many random samples from the source logs and compare encoded bytes.
    pub deep: Option<usize>,
    /// Seed choosing the deep samples.
    pub seed: u64,
    /// Failures (samples or logs recorded in the manifest as not cached) accepted before the
    /// cache counts as failed; 0 = any failure is a problem.
    pub allow_failures: u64,
}

/// Result of a verification.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize)]
pub struct VerifyReport {
    /// Shards read.
    pub shards_checked: usize,
    /// Rows checked.
    pub rows_checked: u64,
    /// Samples recomputed by the deep check.
    pub deep_checked: usize,
    /// Samples the manifest says the cache holds.
    pub samples: u64,
    /// Failures recorded in the manifest, by reason code.
    pub failures_by_reason: BTreeMap<String, FailureGroup>,
    /// One line per problem: `file: row R: column `C`: message`.
    pub problems: Vec<String>,
}

impl VerifyReport {
    /// True when no problem was found.
    pub fn ok(&self) -> bool {
        self.problems.is_empty()
    }
}

/// Reads a map pack given its path (upstream reader, or a test double).
pub type PackReader<'a> = &'a dyn Fn(&Path) -> crate::error::Result<MapPack>;

/// Verifies the cache with the real upstream readers.
pub fn verify(cache_dir: &Path, opts: VerifyOptions) -> VerifyReport {
    verify_with(cache_dir, opts, &UpstreamSource::new(), &|p| {
        crate::source::read_pack(p)
    })
}

/// Map-pack facts needed by the row checks.
struct PackInfo {
    lane_like: Vec<bool>,
}

/// Verifies the cache with a given sample source (deep check) and map pack reader.
pub fn verify_with(
    cache_dir: &Path,
    opts: VerifyOptions,
    source: &dyn SampleSource,
    read_pack: PackReader<'_>,
) -> VerifyReport {
    let mut rep = VerifyReport::default();
    let m = match Manifest::read(cache_dir) {
        Ok(m) => m,
        Err(e) => {
            rep.problems.push(format!("{MANIFEST_FILE}: {e}"));
            return rep;
        }
    };
    for p in m.version_problems() {
        rep.problems.push(format!("{MANIFEST_FILE}: {p}"));
    }
    check_completeness(&m, opts.allow_failures, &mut rep);
    let layout = Layout::new(&m.identity.feature_config);
    check_manifest_sums(&m, &mut rep.problems);
    let packs = check_maps(cache_dir, &m, read_pack, &mut rep.problems);
    check_orphans(cache_dir, &m, &mut rep.problems);
    let mut stored: Vec<Stored> = Vec::new();
    let deep_rows = choose_deep(&m, opts);
    for (si, s) in m.shards.iter().enumerate() {
        let path = cache_dir.join(&s.file);
        let bytes = match fs::read(&path) {
            Ok(b) => b,
            Err(e) => {
                rep.problems.push(format!("{}: cannot read: {e}", s.file));
                continue;
            }
        };
        if bytes.len() as u64 != s.bytes {
            rep.problems.push(format!(
                "{}: size {} differs from the manifest's {}",
                s.file,
                bytes.len(),
                s.bytes
            ));
        }
        let h = blake3_hex(&bytes);
        if h != s.blake3 {
            rep.problems.push(format!(
                "{}: blake3 {h} differs from the manifest's {}",
                s.file, s.blake3
            ));
            continue;
        }
        rep.shards_checked += 1;
        let batches = match read_ipc(&bytes, &path) {
            Ok(b) => b,
            Err(e) => {
                rep.problems.push(format!("{}: unreadable: {e}", s.file));
                continue;
            }
        };
        let mut samples = Vec::new();
        for b in &batches {
            if let Some(p) = schema_problem(b) {
                rep.problems.push(format!("{}: {p}", s.file));
            }
            match decode_batch(b, &layout, &path) {
                Ok(x) => samples.extend(x),
                Err(e) => rep.problems.push(format!("{}: {e}", s.file)),
            }
        }
        if samples.len() as u64 != s.rows {
            rep.problems.push(format!(
                "{}: {} rows, the manifest says {}",
                s.file,
                samples.len(),
                s.rows
            ));
        }
        if let (Some(a), Some(b)) = (samples.first(), samples.last())
            && (a.id.token != s.first_token || b.id.token != s.last_token)
        {
            rep.problems.push(format!(
                "{}: first/last token {}/{} differ from the manifest's {}/{}",
                s.file, a.id.token, b.id.token, s.first_token, s.last_token
            ));
        }
        let pack = packs.get(&s.location);
        for (row, smp) in samples.iter().enumerate() {
            let mut bad = |column: &str, msg: String| {
                rep.problems
                    .push(format!("{}: row {row}: column `{column}`: {msg}", s.file));
            };
            if smp.id.log_name != s.log_name {
                bad(
                    col::LOG_NAME,
                    format!(
                        "`{}`, the shard holds log `{}`",
                        smp.id.log_name, s.log_name
                    ),
                );
            }
            if smp.id.location != s.location {
                bad(
                    col::LOCATION,
                    format!("`{}`, the shard holds `{}`", smp.id.location, s.location),
                );
            }
            if row > 0 {
                let prev = &samples[row - 1].id;
                if (prev.timestamp_us, &prev.token) >= (smp.id.timestamp_us, &smp.id.token) {
                    bad(
                        col::TIMESTAMP_US,
                        "rows are not sorted by (timestamp, token)".into(),
                    );
                }
            }
            row_checks(smp, &layout, pack, &mut bad);
            rep.rows_checked += 1;
        }
        if let Some(rows) = deep_rows.get(&si) {
            for (row, smp) in samples.into_iter().enumerate() {
                if rows.contains(&row) {
                    stored.push(Stored {
                        file: s.file.clone(),
                        row,
                        sample: smp,
                    });
                }
            }
        }
    }
    if opts.deep.is_some() {
        deep_check(&m, &layout, source, cache_dir, &stored, &mut rep);
    }
    rep
}

/// An empty cache, or one with more recorded failures than allowed, is not fit to train on:
/// each is a problem, with the failures listed by reason code.
fn check_completeness(m: &Manifest, allow_failures: u64, rep: &mut VerifyReport) {
    rep.samples = m.samples;
    rep.failures_by_reason = failures_by_reason(&m.failures);
    if m.samples == 0 {
        rep.problems.push(format!(
            "{MANIFEST_FILE}: the cache holds 0 samples ({} logs, {} failures)",
            m.logs.len(),
            m.failures.len()
        ));
    }
    let n = m.failures.len() as u64;
    if n > allow_failures {
        rep.problems.push(format!(
            "{MANIFEST_FILE}: {n} failure(s) recorded, {allow_failures} allowed (--allow-failures)"
        ));
        for (code, g) in &rep.failures_by_reason {
            rep.problems.push(format!(
                "{MANIFEST_FILE}: failure `{code}` x{} ({} whole logs), e.g. {}",
                g.count, g.logs, g.example
            ));
        }
    }
}

fn schema_problem(b: &RecordBatch) -> Option<String> {
    let schema = b.schema();
    let v = schema.metadata().get(SCHEMA_VERSION_KEY);
    (v.map(String::as_str) != Some(&SCHEMA_VERSION.to_string()))
        .then(|| format!("schema version {v:?}, expected {SCHEMA_VERSION}"))
}

fn check_manifest_sums(m: &Manifest, problems: &mut Vec<String>) {
    let total: u64 = m.shards.iter().map(|s| s.rows).sum();
    if total != m.samples {
        problems.push(format!(
            "{MANIFEST_FILE}: samples = {} but the shards hold {total} rows",
            m.samples
        ));
    }
    for log in &m.logs {
        let rows: u64 = m
            .shards
            .iter()
            .filter(|s| s.log_ordinal == log.ordinal)
            .map(|s| s.rows)
            .sum();
        if rows != log.samples {
            problems.push(format!(
                "{MANIFEST_FILE}: log `{}` lists {} samples but its shards hold {rows}",
                log.log_name, log.samples
            ));
        }
    }
}

fn check_maps(
    cache_dir: &Path,
    m: &Manifest,
    read_pack: PackReader<'_>,
    problems: &mut Vec<String>,
) -> BTreeMap<String, PackInfo> {
    let mut out = BTreeMap::new();
    for e in &m.maps {
        let path = cache_dir.join(&e.file);
        match fs::read(&path) {
            Ok(b) => {
                let h = blake3_hex(&b);
                if b.len() as u64 != e.bytes || h != e.blake3 {
                    problems.push(format!(
                        "{}: size/blake3 {}/{h} differ from the manifest's {}/{}",
                        e.file,
                        b.len(),
                        e.bytes,
                        e.blake3
                    ));
                    continue;
                }
            }
            Err(err) => {
                problems.push(format!("{}: cannot read: {err}", e.file));
                continue;
            }
        }
        match read_pack(&path) {
            Ok(p) => {
                out.insert(
                    e.location.clone(),
                    PackInfo {
                        lane_like: p.elements.iter().map(|x| x.kind.is_lane_like()).collect(),
                    },
                );
            }
            Err(err) => problems.push(format!("{}: cannot read map pack: {err}", e.file)),
        }
    }
    for s in &m.shards {
        if !m.maps.iter().any(|e| e.location == s.location) {
            problems.push(format!(
                "{}: no map pack listed for location `{}`",
                s.file, s.location
            ));
        }
    }
    out
}

fn check_orphans(cache_dir: &Path, m: &Manifest, problems: &mut Vec<String>) {
    let listed: BTreeSet<&str> = m
        .shards
        .iter()
        .map(|s| s.file.as_str())
        .chain(m.maps.iter().map(|e| e.file.as_str()))
        .collect();
    for dir in [SHARDS_DIR, MAPS_DIR] {
        let Ok(entries) = fs::read_dir(cache_dir.join(dir)) else {
            continue;
        };
        let mut names: Vec<String> = entries
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        for n in names {
            let rel = format!("{dir}/{n}");
            if !listed.contains(rel.as_str()) {
                let what = if n.ends_with(TMP_SUFFIX) {
                    "temp file of an interrupted write"
                } else {
                    "orphan file"
                };
                problems.push(format!("{rel}: not listed in the manifest ({what})"));
            }
        }
    }
    if let Ok(entries) = fs::read_dir(cache_dir) {
        let mut names: Vec<String> = entries
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(TMP_SUFFIX))
            .collect();
        names.sort();
        for n in names {
            problems.push(format!("{n}: temp file of an interrupted write"));
        }
    }
}

/// Value, mask and id checks of one decoded row.
fn row_checks(s: &Sample, l: &Layout, pack: Option<&PackInfo>, bad: &mut dyn FnMut(&str, String)) {
    let d = &l.dims;
    let max_h = std::f32::consts::PI + 1e-4;
    for (i, a) in s.id.anchor.iter().enumerate() {
        if !a.is_finite() {
            bad(col::ANCHOR, format!("value {i} is {a}"));
        }
    }
    // Padding is zero, headings in range.
    let mut poses = |column: &str, v: &[f32], valid: &[bool], ch: usize, heading: Option<usize>| {
        for (k, &ok) in valid.iter().enumerate() {
            let p = &v[k * ch..(k + 1) * ch];
            if !ok && p.iter().any(|&x| x != 0.0) {
                bad(column, format!("slot {k} is padding but not zero"));
                return;
            }
            if let Some(hc) = heading
                && p[hc].abs() > max_h
            {
                bad(
                    column,
                    format!("slot {k} heading {} outside (−π, π]", p[hc]),
                );
                return;
            }
        }
    };
    poses(
        col::EGO_HISTORY,
        &s.ego_history,
        &s.ego_history_valid,
        5,
        Some(2),
    );
    poses(
        col::EGO_FUTURE,
        &s.ego_future,
        &s.ego_future_valid,
        3,
        Some(2),
    );
    poses(
        col::EGO_FUTURE_EVAL,
        &s.ego_future_eval,
        &s.ego_future_eval_valid,
        3,
        Some(2),
    );
    poses(
        col::AGENTS_HISTORY,
        &s.agents_history,
        &s.agents_history_valid,
        5,
        Some(2),
    );
    poses(
        col::AGENTS_FUTURE,
        &s.agents_future,
        &s.agents_future_valid,
        3,
        Some(2),
    );
    poses(
        col::STATIC_OBJECTS,
        &s.static_objects,
        &s.static_valid,
        5,
        Some(2),
    );
    poses(col::ROUTES, &s.routes, &s.routes_point_valid, 3, Some(2));
    for a in 0..d.n {
        let any = s.agents_history_valid[a * d.h1..(a + 1) * d.h1]
            .iter()
            .any(|&v| v);
        let size = &s.agents_size[a * 2..a * 2 + 2];
        let cat = s.agents_category[a];
        if !any && (size.iter().any(|&x| x != 0.0) || cat != 0) {
            bad(
                col::AGENTS_SIZE,
                format!("agent {a} has no valid frame but a size/category"),
            );
        }
        if cat > 2 {
            bad(
                col::AGENTS_CATEGORY,
                format!("agent {a} category {cat} > 2"),
            );
        }
    }
    for o in 0..d.s {
        let c = s.static_category[o];
        if s.static_valid[o] && !(3..=6).contains(&c) {
            bad(
                col::STATIC_CATEGORY,
                format!("static {o} category {c} not in 3..=6"),
            );
        }
        if !s.static_valid[o] && c != 0 {
            bad(
                col::STATIC_CATEGORY,
                format!("static {o} is padding but has category {c}"),
            );
        }
    }
    let n_el = pack.map(|p| p.lane_like.len());
    let mut ids = |column: &str, v: &[u32], lane: Option<bool>| {
        for (k, &id) in v.iter().enumerate() {
            if id == NO_ELEMENT {
                continue;
            }
            if let Some(n) = n_el
                && id as usize >= n
            {
                bad(
                    column,
                    format!("slot {k}: map id {id} is not below the pack's {n} elements"),
                );
            } else if let (Some(p), Some(lane)) = (pack, lane)
                && p.lane_like[id as usize] != lane
            {
                bad(
                    column,
                    format!("slot {k}: map id {id} has the wrong element kind"),
                );
            }
        }
    };
    ids(col::MAP_LANE_IDS, &s.map_lane_ids, Some(true));
    ids(col::MAP_POLYGON_IDS, &s.map_polygon_ids, Some(false));
    ids(col::ROUTE_ELEMENT_IDS, &s.route_element_ids, Some(true));
    for m in 0..d.m {
        if s.map_lane_traffic_light[m] > 3 {
            bad(
                col::MAP_LANE_TRAFFIC_LIGHT,
                format!("slot {m}: status {} > 3", s.map_lane_traffic_light[m]),
            );
        }
        if s.map_lane_ids[m] == NO_ELEMENT && s.map_lane_on_route[m] {
            bad(
                col::MAP_LANE_ON_ROUTE,
                format!("slot {m} is padding but on-route"),
            );
        }
    }
    let e = l.route_elements;
    for r in 0..d.l {
        if !s.routes_valid[r] {
            if s.routes_point_valid[r * d.r..(r + 1) * d.r]
                .iter()
                .any(|&v| v)
            {
                bad(
                    col::ROUTES_POINT_VALID,
                    format!("route {r} is padding but has valid points"),
                );
            }
            if s.route_element_ids[r * e..(r + 1) * e]
                .iter()
                .any(|&x| x != NO_ELEMENT)
            {
                bad(
                    col::ROUTE_ELEMENT_IDS,
                    format!("route {r} is padding but has element ids"),
                );
            }
        }
    }
    let n_routes = s.routes_valid.iter().filter(|&&v| v).count() as i32;
    let lat_ok = if n_routes == 0 {
        s.mode_lat == -1
    } else {
        s.mode_lat >= 0 && s.mode_lat < n_routes && s.routes_valid[s.mode_lat as usize]
    };
    if !lat_ok {
        bad(
            col::MODE_LAT,
            format!("{} with {n_routes} valid routes", s.mode_lat),
        );
    }
    if s.mode_lon < 0 || s.mode_lon >= d.lon as i32 {
        bad(
            col::MODE_LON,
            format!("{} outside 0..{}", s.mode_lon, d.lon),
        );
    }
    let want = if s.mode_lat < 0 {
        -1
    } else {
        s.mode_lat * d.lon as i32 + s.mode_lon
    };
    if s.mode != want {
        bad(
            col::MODE,
            format!("{}, expected {want} from lat/lon", s.mode),
        );
    }
    for &k in &s.knn_agents {
        if k != u16::MAX && k as usize >= d.n {
            bad(col::KNN_AGENTS, format!("index {k} ≥ N = {}", d.n));
            break;
        }
    }
    for &k in &s.knn_map {
        if k != u16::MAX && k as usize >= d.m + d.p {
            bad(col::KNN_MAP, format!("index {k} ≥ M + P = {}", d.m + d.p));
            break;
        }
    }
}

/// (shard index → rows) picked, seeded, for the deep check.
fn choose_deep(m: &Manifest, opts: VerifyOptions) -> BTreeMap<usize, BTreeSet<usize>> {
    let mut out: BTreeMap<usize, BTreeSet<usize>> = BTreeMap::new();
    let Some(n) = opts.deep else { return out };
    let total = m.samples as usize;
    if total == 0 {
        return out;
    }
    let mut rng = Rng::new(opts.seed ^ 0xDEE9_C0DE);
    let picks: BTreeSet<usize> = (0..n.min(total)).map(|_| rng.below(total)).collect();
    let mut base = 0usize;
    for (si, s) in m.shards.iter().enumerate() {
        for &p in picks.range(base..base + s.rows as usize) {
            out.entry(si).or_default().insert(p - base);
        }
        base += s.rows as usize;
    }
    out
}

/// A stored row picked for the deep check.
struct Stored {
    file: String,
    row: usize,
    sample: Sample,
}

/// Recomputes the picked samples from their source logs and compares the encoded columns.
fn deep_check(
    m: &Manifest,
    l: &Layout,
    source: &dyn SampleSource,
    cache_dir: &Path,
    stored: &[Stored],
    rep: &mut VerifyReport,
) {
    let index_path = Path::new(&m.identity.index.path);
    let rows = match source.read_index(index_path) {
        Ok(r) => r,
        Err(e) => {
            rep.problems.push(format!("deep check: {e}"));
            return;
        }
    };
    let by_token: BTreeMap<&str, &carp_ingest::index::IndexRow> =
        rows.iter().map(|r| (r.token.as_str(), r)).collect();
    let mut by_log: BTreeMap<&str, Vec<&Stored>> = BTreeMap::new();
    for s in stored {
        by_log
            .entry(s.sample.id.log_name.as_str())
            .or_default()
            .push(s);
    }
    let maps_dir = cache_dir.join(MAPS_DIR);
    for (log, picks) in by_log {
        let mut idx_rows = Vec::new();
        for p in &picks {
            match by_token.get(p.sample.id.token.as_str()) {
                Some(r) => idx_rows.push((*r).clone()),
                None => rep.problems.push(format!(
                    "{}: row {}: column `{}`: token {} is not in the index {}",
                    p.file,
                    p.row,
                    col::TOKEN,
                    p.sample.id.token,
                    index_path.display()
                )),
            }
        }
        if idx_rows.is_empty() {
            continue;
        }
        let db = Path::new(&idx_rows[0].db_path).to_path_buf();
        let results =
            match source.compute_log(&db, &idx_rows, &m.identity.feature_config, &maps_dir) {
                Ok(r) => r,
                Err(f) => {
                    rep.problems.push(format!(
                        "deep check: log `{log}`: {} ({})",
                        f.message, f.reason
                    ));
                    continue;
                }
            };
        let picks: Vec<&&Stored> = picks
            .iter()
            .filter(|p| by_token.contains_key(p.sample.id.token.as_str()))
            .collect();
        for (p, res) in picks.into_iter().zip(results) {
            rep.deep_checked += 1;
            let fresh = match res {
                Ok(s) => s,
                Err(f) => {
                    rep.problems.push(format!(
                        "{}: row {}: deep check: recomputation failed: {} ({})",
                        p.file, p.row, f.message, f.reason
                    ));
                    continue;
                }
            };
            match (
                encode_samples(std::slice::from_ref(&fresh), l),
                encode_samples(std::slice::from_ref(&p.sample), l),
            ) {
                (Ok(a), Ok(b)) => {
                    for (i, field) in a.schema().fields().iter().enumerate() {
                        if a.column(i).to_data() != b.column(i).to_data() {
                            rep.problems.push(format!(
                                "{}: row {}: column `{}`: stored value differs from the recomputed sample",
                                p.file, p.row, field.name()
                            ));
                        }
                    }
                }
                (Err(e), _) | (_, Err(e)) => rep
                    .problems
                    .push(format!("{}: row {}: deep check: {e}", p.file, p.row)),
            }
        }
    }
}
