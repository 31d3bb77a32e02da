"""The CLI's progress: plain lines (with elapsed time and an ETA) when not a terminal."""

from __future__ import annotations

import io

from model.cli.common import PLAIN_STEP, progress_printer


def test_progress_off_a_terminal_is_a_few_plain_lines():
    out = io.StringIO()
    show = progress_printer(out)
    for i in range(201):
        show(i / 200, f"step {i}")
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue()
    assert len(lines) == round(1 / PLAIN_STEP) + 1  # every tenth, and the end
    assert lines[-1].strip().startswith("100.0 %") and "step 200" in lines[-1]
    assert "left" in lines[1] and "left" not in lines[-1]
