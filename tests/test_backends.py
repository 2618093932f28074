"""Execution backends (delaycomp.backends): serial, process pool and Dask give the
same results bit for bit; failed tasks are retried once, then reported by name;
records streamed to Parquet (delaycomp.recordstore) are the records."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from delaycomp import backends as B
from delaycomp import predictors as P
from delaycomp.errors import DataError, DesignError
from delaycomp.evaluate import RECORD_KEYS, evaluate
from delaycomp.runs import Run, write_run
from plant_runs import plant_run

T = 1 / 60

distributed = pytest.importorskip("distributed", reason="the Dask backend needs distributed: pip install 'delaycomp[dask]'")


def _synthetic(seed, seconds=10.0):
    return plant_run(seed, seconds)


def _same(a, b):
    """Equal bit for bit (NaN equal to NaN of the same bits)."""
    if isinstance(a, float) or isinstance(b, float):
        return type(a) is type(b) and (np.float64(a).tobytes() == np.float64(b).tobytes())
    return type(a) is type(b) and a == b


def _assert_records_identical(ra, rb):
    """Every field of every record the same bit for bit (the smooth-fit fields included:
    delaycomp.smoothfit's fit does not depend on the process or thread it runs in)."""
    assert len(ra) == len(rb) > 0
    for x, y in zip(ra, rb):
        assert set(x) == set(y)
        for k in x:
            assert _same(x[k], y[k]), (k, x[k], y[k], x["run"], x["predictor"], x["delay_frames"])


# --- task functions (module level: pickled to the workers) -------------------------------
def _square(x):
    return x * x


def _flaky(marker_dir, i):
    """Fails on its first attempt (a marker file tells the retry), then returns i."""
    m = Path(marker_dir) / f"attempt-{i}"
    n = len(list(Path(marker_dir).glob(f"attempt-{i}*")))
    (m.parent / f"attempt-{i}-{n}").touch()
    if n == 0:
        raise OSError(f"transient failure of task {i}")
    return i


def _broken(marker_dir, i):
    (Path(marker_dir) / f"broken-{i}-{len(list(Path(marker_dir).glob(f'broken-{i}-*')))}").touch()
    if i == 2:
        raise ZeroDivisionError("always fails")
    return i


def _bad_input(marker_dir, i):
    (Path(marker_dir) / f"bad-{i}-{len(list(Path(marker_dir).glob(f'bad-{i}-*')))}").touch()
    if i == 1:
        raise DataError("syn1.csv: run too short")
    return i


def _dies(i):
    if i == 1:
        os._exit(3)
    return i


def _blas_threads():
    from threadpoolctl import threadpool_info

    return sorted({p["num_threads"] for p in threadpool_info() if p.get("user_api") == "blas"})


def _mark_init():
    os.environ["DELAYCOMP_TEST_INIT"] = "1"


def _init_seen(_):
    return os.environ.get("DELAYCOMP_TEST_INIT")


# --- parsing -------------------------------------------------------------------------------
def test_parse_cluster():
    assert B.parse_cluster(None, 3) == B.ClusterSpec("pool", jobs=3)
    assert B.parse_cluster("local:4").workers == 4
    assert B.parse_cluster("tcp://10.0.0.5:8786").address == "tcp://10.0.0.5:8786"
    assert B.describe(None, 1) == "serial" and B.describe(None, 2) == "process pool (2)"
    assert B.describe("local:2") == "dask local:2"
    for bad in ("local:0", "local:x", "local:", "10.0.0.5:8786", "http://h:1", "tcp://", 3):
        with pytest.raises(DesignError, match="cluster"):
            B.parse_cluster(bad)
    with pytest.raises(DesignError, match="jobs"):
        B.parse_cluster(None, 0)
    assert B.runs_here(None, 1, 5) and B.runs_here(None, 4, 1) and not B.runs_here(None, 2, 2)
    assert not B.runs_here("local:1", 1, 5)


# --- run_tasks on every backend --------------------------------------------------------------
BACKENDS = ("serial", "pool", "dask")


def _kw(kind, client):
    return {"serial": dict(jobs=1), "pool": dict(jobs=2), "dask": dict(cluster=client)}[kind]


@pytest.mark.parametrize("kind", BACKENDS)
def test_every_task_once_in_any_order(kind, client):
    with B.run_tasks(_square, [(i,) for i in range(23)], **_kw(kind, client), window=3) as tasks:
        got = dict(tasks)
    assert got == {i: i * i for i in range(23)}


@pytest.mark.parametrize("kind", BACKENDS)
def test_a_failed_task_is_retried_once(kind, client, tmp_path):
    with B.run_tasks(_flaky, [(str(tmp_path), i) for i in range(4)], **_kw(kind, client)) as tasks:
        got = dict(tasks)
    assert got == {i: i for i in range(4)}
    # each task ran exactly twice: the failure and its retry
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"attempt-{i}-{n}" for i in range(4) for n in (0, 1))


@pytest.mark.parametrize("kind", BACKENDS)
def test_a_task_that_fails_twice_is_reported_by_name(kind, client, tmp_path):
    names = [f"run-{i}.csv" for i in range(4)]
    with pytest.raises(B.TaskFailed, match=r"task 'run-2\.csv' failed after 2 attempts: ZeroDivisionError: always") as e:
        with B.run_tasks(_broken, [(str(tmp_path), i) for i in range(4)], names, **_kw(kind, client)) as tasks:
            list(tasks)
    assert e.value.name == "run-2.csv" and isinstance(e.value.cause, ZeroDivisionError) and e.value.attempts == 2
    assert len(list(tmp_path.glob("broken-2-*"))) == 2


@pytest.mark.parametrize("kind", BACKENDS)
def test_an_input_error_is_raised_as_it_is_without_retry(kind, client, tmp_path):
    with pytest.raises(DataError, match="syn1.csv: run too short"):
        with B.run_tasks(_bad_input, [(str(tmp_path), i) for i in range(3)], **_kw(kind, client)) as tasks:
            list(tasks)
    assert len(list(tmp_path.glob("bad-1-*"))) == 1


def test_a_dead_pool_worker_is_reported():
    with pytest.raises(B.TaskFailed, match="failed after 1 attempt: RuntimeError: a worker process died"):
        with B.run_tasks(_dies, [(i,) for i in range(3)], [f"r{i}" for i in range(3)], jobs=2) as tasks:
            list(tasks)


def test_dask_workers_are_initialized(client):
    with B.run_tasks(_init_seen, [(i,) for i in range(6)], cluster=client, initializer=_mark_init) as tasks:
        assert {r for _, r in tasks} == {"1"}
    # the distributed nanny starts workers with one BLAS thread, as the pool's initializer sets
    with B.run_tasks(_blas_threads, [()] * 2, cluster=client) as tasks:
        assert all(r in ([], [1]) for _, r in tasks)


def test_unreachable_scheduler_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(B, "CONNECT_TIMEOUT_S", 1.0)
    with pytest.raises(DesignError, match="cannot reach the scheduler"):
        with B.run_tasks(_square, [(1,), (2,)], cluster="tcp://127.0.0.1:9"):
            pass


def test_task_failed_pickles():
    import pickle

    e = pickle.loads(pickle.dumps(B.TaskFailed("r1", ValueError("x"), 2)))
    assert str(e) == "task 'r1' failed after 2 attempts: ValueError: x" and e.name == "r1"


# --- evaluate, tune, experiment: the same bit for bit ----------------------------------------
@pytest.fixture(scope="module")
def runs():
    return [_synthetic(s) for s in range(3)]


@pytest.fixture(scope="module")
def preds(runs):
    return [p for p in P.names() if P.available(p, T, 6, runs[0])[0]]


@pytest.fixture(scope="module")
def serial_eval(runs, preds):
    return evaluate(runs, preds, delays_frames=(3, 12), jobs=1, progress=False)


@pytest.fixture(scope="module")
def dask_eval(runs, preds, client, tmp_path_factory):
    d = tmp_path_factory.mktemp("parquet") / "recs"
    return evaluate(runs, preds, delays_frames=(3, 12), cluster=client, progress=False, records_parquet=d), d


def test_evaluate_identical_on_serial_pool_and_dask(runs, preds, serial_eval, dask_eval):
    assert len(preds) >= 12
    pool = evaluate(runs, preds, delays_frames=(3, 12), jobs=2, progress=False)
    _assert_records_identical(serial_eval.records, pool.records)
    _assert_records_identical(serial_eval.records, dask_eval[0].records)
    assert len(serial_eval.records) == 3 * 2 * len(preds)
    assert dask_eval[0].config["records_parquet"] == str(dask_eval[1])


def test_records_parquet_holds_the_records(dask_eval):
    from delaycomp import recordstore

    ev, d = dask_eval
    assert [p.name for p in recordstore.part_files(d)] == [f"part-{i:06d}.parquet" for i in range(3)]
    df = recordstore.read_records(d)
    assert list(df.columns) == list(RECORD_KEYS)
    back = df.to_dict(orient="records")
    for r in back:
        r["delay_ms_requested"] = None if r["delay_ms_requested"] != r["delay_ms_requested"] else r["delay_ms_requested"]
        for k in ("delay_frames", "warmup_frames", "n_samples", "spike_count", "spike_events"):
            r[k] = int(r[k])
        r["causal"] = bool(r["causal"])
    want = [{k: (float(v) if isinstance(v, (float, np.floating)) else v) for k, v in r.items()} for r in ev.records]
    # the round trip through Parquet is exact, every field
    _assert_records_identical(want, back)
    # the tables from the dataset, moments combined part by part, against pandas on all records
    s_mem = ev.summary()
    s_disk, unavailable, poor = recordstore.scan(d, predictors=ev.predictors, batch_files=2)
    assert list(s_disk.columns) == list(s_mem.columns)
    assert list(s_disk.predictor) == list(s_mem.predictor) and list(s_disk.runs) == list(s_mem.runs)
    for c in s_mem.columns[2:]:
        np.testing.assert_allclose(s_disk[c].to_numpy(float), s_mem[c].to_numpy(float), rtol=1e-12, atol=1e-12,
                                   err_msg=c)
    assert unavailable == ev.unavailable() and poor == ev.poor_fits()


def test_records_not_kept(runs, tmp_path):
    from delaycomp import recordstore

    ev = evaluate(runs[:2], ["none", "mcfarland"], delays_frames=(3,), jobs=2, progress=False,
                  records_parquet=tmp_path / "r", keep_records=False)
    assert ev.records == () and ev.config["records_parquet"] == str(tmp_path / "r")
    df = recordstore.read_records(tmp_path / "r")
    assert list(df.run) == ["syn0", "syn0", "syn1", "syn1"] and list(df.predictor) == ["none", "mcfarland"] * 2
    with pytest.raises(DesignError, match="already holds part"):
        evaluate(runs[:1], ["none"], delays_frames=(3,), jobs=1, progress=False, records_parquet=tmp_path / "r")
    with pytest.raises(DesignError, match="needs records_parquet"):
        evaluate(runs[:1], ["none"], delays_frames=(3,), jobs=1, progress=False, keep_records=False)


def test_evaluate_input_error_keeps_its_type_on_dask(client):
    short = Run(np.arange(80) * T, np.sin(np.arange(80) * T), np.cos(np.arange(80) * T), frame_s=T, name="short")
    with pytest.raises(DataError, match="too short"):
        evaluate([_synthetic(0), short], ["none"], delays_frames=(3,), cluster=client, progress=False)


def test_tune_identical_on_dask(runs, client):
    from delaycomp.tune import tune_delays

    kw = dict(quick=True, identify=False)
    a = tune_delays({"y": runs[:2]}, (50, 100), jobs=1, **kw)
    b = tune_delays({"y": runs[:2]}, (50, 100), cluster=client, **kw)
    assert [r.to_dict() for r in a] == [r.to_dict() for r in b]
    assert a[0].axes[0].scores[0].gain_error_normalized == b[0].axes[0].scores[0].gain_error_normalized


def test_experiment_identical_on_dask(client):
    from delaycomp.sim.experiment import SimSetup, prepare, run_experiment

    prep = prepare(SimSetup(aircraft="eq-2.11", pilot="report", remnant_ratio=0.1))
    kw = dict(delays_ms=(0, 200), compensators=("none", "mcfarland"), seeds=(1, 2), prepared=prep)
    a = run_experiment(prep.setup, "roll-tracking", jobs=1, **kw)
    b = run_experiment(prep.setup, "roll-tracking", cluster=client, **kw)
    assert a.table.equals(b.table)
    assert a.loop_response.keys() == b.loop_response.keys()
    for k in a.loop_response:
        assert np.array_equal(a.loop_response[k]["L"], b.loop_response[k]["L"])


# --- the command line ------------------------------------------------------------------------
def _cli(*args):
    return subprocess.run([sys.executable, "-m", "delaycomp", *args], capture_output=True, text=True, timeout=600)


def test_cli_evaluate_on_a_scheduler_streams_parquet(runs, client, tmp_path):
    files = []
    for r in runs[:2]:
        p = tmp_path / f"{r.name}.csv"
        write_run(r, p)
        files.append(str(p))
    out = tmp_path / "recs"
    p = _cli("evaluate", *files, "--format", "delaycomp-csv", "--delay-frames", "3,6", "--predictors",
             "none,extrapolator,mcfarland", "--cluster", client.scheduler.address, "--records-parquet", str(out))
    assert p.returncode == 0, p.stderr
    assert f"wrote the records to {out}" in p.stderr
    assert "Gain error index" in p.stdout
    from delaycomp import recordstore

    df = recordstore.read_records(out)
    assert len(df) == 2 * 2 * 3 and set(df.run) == {"syn0", "syn1"}


def test_cli_bad_cluster_is_a_usage_error(tmp_path):
    p = _cli("evaluate", "x.csv", "--cluster", "localhost:8786")
    assert p.returncode == 2 and "--cluster" in p.stderr and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    import argparse

    from delaycomp.cli._cluster import cluster_arg
    from delaycomp.cli._common import UsageError

    with pytest.raises(UsageError, match="--cluster: .*local:N"):
        cluster_arg(argparse.Namespace(cluster="local:0"))
    assert cluster_arg(argparse.Namespace(cluster="local:2")) == "local:2"
    assert cluster_arg(argparse.Namespace(cluster=None)) is None


def test_cli_task_failed_exits_1_with_one_line(capsys):
    import argparse

    from delaycomp.cli._common import run_handler

    def fail(args):
        raise B.TaskFailed("syn3.csv", MemoryError("out of memory"), 2)

    assert run_handler(None, argparse.Namespace(func=fail, command="evaluate")) == 1
    err = capsys.readouterr().err
    assert err == "delaycomp evaluate: error: task 'syn3.csv' failed after 2 attempts: MemoryError: out of memory\n"
