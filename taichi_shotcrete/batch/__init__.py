"""Batches of spraying runs: the executor (local pool or Dask, a store of finished runs),
replicates over seeds, the field groups and the paper's sweeps."""
