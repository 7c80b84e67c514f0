"""The feature types' computation without scikit-learn (aldmp_torch.features.extraction)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from aldmp_torch.errors import ConfigError
from aldmp_torch.features import ALDMPFeatures, BSplineFeatures, DMPFeatures
from aldmp_torch.features.extraction import (
    ALDMPExtraction,
    BSplineExtraction,
    DMPExtraction,
    extraction_for,
)

PAIRS = [
    (ALDMPFeatures, ALDMPExtraction, {"extra": ["speed", "length"]}),
    (DMPFeatures, DMPExtraction, {"extra": ["duration"]}),
    (BSplineFeatures, BSplineExtraction, {"normalize": "translation"}),
]


@pytest.mark.parametrize("transformer, extraction, params", PAIRS)
def test_a_transformer_is_its_extraction_with_the_estimator_api(transformer, extraction, params):
    """Same parameters, same numbers and names, same problems; the transformer adds
    scikit-learn's API on top (get_params, clone) and nothing to the features."""
    from sklearn.base import clone

    assert issubclass(transformer, extraction)
    for target in (
        f"aldmp_torch.features.{transformer.__name__}",
        transformer.__module__ + "." + transformer.__name__,
    ):
        assert extraction_for(target) is extraction
    rng = np.random.default_rng(0)
    X = np.cumsum(rng.normal(size=(6, 80, 3)), axis=1)
    X[2, 10] = np.nan  # a bad trajectory: reported the same way by both
    a = transformer(**params, on_error="skip").fit(X)
    b = extraction(**params, on_error="skip").fit(X)
    assert clone(a).get_params() == a.get_params()
    assert {k: getattr(b, k) for k in a.get_params()} == a.get_params()
    (fa, va, pa), (fb, vb, pb) = a.extract(X), b.extract(X)
    np.testing.assert_array_equal(fa, fb)
    np.testing.assert_array_equal(va, vb)
    assert [p.describe() for p in pa] == [p.describe() for p in pb] and not vb[2]
    np.testing.assert_array_equal(a.get_feature_names_out(), b.get_feature_names_out())


def test_other_targets_have_no_extraction():
    assert extraction_for("sklearn.preprocessing.StandardScaler") is None
    assert extraction_for("mypackage.features.ALDMPFeatures") is None  # a user's own class
    assert extraction_for("ALDMPFeatures") is None


def test_an_unfitted_extraction_says_so():
    from sklearn.exceptions import NotFittedError

    with pytest.raises(ConfigError, match="not fitted yet"):
        ALDMPExtraction().transform(np.zeros((1, 5, 2)))
    with pytest.raises(NotFittedError):  # the transformer: scikit-learn's error, as before
        ALDMPFeatures().transform(np.zeros((1, 5, 2)))


def test_extraction_imports_no_scikit_learn():
    """A process that only extracts features (a worker of aldmp-features) loads no
    scikit-learn: about 60 MB and 1 s less."""
    code = (
        "import sys\n"
        "import numpy as np\n"
        "from aldmp_torch.streaming import build_transformers, feature_specs\n"
        "specs = feature_specs(['aldmp', 'dmp', 'bspline'])\n"
        "for t in build_transformers(specs, 2).values():\n"
        "    t.extract(np.cumsum(np.ones((3, 30, 2)), axis=1))\n"
        "print('sklearn' in sys.modules)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "False"
