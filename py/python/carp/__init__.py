"""Read carp feature caches from Python at the speed of the Rust loader.

``carp.Cache(path)`` opens a cache built by ``carp cache build``; ``cache.loader(...)`` iterates
batches of NumPy arrays produced by carp's Rust loader (its threads run with the GIL released;
each array owns the Rust buffer, no copy). ``carp.torch.CarpDataset`` wraps the loader as a
PyTorch ``IterableDataset`` (torch is optional: ``import carp`` never imports it).

Batch keys (B = batch size; dims from ``cache.feature_config``; masks are True where valid;
everything in the sample's anchor frame except ``anchor``):

==========================  =======  ==========================================================
key                         dtype    shape
==========================  =======  ==========================================================
``tokens``                  str      list of B scenario tokens (hex)
``locations``               str      list of B map locations
``anchor``                  float64  [B, 3] anchor pose (x, y, heading) in the location frame
``ego_history``             float32  [B, H1, 10] (x, y, cos h, sin h, vx, vy, length, width, t,
                                     category); H1 = history_frames
``ego_history_mask``        bool     [B, H1]
``ego_future``              float32  [B, T, 3] x, y, heading; T = future_steps
``ego_future_mask``         bool     [B, T]
``ego_future_eval``         float32  [B, T10, 3]; T10 = future_eval_steps (10 Hz)
``ego_future_eval_mask``    bool     [B, T10]
``agents``                  float32  [B, N, H1, 10]; N = num_agents
``agents_mask``             bool     [B, N, H1]
``agents_future``           float32  [B, N, T, 3]
``agents_future_mask``      bool     [B, N, T]
``static_objects``          float32  [B, S, 10] (zero velocity, t = 0); S = num_static
``static_mask``             bool     [B, S]
``map_lanes``               float32  [B, M, 3*Np, 9] centre, left, right points (x, y, cos h,
                                     sin h, speed limit, category, traffic light, on-route,
                                     valid); M = num_map_lanes, Np = points_per_element
``map_lanes_mask``          bool     [B, M]
``map_polygons``            float32  [B, P, Np, 9]; P = num_map_polygons
``map_polygons_mask``       bool     [B, P]
``routes``                  float32  [B, L, R, 9]; L = num_routes, R = route_points
``routes_point_mask``       bool     [B, L, R]
``routes_mask``             bool     [B, L]
``mode_lat``                int64    [B] lateral mode (-1 = none)
``mode_lon``                int64    [B] longitudinal mode
``mode``                    int64    [B] combined mode (-1 = none)
``knn_agents``              int64    [B, T, Ka] agent slot indices (0 where padded)
``knn_agents_mask``         bool     [B, T, Ka]; Ka = knn_agents
``knn_map``                 int64    [B, T, Km] indices into lanes-then-polygons
``knn_map_mask``            bool     [B, T, Km]; Km = knn_map
==========================  =======  ==========================================================

The values are exactly those of the Rust ``carp_cache::Batch`` (``cache/src/batch.rs``).
"""

import json

from . import _carp
from ._carp import CacheError, DamagedCacheError, StaleCacheError

__all__ = [
    "Cache",
    "Loader",
    "CacheError",
    "StaleCacheError",
    "DamagedCacheError",
    "BATCH_KEYS",
    "batch_shapes",
    "bench_rust_loader",
]

#: Agent channels (D_a) and map point channels (D_m).
D_A = _carp.D_A
D_M = _carp.D_M

#: Every key of a batch dict, in order.
BATCH_KEYS = (
    "tokens",
    "locations",
    "anchor",
    "ego_history",
    "ego_history_mask",
    "ego_future",
    "ego_future_mask",
    "ego_future_eval",
    "ego_future_eval_mask",
    "agents",
    "agents_mask",
    "agents_future",
    "agents_future_mask",
    "static_objects",
    "static_mask",
    "map_lanes",
    "map_lanes_mask",
    "map_polygons",
    "map_polygons_mask",
    "routes",
    "routes_point_mask",
    "routes_mask",
    "mode_lat",
    "mode_lon",
    "mode",
    "knn_agents",
    "knn_agents_mask",
    "knn_map",
    "knn_map_mask",
)

SPLITS = ("train", "val", "all")


def batch_shapes(feature_config, batch_size):
    """Shape of every array key of a batch of ``batch_size`` samples for a feature config."""
    c, b = feature_config, batch_size
    h1, t, t10 = c["history_frames"], c["future_steps"], c["future_eval_steps"]
    n, s, m, p = c["num_agents"], c["num_static"], c["num_map_lanes"], c["num_map_polygons"]
    np_, l, r = c["points_per_element"], c["num_routes"], c["route_points"]
    ka, km = c["knn_agents"], c["knn_map"]
    return {
        "anchor": (b, 3),
        "ego_history": (b, h1, D_A),
        "ego_history_mask": (b, h1),
        "ego_future": (b, t, 3),
        "ego_future_mask": (b, t),
        "ego_future_eval": (b, t10, 3),
        "ego_future_eval_mask": (b, t10),
        "agents": (b, n, h1, D_A),
        "agents_mask": (b, n, h1),
        "agents_future": (b, n, t, 3),
        "agents_future_mask": (b, n, t),
        "static_objects": (b, s, D_A),
        "static_mask": (b, s),
        "map_lanes": (b, m, 3 * np_, D_M),
        "map_lanes_mask": (b, m),
        "map_polygons": (b, p, np_, D_M),
        "map_polygons_mask": (b, p),
        "routes": (b, l, r, D_M),
        "routes_point_mask": (b, l, r),
        "routes_mask": (b, l),
        "mode_lat": (b,),
        "mode_lon": (b,),
        "mode": (b,),
        "knn_agents": (b, t, ka),
        "knn_agents_mask": (b, t, ka),
        "knn_map": (b, t, km),
        "knn_map_mask": (b, t, km),
    }


def bench_rust_loader(path, batch_size=64, seed=0, shuffle=True, epoch=0, split="all", val_every=4):
    """Runs one epoch through the Rust loader alone (no Python objects); returns
    ``(samples, seconds)``. The reference for the Python iterator's throughput."""
    return _carp.bench_rust_loader(
        str(path), batch_size, seed, shuffle, epoch, split, val_every
    )


class Cache:
    """An opened carp cache (``manifest.json`` + map packs, read once).

    Raises ``StaleCacheError`` for a cache written by another schema/code version,
    ``DamagedCacheError`` for a missing/unparsable manifest or map pack, with the message the
    ``carp`` CLI prints for the same cache.
    """

    def __init__(self, path):
        self.path = str(path)
        self._native = _carp.Cache(self.path)
        self.manifest = json.loads(self._native.manifest_json())

    @property
    def samples(self):
        """Number of samples in the cache."""
        return self._native.samples

    @property
    def feature_config(self):
        """The feature config the cache was built with (dict; fixes every tensor dim)."""
        return self.manifest["feature_config"]

    @property
    def logs(self):
        """The cache's logs: dicts with ``ordinal``, ``log_name``, ``location``, ``samples``, ..."""
        return self.manifest["logs"]

    @property
    def shards(self):
        """The shard entries of the manifest (file, log_ordinal, rows, first/last token, ...)."""
        return self.manifest["shards"]

    def split_of(self, log_ordinal, val_every=4):
        """``"val"`` or ``"train"``: the split of a log, as ``carp train --val-every``."""
        if val_every >= 2 and log_ordinal % val_every == val_every - 1:
            return "val"
        return "train"

    def split_samples(self, split, val_every=4):
        """Samples in a split (``"train"``, ``"val"`` or ``"all"``)."""
        return self._native.split_samples(split, val_every)

    def verify(self, deep=None, seed=0, raise_on_damage=True, allow_failures=0):
        """Checks the cache's integrity exactly as ``carp verify`` (checksums, schema, ranges,
        masks; with ``deep=N`` also N samples recomputed from the source logs). As the CLI, a
        cache with no samples, or with more than ``allow_failures`` failures recorded in its
        manifest, is a problem too.

        Returns the report dict (``shards_checked``, ``rows_checked``, ``deep_checked``,
        ``problems``). On damage raises ``DamagedCacheError`` with the CLI's message
        (``"N problem(s) found in PATH"``, then one line per problem) unless
        ``raise_on_damage`` is False; the exception's ``problems`` attribute lists them.
        """
        report = json.loads(self._native.verify_json(deep, seed, allow_failures))
        problems = report["problems"]
        if problems and raise_on_damage:
            msg = f"{len(problems)} problem(s) found in {self.path}"
            err = DamagedCacheError("\n  ".join([msg] + problems))
            err.problems = problems
            raise err
        return report

    def loader(
        self,
        batch_size,
        shuffle=True,
        seed=0,
        split="train",
        drop_last=False,
        epochs=None,
        *,
        start_epoch=0,
        val_every=4,
        part=(0, 1),
        prefetch=4,
    ):
        """An iterator of batches (dicts, keys in ``carp.BATCH_KEYS``, documented in the module
        docstring) made by the Rust loader.

        - ``split``: ``"train"`` / ``"val"`` as ``carp train``: every ``val_every``-th log (log
          ordinal ≡ val_every − 1 mod val_every) is validation, the others are training
          (``val_every`` < 2: no hold-out, both are the whole cache); ``"all"``: every log.
        - ``shuffle``/``seed``: shard order, rows within shards and the draw across a window of
          4 shards are shuffled from (seed, epoch); ``shuffle=False`` is manifest order (log
          ordinal, chunk, row).
        - ``epochs``: number of epochs (``None`` = endless); epoch ``e`` is shuffled as the Rust
          trainer's epoch ``e``, starting at ``start_epoch``.
        - ``drop_last``: drop the last incomplete batch of each epoch.
        - ``part=(i, n)``: only the samples at positions ≡ i (mod n) of each epoch's draw
          sequence (data-parallel workers/ranks; the n parts cover every sample once; with
          ``drop_last`` every part gets the same number of samples and batches).
        """
        if split not in SPLITS:
            raise ValueError(f'split must be "train", "val" or "all", not {split!r}')
        if batch_size < 1:
            raise ValueError(f"batch_size must be > 0, got {batch_size}")
        if epochs is not None and epochs < 0:
            raise ValueError(f"epochs must be >= 0 or None, got {epochs}")
        index, count = part
        native = self._native.loader(
            int(batch_size),
            bool(shuffle),
            int(seed),
            split,
            bool(drop_last),
            None if epochs is None else int(epochs),
            int(start_epoch),
            int(val_every),
            int(index),
            int(count),
            int(prefetch),
        )
        return Loader(native, epochs)

    def __repr__(self):
        return f"carp.Cache({self.path!r}, samples={self.samples}, logs={len(self.logs)})"


class Loader:
    """Iterator of batch dicts from ``Cache.loader``; ``len()`` is the number of batches
    it yields when ``epochs`` is finite."""

    def __init__(self, native, epochs):
        self._native = native
        self._epochs = epochs

    def __iter__(self):
        return self

    def __next__(self):
        return self._native.__next__()

    @property
    def batches_per_epoch(self):
        """Batches each epoch yields (for this part)."""
        return self._native.batches_per_epoch

    @property
    def samples_per_epoch(self):
        """Samples each epoch yields (for this part)."""
        return self._native.samples_per_epoch

    @property
    def epoch(self):
        """Epoch of the last batch returned (``None`` before the first)."""
        return self._native.epoch

    def __len__(self):
        if self._epochs is None:
            raise TypeError("an endless loader (epochs=None) has no len()")
        return self._epochs * self.batches_per_epoch
