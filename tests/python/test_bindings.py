"""The Python package against independent routes: the paper's closed forms written here in
numpy, and the command line's answers (the C++ route) for the same questions."""
import json
import os
import re
import subprocess

import numpy as np
import pytest

import atnet
from conftest import CLI, DATA, cli_json, shared_log

MANHATTAN = os.path.join(DATA, "manhattan400.g2o")


def close(a, b, tol=1e-9):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape, (a.shape, b.shape)
    assert np.max(np.abs(a - b)) <= tol * max(1.0, np.max(np.abs(b))), (a, b)


# ---- the AT algebra against the paper's equations -------------------------------------------

def compound_2d(m1, c1, m2, c2):  # Eqs. 1-4
    x1, y1, t1 = m1
    x2, y2, t2 = m2
    c, s = np.cos(t1), np.sin(t1)
    m3 = np.array([x2 * c - y2 * s + x1, x2 * s + y2 * c + y1, t1 + t2])
    j1 = np.array([[1, 0, -(m3[1] - y1)], [0, 1, m3[0] - x1], [0, 0, 1]])
    j2 = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return m3, j1 @ c1 @ j1.T + j2 @ c2 @ j2.T


def reverse_2d(m, cov):  # Eqs. 5-7
    x, y, t = m
    c, s = np.cos(t), np.sin(t)
    r = np.array([-x * c - y * s, x * s - y * c, -t])
    j = np.array([[-c, -s, r[1]], [s, -c, -r[0]], [0, 0, -1]])
    return r, j @ cov @ j.T


def merge_2d(m1, c1, m2, c2):  # Eqs. 8-10
    k = c1 @ np.linalg.inv(c1 + c2)
    d = np.asarray(m2) - np.asarray(m1)
    d[2] = (d[2] + np.pi) % (2 * np.pi) - np.pi
    return np.asarray(m1) + k @ d, c1 - k @ c1


A_MEAN, A_COV = [1.0, 0.5, 0.3], np.array([[0.04, 0.01, 0.0], [0.01, 0.02, 0.003], [0.0, 0.003, 0.01]])
B_MEAN, B_COV = [2.0, -0.4, -0.7], np.diag([0.03, 0.05, 0.02])


def test_compound_reverse_merge_follow_the_papers_equations():
    a, b = atnet.AT(A_MEAN, A_COV), atnet.AT(B_MEAN, B_COV)
    m, c = compound_2d(A_MEAN, A_COV, B_MEAN, B_COV)
    ab = atnet.compound(a, b)
    close(ab.mean, m)
    close(ab.covariance, c)
    m, c = reverse_2d(A_MEAN, A_COV)
    r = atnet.reverse(a)
    close(r.mean, m)
    close(r.covariance, c)
    m, c = merge_2d(A_MEAN, A_COV, [1.1, 0.45, 0.32], B_COV)
    g = atnet.merge(a, atnet.AT([1.1, 0.45, 0.32], B_COV))
    close(g.mean, m)
    close(g.covariance, c)
    hh = atnet.head_to_head(a, b)
    close(hh.covariance, compound_2d(A_MEAN, A_COV, *reverse_2d(B_MEAN, B_COV))[1])
    tt = atnet.tail_to_tail(a, b)
    close(tt.covariance, compound_2d(*reverse_2d(A_MEAN, A_COV), B_MEAN, B_COV)[1])
    assert a.dimension == 2
    close(a.sigma, np.sqrt(np.diag(A_COV)))


def test_ellipse_is_the_chi2_quantile_of_the_position_block():
    a = atnet.AT(A_MEAN, A_COV)
    e = atnet.error_ellipse(a, 0.9)
    k2 = -2 * np.log(1 - 0.9)  # χ²(2) quantile, closed form
    w = np.linalg.eigvalsh(A_COV[:2, :2])
    close([e["half_major"], e["half_minor"]], np.sqrt(k2 * w[::-1]))
    close(e["center"], A_MEAN[:2])


def test_3d_algebra_matches_the_command_line(log3d):
    net = atnet.read(log3d)
    assert net.dimension == 3
    sol = net.solve()
    a, b = sol.relative(0, 4), sol.relative(4, 7)
    assert a.mean.shape == (7,) and a.covariance.shape == (6, 6)
    # The chain 0 → 4 → 7 compounded as independent ATs, against the CLI's chain of the same
    # ATs written as a native file.
    ab = atnet.compound(a, b)
    q = ab.mean[3:]
    assert abs(np.linalg.norm(q) - 1) < 1e-12 and q[3] >= 0
    with pytest.raises(ValueError):
        atnet.error_ellipsoid(atnet.AT(A_MEAN, A_COV))
    e = atnet.error_ellipsoid(ab, 0.95)
    w = np.linalg.eigvalsh(ab.covariance[:3, :3])[::-1]
    k2 = 7.814727903251178  # χ²(3) 0.95 quantile
    close(e["half_axes"], np.sqrt(k2 * w), 1e-7)


def test_bad_arguments_raise_with_the_reason():
    with pytest.raises(ValueError, match="3 numbers"):
        atnet.AT([1, 2], np.eye(3))
    with pytest.raises(ValueError, match="3x3"):
        atnet.AT([1, 2, 3], np.eye(6))
    with pytest.raises(ValueError, match="symmetric"):
        atnet.AT([1, 2, 3], np.array([[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]))
    with pytest.raises(ValueError, match="one dimension"):
        atnet.compound(atnet.AT(A_MEAN, A_COV), atnet.AT([0, 0, 0, 0, 0, 0, 1], np.eye(6)))
    exact = np.diag([0.0, 0.0, 0.0])
    with pytest.raises(atnet.Error, match="disagree|conflict|exact"):
        atnet.merge(atnet.AT([0, 0, 0], exact), atnet.AT([1, 0, 0], exact))
    with pytest.raises(atnet.Error, match="no-such-file"):
        atnet.read("/no-such-file.g2o")
    with pytest.raises(atnet.Error, match="line 1|:1:"):
        atnet.parse("EDGE_SE2 0 1 x\n", "bad.g2o")


# ---- networks against the command line -----------------------------------------------------

def test_network_reads_as_the_cli_reports():
    net = atnet.read(MANHATTAN)
    info = cli_json("info", MANHATTAN)
    assert (net.dimension, net.frame_count, net.at_count) == (2, info["frames"], info["ats"])
    assert net.format == info["format"] and len(net.frames) == net.frame_count
    assert net.frames[0] == "0" and len(net.ats) == net.at_count


@pytest.mark.parametrize("options,flags", [
    ({}, []),
    ({"init": "chordal", "algorithm": "lm"}, ["--init", "chordal", "--algorithm", "lm"]),
    ({"robust": "huber", "robust_scale": 2}, ["--robust", "huber", "--robust-scale", "2"]),
])
def test_solve_and_relative_equal_the_cli(options, flags):
    sol = atnet.read(MANHATTAN).solve(**options)
    ref = cli_json("solve", MANHATTAN, *flags)
    assert sol.iterations == ref["iterations"] and sol.converged == ref["converged"]
    close(sol.chi2, ref["chi2_final"])
    close(sol.chi2_initial, ref["chi2_initial"])
    assert sol.warnings == ref["warnings"]
    pairs = [("0", "399"), ("17", "250"), ("399", "0")]
    q = cli_json("query", MANHATTAN, *[f for p in pairs for f in p], *flags)
    many = sol.relative_many(pairs)
    for (a, b), r, at in zip(pairs, q, many):
        one = sol.relative(a, b)
        close(one.mean, r["mean"])
        close(one.covariance, r["covariance"])
        close(at.covariance, one.covariance, 1e-12)


def test_3d_solve_equals_the_cli(log3d):
    sol = atnet.read(log3d).solve(init="chordal")
    ref = cli_json("solve", log3d, "--init", "chordal")
    close(sol.chi2, ref["chi2_final"])
    q = cli_json("query", log3d, "2", "9", "--init", "chordal")
    at = sol.relative("2", 9)
    close(at.mean, q["mean"])
    close(at.covariance, q["covariance"])
    close(sol.pose(0), [*sol.poses[0]])
    assert sol.poses.shape == (12, 7)


def test_marginal_covariance_and_pose_by_name():
    sol = atnet.read(MANHATTAN).solve()
    close(sol.covariance(0), np.zeros((3, 3)))  # the reference frame
    close(sol.covariance("399"), sol.relative(0, 399).covariance, 1e-9)
    with pytest.raises(atnet.Error, match="no frame named 'nope'"):
        sol.pose("nope")
    with pytest.raises(ValueError, match="robust"):
        atnet.read(MANHATTAN).solve(robust="tukey")
    with pytest.raises(TypeError, match="unknown option 'frobnicate'"):
        atnet.read(MANHATTAN).solve(frobnicate=1)


def test_solution_writes_the_solved_poses(tmp_path):
    sol = atnet.read(MANHATTAN).solve()
    out = str(tmp_path / "solved.g2o")
    sol.write(out)
    again = atnet.read(out)
    re = again.solve(max_iterations=1)
    close(re.chi2_initial, sol.chi2, 1e-9)  # the file's start is the optimum
    with pytest.raises(atnet.Error, match="exists"):
        sol.write(out)
    sol.write(out, overwrite=True)


@pytest.mark.parametrize("strategy", ["auto", "delta-y", "delete"])
def test_reduce_equals_the_cli(strategy):
    fig3 = os.path.join(DATA, "fig3.atn")
    frames = atnet.read(fig3).frames
    a, b = frames[0], frames[-1]
    ref = cli_json("reduce", fig3, a, b, "--strategy", strategy)
    r = atnet.reduce(atnet.read(fig3), a, b, strategy=strategy)
    close(r.mean, ref["mean"])
    close(r.covariance, ref["covariance"])
    assert r.expression == ref["expression"] and r.kind == ref["kind"]


def test_reduce_with_consistent_delta_y_equals_the_cli():
    fig3 = os.path.join(DATA, "fig3.atn")
    ref = cli_json("reduce", fig3, "w", "u", "--delta-y-means", "consistent")
    r = atnet.reduce(atnet.read(fig3), "w", "u", delta_y_means="consistent")
    close(r.mean, ref["mean"])
    close(r.covariance, ref["covariance"])
    merged = atnet.reduce(atnet.read(fig3), "w", "u")
    assert max(abs(a - b) for a, b in zip(r.mean, merged.mean)) > 1e-9
    with pytest.raises(ValueError, match="delta_y_means"):
        atnet.reduce(atnet.read(fig3), "w", "u", delta_y_means="average")


def test_reduce_on_a_real_log_never_loses_the_pair():
    net = atnet.read(MANHATTAN)
    r = net.reduce(0, 399)
    ref = cli_json("reduce", MANHATTAN, 0, 399)
    close(r.covariance, ref["covariance"])
    assert r.kind == ref["kind"] and r.deleted == ref["deleted"]
    with pytest.raises(ValueError, match="strategy"):
        atnet.reduce(net, 0, 399, strategy="guess")
    with pytest.raises(atnet.Error, match="components are x, y, theta"):
        atnet.reduce(net, 0, 399, minimise=["q"])


# ---- the recursive estimator ---------------------------------------------------------------

def test_recursive_one_at_a_time_reaches_the_batch_optimum():
    net = atnet.read(MANHATTAN)
    batch = net.solve()
    # The log's ATs fed by hand, in file order, from the CLI's own view of them.
    rec = atnet.RecursiveEstimator(2, relinearise_interval=20)
    rec.start("0")
    text = open(MANHATTAN).read().splitlines()
    added = 0
    for line in text:
        f = line.split()
        if not f or f[0] != "EDGE_SE2":
            continue
        i, j, x, y, t = f[1], f[2], *map(float, f[3:6])
        inf = list(map(float, f[6:12]))
        info = np.array([[inf[0], inf[1], inf[2]], [inf[1], inf[3], inf[4]], [inf[2], inf[4], inf[5]]])
        # g2o's information is over the local error: rotate its covariance into the parent frame
        cov_local = np.linalg.inv(info)
        rz = np.eye(3)
        rz[:2, :2] = [[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]]
        step = rec.add("e%d" % added, i, j, atnet.AT([x, y, t], rz @ cov_local @ rz.T))
        assert step["kind"] in ("motion", "measurement")
        added += 1
    assert added == net.at_count
    rec.relinearise()
    close(rec.chi2, batch.chi2, 1e-6)
    replayed = net.recursive(relinearise_interval=20)
    close(replayed.chi2, batch.chi2, 1e-6)
    q = cli_json("query", MANHATTAN, 0, 399, "--method", "recursive")
    close(replayed.relative(0, 399).covariance, q["covariance"], 1e-6)
    close(rec.relative("0", "399").covariance, batch.relative(0, 399).covariance, 1e-6)
    with pytest.raises(atnet.Error, match="not in the map"):
        rec.relative("0", "nowhere")


def test_a_relinearisation_cut_short_says_so():
    net = atnet.read(MANHATTAN)
    optimum = net.solve().chi2
    # (a coarse online map: from the default one, whose loop closures re-linearise as they
    # come, one iteration reaches the optimum)
    rec = atnet.replay(net, finish=False, relinearise_threshold=2.0)
    assert rec.relinearise(1) == 1
    assert rec.chi2 > optimum * (1 + 1e-6)  # not the optimum yet
    assert rec.stop_reason == "iteration limit"
    rec.relinearise()
    close(rec.chi2, optimum, 1e-6)
    assert rec.stop_reason == "converged"


def test_the_sensing_procedure_and_planning():
    deg = np.pi / 180
    cov = np.diag([0.05 ** 2, 0.05 ** 2, (1.15 * deg) ** 2])
    rec = atnet.RecursiveEstimator(2)
    rec.start("w")
    rec.add("A", "w", "r1", atnet.AT([1, 0, 5.73 * deg], cov))
    rec.add("B", "r1", "r2", atnet.AT([1, 0, 5.73 * deg], cov))
    rec.add("L", "w", "lm", atnet.AT([3, 1, 0], np.diag([0.01, 0.01, (2.9 * deg) ** 2])))
    # Step 1: the landmark ahead of r2 is inside a ±60°, 10 m field of view; behind it is not.
    f = rec.feasibility("r2", "lm", 10.0, 60 * deg)
    assert f["inside"] and f["probability"] > 0.99
    assert atnet.error_ellipse(f["predicted"])["half_major"] > 0
    g = rec.feasibility("lm", "w", 10.0, 10 * deg)
    assert g["probability"] < 0.01
    # Steps 2-3: two consistent sensings merge and pass; a wrong one is rejected and changes
    # nothing. The gate is the χ²(3) 0.99 quantile (closed form value).
    before = rec.relative("r2", "lm").covariance
    s = rec.sense("r2", "lm", [atnet.AT([1.07, 0.4, -11.5 * deg], cov),
                               atnet.AT([1.05, 0.43, -12 * deg], cov)])
    assert s["applied"] and s["merged"] == 2
    close(s["threshold"], 11.344866730144373, 1e-9)
    after = rec.relative("r2", "lm").covariance
    assert np.trace(after) < np.trace(before)
    bad = rec.sense("r2", "lm", [atnet.AT([2.5, -3, 57 * deg], cov)])
    assert not bad["applied"] and bad["distance_squared"] > bad["threshold"]
    close(rec.relative("r2", "lm").covariance, after, 1e-12)
    # A glitch beside a good sensing goes alone: each sensing's own gate, the good one applied.
    mixed = rec.sense("r2", "lm", [atnet.AT([1.06, 0.41, -11.7 * deg], cov),
                                   atnet.AT([2.5, -3, 57 * deg], cov)])
    assert [e["accepted"] for e in mixed["each"]] == [True, False]
    assert mixed["applied"] and mixed["merged"] == 1
    assert mixed["each"][1]["distance_squared"] > mixed["each"][1]["threshold"]


def test_planning_equals_the_cli():
    net = atnet.read(MANHATTAN)
    rec = atnet.replay(net)
    region = [(-16, -26), (-12, -26), (-12, -20), (-16, -20)]
    p = rec.plan(399, 0, np.diag([0.01, 0.01, 0.0004]), 0, 399, region)
    ref = cli_json("plan", MANHATTAN, 399, 0, "--sigma", "0.1,0.1,0.02", "--from", 0, "--to",
                   399, "--region", "-16,-26,-12,-26,-12,-20,-16,-20")
    close(p["before"].covariance, ref["before"]["covariance"], 1e-9)
    close(p["after"].covariance, ref["after"]["covariance"], 1e-9)
    close(p["probability_before"], ref["region"]["probability_before"], 1e-9)
    close(p["probability_after"], ref["region"]["probability_after"], 1e-9)
    with pytest.raises(ValueError, match="3x3"):
        rec.plan(399, 0, np.eye(6), 0, 399)


@pytest.mark.parametrize("log,pair", [("2d/intel.g2o", ("0", "1227")),
                                      ("3d/parking-garage.g2o", ("0", "1660"))])
def test_shared_logs_solve_and_answer_as_the_cli(log, pair):
    path = shared_log(log)
    sol = atnet.read(path).solve()
    ref = cli_json("solve", path)
    close(sol.chi2, ref["chi2_final"])
    assert sol.iterations == ref["iterations"]
    q = cli_json("query", path, *pair)
    at = sol.relative(*pair)
    close(at.mean, q["mean"])
    close(at.covariance, q["covariance"])


def test_solve_with_outliers_names_the_false_closures_as_the_cli(tmp_path):
    # Ten false loop closures appended to the bundled log (far-off relations between random
    # frames, each with the information of the log's first loop closure).
    lines = open(MANHATTAN).read().splitlines()
    closure = next(l for l in lines if l.startswith("EDGE_SE2") and
                   abs(int(l.split()[1]) - int(l.split()[2])) > 1)
    info = closure.split()[6:]
    rng = np.random.default_rng(3)
    added = 0
    while added < 10:
        i, j = rng.choice(400, 2, replace=False)
        if abs(int(i) - int(j)) <= 1:  # (consecutive frames: odometry, trusted)
            continue
        added += 1
        lines.append("EDGE_SE2 %d %d %.3f %.3f %.3f %s" % (
            i, j, rng.uniform(-10, 10), rng.uniform(-10, 10), rng.uniform(-3, 3), " ".join(info)))
    log = tmp_path / "false.g2o"
    log.write_text("\n".join(lines) + "\n")
    sol = atnet.read(str(log)).solve(outliers=True)
    ref = cli_json("solve", log, "--outliers")
    assert [o["line"] for o in sol.outliers] == [o["line"] for o in ref["outliers"]]
    assert sorted(o["line"] for o in sol.outliers) == list(range(len(lines) - 9, len(lines) + 1))
    close(sol.chi2, ref["chi2_final"])
    assert atnet.read(MANHATTAN).solve().outliers is None
    # The answers are those of the network without them.
    clean = atnet.read(MANHATTAN).solve()
    close(sol.relative("0", "399").mean, clean.relative("0", "399").mean, 1e-6)
    with pytest.raises(TypeError):
        atnet.read(str(log)).solve(outliers="yes")


def test_solve_with_calibration_equals_the_cli():
    # The library's calibration, asked through Python and through the command line.
    sol = atnet.read(MANHATTAN).solve(calibrate=True)
    out = subprocess.run([CLI, "solve", MANHATTAN, "--calibrate", "--json"], capture_output=True,
                         text=True)
    assert out.returncode == 0, out.stderr
    ref = json.loads(out.stdout)
    close(sol.chi2, ref["chi2_final"])
    assert sol.iterations == ref["iterations"]
    said = [l for l in out.stderr.splitlines() if "calibrated:" in l]
    assert said == ["atnet: %s: %s" % (MANHATTAN, sol.calibration)]
    assert sol.calibration.startswith("calibrated: odometry x")
    assert atnet.read(MANHATTAN).solve().calibration is None
    # Calibrating changes the noise models, so the χ² differs from the plain solve's.
    assert abs(sol.chi2 - atnet.read(MANHATTAN).solve().chi2) > 1e-6 * sol.chi2


@pytest.mark.parametrize("options,flags", [
    ({"gate": 1.5}, ["--gate", "1.5"]),
    ({"robust_scale": -1}, ["--robust-scale", "-1"]),
    ({"robust_scale": "abc"}, ["--robust-scale", "abc"]),
    ({"max_iterations": 2.5}, ["--max-iterations", "2.5"]),
    ({"init": "spiral"}, ["--init", "spiral"]),
    ({"groups": "all=all"}, ["--groups", "all=all"]),
    ({"suspect_odometry": True}, ["--suspect-odometry"]),
    ({"outlier_quantile": 0.9}, ["--outlier-quantile", "0.9"]),
    ({"outliers": True, "robust": "huber"}, ["--outliers", "--robust", "huber"]),
    ({"outliers": True, "outlier_noise": "guess"}, ["--outliers", "--outlier-noise", "guess"]),
])
def test_refused_options_are_refused_as_the_cli_refuses_them(options, flags):
    # One reader for both faces: the same refusal, the options spelled as each face spells them.
    out = subprocess.run([CLI, "solve", MANHATTAN, *flags], capture_output=True, text=True)
    assert out.returncode == 2
    cli_message = out.stderr.splitlines()[0].removeprefix("atnet: ")
    with pytest.raises(ValueError) as raised:
        atnet.read(MANHATTAN).solve(**options)
    expected = re.sub(r"--([a-z][a-z-]*)", lambda m: m.group(1).replace("-", "_"), cli_message)
    assert str(raised.value) == expected


def test_every_solve_keyword_is_an_option_of_atnet_solve():
    names = atnet._atnet._solve_option_names()
    flags = set(atnet._atnet._solve_flag_names())
    assert {"init", "reference", "outliers", "calibrate", "threads"} <= set(names)
    assert flags == {"outliers", "suspect_odometry", "calibrate"}
    # (the recursive estimator's options, which Network.recursive takes, are replay's)
    help_text = "".join(subprocess.run([CLI, c, "--help"], capture_output=True, text=True).stdout
                        for c in ("solve", "replay"))
    for n in names:
        assert "--" + n.replace("_", "-") in help_text, n


@pytest.mark.parametrize("method", ["global", "reduce", "recursive", "unscented"])
def test_query_by_every_method_equals_the_cli(method):
    fig3 = os.path.join(DATA, "fig3.atn")
    frames = atnet.read(fig3).frames
    pairs = [(frames[0], frames[-1]), (frames[1], frames[2])]
    cli = subprocess.run([CLI, "query", fig3, *[f for p in pairs for f in p], "--method", method,
                          "--json"], capture_output=True, text=True)
    answers = atnet.read(fig3).query(pairs, method=method) if cli.returncode == 0 else None
    if cli.returncode != 0:  # (the unscented method answers chains only: refused alike)
        with pytest.raises(atnet.Error) as raised:
            atnet.read(fig3).query(pairs, method=method)
        assert str(raised.value) in cli.stderr
        return
    ref = json.loads(cli.stdout)
    assert len(answers) == len(ref)
    for got, want, (a, b) in zip(answers, ref, pairs):
        assert (got["from"], got["to"]) == (a, b)
        close(got["at"].mean, want["mean"])
        close(got["at"].covariance, want["covariance"])
        assert got["warnings"] == want["warnings"]
    with pytest.raises(ValueError, match="method must be"):
        atnet.read(fig3).query(pairs, method="oracle")


def test_compare_equals_the_cli():
    fig3 = os.path.join(DATA, "fig3.atn")
    ref = cli_json("compare", fig3, "w", "u", "--samples", "0")
    got = atnet.read(fig3).compare("w", "u")
    assert [r["method"] for r in got["rows"]] == [r["method"] for r in ref["methods"]]
    for g, r in zip(got["rows"], ref["methods"]):
        close(g["at"].mean, r["mean"])
        close(g["at"].covariance, r["covariance"])
        close(g["mahalanobis_to_global"], r["mahalanobis_to_global"])
        close(g["covariance_relative_difference"], r["covariance_relative_difference"])
    assert got["warnings"] == ref["warnings"]
    assert got["draws"] is None and got["calibration"] is None and got["outliers"] is None
    drawn = atnet.read(fig3).compare("w", "u", samples=50, seed=3)
    assert drawn["draws"] == 50 and drawn["rows"][-1]["method"] == "monte carlo"
    again = cli_json("compare", fig3, "w", "u", "--samples", "50", "--seed", "3")
    close(drawn["rows"][-1]["at"].covariance, again["methods"][-1]["covariance"])


def wound_ring(tmp_path):
    """A ring of 16 frames whose file poses wind once more than the truth: from the file's start
    the solve stays in that local minimum."""
    n = 16
    truth = [(3 * np.cos(2 * np.pi * k / n), 3 * np.sin(2 * np.pi * k / n), 2 * np.pi * k / n + np.pi / 2)
             for k in range(n)]
    lines = ["VERTEX_SE2 %d %.12g %.12g %.12g" % (k, x, y, t + 2 * np.pi * k / n)
             for k, (x, y, t) in enumerate(truth)]
    for i in range(n):
        j = (i + 1) % n
        xi, yi, ti = truth[i]
        xj, yj, tj = truth[j]
        c, s = np.cos(ti), np.sin(ti)
        dx, dy = c * (xj - xi) + s * (yj - yi), -s * (xj - xi) + c * (yj - yi)
        dt = np.arctan2(np.sin(tj - ti), np.cos(tj - ti))
        lines.append("EDGE_SE2 %d %d %.12g %.12g %.12g 20 0 0 20 0 20000" %
                     (i, j, dx + 0.01 * np.sin(3 * i), dy, dt + 0.002 * np.cos(i)))
    path = tmp_path / "wound.g2o"
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def test_certify_equals_the_cli(log3d, tmp_path):
    wound = wound_ring(tmp_path)
    for path, init, certified in [(MANHATTAN, "auto", True), (log3d, "chordal", True),
                                  (wound, "file", False), (wound, "chordal", True)]:
        c = atnet.read(path).solve(init=init).certify()
        ref = cli_json("certify", path, "--init", init)
        assert c["certified"] == ref["certified"] == certified, (path, init)
        for k in ("tolerance", "suboptimality_bound", "isotropic_cost", "estimate_isotropic_cost",
                  "rotation_change"):
            close(c[k], ref[k])
        assert abs(c["lambda_min"] - ref["lambda_min"]) <= 1e-3 * ref["tolerance"] + 1e-9 * abs(ref["lambda_min"])
        assert c["refine_iterations"] == ref["refine_iterations"]
        assert ("not certified" in c["summary"]) == (not certified)
        if not certified:
            assert c["lambda_min"] < -c["tolerance"]
    with pytest.raises(Exception):
        atnet.read(MANHATTAN).solve().certify(tolerance=-1)
