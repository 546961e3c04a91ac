# libgraph (networks of ATs, file formats, reducer, estimators) arrives with issues 3 and 4.
