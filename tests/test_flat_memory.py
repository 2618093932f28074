"""A sweep's client holds no run: run sources (delaycomp.runsource) are loaded by the
tasks in the workers, on the process pool and on Dask, with the same records as the
runs themselves; the clients of the Dask backend keep short message logs (each kept
message holds its task's arguments); the CLI's streamed mode hands the workers paths."""

import gc
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from delaycomp import recordstore
from delaycomp.evaluate import evaluate
from delaycomp.runs import Run, write_run
from delaycomp.runsource import RunFile, is_source, load_run
from plant_runs import plant_run

T = 1 / 60
distributed = pytest.importorskip("distributed", reason="the Dask backend needs distributed: pip install 'delaycomp[dask]'")


def _synthetic(seed, seconds=3.0):
    return plant_run(seed, seconds, n_sines=4, name="tiny", reference_model=None)


@dataclass(frozen=True)
class _Tiny:
    """A run source that leaves a marker naming the process that loaded it."""

    seed: int
    marks: str

    @property
    def name(self):
        return f"tiny{self.seed}"

    def load(self):
        (Path(self.marks) / f"{self.seed}-{os.getpid()}").touch()
        return _synthetic(self.seed)


N_RUNS = 24
PREDS = ("none", "mcfarland")


def _runs_alive():
    gc.collect()
    return sum(isinstance(o, Run) for o in gc.get_objects())


@pytest.mark.parametrize("kind", ["pool", "dask"])
def test_the_workers_load_the_runs_and_the_client_holds_none(kind, client, tmp_path, monkeypatch):
    marks = tmp_path / "marks"
    marks.mkdir()
    sources = [_Tiny(s, str(marks)) for s in range(N_RUNS)]
    seen = []
    write = recordstore.write_part

    def counting_write(directory, index, records):
        seen.append(_runs_alive())  # as each run's records arrive in the client
        return write(directory, index, records)

    monkeypatch.setattr(recordstore, "write_part", counting_write)
    before = _runs_alive()
    kw = dict(jobs=2) if kind == "pool" else dict(cluster=client)
    ev = evaluate(sources, PREDS, delays_frames=(3,), progress=False, records_parquet=tmp_path / "r",
                  keep_records=False, **kw)
    assert len(seen) == N_RUNS and max(seen) == before  # no Run made in the client at any point
    loaded = sorted(p.name for p in marks.iterdir())
    assert len(loaded) == N_RUNS and {int(p.split("-")[0]) for p in loaded} == set(range(N_RUNS))
    assert os.getpid() not in {int(p.split("-")[1]) for p in loaded}  # every run loaded in a worker
    assert ev.records == () and ev.config["runs"] == [s.name for s in sources]
    assert ev.config["delays_frames"] == [[3]] * N_RUNS
    df = recordstore.read_records(tmp_path / "r")
    assert len(df) == N_RUNS * len(PREDS) and list(df.run[:2]) == ["tiny0", "tiny0"]


def test_sources_give_the_records_of_the_runs(tmp_path):
    sources = [_Tiny(s, str(tmp_path)) for s in range(3)]
    runs = [_synthetic(s) for s in range(3)]
    a = evaluate(runs, PREDS, delays_ms=(50, 100), jobs=1, progress=False)
    b = evaluate(sources, PREDS, delays_ms=(50, 100), jobs=2, progress=False)
    assert len(a.records) == len(b.records) == 3 * 2 * len(PREDS)
    fit = ("fit_floor", "fit_r2", "gain_error_fit", "effective_prediction_ms")
    for x, y in zip(a.records, b.records):
        for k in x:
            if k in fit:
                assert y[k] == pytest.approx(x[k], rel=1e-4, nan_ok=True)
            elif isinstance(x[k], float):
                assert np.float64(x[k]).tobytes() == np.float64(y[k]).tobytes(), k
            else:
                assert x[k] == y[k], k
    assert a.config["delays_frames"] == b.config["delays_frames"] == [[3, 6]] * 3
    assert b.records[0]["delay_ms_requested"] == 50.0


def test_run_file_reads_where_the_task_runs(tmp_path, monkeypatch):
    r = _synthetic(7)
    write_run(r, tmp_path / "tiny7.csv")
    monkeypatch.chdir(tmp_path)
    src = RunFile.probe("tiny7.csv", format="delaycomp-csv")
    assert is_source(src) and not is_source(r)
    assert (src.name, src.n, src.frame_s, src.cwd) == ("tiny7", r.n, T, str(tmp_path))
    assert src.duration_s == pytest.approx(r.duration_s)
    monkeypatch.chdir(tmp_path.parent)  # a worker in another directory still finds the file
    back = load_run(src)
    assert np.array_equal(back.y, r.y) and back.meta["source"] == "tiny7.csv"
    write_run(_synthetic(7, seconds=2.0), tmp_path / "tiny7.csv")
    from delaycomp.errors import DataError

    with pytest.raises(DataError, match="tiny7.csv: changed since it was first read"):
        src.load()


def test_the_dask_clients_keep_short_message_logs(client):
    from delaycomp import backends as B

    c, to_close = B._client(B.ClusterSpec("address", address=client.scheduler.address))
    try:
        # the default (1000) would keep the arguments of the last 1000 batches sent, runs included
        assert c.scheduler_comm.recent_message_log.maxlen == B.MESSAGE_LOG_LENGTH == 100
    finally:
        for x in to_close:
            x.close()


def test_cli_streamed_evaluate_hands_the_workers_paths(tmp_path, monkeypatch):
    from delaycomp.cli import main

    files = []
    for s in range(3):
        write_run(_synthetic(s, 6.0), tmp_path / f"tiny{s}.csv")
        files.append(str(tmp_path / f"tiny{s}.csv"))
    got = {}
    import delaycomp.evaluate as E

    orig = E.evaluate

    def spy(runs, *a, **kw):
        got["runs"] = list(runs)
        return orig(got["runs"], *a, **kw)

    monkeypatch.setattr(E, "evaluate", spy)  # the CLI imports evaluate when it runs: it calls the spy
    rc = main(["evaluate", *files, "--format", "delaycomp-csv", "--delays-frames", "3", "--predictors",
               "none,mcfarland", "--jobs", "2", "--records-parquet", str(tmp_path / "r"), "--no-progress"])
    assert rc == 0
    assert [type(r) for r in got["runs"]] == [RunFile] * 3 and [r.path for r in got["runs"]] == files
    assert len(recordstore.read_records(tmp_path / "r")) == 3 * 2
