"""Batch solving on Dask (atnet.batch) against `atnet solve` run file by file: a local cluster of
two workers, a bad file among good ones, input order, files written as --out writes them, a
worker lost mid-run, and the shell entry point."""
import os
import shutil
import subprocess
import sys

import pytest

distributed = pytest.importorskip("distributed")

from atnet import batch  # noqa: E402
from conftest import CLI, DATA, cli_json  # noqa: E402


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=":0")
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    """Four small logs (simulated by the CLI, different seeds) and the bundled one."""
    d = tmp_path_factory.mktemp("logs")
    paths = []
    for seed in (1, 2, 3, 4):
        p = str(d / ("sim%d.g2o" % seed))
        subprocess.run([CLI, "simulate", "--poses", "300", "--seed", str(seed), "--out", p],
                       check=True, capture_output=True)
        paths.append(p)
    return paths + [os.path.join(DATA, "manhattan400.g2o")]


def test_results_in_input_order_equal_atnet_solve(client, logs, tmp_path):
    bad = tmp_path / "bad.g2o"
    bad.write_text("EDGE_SE2 0 1 1 0\n")
    files = [logs[0], str(bad), *logs[1:]]
    results = batch.solve_many(files, client=client, init="chordal")
    assert [r["file"] for r in results] == files
    assert "error" in results[1] and "bad.g2o:1" in results[1]["error"]
    for f, r in zip(files, results):
        if f == str(bad):
            continue
        ref = cli_json("solve", f, "--init", "chordal")
        for key in ("frames", "ats", "iterations", "converged", "stop_reason", "warnings"):
            assert r[key] == ref[key], (f, key)
        assert abs(r["chi2_final"] - ref["chi2_final"]) <= 1e-9 * ref["chi2_final"]
        assert set(ref) <= set(r)


def test_out_writes_what_atnet_solve_out_writes(client, logs, tmp_path):
    out, ref_out = tmp_path / "out", tmp_path / "ref"
    results = batch.solve_many(logs[:2], out=str(out), client=client)
    assert all("error" not in r for r in results)
    subprocess.run([CLI, "solve", *logs[:2], "--out", str(ref_out)], check=True,
                   capture_output=True)
    for f in logs[:2]:
        name = os.path.basename(f)
        assert (out / name).read_text() == (ref_out / name).read_text()
        assert (out / (name + ".json")).is_file()
    # Existing outputs are kept unless force: each file reports it and none is replaced.
    again = batch.solve_many(logs[:1], out=str(out), client=client)
    assert "force" in again[0]["error"]
    forced = batch.solve_many(logs[:1], out=str(out), client=client, force=True)
    assert "error" not in forced[0]


def test_a_worker_lost_mid_run_has_its_files_retried(logs, tmp_path):
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=":0")
    c = distributed.Client(cluster)
    try:
        files = logs * 3
        pids = list(c.run(os.getpid).values())
        futures = [c.submit(batch._solve_one, f, None, False, False, False, {}, pure=False,
                            key="lost-%d" % k) for k, f in enumerate(files)]
        os.kill(pids[0], 9)  # one worker dies with its tasks; the nanny starts another
        results = c.gather(futures)
    finally:
        c.close()
        cluster.close()
    ref = {f: cli_json("solve", f)["chi2_final"] for f in logs}
    assert len(results) == len(files)
    for f, r in zip(files, results):
        assert "error" not in r, r
        assert abs(r["chi2_final"] - ref[f]) <= 1e-9 * ref[f]


def test_bad_options_fail_before_anything_runs(client, logs):
    with pytest.raises(ValueError, match="init must be"):
        batch.solve_many(logs, client=client, init="sideways")
    with pytest.raises(TypeError, match="unknown option"):
        batch.solve_many(logs, client=client, colour="red")
    assert batch.solve_many([], client=client) == []


def test_the_shell_entry_point_on_a_running_scheduler(client, logs, tmp_path):
    address = client.scheduler.address  # a tcp:// scheduler with two workers
    out = tmp_path / "solved"
    run = subprocess.run([sys.executable, "-m", "atnet.batch", *logs[:3], "--scheduler", address,
                          "--out", str(out), "--json"], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    import json
    rows = json.loads(run.stdout)
    assert [r["file"] for r in rows] == logs[:3]
    for f, r in zip(logs[:3], rows):
        assert abs(r["chi2_final"] - cli_json("solve", f)["chi2_final"]) <= 1e-9 * r["chi2_final"]
        assert (out / os.path.basename(f)).is_file()
    unreachable = subprocess.run([sys.executable, "-m", "atnet.batch", logs[0], "--scheduler",
                                  "tcp://127.0.0.1:9", "--connect-timeout", "2"], capture_output=True, text=True,
                                 timeout=120)
    assert unreachable.returncode == 2 and "scheduler" in unreachable.stderr


def test_the_shell_entry_point(logs, tmp_path):
    env = dict(os.environ)
    py = [sys.executable, "-m", "atnet.batch"]
    ok = subprocess.run(py + logs[:2] + ["--json", "--init", "chordal"], capture_output=True,
                        text=True, env=env)
    assert ok.returncode == 0, ok.stderr
    import json
    rows = json.loads(ok.stdout)
    assert [r["file"] for r in rows] == logs[:2]
    missing = str(tmp_path / "missing.g2o")
    bad = subprocess.run(py + [logs[0], missing], capture_output=True, text=True, env=env)
    assert bad.returncode == 1 and "missing.g2o" in bad.stderr
    assert bad.stdout.startswith(logs[0] + ":")
    usage = subprocess.run(py + [logs[0], "--init", "sideways"], capture_output=True, text=True,
                           env=env)
    assert usage.returncode == 2 and "init must be" in usage.stderr
    assert shutil.which(CLI) or os.path.isfile(CLI)


def test_a_plain_script_without_a_main_guard_gets_its_answers(logs, tmp_path):
    """The local cluster of a script that calls solve_many at its top level (no
    `if __name__ == "__main__":`): nothing re-imports the script, the answers come back (as
    `atnet solve` gives them), and the script runs once."""
    script = tmp_path / "plain.py"
    marker = tmp_path / "runs.txt"
    script.write_text(
        "import json, sys\n"
        "from atnet import batch\n"
        "open(%r, 'a').write('run\\n')\n"
        "rows = batch.solve_many(%r, init='chordal')\n"
        "print(json.dumps(rows))\n" % (str(marker), logs[:2]))
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    import json
    rows = json.loads(r.stdout.strip().splitlines()[-1])
    assert [row["file"] for row in rows] == logs[:2]
    for f, row in zip(logs[:2], rows):
        ref = cli_json("solve", f, "--init", "chordal")
        assert abs(row["chi2_final"] - ref["chi2_final"]) <= 1e-9 * ref["chi2_final"]
    assert marker.read_text() == "run\n", "the script was imported again"


def test_the_library_options_reach_the_workers_flags_included(client, logs):
    # Every solve option the library has, flags too, through solve_many and the shell entry
    # point: the outlier search and the calibration as atnet solve runs them.
    got = batch.solve_many(logs[:1], client=client, outliers=True, calibrate=True)
    ref = cli_json("solve", logs[0], "--outliers", "--calibrate")
    assert abs(got[0]["chi2_final"] - ref["chi2_final"]) <= 1e-9 * ref["chi2_final"]
    assert [o["line"] for o in got[0]["outliers"]] == [o["line"] for o in ref["outliers"]]
    address = client.scheduler.address
    run = subprocess.run([sys.executable, "-m", "atnet.batch", logs[0], "--scheduler", address,
                          "--outliers", "--calibrate", "--json"], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    import json
    shell = json.loads(run.stdout)
    assert abs(shell[0]["chi2_final"] - ref["chi2_final"]) <= 1e-9 * ref["chi2_final"]
    assert "outliers" in shell[0]
    with pytest.raises(ValueError, match="suspect_odometry goes with outliers"):
        batch.solve_many(logs[:1], client=client, suspect_odometry=True)
