"""The installed package: `cmake --install` into a fresh prefix, a downstream project (consumer/)
built against it with find_package(atnet CONFIG), and its answer checked against the installed
command line's on the bundled log.

    consumer_test.py BUILD_DIR SOURCE_DIR WORK_DIR
"""
import json
import os
import shutil
import subprocess
import sys

build, source, work = sys.argv[1:4]


def run(cmd, **kw):
    print("+", " ".join(cmd), flush=True)
    return subprocess.run(cmd, check=True, text=True, **kw)


shutil.rmtree(work, ignore_errors=True)
prefix = os.path.join(work, "prefix")
run(["cmake", "--install", build, "--prefix", prefix], stdout=subprocess.DEVNULL)

# Nothing installed may point back into the source or build tree.
for root, _, files in os.walk(os.path.join(prefix, "lib", "cmake", "atnet")):
    for f in files:
        text = open(os.path.join(root, f)).read()
        for tree in (os.path.realpath(source), os.path.realpath(build)):
            assert tree not in text, f"{f} refers to {tree}"
for header in ("atnet.hpp", "pose2.hpp", "version.hpp", "graph/batch/solution.hpp",
               "io/network_io.hpp"):
    assert os.path.isfile(os.path.join(prefix, "include", "atnet", header)), header
# The internal headers (factorisations, ordering, kernels) are not part of the package.
installed = [os.path.relpath(os.path.join(r, f), os.path.join(prefix, "include"))
             for r, _, fs in os.walk(os.path.join(prefix, "include")) for f in fs]
for internal in ("fixed_block_cholesky.hpp", "incremental_cholesky.hpp", "ordering.hpp",
                 "small_cholesky.hpp", "problem.hpp", "block_kernels.hpp"):
    assert not any(h.endswith(internal) for h in installed), internal
# Every installed header is in the umbrella header (and so compiles in the consumer).
umbrella = open(os.path.join(prefix, "include", "atnet", "atnet.hpp")).read()
for h in installed:
    if h.startswith("atnet/ceres/") or h == "atnet/atnet.hpp":
        continue  # (the Ceres backend is separate)
    assert "<%s>" % h in umbrella, h + " is not in <atnet/atnet.hpp>"

consumer = os.path.join(work, "consumer")
run(["cmake", "-S", os.path.join(source, "tests", "package", "consumer"), "-B", consumer,
     "-DCMAKE_BUILD_TYPE=Release", "-DCMAKE_PREFIX_PATH=" + prefix], stdout=subprocess.DEVNULL)
run(["cmake", "--build", consumer, "-j2"], stdout=subprocess.DEVNULL)

log = os.path.join(source, "data", "manhattan400.g2o")
out = run([os.path.join(consumer, "relative"), log, "0", "399"], capture_output=True).stdout
numbers = [[float(v) for v in line.split()] for line in out.strip().splitlines()]
cli = json.loads(run([os.path.join(prefix, "bin", "atnet"), "query", log, "0", "399", "--json"],
                     capture_output=True).stdout)
mean, cov = numbers[0], numbers[1:]
assert len(mean) == 3 and len(cov) == 3, out
for a, b in zip(mean, cli["mean"]):
    assert abs(a - b) <= 1e-9 * max(1.0, abs(b)), (mean, cli["mean"])
for row, cli_row in zip(cov, cli["covariance"]):
    for a, b in zip(row, cli_row):
        assert abs(a - b) <= 1e-9 * max(1.0, abs(b)), (cov, cli["covariance"])

# The consumer's error path: an unknown frame is an error naming it, exit 1.
bad = subprocess.run([os.path.join(consumer, "relative"), log, "0", "no-such-frame"],
                     capture_output=True, text=True)
assert bad.returncode == 1 and "no frame named 'no-such-frame'" in bad.stderr, bad.stderr
# The installed Python package (when it was built) imports from the prefix and agrees too.
site = os.path.join(prefix, "lib", "python3", "dist-packages")
if os.path.isdir(os.path.join(site, "atnet")):
    code = ("import atnet, json, sys; a = atnet.read(sys.argv[1]).solve().relative(0, 399); "
            "print(json.dumps([list(a.mean), a.covariance.tolist()]))")
    env = dict(os.environ, PYTHONPATH=site)
    got = json.loads(run([sys.executable, "-c", code, log], capture_output=True, env=env,
                         cwd=work).stdout)
    for a, b in zip(got[0], cli["mean"]):
        assert abs(a - b) <= 1e-9 * max(1.0, abs(b)), (got[0], cli["mean"])
    print("the installed Python package imports from the prefix and agrees")
print("consumer built against the install; its answer equals the installed CLI's")
