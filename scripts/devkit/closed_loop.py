#!/usr/bin/env python3
"""Reference closed-loop runs with the official nuplan-devkit, for carp's parity tests.

Runs the devkit's own simulation (step time controller, TracksObservation or IDMAgents, the
two-stage LQR + kinematic bicycle controller with the closed-loop simulation config's
parameters, LogFuturePlanner / IDMPlanner / a constant-velocity planner written here) on
scenarios of `carp synth` datasets, scores the rollouts with the devkit's CLS metric set and the
weighted-average aggregator's per-scenario score, and scores given rollouts (ego states written
by carp) with the same metric classes.

This file is carp's own code: it imports the devkit (PYTHONPATH=/tmp/devkit) and calls it; no
devkit code is copied. Run with the devkit venv:

  PYTHONPATH=/tmp/devkit /tmp/devkit-venv/bin/python scripts/devkit/closed_loop.py simulate \
      --synth /tmp/synth-lv --synth /tmp/synth-bos --synth /tmp/synth-pgh --out OUT.json
  PYTHONPATH=/tmp/devkit ... closed_loop.py score --synth ... --rollouts carp.json --out OUT.json

Output JSON (gzip when the name ends in .gz): {"devkit_commit", "scenarios": [{"token",
"log_name", "location", "scenario_type", "iterations", "initial_time_us", "runs": {"<mode>/<planner>":
{"metrics": {name: score}, "stats": {name: {stat: value}}, "score", "seconds", "ego": [[t_us, x,
y, heading, vx, vy, ax, ay, steer, yaw_rate, yaw_accel, steer_rate], ...]}}}]}. Ego states are the
rear-axle states the devkit's history holds (iterations 0..N-2; the devkit never records the last).
"""

from __future__ import annotations

import argparse
import gzip
import importlib
import json
import math
import os
import sqlite3
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

import numpy as np
import yaml

DEVKIT = Path(os.environ.get("DEVKIT_ROOT", "/tmp/devkit"))
CFG = DEVKIT / "nuplan/planning/script/config"
DEVKIT_COMMIT = "e9241677997dd86bfc0bcd44817ab04fe631405b"

import nuplan.database.maps_db.gpkg_mapsdb as gpkg_mapsdb  # noqa: E402
from nuplan.common.actor_state.ego_state import EgoState  # noqa: E402
from nuplan.common.actor_state.state_representation import StateSE2, StateVector2D, TimePoint  # noqa: E402
from nuplan.common.actor_state.vehicle_parameters import get_pacifica_parameters  # noqa: E402
from nuplan.planning.scenario_builder.nuplan_db.nuplan_scenario import NuPlanScenario  # noqa: E402
from nuplan.planning.scenario_builder.nuplan_db.nuplan_scenario_utils import ScenarioExtractionInfo  # noqa: E402
from nuplan.planning.simulation.controller.motion_model.kinematic_bicycle import KinematicBicycleModel  # noqa: E402
from nuplan.planning.simulation.controller.tracker.lqr import LQRTracker  # noqa: E402
from nuplan.planning.simulation.controller.two_stage_controller import TwoStageController  # noqa: E402
from nuplan.planning.simulation.history.simulation_history import SimulationHistory, SimulationHistorySample  # noqa: E402
from nuplan.planning.simulation.observation.idm_agents import IDMAgents  # noqa: E402
from nuplan.planning.simulation.observation.observation_type import DetectionsTracks  # noqa: E402
from nuplan.planning.simulation.observation.tracks_observation import TracksObservation  # noqa: E402
from nuplan.planning.simulation.planner.abstract_planner import AbstractPlanner  # noqa: E402
from nuplan.planning.simulation.planner.idm_planner import IDMPlanner  # noqa: E402
from nuplan.planning.simulation.planner.log_future_planner import LogFuturePlanner  # noqa: E402
from nuplan.planning.simulation.simulation import Simulation  # noqa: E402
from nuplan.planning.simulation.simulation_setup import SimulationSetup  # noqa: E402
from nuplan.planning.simulation.simulation_time_controller.simulation_iteration import SimulationIteration  # noqa: E402
from nuplan.planning.simulation.simulation_time_controller.step_simulation_time_controller import (  # noqa: E402
    StepSimulationTimeController,
)
from nuplan.planning.simulation.trajectory.interpolated_trajectory import InterpolatedTrajectory  # noqa: E402
from nuplan.planning.metrics.aggregator.weighted_average_metric_aggregator import (  # noqa: E402
    WeightedAverageMetricAggregator,
)

MAP_VERSION = "nuplan-maps-v1.0"
VEHICLE = get_pacifica_parameters()

# Scenario types picked first (carp synth's tags), in this order, round-robin per location.
PREFERRED_TYPES = [
    "changing_lane",
    "starting_left_turn",
    "stopping_with_lead",
    "stationary_in_traffic",
    "starting_right_turn",
    "following_lane_with_lead",
    "stationary",
    "changing_lane_with_lead",
    "accelerating_at_traffic_light",
    "traversing_intersection",
]


# ----------------------------------------------------------------------------------- configs


def _numeric(v: Any) -> Any:
    """PyYAML reads `1e-4` (no dot) as a string where OmegaConf reads a float: coerce it."""
    if isinstance(v, str):
        try:
            return float(v)
        except ValueError:
            return v
    if isinstance(v, list):
        return [_numeric(x) for x in v]
    return v


def read_yaml(rel: str) -> Dict[str, Any]:
    """A devkit hydra config file as plain YAML (no interpolation), numeric strings coerced."""
    with open(CFG / rel) as f:
        d = yaml.safe_load(f)
    return d


def target_kwargs(d: Dict[str, Any]) -> Tuple[str, Dict[str, Any]]:
    """(_target_, constructor kwargs) of one instantiable config entry."""
    kw = {k: _numeric(v) for k, v in d.items() if k not in ("_target_", "_convert_", "required_metrics")}
    return d["_target_"], kw


def locate(target: str) -> Any:
    mod, name = target.rsplit(".", 1)
    return getattr(importlib.import_module(mod), name)


def build_metrics(metric_set: str) -> List[Any]:
    """The metric objects of a simulation_metric set (e.g. simulation_closed_loop_nonreactive_agents),
    low level first, then high level with their required metrics wired in, as the devkit's
    metric builder does."""
    base = f"common/simulation_metric/{metric_set}.yaml"
    top = read_yaml(base)
    low: List[str] = []
    high: List[str] = []
    for entry in top["defaults"]:
        if isinstance(entry, dict) and "low_level" in entry:
            low = entry["low_level"]
        if isinstance(entry, dict) and "high_level" in entry:
            high = entry["high_level"]
    built: Dict[str, Any] = {}
    out = []
    for name in low:
        d = read_yaml(f"common/simulation_metric/low_level/{name}.yaml")[name]
        t, kw = target_kwargs(d)
        built[name] = locate(t)(**kw)
        out.append(built[name])
    for name in high:
        d = read_yaml(f"common/simulation_metric/high_level/{name}.yaml")[name]
        t, kw = target_kwargs(d)
        for param, dep in (d.get("required_metrics") or {}).items():
            kw[param] = built[dep]
        built[name] = locate(t)(**kw)
        out.append(built[name])
    return out


def build_aggregator(name: str, tmp: Path) -> WeightedAverageMetricAggregator:
    d = read_yaml(f"simulation/metric_aggregator/{name}.yaml")[name]
    return WeightedAverageMetricAggregator(
        name=d["name"],
        metric_weights=d["metric_weights"],
        file_name="unused",
        aggregator_save_path=tmp,
        multiple_metrics=d["multiple_metrics"],
        challenge_name=d.get("challenge_name"),
    )


MODES = {
    # mode: (metric set, aggregator config)
    "nr": ("simulation_closed_loop_nonreactive_agents", "closed_loop_nonreactive_agents_weighted_average"),
    "r": ("simulation_closed_loop_reactive_agents", "closed_loop_reactive_agents_weighted_average"),
}


# ----------------------------------------------------------------------------------- scenarios


def synth_location(root: Path) -> str:
    with open(root / "maps" / f"{MAP_VERSION}.json") as f:
        d = json.load(f)
    locs = [k for k in d if isinstance(d[k], dict)] if isinstance(d, dict) else []
    # Fallback: the folder under maps/ that holds a map version.
    dirs = [p.name for p in (root / "maps").iterdir() if p.is_dir()]
    for loc in locs + dirs:
        if (root / "maps" / loc).is_dir():
            return loc
    raise SystemExit(f"{root}/maps: no location folder")


def tagged_rows(db: Path) -> List[Tuple[str, str, int, int, int]]:
    """(token hex, type, timestamp, first lidar ts, last lidar ts) of every scenario_tag of a log."""
    con = sqlite3.connect(str(db))
    lo, hi = con.execute("SELECT MIN(timestamp), MAX(timestamp) FROM lidar_pc").fetchone()
    rows = con.execute(
        "SELECT hex(l.token), t.type, l.timestamp FROM scenario_tag t JOIN lidar_pc l ON l.token = t.lidar_pc_token "
        "ORDER BY l.timestamp"
    ).fetchall()
    con.close()
    return [(tok.lower(), ty, ts, lo, hi) for tok, ty, ts in rows]


def pick_scenarios(root: Path, per_location: int) -> List[Dict[str, Any]]:
    """Up to `per_location` scenarios of one synth folder: preferred types round-robin, whole 15 s
    window inside the log, 15 s apart within a log (as the challenge filter)."""
    by_type: Dict[str, List[Dict[str, Any]]] = {}
    for db in sorted((root / "data").glob("*.db")):
        for tok, ty, ts, lo, hi in tagged_rows(db):
            # The window (tag - 3 s .. tag + 12 s), the 2 s history buffer before it and the
            # expert's 8 s future after its last iteration must lie inside the log.
            if ts - 5_500_000 < lo or ts + 20_500_000 > hi:
                continue
            by_type.setdefault(ty, []).append(
                {"token": tok, "scenario_type": ty, "timestamp_us": ts, "db": str(db), "log_name": db.stem}
            )
    picked: List[Dict[str, Any]] = []

    def far(c: Dict[str, Any]) -> bool:
        return all(
            p["log_name"] != c["log_name"] or abs(p["timestamp_us"] - c["timestamp_us"]) >= 15_000_000 for p in picked
        )

    k = 0
    while len(picked) < per_location and k < 50:
        added = False
        for ty in PREFERRED_TYPES:
            cands = [c for c in by_type.get(ty, []) if far(c)]
            if cands and len(picked) < per_location:
                picked.append(cands[min(k, len(cands) - 1) if False else 0])
                added = True
        if not added:
            break
        k += 1
    return picked


def make_scenario(root: Path, location: str, s: Dict[str, Any]) -> NuPlanScenario:
    # Known quirk: GPKGMapsDB opens a layer of every MAP_LOCATIONS entry; narrow it to this root's.
    gpkg_mapsdb.MAP_LOCATIONS = {location}
    return NuPlanScenario(
        data_root=str(root / "data"),
        log_file_load_path=s["db"],
        initial_lidar_token=s["token"],
        initial_lidar_timestamp=s["timestamp_us"],
        scenario_type=s["scenario_type"],
        map_root=str(root / "maps"),
        map_version=MAP_VERSION,
        map_name=location,
        # nuplan_challenge scenario mapping: 15 s from 3 s before the tag, 20 Hz -> 10 Hz.
        scenario_extraction_info=ScenarioExtractionInfo(
            scenario_name=s["scenario_type"], scenario_duration=15.0, extraction_offset=-3.0, subsample_ratio=0.5
        ),
        ego_vehicle_parameters=VEHICLE,
    )


# ----------------------------------------------------------------------------------- planners


class ConstantVelocityPlanner(AbstractPlanner):
    """carp's constant-velocity baseline as a devkit planner: 16 poses over 8 s straight along the
    current heading at the current rear-axle longitudinal speed, zero acceleration."""

    def __init__(self, num_poses: int = 16, horizon_s: float = 8.0) -> None:
        self._n = num_poses
        self._dt = horizon_s / num_poses

    def initialize(self, initialization: Any) -> None:
        pass

    def name(self) -> str:
        return "ConstantVelocityPlanner"

    def observation_type(self) -> Any:
        return DetectionsTracks

    def compute_planner_trajectory(self, current_input: Any) -> InterpolatedTrajectory:
        ego = current_input.history.current_state[0]
        v = ego.dynamic_car_state.rear_axle_velocity_2d.x
        p = ego.rear_axle
        states = [ego]
        for i in range(1, self._n + 1):
            t = i * self._dt
            states.append(
                EgoState.build_from_rear_axle(
                    rear_axle_pose=StateSE2(p.x + v * t * math.cos(p.heading), p.y + v * t * math.sin(p.heading), p.heading),
                    rear_axle_velocity_2d=StateVector2D(v, 0.0),
                    rear_axle_acceleration_2d=StateVector2D(0.0, 0.0),
                    tire_steering_angle=0.0,
                    time_point=ego.time_point + TimePoint(int(t * 1e6)),
                    vehicle_parameters=VEHICLE,
                )
            )
        return InterpolatedTrajectory(states)


def make_planner(name: str, scenario: NuPlanScenario) -> AbstractPlanner:
    if name == "expert":
        d = read_yaml("simulation/planner/log_future_planner.yaml")["log_future_planner"]
        _, kw = target_kwargs(d)
        return LogFuturePlanner(scenario=scenario, **kw)
    if name == "idm":
        d = read_yaml("simulation/planner/idm_planner.yaml")["idm_planner"]
        _, kw = target_kwargs(d)
        return IDMPlanner(**kw)
    if name == "cv":
        return ConstantVelocityPlanner()
    raise SystemExit(f"unknown planner {name}")


def make_observation(mode: str, scenario: NuPlanScenario) -> Any:
    if mode == "nr":
        return TracksObservation(scenario=scenario)
    d = read_yaml("simulation/observation/idm_agents_observation.yaml")
    _, kw = target_kwargs(d)
    return IDMAgents(scenario=scenario, **kw)


def make_controller(scenario: NuPlanScenario) -> TwoStageController:
    d = read_yaml("simulation/ego_controller/tracker/lqr_tracker.yaml")
    _, kw = target_kwargs(d)
    kw = {k: (np.array(v, dtype=np.float64) if isinstance(v, list) else v) for k, v in kw.items()}
    tracker = LQRTracker(vehicle=VEHICLE, **kw)
    # kinematic_bicycle_model.yaml sets only `vehicle`; the rest are the class defaults.
    return TwoStageController(scenario, tracker, KinematicBicycleModel(VEHICLE))


# ----------------------------------------------------------------------------------- runs


def ego_row(s: EgoState) -> List[float]:
    d = s.dynamic_car_state
    r = s.rear_axle
    return [
        int(s.time_point.time_us),
        r.x,
        r.y,
        r.heading,
        d.rear_axle_velocity_2d.x,
        d.rear_axle_velocity_2d.y,
        d.rear_axle_acceleration_2d.x,
        d.rear_axle_acceleration_2d.y,
        s.tire_steering_angle,
        d.angular_velocity,
        d.angular_acceleration,
        d.tire_steering_rate,
    ]


def agent_rows(sample: Any, radius: float = 60.0) -> List[List[Any]]:
    """The tracked objects of a history sample within `radius` of the ego centre:
    [track_token, type, x, y, heading, length, width, vx, vy] (box centre)."""
    c = sample.ego_state.center
    out = []
    for o in sample.observation.tracked_objects.tracked_objects:
        b = o.box.center
        if math.hypot(b.x - c.x, b.y - c.y) > radius:
            continue
        v = getattr(o, "velocity", None)
        out.append(
            [
                o.track_token,
                o.tracked_object_type.fullname,
                _r(b.x),
                _r(b.y),
                _r(b.heading),
                _r(o.box.length),
                _r(o.box.width),
                _r(v.x) if v is not None else 0.0,
                _r(v.y) if v is not None else 0.0,
            ]
        )
    return out


def row_to_ego(row: List[float]) -> EgoState:
    t, x, y, h, vx, vy, ax, ay, st, yr, ya, sr = row
    return EgoState.build_from_rear_axle(
        rear_axle_pose=StateSE2(x, y, h),
        rear_axle_velocity_2d=StateVector2D(vx, vy),
        rear_axle_acceleration_2d=StateVector2D(ax, ay),
        tire_steering_angle=st,
        time_point=TimePoint(int(t)),
        vehicle_parameters=VEHICLE,
        is_in_auto_mode=True,
        angular_vel=yr,
        angular_accel=ya,
        tire_steering_rate=sr,
    )


def simulate(scenario: NuPlanScenario, planner_name: str, mode: str) -> SimulationHistory:
    setup = SimulationSetup(
        time_controller=StepSimulationTimeController(scenario),
        observations=make_observation(mode, scenario),
        ego_controller=make_controller(scenario),
        scenario=scenario,
    )
    planner = make_planner(planner_name, scenario)
    sim = Simulation(setup, callback=None, simulation_history_buffer_duration=2.0)
    planner.initialize(sim.initialize())
    while sim.is_simulation_running():
        traj = planner.compute_trajectory(sim.get_planner_input())
        sim.propagate(traj)
    return sim.history


def history_from_rows(scenario: NuPlanScenario, rows: List[List[float]]) -> SimulationHistory:
    """A devkit history of a given ego run with the log's tracks (non-reactive) at each iteration."""
    hist = SimulationHistory(scenario.map_api, scenario.get_mission_goal())
    states = [row_to_ego(r) for r in rows]
    n = min(len(states), scenario.get_number_of_iterations() - 1)
    for i in range(n):
        nxt = states[i + 1] if i + 1 < len(states) else states[i]
        traj = InterpolatedTrajectory([states[i], nxt] if nxt.time_us > states[i].time_us else [states[i], states[i]])
        obs = DetectionsTracks(scenario.get_tracked_objects_at_iteration(i).tracked_objects)
        tl = list(scenario.get_traffic_light_status_at_iteration(i))
        it = SimulationIteration(states[i].time_point, i)
        hist.add_sample(SimulationHistorySample(it, states[i], traj, obs, tl))
    return hist


def _clean(v: Any) -> Any:
    if v is None:
        return None
    if isinstance(v, (bool, np.bool_)):
        return float(bool(v))
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else (1e9 if f > 0 else -1e9)


def score_history(hist: SimulationHistory, scenario: NuPlanScenario, mode: str, tmp: Path) -> Dict[str, Any]:
    metric_set, agg_name = MODES[mode]
    metrics = build_metrics(metric_set)
    scores: Dict[str, Any] = {}
    stats: Dict[str, Dict[str, Any]] = {}
    for m in metrics:
        res = m.compute(hist, scenario=scenario)
        scores[m.name] = _clean(res[0].metric_score) if res else None
        stats[m.name] = {s.name: _clean(s.value) for s in (res[0].statistics if res else [])}
    agg = build_aggregator(agg_name, tmp)
    cols = {"s": dict(scores)}
    agg._compute_scenario_score(cols)  # the aggregator's own per-scenario formula
    return {"metrics": scores, "stats": stats, "score": cols["s"]["score"]}


def _r(x: float) -> float:
    return round(float(x), 6)


def _rows_out(rows: List[List[float]]) -> List[List[float]]:
    return [[int(r[0])] + [_r(v) for v in r[1:]] for r in rows]


def load_json(p: Path) -> Any:
    op = gzip.open if str(p).endswith(".gz") else open
    with op(p, "rt") as f:
        return json.load(f)


def write_json(p: Path, d: Any) -> None:
    tmp = p.with_name(p.name + ".tmp")
    op = gzip.open if str(p).endswith(".gz") else open
    with op(tmp, "wt") as f:
        json.dump(d, f, separators=(",", ":"))
    os.replace(tmp, p)


def all_scenarios(synth: List[Path], per_location: int) -> List[Tuple[Path, str, Dict[str, Any]]]:
    """The picked scenarios of every synth folder, interleaved across locations."""
    per = []
    for root in synth:
        loc = synth_location(root)
        per.append([(root, loc, s) for s in pick_scenarios(root, per_location)])
    out = []
    for k in range(max((len(p) for p in per), default=0)):
        out.extend(p[k] for p in per if k < len(p))
    return out


def cmd_simulate(a: argparse.Namespace) -> None:
    tmp = Path(tempfile.mkdtemp())
    result = {"devkit_commit": DEVKIT_COMMIT, "scenarios": []}
    planners = a.planners.split(",")
    modes = a.modes.split(",")
    for root, loc, s in all_scenarios([Path(p) for p in a.synth], a.per_location)[a.skip :]:
        sc = make_scenario(root, loc, s)
        n = sc.get_number_of_iterations()
        entry = {
            "token": s["token"],
            "log_name": s["log_name"],
            "location": loc,
            "scenario_type": s["scenario_type"],
            "tag_timestamp_us": s["timestamp_us"],
            "iterations": n,
            "initial_time_us": int(sc.get_time_point(0).time_us),
            "expert": _rows_out([ego_row(sc.get_ego_state_at_iteration(i)) for i in range(n)]),
            "runs": {},
        }
        for mode in modes:
            for p in planners:
                t0 = time.perf_counter()
                try:
                    hist = simulate(sc, p, mode)
                except Exception as e:  # the devkit fails on some generated scenes (e.g. IDMAgents paths)
                    entry["runs"][f"{mode}/{p}"] = {"error": f"{type(e).__name__}: {e}"}
                    print(f"{loc} {s['token'][:8]} {mode}/{p}: devkit failed: {e}", flush=True)
                    continue
                t1 = time.perf_counter()
                sco = score_history(hist, sc, mode, tmp)
                t2 = time.perf_counter()
                sco["sim_seconds"] = round(t1 - t0, 3)
                sco["metric_seconds"] = round(t2 - t1, 3)
                sco["ego"] = _rows_out([ego_row(x.ego_state) for x in hist.data])
                if mode == "r":
                    # The agents the metrics saw (IDMAgents' vehicles + the log's open-loop types).
                    sco["agents"] = [agent_rows(x) for x in hist.data]
                entry["runs"][f"{mode}/{p}"] = sco
                print(
                    f"{loc} {s['scenario_type']:28s} {s['token'][:8]} {mode}/{p:6s} score {sco['score']:.4f} "
                    f"devkit {t2 - t0:.2f} s",
                    flush=True,
                )
        result["scenarios"].append(entry)
        write_json(Path(a.out), result)  # after every scenario, so a cut-short run keeps its part
    write_json(Path(a.out), result)
    secs = [
        r["sim_seconds"] + r["metric_seconds"]
        for e in result["scenarios"]
        for r in e["runs"].values()
        if "sim_seconds" in r
    ]
    print(f"devkit: {len(secs)} runs, {sum(secs) / max(len(secs), 1):.2f} s per scenario run (sim + metrics)")


def cmd_score(a: argparse.Namespace) -> None:
    """Scores rollouts given as {"scenarios": [{"token", "runs": {"nr/<planner>": {"ego": rows}}}]}."""
    tmp = Path(tempfile.mkdtemp())
    given = load_json(Path(a.rollouts))
    index = {s["token"]: (root, loc, s) for root, loc, s in all_scenarios([Path(p) for p in a.synth], a.per_location)}
    out = {"devkit_commit": DEVKIT_COMMIT, "scenarios": []}
    for g in given["scenarios"]:
        if g["token"] not in index:
            print(f"{g['token']}: not among the picked scenarios", file=sys.stderr)
            continue
        root, loc, s = index[g["token"]]
        sc = make_scenario(root, loc, s)
        entry = {"token": g["token"], "log_name": s["log_name"], "scenario_type": s["scenario_type"], "runs": {}}
        for key, run in g["runs"].items():
            mode = key.split("/")[0]
            if mode != "nr":
                continue  # reactive agents depend on the run; only non-reactive runs are re-scored
            hist = history_from_rows(sc, run["ego"])
            sco = score_history(hist, sc, mode, tmp)
            sco["ego"] = _rows_out(run["ego"])
            entry["runs"][key] = sco
            print(f"{g['token'][:8]} {key:10s} devkit score of the given run {sco['score']:.4f}", flush=True)
        out["scenarios"].append(entry)
        write_json(Path(a.out), out)  # after every scenario, so a cut-short run keeps its part


def cmd_merge(a: argparse.Namespace) -> None:
    """Merges `simulate` outputs of the same scenarios run with different planners/modes
    (e.g. one process per planner); keeps the scenarios present in every input."""
    parts = [load_json(Path(p)) for p in a.inputs]
    out = {"devkit_commit": DEVKIT_COMMIT, "scenarios": []}
    common = set.intersection(*[{s["token"] for s in p["scenarios"]} for p in parts])
    for s in parts[0]["scenarios"]:
        if s["token"] not in common:
            continue
        m = dict(s)
        m["runs"] = {}
        for p in parts:
            m["runs"].update(next(x for x in p["scenarios"] if x["token"] == s["token"])["runs"])
        out["scenarios"].append(m)
    write_json(Path(a.out), out)
    print(f"merged {len(out['scenarios'])} scenarios")


def cmd_compare(a: argparse.Namespace) -> None:
    """Table of devkit vs carp simulations: per scenario and planner the devkit's score, carp's
    score (carp's own metrics on carp's rollout) and the largest rear-axle position gap."""
    dk = {s["token"]: s for s in load_json(Path(a.devkit))["scenarios"]}
    cp = load_json(Path(a.carp))["scenarios"]
    print("| scenario | planner | devkit score | carp score | max gap [m] |")
    print("|---|---|---|---|---|")
    for c in cp:
        d = dk.get(c["token"])
        if d is None:
            continue
        for key, run in sorted(c["runs"].items()):
            dr = d["runs"].get(key, {})
            if "ego" not in dr:
                print(f"| {d['scenario_type']} {c['token'][:8]} | {key} | devkit failed | {run['carp_score']:.3f} | |")
                continue
            gap = max(math.hypot(x[1] - y[1], x[2] - y[2]) for x, y in zip(dr["ego"], run["ego"]))
            print(
                f"| {d['location'][3:]} {d['scenario_type']} {c['token'][:8]} | {key} | {dr['score']:.3f} | "
                f"{run['carp_score']:.3f} | {gap:.2f} |"
            )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in ("simulate", "score"):
        p = sub.add_parser(name)
        p.add_argument("--synth", action="append", required=True, help="a `carp synth --out` folder (repeat)")
        p.add_argument("--per-location", type=int, default=8)
        p.add_argument("--out", required=True)
        if name == "simulate":
            p.add_argument("--planners", default="expert,idm,cv")
            p.add_argument("--modes", default="nr,r")
            p.add_argument("--skip", type=int, default=0, help="skip the first K picked scenarios (resume)")
        else:
            p.add_argument("--rollouts", required=True)
    c = sub.add_parser("compare")
    c.add_argument("--devkit", required=True)
    c.add_argument("--carp", required=True)
    m = sub.add_parser("merge")
    m.add_argument("--out", required=True)
    m.add_argument("inputs", nargs="+")
    a = ap.parse_args()
    {"simulate": cmd_simulate, "score": cmd_score, "merge": cmd_merge, "compare": cmd_compare}[a.cmd](a)


if __name__ == "__main__":
    main()
