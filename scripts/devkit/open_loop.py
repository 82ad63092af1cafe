#!/usr/bin/env python3
"""Reference open-loop (OLS) runs with the official nuplan-devkit, for carp's parity tests.

Runs the devkit's `open_loop_boxes` experiment as its config composes it (step time controller,
`TracksObservation`, `LogPlaybackController`: the ego replays the log) with a planner on the same
scenarios as `closed_loop.py`, scores the history with the devkit's `simulation_open_loop_boxes`
metric set and the `open_loop_boxes_weighted_average` aggregator's per-scenario score, and writes
what carp needs to score the same plans: the planner's trajectory (rear-axle states) at every frame
the metrics sample (every 1 s) and the expert centre poses the metrics compare against.

This file is carp's own code: it imports the devkit (PYTHONPATH=/tmp/devkit) and
`closed_loop.py` next to it, and calls them; no devkit code is copied.

  PYTHONPATH=/tmp/devkit /tmp/devkit-venv/bin/python scripts/devkit/open_loop.py \
      --synth /tmp/sim-synth/us-nv-las-vegas-strip --synth ... --per-location 8 \
      --planners cv,expert,idm --out OUT.json.gz

Output (gzip JSON): {"devkit_commit", "scenarios": [{"token", "log_name", "location",
"scenario_type", "iterations", "runs": {"ols/<planner>": {"metrics": {name: score}, "stats":
{name: {stat: value}}, "score", "seconds", "sampled": [iteration, ...], "plans": [[[t_us, x, y,
heading, vx], ...] per sampled iteration], "expert_centre": [[t_us, x, y, heading], ...]}}}]}.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Dict, List

sys.path.insert(0, str(Path(__file__).resolve().parent))

import closed_loop as cl  # noqa: E402
from nuplan.planning.simulation.controller.log_playback import LogPlaybackController  # noqa: E402
from nuplan.planning.simulation.observation.tracks_observation import TracksObservation  # noqa: E402
from nuplan.planning.simulation.simulation import Simulation  # noqa: E402
from nuplan.planning.simulation.simulation_setup import SimulationSetup  # noqa: E402
from nuplan.planning.simulation.simulation_time_controller.step_simulation_time_controller import (  # noqa: E402
    StepSimulationTimeController,
)

cl.MODES["ols"] = ("simulation_open_loop_boxes", "open_loop_boxes_weighted_average")


def simulate_open_loop(scenario: Any, planner_name: str) -> Any:
    setup = SimulationSetup(
        time_controller=StepSimulationTimeController(scenario),
        observations=TracksObservation(scenario=scenario),
        ego_controller=LogPlaybackController(scenario),
        scenario=scenario,
    )
    planner = cl.make_planner(planner_name, scenario)
    sim = Simulation(setup, callback=None, simulation_history_buffer_duration=2.0)
    planner.initialize(sim.initialize())
    while sim.is_simulation_running():
        sim.propagate(planner.compute_trajectory(sim.get_planner_input()))
    return sim.history


def plan_rows(traj: Any) -> List[List[float]]:
    rows = []
    for s in traj.get_sampled_trajectory():
        r = s.rear_axle
        rows.append(
            [int(s.time_point.time_us), cl._r(r.x), cl._r(r.y), cl._r(r.heading), cl._r(s.dynamic_car_state.rear_axle_velocity_2d.x)]
        )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--synth", action="append", required=True, help="a `carp synth --out` folder (repeat)")
    ap.add_argument("--per-location", type=int, default=8)
    ap.add_argument("--planners", default="cv,expert,idm")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
    result: Dict[str, Any] = {"devkit_commit": cl.DEVKIT_COMMIT, "scenarios": []}
    for root, loc, s in cl.all_scenarios([Path(p) for p in a.synth], a.per_location):
        sc = cl.make_scenario(root, loc, s)
        entry = {
            "token": s["token"],
            "log_name": s["log_name"],
            "location": loc,
            "scenario_type": s["scenario_type"],
            "iterations": sc.get_number_of_iterations(),
            "runs": {},
        }
        for p in a.planners.split(","):
            t0 = time.perf_counter()
            try:
                hist = simulate_open_loop(sc, p)
            except Exception as e:  # the devkit's IDMPlanner fails on some generated scenes
                entry["runs"][f"ols/{p}"] = {"error": f"{type(e).__name__}: {e}"}
                print(f"{loc} {s['token'][:8]} ols/{p}: devkit failed: {e}", flush=True)
                continue
            t1 = time.perf_counter()
            sco = cl.score_history(hist, sc, "ols", tmp)
            t2 = time.perf_counter()
            sco["sim_seconds"] = round(t1 - t0, 3)
            sco["metric_seconds"] = round(t2 - t1, 3)
            # The frames the open-loop metrics sample: every (1 / database_interval) iterations.
            step = int(round(1.0 / sc.database_interval))
            sampled = list(range(0, len(hist.data), step))
            sco["sampled"] = sampled
            sco["plans"] = [plan_rows(hist.data[i].trajectory) for i in sampled]
            # The expert states the metrics compare with: every step-th iteration, then 8 s at 1 Hz
            # beyond the last sampled frame (as PlannerExpertAverageL2ErrorStatistics builds them).
            expert = list(sc.get_expert_ego_trajectory())[0::step] + list(
                sc.get_ego_future_trajectory(sampled[-1], 8, 8)
            )
            sco["expert_centre"] = [
                [int(e.time_point.time_us), cl._r(e.center.x), cl._r(e.center.y), cl._r(e.center.heading)]
                for e in expert
            ]
            entry["runs"][f"ols/{p}"] = sco
            print(
                f"{loc} {s['scenario_type']:28s} {s['token'][:8]} ols/{p:6s} score {sco['score']:.4f} "
                f"devkit {t2 - t0:.2f} s",
                flush=True,
            )
        result["scenarios"].append(entry)
        cl.write_json(Path(a.out), result)  # after every scenario, so a cut-short run keeps its part
    cl.write_json(Path(a.out), result)


if __name__ == "__main__":
    main()
