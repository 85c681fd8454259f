"""Data tables transcribed from the thesis behind the ridegym ride model.

The CSV files in this folder hold the thesis's printed tables (numbers kept as
printed; damping in N s/mm). See README.md for provenance, column meanings and
the documented corrections in corrections.csv.
"""

from pathlib import Path

TABLE_DIR = Path(__file__).resolve().parent

__all__ = ["TABLE_DIR"]
