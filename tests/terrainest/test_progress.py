"""terrainest.progress: a bar on a terminal only, never with --quiet; used by bench and train."""

from __future__ import annotations

import io

import pytest

from terrainest.progress import shows_progress, stages


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_bar_only_on_a_terminal_and_never_when_quiet():
    assert shows_progress(Terminal())
    assert not shows_progress(Terminal(), quiet=True)
    assert not shows_progress(io.StringIO())
    closed = io.StringIO()
    closed.close()
    assert not shows_progress(closed)


def test_stages_show_their_labels_and_count():
    stream = Terminal()
    with stages(2, desc="job", stream=stream) as job:
        job.stage("first")
        job.stage("second")
    assert job.done == 2
    text = stream.getvalue()
    assert "job" in text and "first" in text and "1/2 [" in text and ", second" in text


def test_no_output_off_a_terminal_or_when_quiet():
    for stream, quiet in ((io.StringIO(), False), (Terminal(), True)):
        with stages(3, desc="job", stream=stream, quiet=quiet) as job:
            job.stage("a")
        assert job.done == 1 and stream.getvalue() == ""


def test_a_stage_that_fails_still_closes_the_bar():
    stream = Terminal()
    with pytest.raises(RuntimeError):
        with stages(2, desc="job", stream=stream) as job:
            job.stage("a")
            raise RuntimeError("boom")
    assert job.bar.disable or job.bar.n == 1


@pytest.mark.parametrize("quiet", [False, True])
def test_bench_shows_a_bar_on_a_terminal_unless_quiet(monkeypatch, capsys, quiet):
    import sys

    from terrainest.cli import main

    err = Terminal()
    monkeypatch.setattr(sys, "stderr", err)
    assert main(["bench", "--quick", "--only", "filter", *(["--quiet"] if quiet else [])]) == 0
    assert "filter_update_us" in capsys.readouterr().out
    assert ("filter update" in err.getvalue()) is not quiet
