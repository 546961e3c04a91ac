"""Batch solving of many logged networks on a Dask cluster (or a local one).

    from atnet.batch import solve_many
    results = solve_many(["intel.g2o", "M3500.g2o"], out="solved", init="chordal")

Each file is solved as `atnet solve FILE --json` solves it, on a worker; the results come back in
input order, one dict per file with the keys of `atnet solve --json` (file, frames, ats,
iterations, chi2_initial, chi2_final, converged, stop_reason, warnings, seconds), or (file,
error) for a file that failed, which does not stop the others. With `out`, the optimised network
and its JSON report are written into that folder as `atnet solve --out` writes them (the folder
must be reachable by every worker: a shared file system on a cluster). A task whose worker is
lost mid-run is run again on another worker (Dask reschedules it; `retries` more attempts are
allowed for a task that raised).

From a shell:

    python3 -m atnet.batch FILE... [--scheduler tcp://HOST:8786] [--connect-timeout S]
                                   [--out DIR] [--json]
                                   [--init I] [--algorithm A] ...   (atnet solve's options)
"""
import argparse
import json
import os
import sys
import uuid

from . import _atnet

# atnet solve's options, as keywords (the library's solve request).
SOLVE_OPTIONS = tuple(_atnet._solve_option_names())
SOLVE_FLAGS = frozenset(_atnet._solve_flag_names())  # (True or False; the others take a value)


def _solve_one(path, out, force, covariances, skip_bad, options):
    try:
        return _atnet._solve_file(path, out=out, force=force, covariances=covariances,
                                  skip_bad=skip_bad, **options)
    except Exception as e:  # a failure outside the solver (e.g. the options) is this file's
        return {"file": path, "error": str(e)}


def solve_many(paths, out=None, client=None, *, force=False, covariances=False,
               skip_bad=False, retries=2, progress=None, **solve_options):
    """Solves every file of `paths` and returns one dict per file, in input order.

    client: a distributed.Client of a running cluster, or None for a local cluster on this
    machine (one worker in this process with a thread per core, closed afterwards; safe to call
    from a plain script, with or without an `if __name__ == "__main__":` guard).
    out: a folder for the optimised networks and reports (created if missing; existing files
    are kept unless force). solve_options: atnet solve's options (init="chordal", robust="huber",
    ...); a bad option raises ValueError before anything runs.
    progress: print "[k/n] FILE" on stderr as files finish (default: when stderr is a terminal).
    """
    paths = [os.fspath(p) for p in paths]
    unknown = sorted(set(solve_options) - set(SOLVE_OPTIONS))
    if unknown:
        raise TypeError("unknown option(s) %s (options: %s)" % (", ".join(unknown),
                                                                ", ".join(SOLVE_OPTIONS)))
    _atnet._check_solve_options(**solve_options)  # ValueError with the CLI's reason
    if out is not None:
        out = os.path.abspath(os.fspath(out))
    if not paths:
        return []
    if progress is None:
        progress = sys.stderr.isatty()

    from distributed import Client, LocalCluster, as_completed

    own = client is None
    cluster = None
    if own:
        # Threads in this process, not worker processes: the solves release the GIL, so threads
        # use every core as well, and nothing re-imports the caller's script (spawned workers
        # did, restarting for minutes, when a plain script without a __main__ guard called this).
        cluster = LocalCluster(n_workers=1, processes=False, dashboard_address=":0",
                               threads_per_worker=max(1, min(len(paths), os.cpu_count() or 1)))
        client = Client(cluster)
    run = uuid.uuid4().hex[:8]  # one key per task and call (a key seen before is not run again)
    try:
        futures = [
            client.submit(_solve_one, os.path.abspath(p), out, force, covariances, skip_bad,
                          dict(solve_options), key="atnet-solve-%s-%d-%s" % (run, k, os.path.basename(p)),
                          pure=False, retries=retries)
            for k, p in enumerate(paths)
        ]
        if progress:
            for n, f in enumerate(as_completed(futures), 1):
                print("\r[%d/%d] %s\033[K" % (n, len(paths), paths[futures.index(f)]),
                      end="", file=sys.stderr, flush=True)
            print("\r\033[K", end="", file=sys.stderr, flush=True)
        results = client.gather(futures)
    finally:
        if own:
            client.close()
            cluster.close()
    # Report files as the user named them.
    for p, r in zip(paths, results):
        r["file"] = p
    return results


def main(argv=None):
    ap = argparse.ArgumentParser(
        prog="python3 -m atnet.batch",
        description="Solve many logged networks (g2o, TORO, native) on a Dask cluster, as "
                    "'atnet solve' solves each; one summary line per file (or --json).")
    ap.add_argument("files", nargs="+", metavar="FILE")
    ap.add_argument("--scheduler", help="a Dask scheduler's address (tcp://HOST:8786); default: "
                                        "a local cluster on this machine")
    ap.add_argument("--connect-timeout", type=float, default=30.0, metavar="S",
                    help="give up reaching the scheduler after S seconds (default 30)")
    ap.add_argument("--out", help="write the optimised networks and reports into this folder")
    ap.add_argument("--force", action="store_true", help="replace existing output files")
    ap.add_argument("--covariances", action="store_true",
                    help="every frame's marginal in the reports (key marginals)")
    ap.add_argument("--skip-bad", action="store_true", help="skip bad ATs instead of failing")
    ap.add_argument("--json", action="store_true", help="one JSON list of the results")
    for name in SOLVE_OPTIONS:
        if name in SOLVE_FLAGS:
            ap.add_argument("--" + name.replace("_", "-"), dest=name, action="store_true",
                            default=None, help="as for atnet solve")
        else:
            ap.add_argument("--" + name.replace("_", "-"), dest=name, metavar="V",
                            help="as for atnet solve")
    a = ap.parse_args(argv)
    options = {k: getattr(a, k) for k in SOLVE_OPTIONS if getattr(a, k) is not None}
    client = None
    try:
        if a.scheduler:
            from distributed import Client
            client = Client(a.scheduler, timeout=a.connect_timeout)
        results = solve_many(a.files, out=a.out, client=client, force=a.force,
                             covariances=a.covariances, skip_bad=a.skip_bad, **options)
    except (ValueError, TypeError) as e:
        print("atnet.batch: %s" % e, file=sys.stderr)
        return 2
    except OSError as e:
        print("atnet.batch: cannot reach the scheduler: %s" % e, file=sys.stderr)
        return 2
    finally:
        if client is not None:
            client.close()
    code = 0
    for r in results:
        if "error" in r:
            print("atnet.batch: %s" % r["error"], file=sys.stderr)
            code = 1
            continue
        for w in r.get("warnings", []):
            print("atnet.batch: warning: %s: %s" % (r["file"], w), file=sys.stderr)
        if not r["converged"]:
            code = 1
        if not a.json:
            print("%s: %d frames, %d ATs, %d iterations, chi2 %.6g -> %.6g, %s, %.3f s" % (
                r["file"], r["frames"], r["ats"], r["iterations"], r["chi2_initial"],
                r["chi2_final"], r["stop_reason"], r["seconds"]))
    if a.json:
        print(json.dumps(results))
    return code


if __name__ == "__main__":
    sys.exit(main())
