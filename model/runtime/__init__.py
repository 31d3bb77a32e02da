"""Where independent tasks run (this process or a Dask cluster) and how they are cancelled."""
