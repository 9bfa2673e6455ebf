"""Progress reports: a bar on a terminal, whole lines with a total and a time-left estimate
elsewhere (a log file must not collect carriage returns or blank lines)."""
import io
import subprocess
import sys

import numpy as np
import pytest

from voxperm.progress import LogProgress, NoProgress, progress_bar


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_off_a_terminal_the_report_is_whole_lines_with_total_and_time_left():
    out = io.StringIO()
    bar = progress_bar(total=10, desc="compaction", unit="stage", file=out, interval=0.0)
    assert isinstance(bar, LogProgress)
    for _ in range(4):
        bar.update(1)
    bar.set_postfix_str("4 MPa")
    bar.close()
    bar.close()                       # closing twice writes nothing more
    text = out.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert len(lines) == 5 and all(line.strip() for line in lines)
    assert lines[1].startswith("compaction: 2/10 stage (20%), ")
    assert "left" in lines[1]                          # an estimate once some is done
    assert lines[-1].endswith("; 4 MPa")


def test_log_lines_are_rate_limited_but_the_last_is_always_written():
    out = io.StringIO()
    bar = progress_bar(total=1000, desc="pluviation", unit="s", file=out, interval=3600.0)
    for _ in range(1000):
        bar.update(1)
    bar.close()
    assert out.getvalue().splitlines() == [out.getvalue().splitlines()[-1]]
    assert out.getvalue().startswith("pluviation: 1000/1000 s (100%)")


def test_on_a_terminal_it_is_a_tqdm_bar_and_quiet_shows_nothing():
    from tqdm import tqdm

    bar = progress_bar(total=3, desc="x", file=_Tty())
    assert isinstance(bar, tqdm)
    bar.close()
    q = progress_bar(total=3, show=False)
    assert isinstance(q, NoProgress)
    q.update(2)
    q.close()


def test_a_solve_logged_to_a_file_reports_decades_without_carriage_returns(tmp_path):
    from voxperm.generators import sc_sphere_array
    from voxperm.io import write_image

    img = tmp_path / "cell.h5"
    write_image(img, sc_sphere_array(16, 0.2), 1e-6)
    p = subprocess.run([sys.executable, "-m", "voxperm", "solve", str(img), "--axis", "z"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "\r" not in p.stderr and "\n\n" not in p.stderr
    lines = [s for s in p.stderr.splitlines() if s.startswith("stokes z")]
    assert lines, p.stderr
    dec = float(lines[-1].split(": ")[1].split("/")[0])
    assert np.isclose(float(lines[-1].split("/")[1].split()[0]), 6.0)   # default rtol 1e-6
    assert dec >= 5.9


@pytest.mark.parametrize("bad", [None, 0])
def test_an_unknown_total_gives_counts_without_an_estimate(bad):
    out = io.StringIO()
    bar = LogProgress(total=bad, desc="calibrate", unit="run", file=out, interval=0.0)
    bar.update(3)
    bar.close()
    assert out.getvalue().splitlines()[-1].startswith("calibrate: 3 run, ")
    assert "left" not in out.getvalue()
