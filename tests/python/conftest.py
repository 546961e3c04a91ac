"""Shared pieces of the Python tests: where the package, the CLI and the data are, the CLI run as
the second route to every answer, and a small 3-D log."""
import json
import os
import subprocess

import numpy as np
import pytest

CLI = os.environ.get("ATNET_CLI", "atnet")
DATA = os.environ.get("ATNET_DATA", "data")
SHARED = os.environ.get("ATNET_SHARED_DATA", "../shared/data")


def cli_json(*args):
    """The command line's --json answer (the C++ route)."""
    out = subprocess.run([CLI, *map(str, args), "--json"], capture_output=True, text=True)
    assert out.returncode in (0, 1), out.stderr
    return json.loads(out.stdout)


def shared_log(name):
    """A third-party log of ../shared/data, or a skip saying it is absent."""
    path = os.path.join(SHARED, name)
    if not os.path.isfile(path):
        pytest.skip("%s not found: the shared data folder is absent" % path)
    return path


def quat_mul(a, b):
    x1, y1, z1, w1 = a
    x2, y2, z2, w2 = b
    return np.array([w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2, w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2])


def rot(q):
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@pytest.fixture
def log3d(tmp_path):
    """A 3-D g2o log: a ring of 12 poses with odometry and 4 loop closures, noisy vertices."""
    rng = np.random.default_rng(7)
    n = 12
    poses = []
    for k in range(n):
        a = 2 * np.pi * k / n
        q = np.array([0, 0, np.sin(a / 2), np.cos(a / 2)])
        poses.append((np.array([5 * np.cos(a), 5 * np.sin(a), 0.1 * k]), q))
    lines = []
    for k, (t, q) in enumerate(poses):
        tn = t + rng.normal(0, 0.05, 3)
        lines.append("VERTEX_SE3:QUAT %d %s %s" % (k, " ".join("%.12g" % v for v in tn),
                                                    " ".join("%.12g" % v for v in q)))
    info = "100 0 0 0 0 0 100 0 0 0 0 100 0 0 0 400 0 0 400 0 400"
    for i, j in [(k, k + 1) for k in range(n - 1)] + [(0, 6), (3, 9), (2, 11), (11, 0)]:
        ti, qi = poses[i]
        tj, qj = poses[j]
        qi_inv = np.array([-qi[0], -qi[1], -qi[2], qi[3]])
        dt = rot(qi).T @ (tj - ti) + rng.normal(0, 0.1, 3)
        dq = quat_mul(qi_inv, qj)
        lines.append("EDGE_SE3:QUAT %d %d %s %s %s" % (i, j, " ".join("%.12g" % v for v in dt),
                                                      " ".join("%.12g" % v for v in dq), info))
    path = tmp_path / "ring3d.g2o"
    path.write_text("\n".join(lines) + "\n")
    return str(path)
