"""Reading the authors' MOBO trial log (the comparison itself needs their file and runs from the CLI)."""

from __future__ import annotations

import numpy as np
import pytest

from wmpc_fmi.errors import ParameterError
from wmpc_fmi.mobo.authors import match, read_trial_log

LINES = [
    "23.5,1.8,16.2,2.4,238.6,671.2,1153.4;0.774,0.357,0.524,0.393,0.575,0.114,0.436;nan,nan;nan,nan;0",
    "2.7,1.0,18.7,5.8,285.5,1470.3,556.3;0.057,0.209,0.609,0.968,0.699,0.647,0.038;-0.358,-0.481;-0.168,-0.618;1",
]


def test_read_and_match(tmp_path):
    p = tmp_path / "F.csv"
    p.write_text("\n".join(LINES) + "\n")
    log = read_trial_log(p)
    assert len(log) == 2 and [r["feasible"] for r in log] == [False, True]
    assert log[1]["J"] == {"curve": (0.358, 0.481), "straight": (0.168, 0.618)}
    assert np.isnan(log[0]["J"]["curve"][0])
    assert match(log, np.array([2.7, 1.0, 18.7, 5.8, 285.5, 1470.3, 556.34])) is log[1]
    assert match(log, np.array([2.7, 1.0, 18.7, 5.8, 285.5, 1470.3, 557.0])) is None


@pytest.mark.parametrize("bad", ["1,2,3;4;5", LINES[1].replace(";1", ";2"), LINES[1].replace("2.7,", "x,")])
def test_bad_lines_name_file_and_line(tmp_path, bad):
    p = tmp_path / "F.csv"
    p.write_text(LINES[0] + "\n" + bad + "\n")
    with pytest.raises(ParameterError, match=r"F.csv:2: not a trial line"):
        read_trial_log(p)
