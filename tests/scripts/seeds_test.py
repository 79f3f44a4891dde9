"""scripts/seeds on fr1/desk: two modes, two seeds. Its summary must be the statistics of the ATE the
runs wrote to their own run.json, and a failing run must give exit code 1."""
import json
import math
import os
import shutil
import statistics
import subprocess
import sys

script, recon, session, work = sys.argv[1:5]
shutil.rmtree(work, ignore_errors=True)
out = os.path.join(work, "seeds.json")
os.makedirs(work)
p = subprocess.run([sys.executable, script, session, "--modes", "3d,combined", "--seeds", "3,5", "--work", work,
                    "--out", out, "--recon", recon], capture_output=True, text=True)
assert p.returncode == 0, p.stderr
report = json.load(open(out))
assert report["seeds"] == [3, 5], report["seeds"]
name = os.path.basename(os.path.normpath(session))
for mode in ("3d", "combined"):
    entry = report["modes"][mode]
    ate = []
    for seed in (3, 5):
        run = json.load(open(os.path.join(work, "runs", f"{name}_{mode}_seed{seed}", "run.json")))
        assert run["config"]["registration"]["mode"] == mode
        assert run["config"]["registration"]["seed"] == seed
        ate.append(run["metrics"]["ate_m"]["rmse"])
    assert entry["values"]["optimised"] == ate, (entry["values"], ate)
    assert math.isclose(entry["optimised"]["median"], statistics.median(ate)), entry
    assert all(0 < a < 0.1 for a in ate), ate  # desk's 9 frames register to millimetres
    assert f"| {mode} | {statistics.median(ate):.4f} |" in p.stdout, p.stdout
comb = report["modes"]["combined"]
assert 0 <= comb["p_two_sided"] <= 1
assert math.isclose(comb["mean_difference_m"],
                    statistics.mean(comb["values"]["optimised"]) - statistics.mean(report["modes"]["3d"]["values"]["optimised"]))
# A bad option fails the run, and the script says so with exit code 1.
bad = subprocess.run([sys.executable, script, session, "--modes", "3d", "--seeds", "0", "--work", work, "--out", out,
                      "--recon", recon, "--set", "registration.no_such_key=1"], capture_output=True, text=True)
assert bad.returncode == 1, (bad.returncode, bad.stderr)
assert "no_such_key" in bad.stderr, bad.stderr
print("ok")
