"""The results store: header, atomic appends, truncated last lines, foreign and corrupt files, the lock."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from relay_testing import record, write_results

from swarm_relay.results import (
    FORMAT_NAME,
    ResultsFileError,
    ResultsStore,
    ResultsWarning,
    RunKey,
    code_version,
    env_version,
    read_results,
)
from swarm_relay_env import make_config


def test_new_store_writes_a_header_and_round_trips_records(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "r.jsonl"
    with ResultsStore(path) as store:
        assert store.append(record("home-route", "2x5", 10, 2, 500))
        assert store.append(record("home-route", "2x5", 10, 3, 600))
        assert not store.append(record("home-route", "2x5", 10, 2, 999))  # same key: kept once
    lines = path.read_text().splitlines()
    assert json.loads(lines[0])["format"] == FORMAT_NAME and json.loads(lines[0])["version"] == 1
    assert len(lines) == 3
    loaded = read_results(path)
    assert [r["time_to_connectivity"] for r in loaded.records] == [500, 600]
    keys = loaded.keys()  # a set of RunKey (LoadedResults is not a mapping)
    assert RunKey("home-route", "2x5", 10, 3, "0.0.0+test") in keys
    with ResultsStore(path) as store:  # reopening keeps what is there
        assert len(store.records) == 2


def test_truncated_last_line_is_reported_dropped_and_cut_before_appending(tmp_path: Path) -> None:
    path = write_results(tmp_path / "r.jsonl", [record("random-walk", "4x4", 10, 2, 10_000, connected=False)])
    full = json.dumps(record("random-walk", "4x4", 10, 3, 7000))
    with path.open("a") as fh:
        fh.write(full[: len(full) // 2])  # a run killed in the middle of its write
    with pytest.warns(ResultsWarning, match=r"line 3 is a truncated record"):
        loaded = read_results(path)
    assert loaded.truncated_line == 3 and len(loaded.records) == 1
    with pytest.warns(ResultsWarning), ResultsStore(path) as store:
        store.append(record("random-walk", "4x4", 10, 3, 7000))
    loaded = read_results(path)  # no warning now: the partial line was cut
    assert [r["seed"] for r in loaded.records] == [2, 3]
    assert path.read_text().endswith("\n")



@pytest.mark.parametrize("n_records", [0, 1, 2])
def test_a_complete_last_line_without_its_newline_gets_one_before_appending(tmp_path: Path, n_records: int) -> None:
    """A hand edit (or a write cut just before its newline) left the last line complete but unterminated: the next
    sweep used to append onto that line, and from then on the whole file was refused (hardening #3)."""
    recs = [record("home-route", "2x5", 10, 2 + i, 100 + i) for i in range(n_records)]
    path = write_results(tmp_path / "r.jsonl", recs)
    path.write_bytes(path.read_bytes().rstrip(b"\n"))  # the header alone, or the last record, unterminated
    with ResultsStore(path) as store:
        assert len(store.records) == n_records
        assert store.append(record("home-route", "2x5", 10, 50, 700))
    loaded = read_results(path)  # no warning, no error: every record on its own line
    assert [r["seed"] for r in loaded.records] == [*(2 + i for i in range(n_records)), 50]
    assert path.read_text().endswith("\n") and len(path.read_text().splitlines()) == n_records + 2
    with ResultsStore(path) as store:  # reopening a terminated file changes nothing
        assert len(store.records) == n_records + 1
    assert len(path.read_text().splitlines()) == n_records + 2


def test_an_unterminated_last_line_that_is_not_a_record_is_refused_not_dropped(tmp_path: Path) -> None:
    """Complete JSON that is not a valid record is an error naming the line: never cut off silently."""
    path = write_results(tmp_path / "r.jsonl", [record("home-route", "2x5", 10, 2, 100)])
    with path.open("a") as fh:
        fh.write('{"controller": "home-route"}')
    before = path.read_bytes()
    with pytest.raises(ResultsFileError, match=r"line 3: the record has no field"):
        ResultsStore(path).open()
    assert path.read_bytes() == before

@pytest.mark.parametrize(("content", "message"), [
    ("time,steps\n1,2\n", r"line 1 is not a swarm-relay results header"),
    ('{"format": "something-else", "version": 1}\n', r"line 1 is not a swarm-relay results header"),
    ('{"format": "swarm-relay-results", "version": 99}\n', r"format version 99.*upgrade swarm-relay"),
    ("", r"the file is empty"),
])
def test_foreign_files_are_refused_with_the_file_name(tmp_path: Path, content: str, message: str) -> None:
    path = tmp_path / "foreign.csv"
    path.write_text(content)
    with pytest.raises(ResultsFileError, match=message) as info:
        read_results(path)
    assert str(path) in str(info.value)
    if content:
        with pytest.raises(ResultsFileError, match=message):
            ResultsStore(path).open()
    else:  # an empty file (touched, or killed before its header) simply becomes a new results file
        with ResultsStore(path) as store:
            assert store.records == []
        assert read_results(path).records == []


def test_a_damaged_line_in_the_middle_names_the_line(tmp_path: Path) -> None:
    path = write_results(tmp_path / "r.jsonl", [record("home-route", "2x5", 10, s, 100) for s in (2, 3, 4)])
    lines = path.read_text().splitlines()
    lines[2] = lines[2][:-5]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ResultsFileError, match=r"r\.jsonl: line 3 is not valid JSON"):
        read_results(path)


def test_a_record_with_a_missing_or_mistyped_field_names_it(tmp_path: Path) -> None:
    bad = record("home-route", "2x5", 10, 2, 100)
    del bad["distance_m"]
    path = write_results(tmp_path / "r.jsonl", [bad])
    with pytest.raises(ResultsFileError, match=r"line 2: the record has no field 'distance_m'"):
        read_results(path)
    bad = record("home-route", "2x5", 10, 2, 100)
    bad["connected"] = "yes"
    write_results(path, [bad])
    with pytest.raises(ResultsFileError, match=r"line 2: field 'connected' must be bool"):
        read_results(path)


def test_two_sweeps_cannot_append_to_one_file(tmp_path: Path) -> None:
    path = tmp_path / "r.jsonl"
    with ResultsStore(path), pytest.raises(ResultsFileError, match="in use by another sweep"):
        ResultsStore(path).open()


def test_code_version_changes_with_the_config_but_not_with_arena_or_group_size() -> None:
    a = make_config(arena="2x5", n_robots=10)
    b = make_config(arena="4x4", n_robots=20)
    c = make_config(arena="2x5", n_robots=10, wall_contact="reference")
    assert code_version(a, fidelity="default") == code_version(b, fidelity="default")
    assert code_version(a, fidelity="default") != code_version(c, fidelity="default")
    assert code_version(a, fidelity="default") != code_version(a, fidelity="reference")
    assert code_version(a, fidelity="default", controller_options={"pick_interval_steps": 50}) != \
        env_version(a, fidelity="default")


def test_deeply_nested_results_lines_and_set_values_are_clean_errors(tmp_path: Path) -> None:
    """Nesting deeper than the JSON parser's recursion limit raised RecursionError (hardening #9)."""
    from swarm_relay.cli import parse_set

    deep = "[" * 100_000 + "]" * 100_000
    head = json.dumps({"format": "swarm-relay-results", "version": 1})
    for content, match in ((f"{head}\n{deep}\n", "line 2 is nested too deeply"), (f"{deep}\n", "line 1 is not")):
        path = tmp_path / "r.jsonl"
        path.write_text(content)
        with pytest.raises(ResultsFileError, match=match):
            read_results(path)
    assert parse_set([f"max_cycles={deep}"]) == {"max_cycles": deep}  # kept as text: the config refuses it
