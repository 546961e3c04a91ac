"""atnet: where is frame B relative to frame A, and how sure are we?

Approximate transformations (ATs: a relative pose with its covariance) and networks of them,
after Smith & Cheeseman, "On the Representation and Estimation of Spatial Uncertainty" (1986).

    import atnet
    net = atnet.read("intel.g2o")             # g2o, TORO or atnet's native format
    sol = net.solve(init="chordal")           # atnet solve's options as keywords
    at = sol.relative(0, 1727)                # .mean (numpy), .covariance (numpy)
    red = atnet.reduce(net, 0, 1727)          # the series-parallel reducer (Section 5)
    net.query([(0, 1727)], method="recursive")  # any method of atnet query
    net.compare(0, 1727, samples=500)         # every method side by side (atnet compare)

Means are numpy arrays as in `atnet ... --json`: (x, y, theta) in 2-D, (x, y, z, qx, qy, qz, qw)
in 3-D; covariances are 3x3 or 6x6 in the paper's parent-frame convention ([t; rotation vector]
in 3-D). The names are the C++ library's (compound, reverse, merge, error_ellipse,
RecursiveEstimator, replay, ...). Every failure the library reports raises atnet.Error with its
message. Batch solving of many files, locally or on a Dask cluster: atnet.batch.
"""
from ._atnet import (  # noqa: F401
    AT,
    Error,
    Network,
    RecursiveEstimator,
    Reduction,
    Solution,
    compare,
    compound,
    error_ellipse,
    error_ellipsoid,
    head_to_head,
    merge,
    parse,
    query,
    read,
    reduce,
    replay,
    reverse,
    tail_to_tail,
)
from ._atnet import __version__  # noqa: F401  (the library's: atnet --version)


def _network_reduce(self, frm, to, **options):
    """atnet.reduce(self, frm, to, ...)."""
    return reduce(self, frm, to, **options)


def _network_recursive(self, finish=True, **options):
    """atnet.replay(self, finish, ...): the log through the recursive estimator."""
    return replay(self, finish, **options)


def _network_query(self, pairs, method="global", **options):
    """atnet.query(self, pairs, method, ...)."""
    return query(self, pairs, method, **options)


def _network_compare(self, frm, to, **options):
    """atnet.compare(self, frm, to, ...)."""
    return compare(self, frm, to, **options)


Network.reduce = _network_reduce
Network.query = _network_query
Network.compare = _network_compare
Network.recursive = _network_recursive

__all__ = [
    "AT", "Error", "Network", "RecursiveEstimator", "Reduction", "Solution", "compare",
    "compound", "error_ellipse", "error_ellipsoid", "head_to_head", "merge", "parse", "query",
    "read", "reduce",
    "replay", "reverse", "tail_to_tail",
]
