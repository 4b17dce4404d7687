"""Campaigns: many runs of one scenario on Dask (see the README)."""
