"""The logbook: run folders of ASCII logs, read by column name, exported to .mat or .csv."""

from gcs.logbook.export import export_csv, export_mat
from gcs.logbook.reader import LogFormatError, read_header, read_log
from gcs.logbook.runs import create_run_folder, list_runs, log_files, read_metadata, write_metadata
from gcs.logbook.team import TEAM_FILE, TeamFileWriter, read_team
from gcs.logbook.writer import LogWriteError, LogWriter, TeamLogWriter

__all__ = [
    "TEAM_FILE",
    "LogFormatError",
    "LogWriteError",
    "LogWriter",
    "TeamFileWriter",
    "TeamLogWriter",
    "create_run_folder",
    "export_csv",
    "export_mat",
    "list_runs",
    "log_files",
    "read_header",
    "read_log",
    "read_metadata",
    "read_team",
    "write_metadata",
]
