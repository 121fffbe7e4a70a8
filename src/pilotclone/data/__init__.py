"""Data layer: dataset files (Parquet), windows, scalers."""

from pilotclone.data.files import SCHEMA_VERSION, read_trajectory_table, write_trajectory

__all__ = ["SCHEMA_VERSION", "read_trajectory_table", "write_trajectory"]
