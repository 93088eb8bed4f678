"""One speed-grid grammar for the command line and the API, with a bounded size."""

from __future__ import annotations

import numpy as np
import pytest

from refbike.cli import CliError, _args
from refbike.service.speed_grid import MAX_SPEEDS, SpeedGridError, parse_grid


@pytest.mark.parametrize("text", ["0:10:11", "1:2:2", "3:3:1"])
def test_the_cli_and_the_api_read_a_range_alike(text: str) -> None:
    assert np.array_equal(_args.speed_range(text), parse_grid(text))


@pytest.mark.parametrize("text", [f"0:10:{MAX_SPEEDS + 1}", "0:1", "5:1:3", "0:nan:3", "1:2:x", "0:1000:3"])
def test_the_cli_and_the_api_refuse_the_same_ranges(text: str) -> None:
    with pytest.raises(SpeedGridError) as api:
        parse_grid(text)
    with pytest.raises(CliError) as cli:
        _args.speed_range(text)
    assert str(cli.value) == f"--speeds: {api.value}" and api.value.field == "speeds"


def test_lists_are_increasing_and_bounded_in_both() -> None:
    assert _args.speed_list("1,2,5").tolist() == parse_grid("1,2,5", form="list", positive=True).tolist() == [1, 2, 5]
    for text in ("1,-2", "2,1", ",".join(["1"] * 3), ",".join(str(i + 1) for i in range(MAX_SPEEDS + 1))):
        with pytest.raises(CliError):
            _args.speed_list(text)
        with pytest.raises(SpeedGridError):
            parse_grid(text, form="list", positive=True)
