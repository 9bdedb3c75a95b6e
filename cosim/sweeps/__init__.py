"""Parameter sweeps: sweep files (the ``*.toml`` here), their runs on Dask, their plots."""
