"""atnet serve as a process, over HTTP: its answers against the command line's on the same file,
the journal across a real SIGKILL in the middle of a stream of additions (every acknowledged AT
is there after the restart, and the answers equal a fresh solve of the same ATs by the command
line), many clients at once while a writer adds, and the HTTP layer's own refusals."""
import json
import math
import os
import random
import re
import signal
import subprocess
import tempfile
import threading
import time
import urllib.error
import urllib.request

import pytest

CLI = os.environ.get("ATNET_CLI", "atnet")
DATA = os.environ.get("ATNET_DATA", "data")


class Server:
    """atnet serve FILE... on a free port; stop() ends it (kill() with SIGKILL)."""

    def __init__(self, *args):
        self.proc = subprocess.Popen([CLI, "serve", *map(str, args), "--port", "0"],
                                     stderr=subprocess.PIPE, text=True)
        self.notes = []
        deadline = time.time() + 60
        while time.time() < deadline:
            line = self.proc.stderr.readline()
            if not line:
                raise AssertionError("atnet serve ended: " + "".join(self.notes))
            self.notes.append(line)
            m = re.search(r"serving .* at (http://[0-9.]+:\d+)/", line)
            if m:
                self.url = m.group(1)
                # (the rest of stderr drained, so the server never blocks on it)
                threading.Thread(target=lambda: self.notes.extend(self.proc.stderr), daemon=True).start()
                return
        raise AssertionError("atnet serve did not start: " + "".join(self.notes))

    def request(self, method, path, body=None, token=None, headers=None):
        data = None if body is None else (body if isinstance(body, bytes) else json.dumps(body).encode())
        req = urllib.request.Request(self.url + path, data=data, method=method)
        if token:
            req.add_header("Authorization", "Bearer " + token)
        for k, v in (headers or {}).items():
            req.add_header(k, v)
        try:
            with urllib.request.urlopen(req, timeout=60) as r:
                return r.status, r.read().decode()
        except urllib.error.HTTPError as e:
            return e.code, e.read().decode()

    def get(self, path):
        status, text = self.request("GET", path)
        assert status == 200, text
        return json.loads(text)

    def post(self, path, body, token=None):
        status, text = self.request("POST", path, body, token)
        assert status == 200, text
        return json.loads(text)

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            assert self.proc.wait(timeout=30) == 0

    def kill(self):
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(timeout=30)


def cli(*args):
    out = subprocess.run([CLI, *map(str, args)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


# A random walk with loop closures in the native format, each AT with its own full covariance.
def walk(frames=80, closures=12, seed=3):
    rng = random.Random(seed)
    poses = [(0.0, 0.0, 0.0)]
    lines = ["dimension 2"]
    def cov():
        sx, sy, st = rng.uniform(0.02, 0.06), rng.uniform(0.02, 0.06), rng.uniform(0.005, 0.02)
        r = rng.uniform(-0.3, 0.3)
        return [sx * sx, r * sx * sy, 0.0, sy * sy, 0.0, st * st]
    for k in range(1, frames):
        x, y, t = poses[-1]
        step = (rng.uniform(0.5, 1.0), rng.uniform(-0.1, 0.1), rng.uniform(-0.3, 0.3))
        poses.append(compose(poses[-1], step))
        lines.append(at_line("o%d" % k, "f%d" % (k - 1), "f%d" % k, step, cov()))
    for c in range(closures):
        i, j = sorted(rng.sample(range(frames), 2))
        lines.append(at_line("c%d" % c, "f%d" % j, "f%d" % i, between(poses[j], poses[i]), cov()))
    return "\n".join(lines) + "\n", poses


def compose(a, b):
    x, y, t = a
    return (x + math.cos(t) * b[0] - math.sin(t) * b[1], y + math.sin(t) * b[0] + math.cos(t) * b[1],
            math.remainder(t + b[2], 2 * math.pi))


def between(a, b):
    dx, dy = b[0] - a[0], b[1] - a[1]
    c, s = math.cos(a[2]), math.sin(a[2])
    return (c * dx + s * dy, -s * dx + c * dy, math.remainder(b[2] - a[2], 2 * math.pi))


def at_line(name, a, b, mean, c):
    return "at %s %s %s %r %r %r cov %s" % (name, a, b, *mean, " ".join(repr(v) for v in c))


def at_json(name, a, b, mean, c, gate=True):
    rows = [[c[0], c[1], c[2]], [c[1], c[3], c[4]], [c[2], c[4], c[5]]]
    out = {"name": name, "from": a, "to": b, "mean": list(mean), "covariance": rows}
    if not gate:
        out["gate"] = False
    return out


@pytest.fixture
def scratch():
    with tempfile.TemporaryDirectory() as d:
        yield d


def test_answers_are_the_command_lines(scratch):
    path = os.path.join(DATA, "manhattan400.g2o")
    s = Server(path)
    try:
        assert s.get("/health")["status"] == "ok"
        assert s.get("/maps") == ["manhattan400"]
        for method in ("global", "reduce", "recursive"):
            status, text = s.request("GET", "/maps/manhattan400/relative?from=0&to=399&method=" + method)
            assert status == 200, text
            want = cli("query", path, "0", "399", "--method", method, "--json")
            if method == "reduce":
                # The service gives the reducer's whole expression; the command line shortens a
                # long one for people (its first 300 bytes and the length) unless --verbose.
                served, shown = json.loads(text), json.loads(want)
                full = served.pop("expression")
                short = shown.pop("expression")
                assert served == shown
                assert short.startswith(full[:200]) and ("%d characters" % len(full.encode())) in short
                full_cli = json.loads(cli("reduce", path, "0", "399", "--verbose", "--json"))
                assert full == full_cli["expression"]
                continue
            assert text == want, method
        pairs = [["0", "399"], ["17", "250"], ["399", "0"]]
        pairs_file = os.path.join(scratch, "pairs.txt")
        with open(pairs_file, "w") as f:
            f.write("".join("%s %s\n" % tuple(p) for p in pairs))
        status, text = s.request("POST", "/maps/manhattan400/relative", pairs)
        assert status == 200, text
        assert text == cli("query", path, "--pairs", pairs_file, "--json")
        # the reducer's whole answer, as reduce gives it
        status, text = s.request("GET", "/maps/manhattan400/reduce?from=0&to=399&strategy=auto")
        assert status == 200, text
        assert json.loads(text) == json.loads(cli("reduce", path, "0", "399", "--json"))
        frames = s.get("/maps/manhattan400/frames")
        solved = json.loads(cli("solve", path, "--covariances", "--json"))
        assert frames == solved["marginals"]
    finally:
        s.stop()


def test_reduce_and_compare_are_the_command_lines(scratch):
    fig3 = os.path.join(DATA, "fig3.atn")
    s = Server(fig3)
    try:
        for a, b in (("w", "u"), ("t", "v")):
            assert s.get("/maps/fig3/reduce?from=%s&to=%s&steps=1" % (a, b)) == \
                json.loads(cli("reduce", fig3, a, b, "--verbose", "--json"))
            served = s.get("/maps/fig3/compare?from=%s&to=%s&samples=300&seed=7" % (a, b))
            want = json.loads(cli("compare", fig3, a, b, "--samples", "300", "--seed", "7", "--json"))
            for row in served["methods"] + want["methods"]:
                if row["method"] == "monte carlo":  # (its running time, and the note saying it)
                    row.pop("seconds")
                    row["note"] = re.sub(r" in [0-9.e-]+ s", "", row["note"])
            assert served == want
    finally:
        s.stop()


def test_a_sigkill_mid_stream_loses_nothing_acknowledged(scratch):
    text, poses = walk()
    base = os.path.join(scratch, "walk.atn")
    with open(base, "w") as f:
        f.write(text)
    state = os.path.join(scratch, "state")
    rng = random.Random(11)
    sent = []  # (line, json) of every AT sent, in order
    frames = len(poses)
    for k in range(400):
        if k % 3 == 2:  # a loop closure to an older frame, taken ungated (the stream's own)
            i = rng.randrange(frames - 1)
            mean = between(poses[-1], poses[i])
            c = [0.04 ** 2, 0.0, 0.0, 0.04 ** 2, 0.0, 0.01 ** 2]
            sent.append((at_line("s%d" % k, "f%d" % (frames - 1), "f%d" % i, mean, c),
                         at_json("s%d" % k, "f%d" % (frames - 1), "f%d" % i, mean, c, gate=False)))
        else:
            step = (rng.uniform(0.5, 1.0), rng.uniform(-0.1, 0.1), rng.uniform(-0.3, 0.3))
            poses.append(compose(poses[-1], step))
            c = [0.03 ** 2, 0.0, 0.0, 0.03 ** 2, 0.0, 0.01 ** 2]
            sent.append((at_line("s%d" % k, "f%d" % (frames - 1), "f%d" % frames, step, c),
                         at_json("s%d" % k, "f%d" % (frames - 1), "f%d" % frames, step, c)))
            frames += 1
    s = Server(base, "--state", state)
    acked = []
    stop = threading.Event()

    def stream():
        for line, body in sent:
            try:
                status, reply = s.request("POST", "/maps/walk/ats", body)
            except Exception:
                return  # the connection died with the server
            if status != 200:
                return
            acked.append(line)
            if stop.is_set():
                return

    t = threading.Thread(target=stream)
    t.start()
    while len(acked) < 60:
        time.sleep(0.001)
    time.sleep(random.Random().uniform(0.0, 0.05))
    s.kill()  # SIGKILL: no chance to flush or close anything
    stop.set()
    t.join(timeout=60)
    n = len(acked)
    assert 60 <= n < len(sent), "the stream should have been cut in the middle"
    s2 = Server(base, "--state", state)
    try:
        summary = s2.get("/maps/walk")
        base_ats = text.count("\nat ")
        # Every acknowledged AT is there; at most the one in flight besides (journaled before
        # its reply could be sent).
        assert summary["ats"] in (base_ats + n, base_ats + n + 1), (summary, n)
        kept = [line for line, _ in sent[: summary["ats"] - base_ats]]
        assert kept[:n] == acked
        fresh = os.path.join(scratch, "fresh.atn")
        with open(fresh, "w") as f:
            f.write(text + "\n".join(kept) + "\n")
        newest = max(int(l.split()[3][1:]) for l in kept if l.split()[3].startswith("f"))
        for a, b in (("f0", "f%d" % newest), ("f10", "f70"), ("f%d" % (newest // 2), "f%d" % newest)):
            served = s2.get("/maps/walk/relative?from=%s&to=%s" % (a, b))
            want = json.loads(cli("query", fresh, a, b, "--json"))
            for k in range(3):
                assert served["mean"][k] == pytest.approx(want["mean"][k], rel=1e-7, abs=1e-9)
                for j in range(3):
                    assert served["covariance"][k][j] == pytest.approx(want["covariance"][k][j],
                                                                       rel=1e-6, abs=1e-12)
        # and it goes on: a new addition is taken and survives a clean stop too
        s2.post("/maps/walk/ats", at_json("after", "f%d" % newest, "g1", (1.0, 0.0, 0.0),
                                          [0.01, 0, 0, 0.01, 0, 0.001]))
    finally:
        s2.stop()
    s3 = Server(base, "--state", state)
    try:
        assert s3.get("/maps/walk")["ats"] == summary["ats"] + 1
    finally:
        s3.stop()


def test_many_clients_while_a_writer_adds(scratch):
    text, poses = walk(frames=120, closures=20)
    base = os.path.join(scratch, "walk.atn")
    with open(base, "w") as f:
        f.write(text)
    s = Server(base)
    errors, answered = [], [0]
    done = threading.Event()

    def reader(seed):
        rng = random.Random(seed)
        while not done.is_set():
            a, b, c = ("f%d" % rng.randrange(120) for _ in range(3))
            status, reply = s.request("POST", "/maps/walk/relative", [[a, b], [b, c], [a, c]])
            if status != 200:
                errors.append(reply)
                continue
            ab, bc, ac = (tuple(x["mean"]) for x in json.loads(reply))
            m = compose(ab, bc)
            if abs(m[0] - ac[0]) + abs(m[1] - ac[1]) + abs(math.remainder(m[2] - ac[2], 2 * math.pi)) > 1e-8:
                errors.append("one reply mixed two versions of the map: %r %r %r" % (ab, bc, ac))
            answered[0] += 1

    readers = [threading.Thread(target=reader, args=(k,)) for k in range(8)]
    for t in readers:
        t.start()
    try:
        rng = random.Random(5)
        last = 119
        for k in range(30):
            s.post("/maps/walk/ats", at_json("", "f%d" % last, "f%d" % (last + 1), (0.8, 0.0, 0.1),
                                             [0.0009, 0, 0, 0.0009, 0, 0.0001]))
            poses.append(compose(poses[-1], (0.8, 0.0, 0.1)))
            last += 1
            i = rng.randrange(100)
            s.post("/maps/walk/ats", at_json("", "f%d" % last, "f%d" % i, between(poses[-1], poses[i]),
                                             [0.0025, 0, 0, 0.0025, 0, 0.0004], gate=False))
            # (readers answer between additions, however slow the build: the replies interleave)
            seen, t0 = answered[0], time.time()
            while answered[0] < seen + 2 and time.time() - t0 < 30 and not errors:
                time.sleep(0.001)
    finally:
        done.set()
        for t in readers:
            t.join()
        s.stop()
    assert not errors, errors[:3]
    assert answered[0] >= 60


def test_the_http_layer_refuses_in_the_services_words(scratch):
    path = os.path.join(DATA, "manhattan400.g2o")
    token_file = os.path.join(scratch, "token")
    with open(token_file, "w") as f:
        f.write("sesame\n")
    s = Server(path, "--token-file", token_file, "--max-body", "2000")
    try:
        # what a browser could be tricked into: another site's page writing, a rebound name reading
        body = at_json("", "399", "401", (1.0, 0.0, 0.0), [0.01, 0, 0, 0.01, 0, 0.001])
        status, text = s.request("POST", "/maps/manhattan400/ats", body, token="sesame",
                                 headers={"Origin": "http://evil.example"})
        assert status == 403 and "another origin" in json.loads(text)["error"]
        status, text = s.request("GET", "/maps/manhattan400", headers={"Host": "evil.example:8080"})
        assert status == 403 and "not this machine" in json.loads(text)["error"]
        assert s.request("GET", "/maps/manhattan400", headers={"Host": "localhost"})[0] == 200
        assert s.get("/maps/manhattan400")["ats"] == 424
        body = at_json("", "399", "400", (1.0, 0.0, 0.0), [0.01, 0, 0, 0.01, 0, 0.001])
        status, text = s.request("POST", "/maps/manhattan400/ats", body)
        assert status == 401 and "token" in json.loads(text)["error"]
        status, text = s.request("POST", "/maps/manhattan400/ats", b"[" + b" " * 5000 + b"]", token="sesame")
        assert status == 413 and json.loads(text)["error"]
        status, text = s.request("POST", "/maps/manhattan400/ats", b"{oops", token="sesame")
        assert status == 400 and "not JSON" in json.loads(text)["error"]
        assert s.get("/maps/manhattan400")["ats"] == 424
        reply = s.post("/maps/manhattan400/ats", body, token="sesame")
        assert reply["kind"] == "motion" and reply["applied"]
        # the service's own page may write (same origin)
        status, _ = s.request("POST", "/maps/manhattan400/solve", b"", token="sesame",
                              headers={"Origin": s.url})
        assert status == 200
        status, text = s.request("GET", "/")
        assert status == 200 and "<canvas" in text
    finally:
        s.stop()


def test_bad_starts_are_refused_with_the_reason(scratch):
    out = subprocess.run([CLI, "serve", os.path.join(scratch, "missing.g2o"), "--port", "0"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "missing.g2o" in out.stderr
    out = subprocess.run([CLI, "serve", os.path.join(DATA, "manhattan400.g2o"), "--port", "99999"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "--port" in out.stderr
    # a port in use is refused, not shared
    s = Server(os.path.join(DATA, "fig3.atn"))
    try:
        port = s.url.rsplit(":", 1)[1]
        out = subprocess.run([CLI, "serve", os.path.join(DATA, "fig3.atn"), "--port", port],
                             capture_output=True, text=True, timeout=60)
        assert out.returncode == 1 and "in use" in out.stderr
    finally:
        s.stop()
    a = os.path.join(scratch, "a")
    os.makedirs(a)
    for d in (scratch, a):
        with open(os.path.join(d, "m.atn"), "w") as f:
            f.write(walk(frames=5, closures=1)[0])
    out = subprocess.run([CLI, "serve", os.path.join(scratch, "m.atn"), os.path.join(a, "m.atn"), "--port", "0"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "second map named 'm'" in out.stderr
