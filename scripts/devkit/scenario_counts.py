#!/usr/bin/env python3
"""Oracle fixture: the nuplan-devkit's scenario builder + ScenarioFilter on a carp-synth dataset.

For each devkit-format scenario-filter YAML given, runs `NuPlanScenarioBuilder.get_scenarios`
(sequential worker) on the logs under --data and writes `<filter stem>.json` to --out with the
count and the [token, log name, type] of every scenario, sorted by token. Hydra keys `_target_` /
`_convert_` are dropped, `${splitter.log_splits.<split>}` is resolved from --splitter, and a
relative `token_set_path` is taken relative to the filter file (as carp does).

Usage (see tests/fixtures/devkit/scenario_filter/README.md for the exact regenerating command):
    PYTHONPATH=/tmp/devkit /tmp/devkit-venv/bin/python scripts/devkit/scenario_counts.py \
        --data DIR/data --maps DIR/maps --out OUTDIR [--scenario-mapping FILE] FILTER.yaml...

Only devkit APIs are called; nothing of the devkit is copied here.
"""

import argparse
import json
import os
import re
import sys
from pathlib import Path

import yaml

FILTER_FIELDS = [
    "scenario_types",
    "scenario_tokens",
    "log_names",
    "map_names",
    "num_scenarios_per_type",
    "limit_total_scenarios",
    "timestamp_threshold_s",
    "ego_displacement_minimum_m",
    "expand_scenarios",
    "remove_invalid_goals",
    "shuffle",
    "ego_start_speed_threshold",
    "ego_stop_speed_threshold",
    "speed_noise_tolerance",
    "token_set_path",
    "fraction_in_token_set_threshold",
    "ego_route_radius",
]
BOOL_FIELDS = {"expand_scenarios", "remove_invalid_goals", "shuffle"}
INTERP = re.compile(r"^\$\{splitter\.log_splits\.([A-Za-z0-9_]+)\}$")


def present_locations(maps_root: Path) -> set:
    """Map locations with a folder under the maps root (GPKGMapsDB opens each of MAP_LOCATIONS)."""
    return {p.name for p in maps_root.iterdir() if p.is_dir()}


def load_filter(path: Path, splitter: dict):
    """A devkit ScenarioFilter from a YAML file, the way Hydra would instantiate it."""
    from nuplan.planning.scenario_builder.scenario_filter import ScenarioFilter

    raw = yaml.safe_load(path.read_text()) or {}
    kwargs = {}
    for key, value in raw.items():
        if key in ("_target_", "_convert_"):
            continue
        if key not in FILTER_FIELDS:
            raise SystemExit(f"{path}: unknown key {key}")
        if isinstance(value, str) and "${" in value:
            m = INTERP.match(value.strip())
            if not m or splitter is None:
                raise SystemExit(f"{path}: key {key}: cannot resolve {value}")
            value = list(splitter["log_splits"][m.group(1)])
        kwargs[key] = value
    for key in FILTER_FIELDS:
        kwargs.setdefault(key, None)
    for key in BOOL_FIELDS:
        kwargs[key] = bool(kwargs[key])
    if kwargs["token_set_path"] is not None:
        p = Path(kwargs["token_set_path"])
        kwargs["token_set_path"] = p if p.is_absolute() else path.parent / p
    return ScenarioFilter(**kwargs)


def write_doc(fh, filter_name: str, mapping_name, rows: list) -> None:
    """The fixture JSON: count, filter and mapping file names, [token, log, type] per line."""
    fh.write("{\n")
    fh.write(f' "filter": {json.dumps(filter_name)},\n')
    fh.write(f' "scenario_mapping": {json.dumps(mapping_name)},\n')
    fh.write(f' "count": {len(rows)},\n')
    fh.write(' "scenarios": [\n')
    fh.write(",\n".join("  " + json.dumps(r) for r in rows))
    fh.write("\n ]\n}\n")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, required=True, help="folder of log .db files")
    ap.add_argument("--maps", type=Path, required=True, help="maps root (nuplan-maps-v1.0.json)")
    ap.add_argument("--out", type=Path, required=True, help="output folder for <filter>.json")
    ap.add_argument("--splitter", type=Path, help="devkit splitter YAML for ${splitter.log_splits.*}")
    ap.add_argument("--scenario-mapping", type=Path, help="devkit scenario-mapping YAML")
    ap.add_argument("--suffix", default="", help="appended to each output file stem")
    ap.add_argument("filters", type=Path, nargs="+")
    a = ap.parse_args()

    import nuplan.database.maps_db.gpkg_mapsdb as gpkg_mapsdb

    gpkg_mapsdb.MAP_LOCATIONS = present_locations(a.maps)

    from nuplan.planning.scenario_builder.nuplan_db.nuplan_scenario_builder import NuPlanScenarioBuilder
    from nuplan.planning.scenario_builder.nuplan_db.nuplan_scenario_utils import ScenarioMapping
    from nuplan.planning.utils.multithreading.worker_sequential import Sequential

    mapping = None
    if a.scenario_mapping is not None:
        m = yaml.safe_load(a.scenario_mapping.read_text())
        mapping = ScenarioMapping(
            {k: tuple(v) for k, v in (m.get("scenario_map") or {}).items()},
            m.get("subsample_ratio_override"),
        )
    splitter = yaml.safe_load(a.splitter.read_text()) if a.splitter else None
    builder = NuPlanScenarioBuilder(
        data_root=str(a.data),
        map_root=str(a.maps),
        sensor_root=str(a.data),
        db_files=None,
        map_version="nuplan-maps-v1.0",
        max_workers=1,
        verbose=False,
        scenario_mapping=mapping,
    )
    a.out.mkdir(parents=True, exist_ok=True)
    for fpath in a.filters:
        scenario_filter = load_filter(fpath, splitter)
        scenarios = builder.get_scenarios(scenario_filter, Sequential())
        rows = sorted([s.token, s.log_name, s.scenario_type] for s in scenarios)
        out = a.out / f"{fpath.stem}{a.suffix}.json"
        tmp = out.with_suffix(".json.tmp")
        with open(tmp, "w") as fh:
            write_doc(fh, fpath.name, a.scenario_mapping.name if a.scenario_mapping else None, rows)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, out)
        print(f"{fpath.name}: {len(rows)} scenarios -> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
