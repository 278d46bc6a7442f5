"""Atomic writes: whole files or the old ones, through symbolic links, and streams written as they are."""

import os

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
