"""Tests of the scikit-learn feature transformers."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from sklearn.utils.estimator_checks import parametrize_with_checks

from aldmp_torch.errors import ConfigError, InvalidTrajectoryError, ShapeError
from aldmp_torch.features import ALDMPFeatures, BSplineFeatures, DMPFeatures
from aldmp_torch.primitives import ALDMPConfig, BSplineConfig, DMPConfig

TRANSFORMERS = [ALDMPFeatures, DMPFeatures, BSplineFeatures]


def _random_walks(n=12, seed=0, d=3, lo=25, hi=60):
    rng = np.random.default_rng(seed)
    return [np.cumsum(rng.normal(size=(int(rng.integers(lo, hi)), d)), 0) for _ in range(n)]


def _curve(n_samples=120, scale=1.0, offset=0.0):
    u = np.linspace(0, 1, n_samples)
    p = 10 * u**3 - 15 * u**4 + 6 * u**5
    return scale * np.stack([p, np.sin(np.pi * p), 0.3 * p**2], -1) + offset


@pytest.mark.parametrize("cls", TRANSFORMERS)
def test_shapes_and_names(cls):
    X = _random_walks()
    f = cls().fit(X)
    F = f.transform(X)
    assert F.shape == (len(X), 3 * 20)
    assert F.dtype == np.float64
    names = f.get_feature_names_out()
    assert len(names) == F.shape[1] and len(set(names)) == len(names)
    assert np.isfinite(F).all()


def test_extra_descriptors_and_names():
    X = _random_walks()
    f = ALDMPFeatures(n_basis=10, n_speed_basis=5, extra=("speed", "length", "displacement")).fit(X)
    F = f.transform(X)
    assert F.shape == (len(X), 3 * 10 + 5 + 1 + 3)
    names = list(f.get_feature_names_out())
    assert names[30:35] == [f"v_{i:02d}" for i in range(5)] and names[35] == "L"
    # The length column is the path length of each trajectory.
    lengths = [np.linalg.norm(np.diff(x, axis=0), axis=1).sum() for x in X]
    np.testing.assert_allclose(F[:, 35], lengths, rtol=1e-4)


@pytest.mark.parametrize("cls", TRANSFORMERS)
def test_list_equals_3d_array_equals_one_at_a_time(cls):
    X = np.stack([x[:25] for x in _random_walks()])
    f = cls(dtype="float64").fit(X)
    a = f.transform(X)
    b = f.transform(list(X))
    c = np.concatenate([f.transform(X[i : i + 1]) for i in range(len(X))])
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(a, c, rtol=1e-12, atol=1e-10)


@pytest.mark.parametrize("cls", TRANSFORMERS)
def test_ragged_list_equals_individual_trajectories(cls):
    X = _random_walks()
    f = cls(dtype="float64").fit(X)
    a = f.transform(X)
    c = np.concatenate([f.transform([x]) for x in X])
    np.testing.assert_allclose(a, c, rtol=1e-10, atol=1e-8)


@pytest.mark.parametrize("cls", TRANSFORMERS)
def test_float32_close_to_float64(cls):
    X = [_curve(150, scale=s) for s in (0.5, 1.0, 2.0)]
    a = cls(dtype="float32").fit(X).transform(X)
    b = cls(dtype="float64").fit(X).transform(X)
    np.testing.assert_allclose(a, b, rtol=2e-3, atol=2e-3 * np.abs(b).max())


def test_chunking_does_not_change_results():
    X = _random_walks(n=25)
    a = ALDMPFeatures(dtype="float64").fit_transform(X)
    b = ALDMPFeatures(dtype="float64", chunk_size=4, progress=True).fit_transform(X)
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-10)


def test_aldmp_features_are_scale_and_translation_invariant_by_default():
    base = _curve()
    X = [base, 3.0 * base + 5.0]
    F = ALDMPFeatures(dtype="float64").fit_transform(X)
    np.testing.assert_allclose(F[0], F[1], rtol=1e-6, atol=1e-6 * np.abs(F[0]).max())


def test_bspline_translation_normalisation():
    base = _curve()
    X = [base, base + 2.0]
    plain = BSplineFeatures(dtype="float64").fit_transform(X)
    assert not np.allclose(plain[0], plain[1])
    norm = BSplineFeatures(dtype="float64", normalize="translation").fit_transform(X)
    # Equal up to the ridge term (1e-8 relative), which shrinks control points towards 0.
    np.testing.assert_allclose(norm[0], norm[1], atol=1e-6)


def test_timestamps_of_trajectory_set_are_used():
    from aldmp_torch.datasets import TrajectorySet

    y = _curve(100)
    t_uniform = np.linspace(0, 1, 100)
    t_warped = t_uniform**2  # same samples, different timing
    ts = TrajectorySet([y, y], [t_uniform, t_warped])
    dmp = DMPFeatures(dtype="float64").fit(ts).transform(ts)
    assert np.linalg.norm(dmp[0] - dmp[1]) > 0.1 * np.linalg.norm(dmp[0])
    aldmp = ALDMPFeatures(dtype="float64").fit(ts).transform(ts)
    np.testing.assert_allclose(aldmp[0], aldmp[1], rtol=1e-9, atol=1e-9)


def test_bad_trajectory_policy():
    X = _random_walks(n=5)
    X[2] = X[2].copy()
    X[2][4] = np.nan
    f = ALDMPFeatures().fit(X[:2])
    with pytest.raises(InvalidTrajectoryError, match="index 2"):
        f.transform(X)
    g = ALDMPFeatures(on_error="skip").fit(X[:2])
    with pytest.warns(UserWarning, match="index 2"):
        F = g.transform(X)
    assert np.isnan(F[2]).all() and np.isfinite(np.delete(F, 2, axis=0)).all()
    good = ALDMPFeatures().fit(X[:2]).transform([X[i] for i in (0, 1, 3, 4)])
    np.testing.assert_allclose(np.delete(F, 2, axis=0), good, rtol=1e-6)
    _, valid, problems = g.extract(X)
    assert valid.tolist() == [True, True, False, True, True]
    assert problems[0].index == 2 and problems[0].sample == 4


# ------------------------------------------------------------------ parameters from the configs

CONFIGS = {ALDMPFeatures: ALDMPConfig, DMPFeatures: DMPConfig, BSplineFeatures: BSplineConfig}


@pytest.mark.parametrize("cls", TRANSFORMERS)
def test_fit_parameters_stay_in_step_with_the_config_dataclass(cls):
    config = CONFIGS[cls]
    params = cls().get_params()
    for f in dataclasses.fields(config):
        assert f.name in params, f"{cls.__name__} lacks the {config.__name__} field {f.name}"
        assert params[f.name] == f.default, f.name
    # every field reaches the config the fit uses
    changed = {"n_basis": 7, "min_samples": 5, "regularization": 1e-4}
    if cls is ALDMPFeatures:
        changed |= {"interpolation": "hermite", "min_step": 0.01, "stationary_threshold": 0.1}
    cfg = cls(**changed)._config()
    assert cfg == dataclasses.replace(config(), **changed)


@pytest.mark.parametrize(
    "name, cls", [("aldmp", ALDMPFeatures), ("dmp", DMPFeatures), ("bspline", BSplineFeatures)]
)
def test_hydra_feature_configs_list_every_fit_parameter(name, cls):
    import yaml

    from aldmp_torch.datasets._paths import repo_root

    spec = yaml.safe_load((repo_root() / "configs" / "features" / f"{name}.yaml").read_text())[name]
    params = set(cls().get_params())
    keys = set(spec) - {"_target_"}
    assert keys <= params
    missing = {f.name for f in dataclasses.fields(CONFIGS[cls])} - keys
    assert not missing, f"configs/features/{name}.yaml lacks {sorted(missing)}"
    assert cls(**spec_kwargs(spec))._config() == CONFIGS[cls](
        **{f.name: spec[f.name] for f in dataclasses.fields(CONFIGS[cls])}
    )


def spec_kwargs(spec):
    return {k: v for k, v in spec.items() if k != "_target_"}


def test_hermite_interpolation_is_reachable_and_changes_the_features():
    X = _random_walks(n=4)
    a = ALDMPFeatures(dtype="float64").fit_transform(X)
    b = ALDMPFeatures(dtype="float64", interpolation="hermite").fit_transform(X)
    assert np.isfinite(b).all() and not np.allclose(a, b)


def test_min_samples_reaches_the_fit():
    X = [_curve(12), _curve(5)]
    _, valid, problems = ALDMPFeatures(min_samples=8, on_error="skip").fit(X).extract(X)
    assert valid.tolist() == [True, False] and problems[0].index == 1


# ------------------------------------------------------------------ lenient mode, odd inputs


def test_skip_mode_fits_a_pipeline_on_data_with_one_nan_trajectory():
    from sklearn.impute import SimpleImputer
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline

    X = _random_walks(n=10)
    X[3] = X[3].copy()
    X[3][5] = np.nan
    y = np.arange(10) % 2
    pipe = make_pipeline(
        ALDMPFeatures(on_error="skip"), SimpleImputer(), LogisticRegression(max_iter=200)
    )
    with pytest.warns(UserWarning, match="index 3"):
        pipe.fit(X, y)
    with pytest.warns(UserWarning, match="index 3"):
        assert pipe.predict(X).shape == (10,)
    with pytest.raises(InvalidTrajectoryError, match="index 3"):
        ALDMPFeatures(on_error="raise").fit(X)


@pytest.mark.parametrize("cls", TRANSFORMERS)
def test_on_error_nan_is_a_deprecated_name_of_skip(cls):
    X = _random_walks(n=3)
    X[1] = X[1].copy()
    X[1][2] = np.nan
    with pytest.warns(FutureWarning, match="on_error='skip'"):
        f = cls(on_error="nan").fit(X)
    with pytest.warns(UserWarning):
        F = f.transform(X)
    assert np.isnan(F[1]).all() and np.isfinite(F[[0, 2]]).all()
    with pytest.raises(ConfigError, match="'raise' or 'skip'"):
        cls(on_error="ignore").fit(X)


def test_extra_given_as_one_name_is_that_descriptor():
    X = _random_walks(n=3)
    one = ALDMPFeatures(extra="speed").fit(X)
    seq = ALDMPFeatures(extra=("speed",)).fit(X)
    np.testing.assert_array_equal(one.transform(X), seq.transform(X))
    assert list(one.get_feature_names_out()) == list(seq.get_feature_names_out())
    with pytest.raises(ConfigError, match="unknown extra"):
        ALDMPFeatures(extra="sped").fit(X)


@pytest.mark.parametrize("lengths", [(1, 1), (0, 1), (0, 0), (1,)])
@pytest.mark.parametrize("cls", TRANSFORMERS)
def test_batch_of_only_0_or_1_sample_trajectories_is_reported(cls, lengths):
    X = [np.ones((n, 2)) for n in lengths]
    with pytest.raises((InvalidTrajectoryError, ShapeError), match="sample"):
        cls().fit(X).transform(X)
    if max(lengths) == 0:
        return  # no samples at all: the input has no trajectory data (ShapeError in fit)
    f = cls(on_error="skip").fit(X)
    F, valid, problems = f.extract(X)
    assert not valid.any() and np.isnan(F).all()
    assert sorted(p.index for p in problems) == list(range(len(lengths)))
    assert all("too few samples" in p.reason for p in problems)


@pytest.mark.parametrize(
    "X",
    [
        [np.ones((5, 2), dtype=complex), np.ones((6, 2))],
        [torch.ones((5, 2), dtype=torch.complex64)],
        np.ones((2, 5, 2), dtype=np.complex128),
    ],
    ids=["list-of-complex-arrays", "list-of-complex-tensors", "complex-3d-array"],
)
def test_complex_input_is_refused_not_cast(X):
    with pytest.raises(ShapeError, match="Complex data not supported"):
        ALDMPFeatures().fit(X)


def test_configuration_errors():
    X = _random_walks(n=3)
    with pytest.raises(ConfigError, match="scaling"):
        ALDMPFeatures(scaling="bogus").fit(X)
    with pytest.raises(ConfigError, match="extra"):
        ALDMPFeatures(extra=("nope",)).fit(X)
    with pytest.raises(ConfigError, match="normalize"):
        DMPFeatures(normalize="x").fit(X)
    with pytest.raises(ShapeError, match="dimensions"):
        ALDMPFeatures().fit(X).transform([x[:, :2] for x in X])
    with pytest.raises(ShapeError):
        ALDMPFeatures().fit(np.zeros((3, 4, 2, 1)))


def test_device_follows_parameter():
    if not torch.cuda.is_available():
        pytest.skip("no CUDA device")
    X = _random_walks()
    a = ALDMPFeatures(dtype="float64").fit_transform(X)
    b = ALDMPFeatures(dtype="float64", device="cuda").fit_transform(X)
    np.testing.assert_allclose(a, b, rtol=1e-8, atol=1e-8)


# scikit-learn's common checks feed 2-D tabular data; the transformers read an (n, T) array as n
# one-dimensional trajectories of T samples, and most checks pass that way. The ones listed below
# fail for reasons inherent to trajectory input (each reason says which); the properties they
# guard (subset/order invariance, dtype handling) are also tested on real trajectories above.
# The AL-DMP instance under test has stationary_threshold=0: the checks' rows have 3-5 samples,
# and with the default threshold a row with one short chord counts as pausing (fewer than 3
# moving samples), which is the pause detection working, not an API fault.
_INHERENT = {
    "check_n_features_in": "a trajectory may have any number of samples T: there is no fixed "
    "n_features_in_ (an (n, T) input has T samples per trajectory, not T features)",
    "check_n_features_in_after_fitting": "transform accepts trajectories of any length, so a "
    "different number of columns (samples) is not an error",
    "check_fit_idempotent": "feeds 2-sample trajectories, too short for any of the fits "
    "(min_samples=3: a curve needs three samples for its derivatives)",
}
_CONSTANT_ROWS = (
    "integer-cast random rows include a row that never moves (ALDMP: also rows with repeated "
    "samples, i.e. pauses): such a trajectory has no features and is reported, by design"
)
_EXPECTED = {
    "ALDMPFeatures": {**_INHERENT, "check_estimators_dtypes": _CONSTANT_ROWS},
    "DMPFeatures": {**_INHERENT, "check_estimators_dtypes": _CONSTANT_ROWS},
    "BSplineFeatures": dict(_INHERENT),
}


def _expected_failed(estimator):
    return _EXPECTED[type(estimator).__name__]


@parametrize_with_checks(
    [
        ALDMPFeatures(dtype="float64", stationary_threshold=0.0),
        DMPFeatures(dtype="float64"),
        BSplineFeatures(dtype="float64"),
    ],
    expected_failed_checks=_expected_failed,
)
def test_sklearn_compatible(estimator, check):
    check(estimator)


@pytest.mark.parametrize("offset", [1e4, 1e5, 1.7e9])
def test_float32_features_do_not_depend_on_a_clock_offset_of_the_timestamps(offset):
    # issue 11: the float32 transformers cast the timestamps before the fits made them relative
    from aldmp_torch.datasets import TrajectorySet
    from aldmp_torch.features import ALDMPFeatures, DMPFeatures

    rng = np.random.default_rng(0)
    u = np.linspace(0.0, 1.0, 60)
    pos = [
        np.stack([np.sin(3 * u), np.cos(2 * u) + 0.1 * i], 1) + 1e-3 * rng.normal(size=(60, 2))
        for i in range(3)
    ]
    times = [u * 2.0 + 0.01 * i for i in range(3)]
    for cls in (ALDMPFeatures, DMPFeatures):
        ref = cls(n_basis=6, extra="speed" if cls is ALDMPFeatures else "duration")
        ref_f = ref.fit_transform(TrajectorySet(pos, timestamps=times))
        got = cls(**ref.get_params()).fit_transform(
            TrajectorySet(pos, timestamps=[t + offset for t in times])
        )
        tol = 1e-3 if offset > 1e6 else 1e-5  # float64 itself rounds 1.7e9 s to 2e-7 s
        np.testing.assert_allclose(got, ref_f, rtol=tol, atol=tol * np.abs(ref_f).max())


def test_float32_dmp_features_of_a_long_recording_match_float64():
    # issue 11: float32 rounding of 2e4 samples, amplified by the 1 / h^2 of the second
    # derivatives, moved float32 DMP features by 37 %; the fit gets the float64 data
    from aldmp_torch.features import DMPFeatures

    u = np.linspace(0.0, 1.0, 20_000)
    pos = [np.stack([np.sin(3 * u) + 2.0, np.cos(2 * u)], 1)]
    f32 = DMPFeatures(n_basis=10).fit_transform(pos)
    f64 = DMPFeatures(n_basis=10, dtype="float64").fit_transform(pos)
    assert np.abs(f32 - f64).max() <= 1e-6 * np.abs(f64).max()


@pytest.mark.parametrize("cls", [ALDMPFeatures, DMPFeatures, BSplineFeatures])
def test_extract_hands_the_positions_over_in_the_fits_dtype_and_leaves_them_alone(cls):
    """float32 data reach the fit without a float64 copy on the way (a view where the dtype
    already fits): the caller's tensor is untouched and the features are those of the same
    data given as float64 (the positions are rounded to the fit's dtype either way)."""
    g = torch.Generator().manual_seed(3)
    x = torch.cumsum(torch.rand(12, 40, 3, generator=g), 1).float()
    x[2, 7] = float("nan")
    kept = x.clone()
    tr = cls(on_error="skip").fit(x.double())
    f32, ok32, _ = tr.extract(x)
    f64, ok64, _ = tr.extract(x.double())
    assert torch.equal(torch.nan_to_num(x, 7.0), torch.nan_to_num(kept, 7.0))
    np.testing.assert_array_equal(ok32, ok64)
    np.testing.assert_array_equal(f32, f64)
