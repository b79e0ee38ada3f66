import numpy as np
import pytest

from metro.errors import DegenerateInputError, InputError
from metro.points import PointSet, as_points, match_ids


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ([1.0, 2.0], r"must have shape \(n, 2\), got shape \(2,\)"),
        ([[1.0, 2.0, 3.0]], r"must have shape \(n, 2\), got shape \(1, 3\)"),
        ([[1.0, np.nan]], r"must be finite; row 0"),
        ([[1.0, np.inf]], r"must be finite; row 0"),
        ([["a", "b"]], r"must be numeric"),
    ],
)
def test_as_points_rejects_bad_input_with_named_argument(value, message):
    with pytest.raises(InputError, match=r"image_px \[px\] " + message):
        as_points(value, 2, "image_px", "px")


def test_as_points_copies_and_freezes():
    src = np.array([[1.0, 2.0]])
    out = as_points(src, 2, "p")
    src[0, 0] = 9
    assert out[0, 0] == 1.0 and not out.flags.writeable


def test_as_points_min_count():
    with pytest.raises(DegenerateInputError, match="at least 3 points, got 2"):
        as_points([[0, 0], [1, 1]], 2, "p", min_count=3)


def test_pointset_rejects_duplicate_ids():
    with pytest.raises(InputError, match="duplicate point id 'a'"):
        PointSet(ids=("a", "a"), xyz=np.zeros((2, 2)))


def test_match_by_id_not_position():
    image = PointSet(ids=("b", "a"), xyz=[[2.0, 2.0], [1.0, 1.0]])
    ref = PointSet(ids=("a", "b", "c"), xyz=[[10.0, 0, 0], [20.0, 0, 0], [30.0, 0, 0]])
    m = match_ids(image, ref)
    assert m.ids == ("b", "a")
    np.testing.assert_array_equal(ref.xyz[m.reference_idx, 0], [20.0, 10.0])
    assert m.unseen_reference == ("c",)


def test_match_unknown_image_id_is_an_error_unless_allowed():
    image = PointSet(ids=("a", "x"), xyz=[[1.0, 1.0], [2.0, 2.0]], source="img.csv")
    ref = PointSet(ids=("a",), xyz=[[0.0, 0, 0]])
    with pytest.raises(
        InputError, match=r"img.csv: 1 image point id\(s\) not in the reference.*'x'"
    ):
        match_ids(image, ref)
    m = match_ids(image, ref, allow_unmatched=True)
    assert m.ids == ("a",) and m.unmatched_image == ("x",)
