"""The run folder: its file names, its lock, its metadata and provenance, and the readers and
writers of its rows (in every format a version of the harness wrote). `RunFolder` is the one
owner of a run's files: every other part goes through it, and none names a file in it.

- `hold` locks `OUT/.lock` (``flock``) for as long as a run writes the folder. The
  kernel drops the lock when the process ends, however it ends, so a killed run leaves no
  stale lock; a second run on the folder is refused while the first holds it.
- `write_json` writes through a temporary file and a rename, so `run.json` is always
  either the old or the new one, never a torn one; `environment` is the provenance it
  records (versions, git commit, machine).
- `check_resumable` compares the config with `run.json`'s and with the rows
  themselves: every row carries its config's fingerprint (`config_id`), task, method and state
  values, so rows of another config are recognised even when `run.json` is gone.
- `read_rows` is the one reader of `trials.csv` (and `rows.csv`): it returns every row
  in the current format, as the CSV would hold it, so folders written before a format change
  still read. The changes it undoes (old -> current): `overstretched`, `severed`: ``0``/``1``
  -> ``False``/``True``; `severed_frame`: ``-1`` when the rope did not sever -> empty;
  `distortion` -> `distortion_m2`; `state_id` -> `trial_id`. Columns a format lacks
  (`paper_distortion_m2` before it was measured) are simply absent.
"""

from __future__ import annotations

import csv
import errno
import fcntl
import json
import os
import platform
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING

from tsmrpm_bench.errors import UserError
from tsmrpm_bench.tasks import identity, trial_columns

if TYPE_CHECKING:
    import pandas as pd
    from tsmrpm_bench.config import BenchConfig
    from tsmrpm_bench.records import Row

# The files of a run folder.
LOCK = ".lock"
RUN = "run.json"  # the config, versions, commit, machine, start and end, totals
ROWS = "rows.csv"  # rows appended as trials finish (a resumed run continues it)
TRIALS = "trials.csv"  # every row, sorted by (trial_id, method): the run's result
STATES = "states.csv"  # a dry run's list of the trials it would run
DEMOS = "demos"  # the recorded demonstration of the task


class FolderError(UserError, RuntimeError):
    """A run folder that this run must not write: busy, of another run, or unreadable."""


def demonstration_file(demos: Path, task: str) -> Path:
    """Where the demonstration of `task` is saved in a folder of demonstrations."""
    return Path(demos) / f"{task}.npz"


@dataclass(frozen=True)
class RunFolder:
    """One run's folder and its files: the rows as trials finish (`rows.csv`), every row
    sorted (`trials.csv`), a dry run's list (`states.csv`), the metadata (`run.json`), the
    recorded demonstrations (`demos/`) and the report's outputs. It locks the folder while a
    run writes it, and recognises another config's rows by their fingerprint."""

    path: Path

    def __post_init__(self):
        object.__setattr__(self, "path", Path(self.path))

    @property
    def rows_file(self) -> Path:
        return self.path / ROWS

    @property
    def trials_file(self) -> Path:
        return self.path / TRIALS

    @property
    def states_file(self) -> Path:
        return self.path / STATES

    @property
    def run_file(self) -> Path:
        return self.path / RUN

    @property
    def demos(self) -> Path:
        return self.path / DEMOS

    def demonstration_file(self, task: str) -> Path:
        return demonstration_file(self.demos, task)

    def output(self, name: str) -> Path:
        """A file or folder the report writes (table1.md, figures, ...)."""
        return self.path / name

    def hold(self):
        """Hold the folder's lock for the block (`hold`)."""
        return hold(self.path)

    def info(self) -> dict:
        """run.json's data, {} where there is none."""
        return read_json(self.run_file)

    def write_info(self, data: dict) -> None:
        write_json(self.run_file, data)

    def logged_rows(self) -> list[dict[str, str]]:
        """The complete rows of rows.csv (none where there is no such file)."""
        return logged_rows(self.rows_file)

    def has_rows(self) -> bool:
        return self.rows_file.exists()

    def row_log(self, columns: list[str]) -> RowLog:
        """rows.csv, opened for appending rows of these columns."""
        return RowLog(self.rows_file, columns)

    def write_trials(self, rows: list[dict], columns: list[str]) -> list[dict]:
        """trials.csv: `rows` sorted by (trial_id, method), one per pair; returns them."""
        unique = {(int(r["trial_id"]), r["method"]): r for r in rows}
        ordered = [unique[key] for key in sorted(unique)]
        temporary = self.trials_file.with_suffix(".tmp")
        with temporary.open("w", newline="") as file:
            writer = csv.DictWriter(file, fieldnames=columns)
            writer.writeheader()
            writer.writerows(ordered)
        temporary.replace(self.trials_file)
        return ordered

    def write_states(self, listing: bytes) -> Path:
        self.states_file.write_bytes(listing)
        return self.states_file

    def drop_states_unless(self, listing: bytes) -> None:
        """Remove a dry run's states.csv that lists other trials than `listing`."""
        if self.states_file.exists() and self.states_file.read_bytes() != listing:
            self.states_file.unlink()

    def trials(self, partial: bool = False) -> pd.DataFrame:
        """The rows as a typed DataFrame: trials.csv's, or with `partial` rows.csv's (a torn
        last line dropped)."""
        if partial:
            return trials_frame(self.rows_file, torn_tail=True)
        return trials_frame(self.trials_file)

    def check_resumable(self, config: BenchConfig) -> None:
        """FolderError unless run.json and rows.csv are `config`'s."""
        check_resumable(self.path, config, self.info(), self.logged_rows())

    def config(self) -> BenchConfig:
        """The config run.json records, its plug-ins loaded first; FolderError where this is
        no run's folder or its config is of a version this one cannot read, PluginError where
        a plug-in cannot load."""
        from tsmrpm_bench.config import BenchConfig
        from tsmrpm_bench.plugins import PluginError

        if not self.run_file.is_file():
            raise FolderError(f"{self.path} is not a run folder: expected {self.run_file}")
        info = self.info()
        try:
            return BenchConfig.from_dict(info["config"])
        except PluginError:
            raise
        except (TypeError, KeyError, ValueError) as error:
            raise FolderError(
                f"{self.run_file}: its config cannot be read by this version ({error})"
            ) from None


class RowLog:
    """The append-only `rows.csv`: one line per finished row, flushed and fsynced."""

    def __init__(self, path: Path, columns: list[str]):
        self.path = path
        header = _header(path)
        if header and header != columns:
            raise FolderError(
                f"{path} holds rows of another row format (its columns differ from this "
                "version's); resume it with the version that wrote it, or choose another "
                "output folder"
            )
        with writing(path):
            if path.exists():
                _drop_torn_tail(path)
            fresh = not path.exists() or path.stat().st_size == 0
            self.file = path.open("a", newline="")
            self.writer = csv.DictWriter(self.file, fieldnames=columns)
            if fresh:
                self.writer.writeheader()
                self.file.flush()

    def append(self, rows: list[Row]) -> None:
        with writing(self.path):
            self.writer.writerows(row.as_dict() for row in rows)
            self.file.flush()
            os.fsync(self.file.fileno())

    def close(self) -> None:
        with suppress(OSError):  # what a full disk refused is lost with the states in flight
            self.file.close()


class WriteError(UserError, RuntimeError):
    """A file of the folder that cannot be written (a full disk, a file-size limit)."""


@contextmanager
def writing(path: Path) -> Iterator[None]:
    """Turn a failed write of `path` into a WriteError saying the finished states are saved."""
    try:
        yield
    except OSError as error:
        raise WriteError(
            f"cannot write {path}: {error.strerror or error}; the finished states are saved: "
            "make room (or raise the limit) and run again with --resume"
        ) from None


def _drop_torn_tail(path: Path) -> None:
    """Cut a last line that a kill left half written (in place: the rows before it stay)."""
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        os.truncate(path, data.rfind(b"\n") + 1)


def _header(path: Path) -> list[str]:
    """The column names of a CSV's first line; [] for a missing or empty file."""
    if not path.exists():
        return []
    with path.open(newline="") as file:
        return next(csv.reader(file), [])


def prepare(out: Path) -> None:
    """Create the output folder; a clear error where `out` cannot be one."""
    if out.exists() and not out.is_dir():
        raise FolderError(f"--out {out} is a file; expected a folder (or a path to create)")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise FolderError(f"cannot create the output folder {out}: {error.strerror}") from None


@contextmanager
def hold(out: Path) -> Iterator[None]:
    """Hold the folder's lock for the block; FolderError if another run holds it."""
    prepare(out)
    path = out / LOCK
    descriptor = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as error:
            if error.errno not in (errno.EWOULDBLOCK, errno.EACCES):
                raise
            holder = os.pread(descriptor, 64, 0).decode(errors="replace").strip() or "?"
            raise FolderError(
                f"{out} is being written by another run (process {holder}); wait for it to "
                "finish, or choose another output folder"
            ) from None
        os.ftruncate(descriptor, 0)
        os.pwrite(descriptor, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(descriptor)  # releases the lock


def write_json(path: Path, data: dict) -> None:
    """Write `data` to `path` atomically: a reader sees the old file or the new, whole."""
    temporary = path.with_name(f".{path.name}.tmp")
    with temporary.open("w") as file:
        file.write(json.dumps(data, indent=2) + "\n")
        file.flush()
        os.fsync(file.fileno())
    temporary.replace(path)


def read_json(path: Path) -> dict:
    """A run's `run.json`, {} when absent; FolderError naming it when it cannot be read."""
    if not path.exists():
        return {}
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise FolderError(
            f"{path} cannot be read ({error}); restore it, or delete it to resume from the "
            "rows alone (they carry the config's fingerprint)"
        ) from None
    if not isinstance(data, dict):
        raise FolderError(f"{path} is not a run's metadata (a JSON object)")
    return data


def check_resumable(out: Path, config: BenchConfig, info: dict, rows: list[dict]) -> None:
    """FolderError unless `info` (run.json's data) and `rows` (rows.csv's) are this config's."""
    saved = info.get("config")
    ours = config.to_dict()
    if saved is not None and _without_trials(saved) != _without_trials(ours):
        differing = sorted(key for key in (set(saved) | set(ours)) - {"trials"}
                           if saved.get(key) != ours.get(key))  # fmt: skip
        raise FolderError(
            f"{out} holds a run of another config (run.json: {info.get('config_file') or '?'}, "
            f"config_id {info.get('config_id', '?')}; this one's is {config.fingerprint()}, "
            f"differing in {', '.join(differing)}); resume it with the config it was started "
            "with, or choose another output folder"
        )
    fingerprint = config.fingerprint()
    for line, row in enumerate(rows, start=2):
        problem = _foreign(row, config, fingerprint)
        if problem:
            raise FolderError(
                f"{out / ROWS} line {line} is a row of another run ({problem}); resume "
                "it with the config it was started with, or choose another output folder"
            )


def _without_trials(config: dict) -> dict:
    """A config's data but its `trials` subset, which a resumed run may change (as the rows'
    fingerprint leaves it out)."""
    return {key: value for key, value in config.items() if key != "trials"}


def _foreign(row: dict, config: BenchConfig, fingerprint: str) -> str:
    """Why `row` is not one of `config`'s rows; empty when it is."""
    if row.get("config_id", fingerprint) != fingerprint:
        return f"config {row['config_id']}, this one {fingerprint}"
    if row.get("task") != config.task:
        return f"task {row.get('task')!r}, this one {config.task!r}"
    if row.get("method") not in config.methods:
        return f"method {row.get('method')!r}, not among {', '.join(config.methods)}"
    try:
        trial_id = int(row["trial_id"])
        expected = identity(config.trial(trial_id))
    except (KeyError, TypeError, ValueError):
        return f"trial {row.get('trial_id')!r} is not a trial of this config"
    for column in trial_columns(config.task_object, type(config.observation)):
        if column in row and str(expected[column]) != row[column]:
            ours = expected[column]
            return f"trial {trial_id}'s {column} is {row[column]!r}, this config's {ours!r}"
    return ""


RENAMED = {"distortion": "distortion_m2", "state_id": "trial_id"}
BOOLEAN_COLUMNS = ("overstretched", "severed")
TEXT_COLUMNS = ("task", "method", "status", "error", "setting", "engine", "config_id")
_OLD_BOOLEANS = {"0": "False", "1": "True"}


class RowsError(UserError, ValueError):
    """A file that is not a run's trials CSV."""


def read_rows(path: Path, torn_tail: bool = False) -> tuple[list[str], list[dict[str, str]]]:
    """The columns and rows of a run folder's `trials.csv` (or of that file), normalised to
    the current format; cells are the CSV's text. RowsError, naming the file and the line,
    for anything that is not a whole trials CSV; with `torn_tail`, a last line cut short (as
    a killed run leaves `rows.csv`) is dropped instead."""
    path = Path(path)
    file = path / TRIALS if path.is_dir() and path.suffix != ".csv" else path
    if not file.exists():
        raise RowsError(f"{file} does not exist: expected a run folder holding trials.csv")
    if not file.is_file():
        raise RowsError(f"{file} is not a file: expected a run's trials CSV")
    try:
        with file.open(newline="") as handle:
            text = handle.read()
    except UnicodeDecodeError:
        raise RowsError(f"{file} is not a text CSV: it holds bytes that are not UTF-8") from None
    if not text.strip():
        raise RowsError(f"{file} is empty: expected a header line and rows")
    lines = text.splitlines(keepends=True)
    if torn_tail and not text.endswith("\n"):
        lines = lines[:-1]
    try:
        reader = csv.DictReader(lines)
        columns = [RENAMED.get(c, c) for c in reader.fieldnames or ()]
        missing = {"trial_id", "method", "status"} - set(columns)
        if missing:
            raise RowsError(f"{file} is not a trials CSV: it lacks {', '.join(sorted(missing))}")
        rows = []
        for row in reader:
            extra = row.pop(None, None) or []  # cells beyond the header's
            short = sum(value is None for value in row.values())  # cells the line lacks
            if extra or short:
                cells = len(columns) - short + len(extra)
                raise RowsError(
                    f"{file} line {reader.line_num} has {cells} cells, the header "
                    f"{len(columns)}: the file was cut short or edited"
                )
            rows.append(normalise_row(row))
    except csv.Error as error:
        raise RowsError(f"{file} is not a CSV ({error})") from None
    if not torn_tail and not text.endswith("\n"):
        raise RowsError(f"{file} ends in the middle of a line: the file was cut short")
    return columns, rows


def normalise_row(row: dict[str, str]) -> dict[str, str]:
    """One CSV row (text cells) in the current format."""
    row = {RENAMED.get(key, key): value for key, value in row.items()}
    for column in BOOLEAN_COLUMNS:
        if column in row:
            row[column] = _OLD_BOOLEANS.get(row[column], row[column])
    if row.get("severed_frame") == "-1" or (
        row.get("severed") == "False" and row.get("severed_frame", "") != ""
    ):
        row["severed_frame"] = ""
    return row


def logged_rows(path: Path) -> list[dict[str, str]]:
    """The complete rows of a run's `rows.csv` (a last line a kill cut short left out); none
    where there is no such file."""
    path = Path(path)
    if not path.exists() or path.stat().st_size == 0:
        return []
    return read_rows(path, torn_tail=True)[1]


def trials_frame(path: Path, torn_tail: bool = False) -> pd.DataFrame:
    """`trials.csv` as a typed DataFrame in the current format: booleans as pandas'
    nullable ``boolean``, integers as ``Int64``, the rest numbers, text kept as text. A
    column of another task or observation (a camera's `camera`, `depth_noise`) is read by
    its cells: booleans where they are all True or False, numbers where they all parse,
    else text."""
    import pandas as pd  # the report's, not the sweep's

    columns, rows = read_rows(path, torn_tail)
    frame = pd.DataFrame(rows, columns=columns)
    for column in columns:
        cells = frame[column].fillna("").astype(str)
        filled = cells[cells != ""]
        if column in BOOLEAN_COLUMNS or (
            column not in TEXT_COLUMNS and len(filled) and filled.isin(["True", "False"]).all()
        ):
            frame[column] = cells.map({"True": True, "False": False}).astype("boolean")
        elif column in TEXT_COLUMNS:
            frame[column] = cells
        else:
            numbers = pd.to_numeric(cells.replace("", None), errors="coerce")
            spelt = cells.str.lower().isin(["", "nan", "inf", "-inf", "+inf"])
            text = bool((numbers.isna() & ~spelt).any())  # a cell that is no number
            frame[column] = cells if text else numbers
    for column in ("trial_id", "severed_frame", "grasp_index", "sim_steps"):
        if column in frame:
            frame[column] = frame[column].astype("Int64")
    return frame


def environment() -> dict:
    """Package versions, git commit and machine: the provenance run.json records."""
    from tsmrpm_bench.engines import packages

    versions = {}
    for package in ("tsmrpm", "numpy", "scipy", "numba", *packages()):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = "not installed"
    commit = git_commit()
    try:
        dirty = bool(
            subprocess.run(
                ["git", "status", "--porcelain", "--untracked-files=no"],
                capture_output=True,
                text=True,
                check=True,
                cwd=Path(__file__).resolve().parent,
            ).stdout.strip()
        )
    except (OSError, subprocess.CalledProcessError):
        dirty = None
    return {
        "versions": versions,
        "python": sys.version.split()[0],
        "git_commit": commit,
        "git_uncommitted_changes": dirty,
        "machine": {
            "cpu_count": os.cpu_count(),
            "platform": platform.platform(),
            "cpu": compiled_for(),
        },
    }


def compiled_for() -> str:
    """The CPU the registration's kernels are compiled for: LLVM's name of this one (e.g.
    "znver2") unless NUMBA_CPU_NAME names another. On one such CPU the rows are reproduced bit
    for bit; code compiled for another rounds differently."""
    import numba
    from llvmlite import binding

    # numba.config sets its attributes from the environment at import: mypy cannot see them.
    return numba.config.CPU_NAME or binding.get_host_cpu_name()  # type: ignore[attr-defined]


def git_commit() -> str:
    """The commit of the checkout this package runs from; "unknown" outside one."""
    try:
        return subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
            cwd=Path(__file__).resolve().parent,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
