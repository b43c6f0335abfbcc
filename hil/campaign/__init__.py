"""Campaigns (``espsim campaign``): a matrix of run parameters expanded into lockstep runs, run
on the local cores or a Dask cluster, one results row per run, resumable, with plots."""
