"""The feature registry: types register where they are defined, saved models find them."""

from __future__ import annotations

import pytest
from sklearn.base import BaseEstimator, TransformerMixin

from aldmp_torch.errors import ConfigError, ModelError
from aldmp_torch.features import ALDMPFeatures, BSplineFeatures, DMPFeatures, registry
from aldmp_torch.features.registry import (
    feature_type,
    feature_type_name,
    feature_types,
    register_feature,
)
from aldmp_torch.recognition.trajectory_classifier import build_features, feature_spec


def test_the_library_types_are_registered():
    types = feature_types()
    for cls in (ALDMPFeatures, DMPFeatures, BSplineFeatures):
        assert types[cls.__name__] is cls
        assert feature_type_name(cls()) == cls.__name__


def test_a_new_type_is_one_decorator(monkeypatch):
    monkeypatch.setattr(registry, "_TYPES", dict(registry._TYPES))

    @register_feature
    class ToyFeatures(TransformerMixin, BaseEstimator):
        def __init__(self, scale: float = 1.0):
            self.scale = scale

    assert feature_type("ToyFeatures") is ToyFeatures
    spec = feature_spec(ToyFeatures(scale=2.0))
    assert spec == {"class": "ToyFeatures", "params": {"scale": 2.0}}
    assert build_features(spec).scale == 2.0


def test_a_taken_name_is_refused(monkeypatch):
    monkeypatch.setattr(registry, "_TYPES", dict(registry._TYPES))

    with pytest.raises(ConfigError, match="is taken by"):

        @register_feature
        class ALDMPFeatures(BaseEstimator):  # noqa: F811 - the point of the test
            pass


def test_unregistered_and_unknown_types_are_refused():
    class Loose(BaseEstimator):
        pass

    assert feature_type_name(Loose()) is None
    with pytest.raises(ConfigError, match="registered feature type"):
        feature_spec(Loose())
    with pytest.raises(ModelError, match="does not know"):
        build_features({"class": "NoSuchFeatures", "params": {}})


def test_export_keeps_the_old_name():
    from aldmp_torch.export import FEATURE_CLASSES

    assert FEATURE_CLASSES == feature_types()
