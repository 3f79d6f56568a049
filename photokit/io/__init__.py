"""Exchange formats: BAL ("Bundle Adjustment in the Large") and DBAT-style project folders."""

from .bal import read_bal, write_bal
from .dbat import DBATProject, read_dbat

__all__ = ["read_bal", "write_bal", "read_dbat", "DBATProject"]
