"""`delaycomp simulate`, `experiment` and `demo`: outputs and exit status 2 on bad input."""

import json

import pytest

from delaycomp.cli import main
from delaycomp.readers import read_run


def test_simulate_writes_readable_recordings(tmp_path, capsys):
    pytest.importorskip("jsbsim")
    out = tmp_path / "runs"
    rc = main(["simulate", "--aircraft", "737", "--task", "roll-tracking", "--runs", "2", "--seed", "5",
               "--duration", "3", "--jobs", "1", "-o", str(out), "--json"])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    files = [r["file"] for r in doc["runs"]]
    assert [r["seed"] for r in doc["runs"]] == [5, 6] and len(files) == 2
    run = read_run(files[0], format="delaycomp-csv")
    assert run.n == 180 and run.ddy is not None and run.u is not None
    assert run.meta["task"] == "roll-tracking" and run.meta["seed"] == 5
    assert (out / "reference_model.json").is_file()


def test_experiment_on_the_linear_model(tmp_path, capsys):
    rc = main(["experiment", "--aircraft", "eq-2.11", "--pilot", "report", "--delays", "0,100",
               "--compensators", "none,mcfarland", "--seeds", "1", "--jobs", "1", "-o", str(tmp_path), "--json"])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    rows = {(r["compensator"], r["delay_ms"]): r for r in doc["summary"]}
    assert set(rows) == {("none", 0.0), ("none", 100.0), ("mcfarland", 0.0), ("mcfarland", 100.0)}
    assert rows[("none", 100.0)]["rmse_deg"] > rows[("none", 0.0)]["rmse_deg"]
    assert (tmp_path / "experiment.html").read_text().startswith("<!doctype html>")
    assert (tmp_path / "experiment.csv").is_file()


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--runs", "0"],
        ["simulate", "--aircraft", "concorde-x"],
        ["simulate", "--remnant", "-1"],
        ["simulate", "--duration", "0"],
        ["simulate", "--compensator", "magic"],
        ["simulate", "--task", "loop-the-loop"],
        ["experiment", "--delays", "0,x"],
        ["experiment", "--delays", "-100"],
        ["experiment", "--compensators", "none,foo"],
        ["experiment", "--band", "0.4,0.1"],
        ["experiment", "--seeds", "a"],
        ["demo", "--runs", "0"],
        ["demo", "--seeds", ""],
    ],
)
def test_bad_input_exits_2(argv, capsys):
    try:
        rc = main(argv)
    except SystemExit as e:  # argparse's own errors (choices, types)
        rc = e.code
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err and ("error" in err[-1])


def test_recordings_folder_can_be_moved(tmp_path):
    # The reference model is named relative to the recordings, so a moved folder still
    # evaluates with its own plant.
    import shutil

    from delaycomp.evaluate import evaluate
    from delaycomp.readers import read_run

    src, dst = tmp_path / "a", tmp_path / "b"
    rc = main(["simulate", "--aircraft", "eq-2.11", "--pilot", "report", "--task", "roll-tracking", "--runs", "1",
               "--seed", "3", "--duration", "20", "--jobs", "1", "-o", str(src)])
    assert rc == 0
    shutil.move(str(src), str(dst))
    files = sorted(dst.glob("*.csv"))
    runs = [read_run(f, format="delaycomp-csv") for f in files]
    ev = evaluate(runs, predictors=["state-space"], delays_frames=[6], jobs=1, progress=False)
    assert len(ev.to_pandas()) == 1
