"""Parsing of the stereo calibration's board spec."""

import pytest

from metro.errors import InputError
from metro.solvers.stereo_calibrate import parse_chessboard


def test_stereo_board_spec_takes_the_board_prefix():
    assert parse_chessboard("chessboard:9x6:30") == parse_chessboard("9x6:30") == (9, 6, 30.0)
    with pytest.raises(InputError, match="chessboard:COLSxROWS:SQUARE_MM"):
        parse_chessboard("circles:9x6:30")
