//! `carp._carp`: the native half of the `carp` Python package (PyO3). It opens a carp cache
//! with carp-cache's [`Loader`] and hands its [`Batch`]es to Python as dicts of NumPy arrays:
//! batches are produced by the loader's threads while the GIL is released, and each batch
//! buffer becomes a NumPy array without a copy (the array owns the Rust `Vec`).
//!
//! The Python-facing API (docs, argument checks, `carp.torch`) lives in `py/python/carp`.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Instant;

use carp_cache::batch::{D_A, D_M};
use carp_cache::{Batch, Dims, Loader, LoaderOptions, Partition, VerifyOptions};
use numpy::PyArray;
use numpy::ndarray::{ArrayD, IxDyn};
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

create_exception!(
    carp,
    CacheError,
    PyException,
    "A carp cache cannot be opened or read; the message is the one the `carp` CLI prints."
);
create_exception!(
    carp,
    StaleCacheError,
    CacheError,
    "The cache was written by another schema/code version or its config hash does not match."
);
create_exception!(
    carp,
    DamagedCacheError,
    CacheError,
    "A cache file is missing, truncated or does not decode (or `verify` found problems)."
);

/// Converts a carp-cache error into the matching Python exception, with the CLI's message.
fn py_err(e: carp_cache::CacheError) -> PyErr {
    use carp_cache::CacheError as E;
    let msg = e.to_string();
    match e {
        E::Stale { .. } => StaleCacheError::new_err(msg),
        E::Options(_) => PyValueError::new_err(msg),
        E::Io { .. } | E::Arrow { .. } | E::Manifest { .. } | E::Decode { .. } => {
            DamagedCacheError::new_err(msg)
        }
        _ => CacheError::new_err(msg),
    }
}

/// The decode thread pool of this process, with the pid that made it.
static POOL: Mutex<Option<(u32, Arc<rayon::ThreadPool>)>> = Mutex::new(None);

/// The decode pool of the current process. A process forked from one whose pool had started
/// (a PyTorch DataLoader worker) gets a fresh pool: the parent's threads do not exist in the
/// child, so using rayon's global pool there would hang. Called with the GIL held only, so no
/// other thread holds the lock while Python forks.
fn process_pool() -> PyResult<Arc<rayon::ThreadPool>> {
    let pid = std::process::id();
    let mut slot = POOL.lock().unwrap_or_else(PoisonError::into_inner);
    if let Some((p, pool)) = slot.as_ref()
        && *p == pid
    {
        return Ok(Arc::clone(pool));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .thread_name(|i| format!("carp-decode-{i}"))
        .build()
        .map_err(|e| PyValueError::new_err(format!("decode thread pool: {e}")))?;
    let pool = Arc::new(pool);
    if let Some((_, inherited)) = slot.replace((pid, Arc::clone(&pool))) {
        // The parent's pool: its threads are gone here, so it is never dropped (no signals).
        std::mem::forget(inherited);
    }
    Ok(pool)
}

/// Which logs a loader reads, as `carp train` splits them (`tools/src/cmd_train.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Split {
    /// Logs whose ordinal is not ≡ `val_every − 1` (mod `val_every`).
    Train,
    /// Every `val_every`-th log: ordinal ≡ `val_every − 1` (mod `val_every`).
    Val,
    /// Every log.
    All,
}

impl Split {
    fn parse(s: &str) -> PyResult<Self> {
        match s {
            "train" => Ok(Split::Train),
            "val" => Ok(Split::Val),
            "all" => Ok(Split::All),
            other => Err(PyValueError::new_err(format!(
                "split must be \"train\", \"val\" or \"all\", not {other:?}"
            ))),
        }
    }
}

/// The loader over one split. Like `carp train --val-every N`: a value below 2 holds nothing
/// out (both splits are the whole cache), and an empty split is an error.
fn split_loader(l: &Loader, dir: &Path, split: Split, val_every: usize) -> PyResult<Loader> {
    if split == Split::All || val_every < 2 {
        return Ok(l.subset(|_| true));
    }
    let val = split == Split::Val;
    let sub = l.subset(|s| (s.log_ordinal % val_every == val_every - 1) == val);
    if sub.is_empty() {
        return Err(CacheError::new_err(format!(
            "{}: the {} split is empty (too few logs for val_every {val_every})",
            dir.display(),
            if val { "validation" } else { "training" }
        )));
    }
    Ok(sub)
}

/// One field of a batch as an array: its key, shape and data.
enum Field {
    F32(&'static str, Vec<usize>, Vec<f32>),
    F64(&'static str, Vec<usize>, Vec<f64>),
    I64(&'static str, Vec<usize>, Vec<i64>),
    Bool(&'static str, Vec<usize>, Vec<bool>),
}

/// Every tensor field of `b` with its shape (the `Batch` field docs), moving the buffers.
fn fields(b: Batch, d: &Dims) -> Vec<Field> {
    use Field::*;
    let n = b.size;
    vec![
        F64("anchor", vec![n, 3], b.anchor),
        F32("ego_history", vec![n, d.h1, D_A], b.ego_history),
        Bool("ego_history_mask", vec![n, d.h1], b.ego_history_mask),
        F32("ego_future", vec![n, d.t, 3], b.ego_future),
        Bool("ego_future_mask", vec![n, d.t], b.ego_future_mask),
        F32("ego_future_eval", vec![n, d.t10, 3], b.ego_future_eval),
        Bool(
            "ego_future_eval_mask",
            vec![n, d.t10],
            b.ego_future_eval_mask,
        ),
        F32("agents", vec![n, d.n, d.h1, D_A], b.agents),
        Bool("agents_mask", vec![n, d.n, d.h1], b.agents_mask),
        F32("agents_future", vec![n, d.n, d.t, 3], b.agents_future),
        Bool(
            "agents_future_mask",
            vec![n, d.n, d.t],
            b.agents_future_mask,
        ),
        F32("static_objects", vec![n, d.s, D_A], b.static_objects),
        Bool("static_mask", vec![n, d.s], b.static_mask),
        F32("map_lanes", vec![n, d.m, 3 * d.np, D_M], b.map_lanes),
        Bool("map_lanes_mask", vec![n, d.m], b.map_lanes_mask),
        F32("map_polygons", vec![n, d.p, d.np, D_M], b.map_polygons),
        Bool("map_polygons_mask", vec![n, d.p], b.map_polygons_mask),
        F32("routes", vec![n, d.l, d.r, D_M], b.routes),
        Bool("routes_point_mask", vec![n, d.l, d.r], b.routes_point_mask),
        Bool("routes_mask", vec![n, d.l], b.routes_mask),
        I64("mode_lat", vec![n], b.mode_lat),
        I64("mode_lon", vec![n], b.mode_lon),
        I64("mode", vec![n], b.mode),
        I64("knn_agents", vec![n, d.t, d.ka], b.knn_agents),
        Bool("knn_agents_mask", vec![n, d.t, d.ka], b.knn_agents_mask),
        I64("knn_map", vec![n, d.t, d.km], b.knn_map),
        Bool("knn_map_mask", vec![n, d.t, d.km], b.knn_map_mask),
    ]
}

/// A NumPy array owning `v` (no copy), with `shape`.
fn array<'py, T: numpy::Element>(
    py: Python<'py>,
    key: &str,
    shape: Vec<usize>,
    v: Vec<T>,
) -> PyResult<Bound<'py, PyAny>> {
    let a = ArrayD::from_shape_vec(IxDyn(&shape), v)
        .map_err(|e| PyValueError::new_err(format!("batch field {key}: {e}")))?;
    Ok(PyArray::from_owned_array(py, a).into_any())
}

/// A batch as a dict: `tokens`, `locations` (lists of str) and one array per tensor field.
fn to_dict<'py>(py: Python<'py>, mut b: Batch, d: &Dims) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("tokens", PyList::new(py, std::mem::take(&mut b.tokens))?)?;
    out.set_item(
        "locations",
        PyList::new(py, std::mem::take(&mut b.locations))?,
    )?;
    for f in fields(b, d) {
        let (key, arr) = match f {
            Field::F32(k, s, v) => (k, array(py, k, s, v)?),
            Field::F64(k, s, v) => (k, array(py, k, s, v)?),
            Field::I64(k, s, v) => (k, array(py, k, s, v)?),
            Field::Bool(k, s, v) => (k, array(py, k, s, v)?),
        };
        out.set_item(key, arr)?;
    }
    Ok(out)
}

/// An opened cache: the manifest and the map packs, read once and shared by its loaders.
#[pyclass(module = "carp._carp", frozen)]
struct Cache {
    dir: PathBuf,
    loader: Loader,
}

#[pymethods]
impl Cache {
    /// Opens the cache at `path` (reads `manifest.json` and the map packs, checks versions).
    #[new]
    fn new(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let opts = LoaderOptions::default();
        let loader = py.detach(|| Loader::open(&path, opts)).map_err(py_err)?;
        Ok(Self { dir: path, loader })
    }

    /// The manifest as JSON text.
    fn manifest_json(&self) -> PyResult<String> {
        serde_json::to_string(self.loader.manifest())
            .map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// Samples in the cache.
    #[getter]
    fn samples(&self) -> u64 {
        self.loader.len()
    }

    /// Runs `carp verify` on the cache; returns the report as JSON text.
    #[pyo3(signature = (deep=None, seed=0, allow_failures=0))]
    fn verify_json(
        &self,
        py: Python<'_>,
        deep: Option<usize>,
        seed: u64,
        allow_failures: u64,
    ) -> PyResult<String> {
        let dir = self.dir.clone();
        let opts = VerifyOptions {
            deep,
            seed,
            allow_failures,
        };
        let r = py.detach(move || carp_cache::verify(&dir, opts));
        serde_json::to_string(&r).map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// Samples of a split (see `loader`).
    #[pyo3(signature = (split, val_every))]
    fn split_samples(&self, split: &str, val_every: usize) -> PyResult<u64> {
        Ok(split_loader(&self.loader, &self.dir, Split::parse(split)?, val_every)?.len())
    }

    /// An iterator of batches; arguments are documented on `carp.Cache.loader`.
    #[pyo3(signature = (batch_size, shuffle, seed, split, drop_last, epochs, start_epoch,
        val_every, part_index, part_count, prefetch))]
    #[allow(clippy::too_many_arguments)]
    fn loader(
        &self,
        batch_size: usize,
        shuffle: bool,
        seed: u64,
        split: &str,
        drop_last: bool,
        epochs: Option<u64>,
        start_epoch: u64,
        val_every: usize,
        part_index: usize,
        part_count: usize,
        prefetch: usize,
    ) -> PyResult<Batches> {
        if part_count == 0 || part_index >= part_count {
            return Err(PyValueError::new_err(format!(
                "part ({part_index}, {part_count}): want 0 <= index < count"
            )));
        }
        let opts = LoaderOptions {
            batch_size,
            seed,
            shuffle,
            prefetch: prefetch.max(1),
            drop_last,
            epoch: start_epoch,
        };
        let loader = split_loader(&self.loader, &self.dir, Split::parse(split)?, val_every)?
            .with_options(opts)
            .map_err(py_err)?
            .with_thread_pool(process_pool()?);
        let part = Partition {
            index: part_index,
            count: part_count,
        };
        Ok(Batches {
            dims: loader.dims(),
            end_epoch: epochs.map(|e| start_epoch.saturating_add(e)),
            next_epoch: start_epoch,
            epoch: None,
            part,
            current: Mutex::new(None),
            loader,
        })
    }
}

/// Iterator of batches over epochs `start_epoch ..` (each epoch shuffled from (seed, epoch),
/// exactly as the Rust trainer's `iter_epoch`).
#[pyclass(module = "carp._carp")]
struct Batches {
    loader: Loader,
    dims: Dims,
    part: Partition,
    next_epoch: u64,
    end_epoch: Option<u64>,
    /// Epoch of the last batch returned.
    epoch: Option<u64>,
    /// The running epoch (a `Mutex` only to make the class `Sync`; `__next__` has `&mut`).
    current: Mutex<Option<carp_cache::BatchIter>>,
}

#[pymethods]
impl Batches {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__<'py>(&mut self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let per_epoch = self.loader.part_batches(self.part);
        loop {
            let cur = self
                .current
                .get_mut()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            if cur.is_none() {
                if self.end_epoch.is_some_and(|e| self.next_epoch >= e) || per_epoch == 0 {
                    return Ok(None);
                }
                *cur = Some(self.loader.iter_epoch_part(self.next_epoch, self.part));
                self.epoch = Some(self.next_epoch);
                self.next_epoch += 1;
            }
            let Some(it) = cur.as_mut() else {
                return Ok(None);
            };
            match py.detach(|| it.next()) {
                Some(Ok(b)) => return to_dict(py, b, &self.dims).map(Some),
                Some(Err(e)) => {
                    // A damaged cache ends the iteration: the error, then StopIteration.
                    *cur = None;
                    self.end_epoch = Some(self.next_epoch);
                    return Err(py_err(e));
                }
                None => *cur = None,
            }
        }
    }

    /// Batches per epoch (of this part).
    #[getter]
    fn batches_per_epoch(&self) -> u64 {
        self.loader.part_batches(self.part)
    }

    /// Samples per epoch (of this part).
    #[getter]
    fn samples_per_epoch(&self) -> u64 {
        self.loader.part_len(self.part)
    }

    /// Epoch of the last batch returned (None before the first).
    #[getter]
    fn epoch(&self) -> Option<u64> {
        self.epoch
    }

    /// Epochs left after the current one (None = endless).
    #[getter]
    fn end_epoch(&self) -> Option<u64> {
        self.end_epoch
    }
}

/// Throughput of the Rust loader alone (no Python conversion, GIL released): iterates one
/// epoch of the split and returns (samples, seconds).
#[pyfunction]
#[pyo3(signature = (path, batch_size=64, seed=0, shuffle=true, epoch=0, split="all", val_every=4))]
#[allow(clippy::too_many_arguments)]
fn bench_rust_loader(
    py: Python<'_>,
    path: PathBuf,
    batch_size: usize,
    seed: u64,
    shuffle: bool,
    epoch: u64,
    split: &str,
    val_every: usize,
) -> PyResult<(u64, f64)> {
    let opts = LoaderOptions {
        batch_size,
        seed,
        shuffle,
        ..LoaderOptions::default()
    };
    let l = Loader::open(&path, opts).map_err(py_err)?;
    let l =
        split_loader(&l, &path, Split::parse(split)?, val_every)?.with_thread_pool(process_pool()?);
    py.detach(move || {
        let t0 = Instant::now();
        let mut n = 0u64;
        for b in l.iter_epoch(epoch) {
            n += b?.size as u64;
        }
        Ok((n, t0.elapsed().as_secs_f64()))
    })
    .map_err(py_err)
}

/// NumPy `.npy` (format 1.0) bytes of a little-endian array.
fn npy(descr: &str, shape: &[usize], data: &[u8]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|x| x.to_string()).collect();
    let shape = match dims.len() {
        1 => format!("({},)", dims[0]),
        _ => format!("({})", dims.join(", ")),
    };
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    // magic (6) + version (2) + header length (2) + header + '\n', padded to 64 bytes.
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat(unpadded.div_ceil(64) * 64 - unpadded));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + data.len());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(data);
    out
}

/// The reference the Python tests compare against: the Rust loader's batches of one epoch of
/// the whole cache, written straight from the `Batch` buffers as `.npy` files (one folder per
/// batch: `<key>.npy`, `tokens.txt`, `locations.txt`), without NumPy or the conversion above.
/// Returns the number of batches written.
#[pyfunction]
#[pyo3(signature = (path, out_dir, batch_size, seed=0, shuffle=true, drop_last=false, epoch=0,
    max_batches=None))]
#[allow(clippy::too_many_arguments)]
fn dump_reference_batches(
    path: PathBuf,
    out_dir: PathBuf,
    batch_size: usize,
    seed: u64,
    shuffle: bool,
    drop_last: bool,
    epoch: u64,
    max_batches: Option<usize>,
) -> PyResult<usize> {
    let opts = LoaderOptions {
        batch_size,
        seed,
        shuffle,
        drop_last,
        ..LoaderOptions::default()
    };
    let l = Loader::open(&path, opts).map_err(py_err)?;
    let d = l.dims();
    let io =
        |p: &Path, e: std::io::Error| DamagedCacheError::new_err(format!("{}: {e}", p.display()));
    let mut written = 0;
    for (i, b) in l.iter_epoch(epoch).enumerate() {
        if max_batches.is_some_and(|m| i >= m) {
            break;
        }
        let mut b = b.map_err(py_err)?;
        let dir = out_dir.join(format!("batch-{i:04}"));
        std::fs::create_dir_all(&dir).map_err(|e| io(&dir, e))?;
        let mut files = vec![
            (
                "tokens.txt".to_string(),
                (b.tokens.join("\n") + "\n").into_bytes(),
            ),
            (
                "locations.txt".to_string(),
                (b.locations.join("\n") + "\n").into_bytes(),
            ),
        ];
        b.tokens.clear();
        b.locations.clear();
        for f in fields(b, &d) {
            let (key, bytes) = match f {
                Field::F32(k, s, v) => {
                    let raw: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
                    (k, npy("<f4", &s, &raw))
                }
                Field::F64(k, s, v) => {
                    let raw: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
                    (k, npy("<f8", &s, &raw))
                }
                Field::I64(k, s, v) => {
                    let raw: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
                    (k, npy("<i8", &s, &raw))
                }
                Field::Bool(k, s, v) => {
                    let raw: Vec<u8> = v.iter().map(|&x| u8::from(x)).collect();
                    (k, npy("|b1", &s, &raw))
                }
            };
            files.push((format!("{key}.npy"), bytes));
        }
        for (name, bytes) in files {
            carp_cache::shard::write_atomic(&dir.join(name), &bytes).map_err(py_err)?;
        }
        written += 1;
    }
    Ok(written)
}

/// The native module `carp._carp`.
#[pymodule]
fn _carp(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("CacheError", py.get_type::<CacheError>())?;
    m.add("StaleCacheError", py.get_type::<StaleCacheError>())?;
    m.add("DamagedCacheError", py.get_type::<DamagedCacheError>())?;
    m.add("D_A", D_A)?;
    m.add("D_M", D_M)?;
    m.add_class::<Cache>()?;
    m.add_class::<Batches>()?;
    m.add_function(wrap_pyfunction!(bench_rust_loader, m)?)?;
    m.add_function(wrap_pyfunction!(dump_reference_batches, m)?)?;
    Ok(())
}
