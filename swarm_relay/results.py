"""The results store of sweeps: JSON Lines, one header line, then one record per finished run.

File format (``swarm-relay-results``, version 1)::

    {"format": "swarm-relay-results", "version": 1, "created": "2026-01-01T00:00:00+00:00"}
    {"controller": "home-route", "arena": "2x5", "n_robots": 20, "seed": 2, "code_version": "0.1.0+1a2b3c4d", ...}
    ...

* A run is identified by its **key** ``(controller, arena, n_robots, seed, code_version)``; ``code_version`` is
  the package version plus a short hash of everything else that shapes a run (the env config apart from arena and
  group size, the fidelity mode, the controller's options; see :func:`code_version`), so results of different
  code or settings never mix, and a rerun of the same sweep skips every key already present. ``env_version`` is
  the same without the controller options: the report compares controllers that share it.
* Only the sweep's parent process writes. Each record is appended as one ``write`` of one line on a file opened
  with ``O_APPEND``, then flushed and ``fsync``-ed, so a killed sweep leaves at most a truncated last line. That
  line is reported (a :class:`ResultsWarning`) and dropped, and the run it belonged to is redone on resume. A
  complete last line without its newline (a hand edit) is kept and gets its newline before the next append.
* A sweep holds an exclusive advisory lock (``flock``) on the file while it appends, so two sweeps cannot
  interleave into one file.
* Anything else that does not parse (a foreign file, a damaged line in the middle, a newer format version) raises
  :class:`ResultsFileError` naming the file and the line.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import errno
import hashlib
import json
import os
import warnings
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "RECORD_FIELDS",
    "LoadedResults",
    "ResultsFileError",
    "ResultsStore",
    "ResultsWarning",
    "RunKey",
    "code_version",
    "config_hash",
    "env_version",
    "load_many",
    "package_version",
    "read_results",
]

FORMAT_NAME = "swarm-relay-results"
FORMAT_VERSION = 1

#: Required fields of a record and their types (JSON types after loading).
RECORD_FIELDS: dict[str, tuple[type, ...]] = {
    "controller": (str,),
    "arena": (str,),
    "n_robots": (int,),
    "seed": (int,),
    "code_version": (str,),
    "fidelity": (str,),
    "connected": (bool,),
    "time_to_connectivity": (int,),
    "max_cycles": (int,),
    "distance_m": (int, float),
    "collisions": (int,),
}


class ResultsFileError(ValueError):
    """A results file that cannot be used (not ours, damaged, or written by a newer format)."""


class ResultsWarning(UserWarning):
    """Something about a results file worth knowing that did not stop the load (a truncated last line)."""


@dataclass(frozen=True, order=True)
class RunKey:
    """What identifies one run in a results file."""

    controller: str
    arena: str
    n_robots: int
    seed: int
    code_version: str

    @classmethod
    def of(cls, record: Mapping[str, Any]) -> RunKey:
        return cls(record["controller"], record["arena"], int(record["n_robots"]), int(record["seed"]),
                   record["code_version"])


def package_version() -> str:
    """The installed swarm-relay version (the source tree's when not installed)."""
    from importlib import metadata

    try:
        return metadata.version("swarm-relay")
    except metadata.PackageNotFoundError:  # pragma: no cover - running from a bare checkout
        return "0+unknown"


def config_hash(payload: Mapping[str, Any]) -> str:
    """Eight hex digits of SHA-256 over a canonical JSON dump of ``payload``."""
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:8]


#: RelayConfig fields added after results files existed, with the value that behaves as before their time: they
#: are left out of the version hash at that value, so the records of earlier runs keep their keys (and resume).
_FIELDS_ADDED_LATER: dict[str, Any] = {
    "actuation_delay_steps": 0, "track_maintenance": False, "maintenance_sample_steps": 10, "fault_kind": "none",
    "fault_count": 0, "fault_at_step": None, "fault_after_connection_steps": None, "fault_interval_steps": 0,
    "fault_hazard": 0.0, "fault_targets": "any", "radio_model": "disc", "radio_p0_dbm": -40.0,
    "radio_path_loss_exponent": 2.5, "radio_reference_distance_m": 1.0, "radio_threshold_dbm": None,
    "radio_shadowing_sd_db": 4.0, "radio_shadowing_corr": 0.95, "route_loss": 0.0,
    "sink_motion": "fixed", "sink_path": None, "sink_path_mode": "loop", "sink_speed_mps": 0.05,
    "sink_range_m": None, "obstacles": (), "obstacle_thickness_m": 0.04, "radio_blocked_by_walls": False,
}


def _env_payload(env_config: Any, fidelity: str) -> dict[str, Any]:
    cfg = dataclasses.asdict(env_config) if dataclasses.is_dataclass(env_config) else dict(env_config)
    for k in ("arena_width_m", "arena_height_m", "n_robots"):
        cfg.pop(k, None)
    for k, old in _FIELDS_ADDED_LATER.items():
        if k in cfg and (cfg[k] == old or (isinstance(old, tuple) and isinstance(cfg[k], list) and not cfg[k]
                                           and not old)):  # () read back from JSON is []
            del cfg[k]
    return {"env": cfg, "fidelity": fidelity}


def env_version(env_config: Any, *, fidelity: str, arms: Mapping[str, Mapping[str, Any]] | None = None) -> str:
    """``<package version>+<hash>`` of the env config apart from arena size and group size (those are in the key),
    and the fidelity mode's name: runs with equal env versions are comparable across controllers. ``arms``: env
    overrides that single controller arms get on top of ``env_config`` (a sweep's arm overrides), also hashed."""
    payload = _env_payload(env_config, fidelity)
    if arms:
        payload["arms"] = {c: dict(v) for c, v in arms.items() if v}
    return f"{package_version()}+{config_hash(payload)}"


def code_version(env_config: Any, *, fidelity: str, controller_options: Mapping[str, Any] | None = None) -> str:
    """The key's version: like :func:`env_version`, and the hash also covers the controller's options (if any)."""
    opts = dict(controller_options or {})
    if not opts:
        return env_version(env_config, fidelity=fidelity)
    return f"{package_version()}+{config_hash({**_env_payload(env_config, fidelity), 'controller': opts})}"


@dataclass
class LoadedResults:
    """The records of a results file, in file order, without duplicates."""

    path: Path
    records: list[dict[str, Any]] = field(default_factory=list)
    truncated_line: int | None = None
    """1-based number of a truncated last line that was dropped (a run killed while it was being written)."""
    duplicates: int = 0
    """Records whose key appeared earlier in the file (ignored; only possible if the file was edited by hand)."""

    def keys(self) -> set[RunKey]:
        return {RunKey.of(r) for r in self.records}


def _header() -> dict[str, Any]:
    now = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    return {"format": FORMAT_NAME, "version": FORMAT_VERSION, "created": now}


def _check_header(path: Path, line: bytes) -> None:
    foreign = ResultsFileError(
        f"{path}: line 1 is not a swarm-relay results header (expected a JSON object with "
        f"\"format\": \"{FORMAT_NAME}\"); is this a results file written by 'swarm-relay sweep'?"
    )
    try:
        head = json.loads(line)
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError):
        raise foreign from None
    if not isinstance(head, dict) or head.get("format") != FORMAT_NAME:
        raise foreign
    version = head.get("version")
    if not isinstance(version, int) or isinstance(version, bool):
        raise ResultsFileError(f"{path}: line 1: the header's version must be an integer, got {version!r}")
    if version > FORMAT_VERSION:
        raise ResultsFileError(
            f"{path}: written in results format version {version}, this swarm-relay reads up to "
            f"version {FORMAT_VERSION}: upgrade swarm-relay"
        )


def _check_record(where: str, rec: Any) -> dict[str, Any]:
    if not isinstance(rec, dict):
        raise ResultsFileError(f"{where}: a record must be a JSON object, got {type(rec).__name__}")
    for name, types in RECORD_FIELDS.items():
        if name not in rec:
            raise ResultsFileError(f"{where}: the record has no field {name!r}")
        v = rec[name]
        if not isinstance(v, types) or (isinstance(v, bool) and bool not in types):
            want = " or ".join(t.__name__ for t in types)
            raise ResultsFileError(f"{where}: field {name!r} must be {want}, got {v!r}")
    for name in _MEASURES:  # the report computes with these as float64: a damaged value must not reach it
        v = rec[name]
        if not 0 <= v <= 2**53:  # (NaN and inf fail too)
            raise ResultsFileError(f"{where}: field {name!r} must be in [0, 2**53], got {_short(v)}")
    return rec


#: the numeric fields of a record that the report computes with
_MEASURES = ("time_to_connectivity", "max_cycles", "distance_m", "collisions")


def _short(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 40 else f"{text[:20]}... ({len(text)} characters)"


def _iter_lines(data: bytes) -> Iterator[tuple[int, bytes, bool]]:
    """(1-based line number, content, ends with a newline)."""
    lines = data.split(b"\n")
    last = len(lines) - 1
    for i, line in enumerate(lines):
        if i == last:
            if line:
                yield i + 1, line, False
        else:
            yield i + 1, line, True


def read_results(path: str | os.PathLike[str]) -> LoadedResults:
    """Load and validate a results file. A truncated last line is dropped with a :class:`ResultsWarning`.

    Raises:
        FileNotFoundError: no such file.
        ResultsFileError: not a swarm-relay results file, or a damaged line other than a truncated last one.
    """
    p = Path(path)
    data = p.read_bytes()
    out = LoadedResults(path=p)
    if not data:
        raise ResultsFileError(f"{p}: the file is empty (a results file starts with a header line)")
    seen: set[RunKey] = set()
    for lineno, line, complete in _iter_lines(data):
        if lineno == 1:
            _check_header(p, line)
            continue
        if not line.strip():
            if complete:
                raise ResultsFileError(f"{p}: line {lineno} is empty (records are one JSON object per line)")
            continue
        try:
            rec = json.loads(line)
        except RecursionError:
            raise ResultsFileError(f"{p}: line {lineno} is nested too deeply to be a record") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            if not complete:
                out.truncated_line = lineno
                warnings.warn(
                    f"{p}: line {lineno} is a truncated record (a sweep was killed while writing it); it is "
                    "ignored and that run will be redone by the next sweep",
                    ResultsWarning, stacklevel=2,
                )
                continue
            raise ResultsFileError(f"{p}: line {lineno} is not valid JSON ({exc.msg} at column {exc.colno})") from None
        rec = _check_record(f"{p}: line {lineno}", rec)
        key = RunKey.of(rec)
        if key in seen:
            out.duplicates += 1
            continue
        seen.add(key)
        out.records.append(rec)
    return out


class ResultsStore:
    """Append-only access to one results file for a sweep (use as a context manager).

    Opening creates the file with its header if it does not exist, validates it otherwise, cuts off a truncated
    last line, and takes an exclusive lock until :meth:`close`.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._fd: int | None = None
        self.loaded = LoadedResults(path=self.path)
        self._keys: set[RunKey] = set()

    def __enter__(self) -> ResultsStore:  # noqa: PYI034 - typing.Self needs Python 3.11
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def open(self) -> None:
        p = self.path
        if p.exists() and p.is_dir():
            raise ResultsFileError(f"{p} is a directory: give the path of a results file (e.g. {p / 'results.jsonl'})")
        p.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(p, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o644)
        try:
            self._lock(fd)
            if os.fstat(fd).st_size == 0:
                self._write(fd, _header())
                self.loaded = LoadedResults(path=p)
            else:
                self.loaded = read_results(p)
                data = p.read_bytes()
                if self.loaded.truncated_line is not None:
                    # cut the partial line (read_results warned) so that the next record starts on a line of its own
                    os.ftruncate(fd, data.rfind(b"\n") + 1)
                    os.fsync(fd)
                elif not data.endswith(b"\n"):
                    # a complete last line (header or record) without its newline, e.g. after a hand edit: end it,
                    # else the next record would be appended onto it
                    os.write(fd, b"\n")
                    os.fsync(fd)
        except BaseException:
            os.close(fd)
            raise
        self._fd = fd
        self._keys = self.loaded.keys()

    def _lock(self, fd: int) -> None:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - Windows: no advisory lock
            return
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ResultsFileError(
                f"{self.path} is in use by another sweep (it holds the file's lock): wait for it or use another file"
            ) from None

    @staticmethod
    def _write(fd: int, obj: Mapping[str, Any]) -> None:
        line = (json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False) + "\n").encode()
        n = os.write(fd, line)  # one write on an O_APPEND file: the record lands whole or (if killed) truncated
        if n != len(line):  # only on a full disk: the partial line is cut when the file is next opened
            raise OSError(errno.ENOSPC, f"short write ({n} of {len(line)} bytes; is the disk full?)")
        os.fsync(fd)

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # also releases the lock
            self._fd = None

    @property
    def records(self) -> list[dict[str, Any]]:
        return self.loaded.records

    def __contains__(self, key: RunKey) -> bool:
        return key in self._keys

    def append(self, record: Mapping[str, Any]) -> bool:
        """Append one validated record; returns False (and writes nothing) if its key is already stored."""
        if self._fd is None:
            raise RuntimeError("ResultsStore is not open: use it as a context manager or call open()")
        rec = _check_record(f"record for {self.path}", dict(record))
        key = RunKey.of(rec)
        if key in self._keys:
            return False
        try:
            self._write(self._fd, rec)
        except OSError as exc:  # ENOSPC, EIO: say which file; the records before this one are safe
            raise OSError(exc.errno, f"cannot append to the results file ({exc.strerror or exc})",
                          str(self.path)) from exc
        self._keys.add(key)
        self.loaded.records.append(rec)
        return True


def load_many(paths: Iterable[str | os.PathLike[str]]) -> list[dict[str, Any]]:
    """Records of several results files, concatenated (later duplicates of a key are dropped)."""
    seen: set[RunKey] = set()
    out: list[dict[str, Any]] = []
    for p in paths:
        for rec in read_results(p).records:
            k = RunKey.of(rec)
            if k not in seen:
                seen.add(k)
                out.append(rec)
    return out

