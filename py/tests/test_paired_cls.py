"""scripts/paired-cls.py (the paired closed-loop comparison of two planners) on hand-made CSVs
whose differences, counts and bootstrap intervals are known by hand."""

import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "paired-cls.py"
HEADER = "log_name,token,scenario_type,iterations,cls\n"


def write(path, rows):
    path.write_text(HEADER + "".join(f"{log},{tok},t,150,{cls}\n" for log, tok, cls in rows))
    return str(path)


def run(*args):
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args], capture_output=True, text=True, check=False
    )


def test_counts_and_a_constant_difference(tmp_path):
    a = write(tmp_path / "a.csv", [("l1", "s1", 0.5), ("l1", "s2", 0.0), ("l2", "s1", 0.25)])
    # B is A + 0.25 on every shared scenario, and has one more that A lacks.
    b = write(
        tmp_path / "b.csv",
        [("l1", "s1", 0.75), ("l1", "s2", 0.25), ("l2", "s1", 0.5), ("l3", "s9", 1.0)],
    )
    r = run(a, b, "--resamples", "200")
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "scenarios 3 (unmatched, left out: 1)" in out
    assert "A 0.2500  B 0.5000  B - A +0.2500" in out
    assert "B better 3, worse 0, equal 0" in out
    # Every resample of a constant difference has that mean.
    assert "[+0.2500, +0.2500]" in out


def test_two_sets_join_and_the_interval_brackets_the_mean(tmp_path):
    # Set 1: B wins one scenario by 1; set 2: B loses one by 1 and ties one.
    a1 = write(tmp_path / "a1.csv", [("l1", "s1", 0.0)])
    a2 = write(tmp_path / "a2.csv", [("l2", "s1", 1.0), ("l2", "s2", 1.0)])
    b1 = write(tmp_path / "b1.csv", [("l1", "s1", 1.0)])
    b2 = write(tmp_path / "b2.csv", [("l2", "s1", 0.0), ("l2", "s2", 1.0)])
    r = run(f"{a1},{a2}", f"{b1},{b2}", "--resamples", "2000")
    assert r.returncode == 0, r.stderr
    assert "B - A +0.0000" in r.stdout
    assert "B better 1, worse 1, equal 1" in r.stdout
    line = next(x for x in r.stdout.splitlines() if x.startswith("bootstrap"))
    lo, hi = (float(v) for v in line.split("[")[1].split("]")[0].split(","))
    # Resampled means of {+1, -1, 0} over 3 draws lie in [-1, 1] and the 95 % interval
    # brackets 0 with both ends at least a third away (P(mean >= 1/3) = 10/27 > 2.5 %, and so below).
    assert -1.0 <= lo <= -1 / 3 and 1 / 3 <= hi <= 1.0


def test_a_scenario_listed_twice_is_an_error_naming_the_file(tmp_path):
    a = write(tmp_path / "a.csv", [("l1", "s1", 0.5), ("l1", "s1", 0.0)])
    b = write(tmp_path / "b.csv", [("l1", "s1", 0.5)])
    r = run(a, b)
    assert r.returncode != 0
    assert "a.csv" in r.stderr and "appears twice" in r.stderr


def test_no_shared_scenario_is_an_error(tmp_path):
    a = write(tmp_path / "a.csv", [("l1", "s1", 0.5)])
    b = write(tmp_path / "b.csv", [("l2", "s1", 0.5)])
    r = run(a, b)
    assert r.returncode != 0 and "share no scenario" in r.stderr
