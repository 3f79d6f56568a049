"""Exchange formats: BAL ("Bundle Adjustment in the Large"), DBAT project files (XML) and DBAT-style
folders, PhotoModeler exports, and DBAT's report."""

from .bal import read_bal, write_bal
from .dbat import DBATProject, ProjectFileError, build_project, read_dbat
from .dbat_report import dbat_numbers, dbat_report, parse_dbat_report
from .dbat_xml import read_dbat_xml
from .photomodeler import read_photomodeler

__all__ = ["read_bal", "write_bal", "read_dbat", "DBATProject", "ProjectFileError", "build_project", "read_dbat_xml",
           "read_photomodeler", "dbat_numbers", "dbat_report", "parse_dbat_report"]
