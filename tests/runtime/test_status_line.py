"""The live status line: the last second's latencies, on a terminal only."""

import io

from runtime.report import StatusLine

from .fakes import arm, run


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def drive_and_show(loop, line: StatusLine, ticks: int, elapsed_s: float) -> None:
    for _ in range(ticks):
        run(loop, 1)
        line.observe(loop)
    line.show(loop, elapsed_s, 100.0)


def test_the_status_line_shows_the_last_seconds_latency_and_the_report_the_whole_runs(rig):
    loop, _, _, runner, _ = rig
    terminal = Terminal()
    line = StatusLine(True, terminal)
    arm(loop)
    runner.infer_ms = 5.0
    drive_and_show(loop, line, 50, 1.0)
    assert "e2e p50 5.50 p99 5.50 ms" in terminal.getvalue()  # the frame's 0.5 ms age + 5 ms inference
    runner.infer_ms = 1.0
    drive_and_show(loop, line, 50, 2.0)
    assert "e2e p50 1.50 p99 1.50 ms" in terminal.getvalue().split("\r")[-1]
    assert loop.latency.summary_ms("end_to_end")["p99"] == 5.5


def test_a_second_without_a_drive_shows_no_latency_and_a_pipe_gets_no_line(rig):
    loop, _, _, _, _ = rig
    terminal = Terminal()
    StatusLine(True, terminal).show(loop, 1.0, 0.0)
    assert "e2e p50 - p99 - ms" in terminal.getvalue()
    piped = io.StringIO()
    arm(loop)
    drive_and_show(loop, StatusLine(True, piped), 3, 1.0)
    assert loop.last_tick["end_to_end"] > 0 and piped.getvalue() == ""
