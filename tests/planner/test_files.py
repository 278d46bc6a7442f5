"""Atomic writes: whole files or the old ones, through symbolic links, and streams written as they are."""

import os
import sys

import pytest

from planner.files import atomic_write_text


def test_a_write_through_a_link_replaces_the_file_it_points_to_and_keeps_the_link(tmp_path):
    target = tmp_path / "target.plan"
    target.write_text("old")
    link = tmp_path / "link.plan"
    link.symlink_to(target)
    assert atomic_write_text(link, "new") == link
    assert link.is_symlink() and target.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.plan", "target.plan"]  # no temporary left


def test_a_dangling_link_gets_its_file_and_a_stream_is_written_as_it_is(tmp_path):
    link = tmp_path / "link.plan"
    link.symlink_to(tmp_path / "made.plan")
    atomic_write_text(link, "made")
    assert link.is_symlink() and (tmp_path / "made.plan").read_text() == "made"
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    reader = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)
    try:
        atomic_write_text(fifo, "through")
        assert os.read(reader, 100) == b"through"
    finally:
        os.close(reader)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/dev/full and /dev/zero are Linux's")
def test_a_file_that_cannot_be_written_is_one_line_naming_it_and_leaves_nothing(tmp_path):
    from planner.errors import InputError

    with pytest.raises(InputError, match=r"^/dev/full: cannot write \(No space left on device\)$"):
        atomic_write_text("/dev/full", "x" * 100_000)
    blocked = tmp_path / "file"
    blocked.write_text("")
    with pytest.raises(InputError, match="cannot write"):
        atomic_write_text(blocked / "out.json", "{}")  # a folder that is a file
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_standard_output_is_written_in_order_as_a_pipe_or_a_redirection_receives_it(tmp_path):
    import subprocess

    log = tmp_path / "app.log"
    log.write_text("earlier\n")
    code = "from planner.files import atomic_write_text; print('said', flush=True); atomic_write_text('/dev/stdout', 'written\\n')"
    with open(log, "a") as out:  # a shell's >> app.log
        subprocess.run([sys.executable, "-c", code], stdout=out, check=True)
    assert log.read_text() == "earlier\nsaid\nwritten\n"
    piped = subprocess.run([sys.executable, "-c", code], stdout=subprocess.PIPE, check=True)
    assert piped.stdout == b"said\nwritten\n"
    # a shell's > file: what is printed after goes after the data, not over it
    after = code + "; print('then', flush=True)"
    with open(log, "w") as out:
        subprocess.run([sys.executable, "-c", after], stdout=out, check=True)
    assert log.read_text() == "said\nwritten\nthen\n"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/dev/zero is Linux's")
def test_a_text_file_is_read_with_universal_newlines_and_an_endless_one_is_refused(tmp_path):
    from planner.errors import InputError
    from planner.files import read_text

    crlf = tmp_path / "windows.csv"
    crlf.write_bytes(b"\xef\xbb\xbft,x\r\n0,1\r1,2\n")
    assert read_text(crlf) == "t,x\n0,1\n1,2\n"
    with pytest.raises(InputError, match=r"^/dev/zero: larger than 256 MiB; expected a plan file$"):
        read_text("/dev/zero", "plan file")


def test_a_full_non_blocking_pipe_is_waited_for_not_cut_short():
    import threading

    from planner.files import atomic_write_bytes

    data = bytes(range(256)) * 4096  # 1 MiB, far more than a pipe holds
    r, w = os.pipe()
    os.set_blocking(w, False)  # as a parent process may leave it
    got = bytearray()

    def read_slowly():
        import time

        while chunk := os.read(r, 65536):
            got.extend(chunk)
            time.sleep(0.001)

    reader = threading.Thread(target=read_slowly)
    reader.start()
    try:
        atomic_write_bytes(f"/dev/fd/{w}", data)
    finally:
        os.close(w)
        reader.join()
        os.close(r)
    assert bytes(got) == data


def test_a_scenario_or_zone_file_too_large_is_refused_in_one_line(tmp_path, monkeypatch):
    import planner.files
    from planner.errors import InputError
    from planner.scenario import Scenario
    from planner.zones import read_geojson

    monkeypatch.setattr(planner.files, "MAX_TEXT_BYTES", 64)
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * 100 + "\n")
    with pytest.raises(InputError, match=r"big.toml: larger than 0 MiB; expected a scenario file"):
        Scenario.load(big)
    zones = tmp_path / "big.geojson"
    zones.write_text('{"type": "FeatureCollection", "features": []}' + " " * 100)
    with pytest.raises(InputError, match=r"big.geojson: larger than 0 MiB; expected a zone file"):
        read_geojson(zones, None, str(zones))


def test_streams_and_pipes_are_written_in_place_and_files_by_rename(tmp_path):
    from planner.files import written_in_place

    regular = tmp_path / "plan.json"
    assert not written_in_place(regular)  # not there yet: made by rename
    regular.write_text("{}")
    assert not written_in_place(regular)
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    assert written_in_place(fifo) and written_in_place("/dev/stdout") and written_in_place("/dev/fd/2")
