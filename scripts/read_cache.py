#!/usr/bin/env python3
"""Standalone reader of a carp feature cache, written from docs/shard-schema.md.

Needs only pyarrow (no numpy, no carp code). Opens CACHE/manifest.json, finds the shard row
of each requested scenario token, reads the map pack of its location, and rebuilds the
tensors the carp loader delivers for that sample (SPEC section 4): ego_history [H1, 10],
agents [N, H1, 10] + mask, static_objects [S, 10], map_lanes [M, 3*Np, 9] + mask,
map_polygons [P, Np, 9] + mask, routes [L, R, 9] + masks, futures, modes and KNN indices.
Prints one JSON object on stdout:

    {"dims": {...}, "samples": [{"token": ..., "ego_history": [[...]], ...}],
     "map_packs": {"<location>": {"elements": n, "kind": [...], ..., "raster": {...}}}}

Usage: python3 scripts/read_cache.py CACHE_DIR [--token HEX ...] [--list]
Without --token the first row of the first shard is used; --list prints every token instead.
"""

import argparse
import json
import math
import os
import sys

import pyarrow as pa
import pyarrow.ipc

# Quantisation scales (docs/shard-schema.md, "Quantisation"): stored i16 = round(value * scale).
POS_SCALE = 100.0  # metres -> centimetres
HEADING_SCALE = 10000.0  # radians -> 1e-4 rad
VEL_SCALE = 100.0  # m/s -> cm/s
POSE_SCALES = [POS_SCALE, POS_SCALE, HEADING_SCALE, VEL_SCALE, VEL_SCALE]
STATIC_SCALES = [POS_SCALE, POS_SCALE, HEADING_SCALE, POS_SCALE, POS_SCALE]
FUT_SCALES = [POS_SCALE, POS_SCALE, HEADING_SCALE]
SIZE_SCALES = [POS_SCALE, POS_SCALE]

# Conventions of the loader (docs/shard-schema.md, "Expansion").
EGO_LENGTH_M = 5.176
EGO_WIDTH_M = 2.297
EGO_CATEGORY = 7.0
TL_UNKNOWN = 3.0
NO_ELEMENT = 0xFFFFFFFF  # u32::MAX in id columns
KNN_PAD = 0xFFFF  # u16::MAX in KNN columns
LANE_LIKE = (0, 1)  # element kinds lane, lane connector
D_A = 10
D_M = 9
MAP_FORMAT = "map_pack/1"
SCHEMA_VERSION = "1"


class CacheReadError(Exception):
    """A cache file does not follow docs/shard-schema.md."""


def dims_of(cfg):
    """Tensor dimensions from the manifest's feature_config."""
    return {
        "h1": cfg["history_frames"],
        "t": cfg["future_steps"],
        "t10": cfg["future_eval_steps"],
        "n": cfg["num_agents"],
        "s": cfg["num_static"],
        "m": cfg["num_map_lanes"],
        "p": cfg["num_map_polygons"],
        "np": cfg["points_per_element"],
        "l": cfg["num_routes"],
        "r": cfg["route_points"],
        "e": cfg["route_max_elements"],
        "ka": cfg["knn_agents"],
        "km": cfg["knn_map"],
    }


def read_ipc(path):
    """Every record batch of an Arrow IPC file, as one table (buffers may be zstd)."""
    with pa.memory_map(path, "r") as src:
        return pa.ipc.open_file(src).read_all()


def chunks(flat, size):
    """Splits a flat list into consecutive lists of `size`."""
    return [flat[i : i + size] for i in range(0, len(flat), size)]


def dequantize(ints, scales):
    """Stored i16 -> delivered float, channels cycling with `scales`."""
    c = len(scales)
    return [q / scales[i % c] for i, q in enumerate(ints)]


def row_values(table, name, row, size, path):
    """The flat values of fixed-size-list column `name` at `row`, checked against `size`."""
    if name not in table.column_names:
        raise CacheReadError(f"{path}: column `{name}` missing")
    col = table.column(name)
    if not pa.types.is_fixed_size_list(col.type) or col.type.list_size != size:
        raise CacheReadError(f"{path}: column `{name}` is {col.type}, expected a list of {size}")
    return col[row].values.to_pylist()


def scalar(table, name, row):
    return table.column(name)[row].as_py()


# ---------------------------------------------------------------- map pack


def with_headings(pts):
    """(x, y) points -> (x, y, cos, sin): direction of segment k -> k+1, last uses k-1 -> k."""
    n = len(pts)
    out = []
    for k in range(n):
        if n < 2:
            a, b = pts[k], pts[k]
        elif k + 1 < n:
            a, b = pts[k], pts[k + 1]
        else:
            a, b = pts[k - 1], pts[k]
        dx, dy = b[0] - a[0], b[1] - a[1]
        ln = math.hypot(dx, dy)
        c, s = (dx / ln, dy / ln) if ln > 0 else (1.0, 0.0)
        out.append((pts[k][0], pts[k][1], c, s))
    return out


class MapPack:
    """One `maps/<location>.arrow`: element columns plus schema metadata (raster)."""

    def __init__(self, path):
        self.path = path
        with pa.memory_map(path, "r") as src:
            reader = pa.ipc.open_file(src)
            md = reader.schema.metadata or {}
            self.meta = {k.decode(): v.decode() for k, v in md.items()}
            self.table = reader.read_all()
        if self.meta.get("carp.format") != MAP_FORMAT:
            raise CacheReadError(f"{path}: carp.format is {self.meta.get('carp.format')!r}")
        self.np = int(self.meta["carp.points_per_element"])
        t = self.table
        self.ids = t.column("id").to_pylist()
        if self.ids != list(range(len(self.ids))):
            raise CacheReadError(f"{path}: ids are not the row indices")
        self.kind = t.column("kind").to_pylist()
        self.speed = t.column("speed_limit_mps").to_pylist()
        self._geom = {}

    def __len__(self):
        return len(self.ids)

    def geometry(self, eid):
        """(kind, speed, [centre, left, right]) with per-point headings; location frame."""
        if eid in self._geom:
            return self._geom[eid]
        lines = []
        for name in ("center", "left", "right"):
            pts = self.table.column(name)[eid].as_py()
            lines.append(with_headings([(p[0], p[1]) for p in pts]) if pts is not None else [])
        speed = self.speed[eid]
        g = (self.kind[eid], 0.0 if speed is None else speed, lines)
        self._geom[eid] = g
        return g

    def raster(self):
        """The drivable raster decoded from the schema metadata (zstd frame, hex)."""
        m = self.meta
        n_bytes = int(m["carp.raster.bits_len"])
        z = bytes.fromhex(m["carp.raster.bits_zstd_hex"])
        bits = pa.decompress(z, decompressed_size=n_bytes, codec="zstd", asbytes=True)
        width, height = int(m["carp.raster.width"]), int(m["carp.raster.height"])
        if len(bits) != (width * height + 7) // 8:
            raise CacheReadError(f"{self.path}: raster {width}x{height} has {len(bits)} bytes")
        return {
            "origin": [float(m["carp.raster.origin_x"]), float(m["carp.raster.origin_y"])],
            "cell_m": float(m["carp.raster.cell_m"]),
            "width": width,
            "height": height,
            "bits_len": n_bytes,
            "drivable_cells": sum(bin(b).count("1") for b in bits),
            # Position-sensitive check: sum of the row-major indices of the drivable cells.
            "drivable_index_sum": sum(
                8 * i + j for i, b in enumerate(bits) if b for j in range(8) if b >> j & 1
            ),
        }

    def summary(self):
        t = self.table
        return {
            "location": self.meta["carp.location"],
            "version": self.meta["carp.version"],
            "epsg": int(self.meta["carp.epsg"]),
            "origin": [float(self.meta["carp.origin_x"]), float(self.meta["carp.origin_y"])],
            "points_per_element": self.np,
            "elements": len(self),
            "fid": t.column("fid").to_pylist(),
            "kind": self.kind,
            "roadblock_fid": t.column("roadblock_fid").to_pylist(),
            "speed_limit_mps": self.speed,
            "has_traffic_light": t.column("has_traffic_light").to_pylist(),
            "successors": t.column("successors").to_pylist(),
            "predecessors": t.column("predecessors").to_pylist(),
            "left_neighbor": t.column("left_neighbor").to_pylist(),
            "right_neighbor": t.column("right_neighbor").to_pylist(),
            "raster": self.raster(),
        }


# ---------------------------------------------------------------- expansion


def to_anchor(anchor, p):
    """Location-frame (x, y, cos, sin) -> anchor frame: p' = R(-theta) (p - a)."""
    c, s = math.cos(anchor[2]), math.sin(anchor[2])
    dx, dy = p[0] - anchor[0], p[1] - anchor[1]
    return [c * dx + s * dy, -s * dx + c * dy, p[2] * c + p[3] * s, p[3] * c - p[2] * s]


def agent_row(valid, pose, length, width, t, cat):
    """D_A channels of a stored (x, y, h, vx, vy); zeros when invalid."""
    if not valid:
        return [0.0] * D_A
    x, y, h, vx, vy = pose
    return [x, y, math.cos(h), math.sin(h), vx, vy, length, width, t, cat]


def expand(table, row, d, cfg, pack, path):
    """Rebuilds the delivered tensors of shard row `row` (see docs/shard-schema.md)."""
    h1, n, s_, m, p, np_, l, r, e = (d[k] for k in ("h1", "n", "s", "m", "p", "np", "l", "r", "e"))
    t, t10, ka, km = d["t"], d["t10"], d["ka"], d["km"]
    v = lambda name, size: row_values(table, name, row, size, path)  # noqa: E731
    anchor = v("anchor", 3)
    step = cfg["history_step_s"]
    times = [(i - (h1 - 1)) * step for i in range(h1)]

    ego_h = chunks(dequantize(v("ego_history", h1 * 5), POSE_SCALES), 5)
    ego_hv = v("ego_history_valid", h1)
    ego_history = [
        agent_row(ego_hv[i], ego_h[i], EGO_LENGTH_M, EGO_WIDTH_M, times[i], EGO_CATEGORY)
        for i in range(h1)
    ]

    ag_h = chunks(dequantize(v("agents_history", n * h1 * 5), POSE_SCALES), 5)
    ag_hv = v("agents_history_valid", n * h1)
    size = chunks(dequantize(v("agents_size", n * 2), SIZE_SCALES), 2)
    cat = v("agents_category", n)
    agents = [
        [
            agent_row(ag_hv[a * h1 + i], ag_h[a * h1 + i], size[a][0], size[a][1], times[i], float(cat[a]))
            for i in range(h1)
        ]
        for a in range(n)
    ]

    st = chunks(dequantize(v("static_objects", s_ * 5), STATIC_SCALES), 5)
    st_c = v("static_category", s_)
    st_v = v("static_valid", s_)
    static_objects = []
    for o in range(s_):
        if st_v[o]:
            x, y, hh, ln, wd = st[o]
            static_objects.append(
                [x, y, math.cos(hh), math.sin(hh), 0.0, 0.0, ln, wd, 0.0, float(st_c[o])]
            )
        else:
            static_objects.append([0.0] * D_A)

    def element(eid, column, lane):
        if eid >= len(pack):
            raise CacheReadError(f"{path}: row {row}: `{column}` id {eid} >= {len(pack)} elements")
        g = pack.geometry(eid)
        if (g[0] in LANE_LIKE) != lane:
            raise CacheReadError(f"{path}: row {row}: `{column}` id {eid} has kind {g[0]}")
        return g

    def points(line, tail, column):
        if len(line) != np_:
            raise CacheReadError(f"{path}: row {row}: `{column}` element has {len(line)} points")
        return [to_anchor(anchor, q) + tail for q in line]

    lane_ids = v("map_lane_ids", m)
    lane_tl = v("map_lane_traffic_light", m)
    lane_or = v("map_lane_on_route", m)
    map_lanes, map_lanes_mask = [], []
    for k in range(m):
        if lane_ids[k] == NO_ELEMENT:
            map_lanes.append([[0.0] * D_M for _ in range(3 * np_)])
            map_lanes_mask.append(False)
            continue
        kind, speed, lines = element(lane_ids[k], "map_lane_ids", True)
        tail = [speed, float(kind), float(lane_tl[k]), 1.0 if lane_or[k] else 0.0, 1.0]
        map_lanes.append([q for line in lines for q in points(line, tail, "map_lane_ids")])
        map_lanes_mask.append(True)

    poly_ids = v("map_polygon_ids", p)
    map_polygons, map_polygons_mask = [], []
    for k in range(p):
        if poly_ids[k] == NO_ELEMENT:
            map_polygons.append([[0.0] * D_M for _ in range(np_)])
            map_polygons_mask.append(False)
            continue
        kind, speed, lines = element(poly_ids[k], "map_polygon_ids", False)
        tail = [speed, float(kind), TL_UNKNOWN, 0.0, 1.0]
        map_polygons.append(points(lines[0], tail, "map_polygon_ids"))
        map_polygons_mask.append(True)

    rt = chunks(dequantize(v("routes", l * r * 3), FUT_SCALES), 3)
    rt_pv = v("routes_point_valid", l * r)
    rt_ids = chunks(v("route_element_ids", l * e), e) if e > 0 else [[] for _ in range(l)]
    routes = []
    for j in range(l):
        first = rt_ids[j][0] if rt_ids[j] else NO_ELEMENT
        if first != NO_ELEMENT and first < len(pack):
            kind, speed, _ = pack.geometry(first)
            speed, rcat = speed, float(kind)
        else:
            speed, rcat = 0.0, 0.0
        pts = []
        for k in range(r):
            i = j * r + k
            if rt_pv[i]:
                x, y, hh = rt[i]
                pts.append([x, y, math.cos(hh), math.sin(hh), speed, rcat, TL_UNKNOWN, 1.0, 1.0])
            else:
                pts.append([0.0] * D_M)
        routes.append(pts)

    def knn(name, per):
        raw = chunks(v(name, t * per), per)
        return (
            [[0 if q == KNN_PAD else q for q in step_] for step_ in raw],
            [[q != KNN_PAD for q in step_] for step_ in raw],
        )

    knn_agents, knn_agents_mask = knn("knn_agents", ka)
    knn_map, knn_map_mask = knn("knn_map", km)

    return {
        "token": scalar(table, "token", row),
        "log_name": scalar(table, "log_name", row),
        "location": scalar(table, "location", row),
        "scenario_type": scalar(table, "scenario_type", row),
        "timestamp_us": scalar(table, "timestamp_us", row),
        "anchor": anchor,
        "ego_history": ego_history,
        "ego_history_mask": ego_hv,
        "ego_future": chunks(dequantize(v("ego_future", t * 3), FUT_SCALES), 3),
        "ego_future_mask": v("ego_future_valid", t),
        "ego_future_eval": chunks(dequantize(v("ego_future_eval", t10 * 3), FUT_SCALES), 3),
        "ego_future_eval_mask": v("ego_future_eval_valid", t10),
        "agents": agents,
        "agents_mask": chunks(ag_hv, h1),
        "agents_future": chunks(chunks(dequantize(v("agents_future", n * t * 3), FUT_SCALES), 3), t),
        "agents_future_mask": chunks(v("agents_future_valid", n * t), t),
        "static_objects": static_objects,
        "static_mask": st_v,
        "map_lanes": map_lanes,
        "map_lanes_mask": map_lanes_mask,
        "map_polygons": map_polygons,
        "map_polygons_mask": map_polygons_mask,
        "routes": routes,
        "routes_point_mask": chunks(rt_pv, r),
        "routes_mask": v("routes_valid", l),
        "mode_lat": scalar(table, "mode_lat", row),
        "mode_lon": scalar(table, "mode_lon", row),
        "mode": scalar(table, "mode", row),
        "knn_agents": knn_agents,
        "knn_agents_mask": knn_agents_mask,
        "knn_map": knn_map,
        "knn_map_mask": knn_map_mask,
    }


# ---------------------------------------------------------------- main


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cache", help="cache directory (holds manifest.json)")
    ap.add_argument("--token", action="append", default=[], help="scenario token (repeatable)")
    ap.add_argument("--list", action="store_true", help="print every token and exit")
    a = ap.parse_args(argv)

    with open(os.path.join(a.cache, "manifest.json"), encoding="utf-8") as f:
        manifest = json.load(f)
    if str(manifest["schema_version"]) != SCHEMA_VERSION:
        raise CacheReadError(f"schema_version {manifest['schema_version']}, this reader knows 1")
    cfg = manifest["feature_config"]
    d = dims_of(cfg)
    packs = {}

    def pack_of(location):
        if location not in packs:
            entry = next((mp for mp in manifest["maps"] if mp["location"] == location), None)
            if entry is None:
                raise CacheReadError(f"manifest lists no map pack for `{location}`")
            packs[location] = MapPack(os.path.join(a.cache, entry["file"]))
        return packs[location]

    wanted = list(a.token)
    found = {}
    listed = []
    for sh in manifest["shards"]:
        path = os.path.join(a.cache, sh["file"])
        table = read_ipc(path)
        md = table.schema.metadata or {}
        if md.get(b"carp.schema_version", b"").decode() != SCHEMA_VERSION:
            raise CacheReadError(f"{path}: schema metadata carp.schema_version is not 1")
        tokens = table.column("token").to_pylist()
        if len(tokens) != sh["rows"]:
            raise CacheReadError(f"{path}: {len(tokens)} rows, the manifest says {sh['rows']}")
        if a.list:
            listed.extend(tokens)
            continue
        if not wanted and tokens:
            wanted = [tokens[0]]
        for row, tok in enumerate(tokens):
            if tok in wanted and tok not in found:
                loc = table.column("location")[row].as_py()
                found[tok] = expand(table, row, d, cfg, pack_of(loc), path)
        if all(w in found for w in wanted):
            break
    if a.list:
        json.dump({"tokens": listed}, sys.stdout)
        sys.stdout.write("\n")
        return 0
    missing = [w for w in wanted if w not in found]
    if missing:
        raise CacheReadError(f"token(s) not in the cache: {', '.join(missing)}")
    out = {
        "dims": d,
        "samples": [found[w] for w in wanted],
        "map_packs": {loc: pk.summary() for loc, pk in sorted(packs.items())},
    }
    json.dump(out, sys.stdout)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except (CacheReadError, KeyError, OSError, pa.ArrowException) as e:
        print(f"read_cache.py: {e}", file=sys.stderr)
        sys.exit(1)
