"""Writes configs/filters/{val14,reduced_val14,test14_random,test14_hard}.yaml from their public
sources (token and type lists are data). Usage, with git mirrors of both repositories:
    python3 scripts/devkit/make_split_filters.py TUPLAN_GARAGE.git PLANTF.git OUT_DIR
"""
import subprocess, yaml, sys
def show(repo, commit, path):
    return subprocess.check_output(["git","--git-dir",repo,"show",f"{commit}:{path}"]).decode()
TG, PT, OUT = sys.argv[1], sys.argv[2], sys.argv[3]
def commit(repo):
    return subprocess.check_output(["git","--git-dir",repo,"rev-parse","HEAD"]).decode().strip()
srcs = [
 ("val14.yaml", "Val14 (PDM, Dauner et al. 2023, \"Parting with Misconceptions about Learning-based Vehicle Motion Planning\")", TG, "tuplan_garage/planning/script/config/common/scenario_filter/val14_split.yaml"),
 ("reduced_val14.yaml", "reduced Val14 (PDM / tuplan_garage)", TG, "tuplan_garage/planning/script/config/common/scenario_filter/reduced_val14_split.yaml"),
 ("test14_random.yaml", "Test14-random (PlanTF, Cheng et al. 2023, \"Rethinking Imitation-based Planner for Autonomous Driving\")", PT, "config/scenario_filter/test14-random.yaml"),
 ("test14_hard.yaml", "Test14-hard (PlanTF, Cheng et al. 2023)", PT, "config/scenario_filter/test14-hard.yaml"),
]
KEYS=["scenario_types","scenario_tokens","log_names","map_names","num_scenarios_per_type","limit_total_scenarios","timestamp_threshold_s","ego_displacement_minimum_m","ego_start_speed_threshold","ego_stop_speed_threshold","speed_noise_tolerance","expand_scenarios","remove_invalid_goals","shuffle"]
for out, title, repo, path in srcs:
    c = commit(repo)
    # find the last commit touching the file
    last = subprocess.check_output(["git","--git-dir",repo,"log","-1","--format=%H","--",path]).decode().strip() or c
    text = show(repo, c, path)
    raw_lines = text.splitlines()
    d = yaml.safe_load(text)
    gh = "autonomousvision/tuplan_garage" if repo == TG else "jchengai/planTF"
    lines = [f"# {title}.",
             f"# Source: https://github.com/{gh}/blob/{last}/{path}",
             f"# (data: token and type lists as published there, keys in the nuplan-devkit ScenarioFilter format).",
            ]
    if any("${splitter" in str(v) for v in d.values()):
        lines.append("# log_names is a Hydra interpolation: pass the devkit's splitter file, e.g.")
        lines.append("#   carp ingest --filter configs/filters/" + out + " --splitter $NUPLAN_DEVKIT/nuplan/planning/script/config/common/splitter/nuplan.yaml ...")
    if out.startswith("test14"):
        lines.append("# Test14 runs on the nuPlan test split (PlanTF uses the devkit's nuplan_challenge builder,")
        lines.append("# data_root nuplan-v1.1/test): carp ingest --data $NUPLAN_DATA_ROOT/nuplan-v1.1/test --filter configs/filters/" + out + " ...")
    if out == "test14_random.yaml":
        lines.append("# The source publishes no token list for Test14-random: the split is this type list,")
        lines.append("# 20 per type (equal-step), 15 s apart, over the test logs.")
    lines += ["_target_: nuplan.planning.scenario_builder.scenario_filter.ScenarioFilter", "_convert_: 'all'", ""]
    for k in KEYS:
        v = d.get(k)
        if isinstance(v, list):
            if len(v) == 0:
                lines.append(f"{k}: null"); continue
            lines.append(f"{k}:")
            for item in v:
                lines.append(f"  - '{item}'" if k=="scenario_tokens" else f"  - {item}")
        elif isinstance(v, bool):
            lines.append(f"{k}: {'true' if v else 'false'}")
        elif v is None:
            lines.append(f"{k}: null")
        else:
            lines.append(f"{k}: {v}")
    n_tok = len(d.get("scenario_tokens") or [])
    print(out, last, "tokens", n_tok, "types", len(d.get("scenario_types") or []), {k: d.get(k) for k in KEYS if not isinstance(d.get(k), list)})
    open(f"{OUT}/{out}","w").write("\n".join(lines)+"\n")
