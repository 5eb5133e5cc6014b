"""Pure core: parameters, anti-dive line, pitch model and estimator (numpy/scipy/filterpy only)."""
