"""Benchmarks shipped with the package (``pilotclone bench ...``, ``benchmarks/*.py``)."""
