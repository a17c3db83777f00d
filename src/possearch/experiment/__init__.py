"""Monte Carlo experiments: the runner, executors (local processes, Dask), the store."""
