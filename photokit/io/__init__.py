"""Exchange formats: BAL ("Bundle Adjustment in the Large")."""

from .bal import read_bal, write_bal

__all__ = ["read_bal", "write_bal"]
