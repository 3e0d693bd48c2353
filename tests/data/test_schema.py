"""The view contract rejects what the renderer must not write, naming the field."""

import numpy as np
import pytest

from vitacman.data import check_view


def test_synthetic_view_satisfies_the_contract(view):
    assert check_view(view(N=77, K=3)) == {"H": 48, "W": 64, "N": 77, "K": 3}


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("points", None, "'points' is missing"),
        ("points", [[0.0, 0.0, 0.0]], "'points' must be a numpy array"),
        ("points", np.zeros((300, 3), np.float64), "'points' must have dtype float32"),
        ("movable", np.zeros(300, np.int32), "'movable' must have dtype int16"),
        ("normals", np.zeros((300, 4), np.float32), "'normals' has shape"),
        ("flows", np.zeros((2, 299, 3), np.float32), "'flows' has shape"),
        ("qpos", np.zeros(3, np.float32), "'qpos' has shape"),
        ("depth", np.zeros((48, 64, 1), np.float32), "'depth' must have shape"),
        ("movable", np.full(300, 3, np.int16), r"'movable' holds part ids in \[3, 3\]"),
        ("holdable_image", np.full((48, 64), -1, np.int16), "'holdable_image' holds part ids"),
        ("open_sign", np.array([1, 0], np.int8), "'open_sign' must take values in"),
        ("joint_type", np.array([0, 2], np.int8), "'joint_type' must take values in"),
        ("pixels", np.full((300, 2), 64, np.int32), "'pixels' has \\(v, u\\) outside"),
        ("split", "training", "'split' must be one of"),
        ("category", "", "'category' must be a non-empty str"),
        ("extra", np.zeros(3), r"outside the contract: \['extra'\]"),
    ],
)
def test_contract_violations_name_the_field(view, field, value, message):
    sample = view()
    if value is None:
        del sample[field]
    else:
        sample[field] = value
    with pytest.raises(ValueError, match=message):
        check_view(sample)


def test_subset_check_ignores_other_arrays_and_unknown_field_names(view):
    sample = {k: v for k, v in view().items() if k not in ("flows", "points")}
    assert check_view(sample, ("rgb", "movable_image")) == {"H": 48, "W": 64}
    with pytest.raises(ValueError, match="unknown array field"):
        check_view(sample, ("rgb", "colour"))

