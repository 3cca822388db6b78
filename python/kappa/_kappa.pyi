"""Type stubs of kappa's native module (python/src/lib.rs). Use the package `kappa`, whose
functions build `argv` from keyword arguments named as the CLI's flags."""

from typing import Any

__version__: str
SUMMARY_COLUMNS: list[str]

class Error(Exception):
    """A kappa run that failed (the message says why)."""

class InputError(Error):
    """A located problem in an input file."""

    path: str
    line: int
    column: str | None
    found: str
    expected: str
    hint: str | None

class UsageError(Error):
    """A setting that kappa's parsers refuse, or a combination the call cannot take."""

class Ephemeris:
    """One object of an ephemeris file, in memory."""

    @property
    def object(self) -> str: ...
    @property
    def frame(self) -> str: ...
    @property
    def center(self) -> str: ...
    @property
    def time_scale(self) -> str: ...
    @property
    def epoch(self) -> str: ...
    @property
    def path(self) -> str: ...
    @property
    def sha256(self) -> str: ...
    @property
    def format(self) -> str: ...
    @property
    def segments(self) -> int: ...
    def __len__(self) -> int: ...
    def _arrays(self) -> tuple[bytes, bytes, bytes | None]: ...

Columns = list[tuple[str, str, Any]]
"""(name, kind, data): kind "f8" or "i8" with little-endian bytes, or "str" with a list."""

Messages = dict[str, list[str]]
"""{"warnings": [...], "notes": [...]}"""

def read(argv: list[str]) -> tuple[list[Ephemeris], Messages]: ...
def analyze(argv: list[str], ephemeris: Ephemeris | None = None, write: bool = False) -> dict[str, Any]:
    """report (str), table (Columns), summary (str), rows (JSON str), file_messages, messages."""
def fit(argv: list[str], out: str | None = None) -> dict[str, Any]:
    """table (Columns), messages."""
def curvature(argv: list[str], out: str | None = None) -> dict[str, Any]:
    """table (Columns), messages."""
def simulate(argv: list[str], out: str | None = None, truth: str | None = None) -> dict[str, Any]:
    """ephemerides (list[Ephemeris]), truth (Columns), burns (list[str]), summary (str)."""
def screen(argv: list[str]) -> dict[str, Any]:
    """report (str), table (Columns), exit_code (int), summary (str), messages."""
def batch_folders(files: list[str], objects: list[tuple[int, str]]) -> list[str]: ...
def summary_csv(rows_json: str) -> str: ...
def write_summaries(out: str, rows_json: str, files: list[tuple[str, list[str], list[str]]]) -> None: ...
