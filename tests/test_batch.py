"""`sts-studio batch`: every rise of every recording, with reasons for what is not a rise."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest


@pytest.mark.slow
def test_batch_runs_each_rise_and_refuses_what_is_not_a_rise(real_data, tmp_path):
    folder = tmp_path / "recs"
    folder.mkdir()
    for name in ("vaila_sts_rise.c3d", "labval_static.trc"):
        (folder / name).symlink_to(real_data / name)
    proc = subprocess.run([sys.executable, "-m", "studio", "batch", str(folder), "--models",
                           "identified,markers", "--jobs", "1", "--no-progress", "--json"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    doc = json.loads(proc.stdout.strip().splitlines()[-1])
    rows = doc["rises"]
    static = [r for r in rows if r["clip"].endswith("labval_static.trc")]
    assert len(static) == 1 and "no sit-to-stand" in static[0]["error"]
    vaila = {r["mass_model"]: r for r in rows if r["clip"].endswith("vaila_sts_rise.c3d")}
    assert set(vaila) == {"identified", "markers"}
    assert vaila["identified"]["feasible"] is True and vaila["identified"]["stood_up"] is True
    assert vaila["identified"]["outcome"] == "Stood up"  # the simulation's outcome in words
    # The rise's notes reach every arm's row: the crop starts at seat-off, so a lead-in was added.
    assert all("lead-in" in r["notes"] for r in vaila.values()), [r["notes"] for r in vaila.values()]
    assert static[0]["outcome"] is None
    assert vaila["markers"]["feasible"] is None
    # The arms share the identified arm's timing.
    assert vaila["markers"]["time_scale"] == vaila["identified"]["time_scale"]
    assert doc["summary"]["identified"] == {"stood": 1, "total": 1, "feasible": 1}
    assert "labval_static.trc" in proc.stderr  # the table names the refused file
    assert doc["pd_warning"] is None and "joint PD, every rise" not in proc.stderr


def test_batch_names_a_delay_the_joint_pd_cannot_take_once(real_data, tmp_path):
    """The G1 with a 5 ms delay: the delay check's warning, the robot's and the settings' alone,
    is said once for the batch (here one recording, a static trial refused as no rise)."""
    folder = tmp_path / "recs"
    folder.mkdir()
    (folder / "labval_static.trc").symlink_to(real_data / "labval_static.trc")
    proc = subprocess.run([sys.executable, "-m", "studio", "batch", str(folder), "--robot", "g1",
                           "--delay-ms", "5", "--jobs", "1", "--no-progress", "--json"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    doc = json.loads(proc.stdout.strip().splitlines()[-1])
    assert doc["pd_warning"].startswith("the joint PD is unstable with a 5 ms delay")
    assert "ankle_roll_joint" in doc["pd_warning"]
    assert proc.stderr.count("joint PD, every rise: the joint PD is unstable with a 5 ms delay") == 1


def test_batch_refuses_an_unknown_model(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "studio", "batch", str(tmp_path), "--models", "nope"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "unknown model" in proc.stderr


def test_batch_seeds_every_run_of_its_noise_sweep():
    """--seed is one value for the whole sweep: every combination of the swept settings carries it,
    and a seed the settings' rule refuses is an input error naming the flag."""
    from solvers.errors import InputError
    from studio.cli import build_parser
    from studio.commands.batch import sim_grid

    parser = build_parser()
    args = parser.parse_args(["batch", "x.c3d", "--noise", "0,1", "--delay-ms", "0,5", "--seed", "42"])
    grid = sim_grid(args)
    assert len(grid) == 4 and all(g["seed"] == 42 for g in grid)
    assert sorted((g["delay_ms"], g["noise"]) for g in grid) == [(0.0, 0.0), (0.0, 1.0), (5.0, 0.0), (5.0, 1.0)]
    with pytest.raises(InputError, match="--seed"):
        sim_grid(parser.parse_args(["batch", "x.c3d", "--seed", "-1"]))
