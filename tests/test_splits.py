"""Tests of aldmp_torch.recognition.splits: per-class ratio splits and subject protocols."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aldmp_torch.errors import ConfigError
from aldmp_torch.recognition.splits import (
    DEFAULT_RATIOS,
    cross_subject_split,
    leave_subjects_out,
    n_train_per_class,
    ratio_splits,
)


@st.composite
def labelled_sets(draw):
    """Shuffled labels of 2-6 classes with 2-25 members each, and a sorted list of ratios."""
    counts = draw(st.lists(st.integers(2, 25), min_size=2, max_size=6))
    names = draw(st.sampled_from([None, "str"]))
    labels = np.repeat(np.arange(len(counts)), counts)
    if names:
        labels = np.array([f"action {c:02d}" for c in labels])
    order = draw(st.permutations(range(labels.shape[0])))
    ratios = draw(st.lists(st.floats(0.01, 0.99), min_size=1, max_size=5, unique=True).map(sorted))
    seed = draw(st.integers(0, 2**31 - 1))
    return labels[list(order)], ratios, seed


@settings(max_examples=60, deadline=None)
@given(labelled_sets())
def test_split_properties(case):
    labels, ratios, seed = case
    splits = ratio_splits(labels, ratios, seed)
    assert list(splits) == ratios
    classes, counts = np.unique(labels, return_counts=True)
    previous = np.array([], dtype=np.int64)
    for ratio in ratios:
        train, test = splits[ratio]
        assert train.dtype == np.int64 and test.dtype == np.int64
        assert np.all(np.diff(train) > 0) and np.all(np.diff(test) > 0)
        # disjoint and complete
        assert np.intersect1d(train, test).size == 0
        np.testing.assert_array_equal(np.union1d(train, test), np.arange(labels.shape[0]))
        # stratified: the documented count per class, one test trajectory at least
        for c, n in zip(classes, counts, strict=True):
            n_train = int(np.sum(labels[train] == c))
            assert n_train == n_train_per_class(int(n), ratio)
            assert 1 <= n_train <= n - 1
            assert n_train == max(1, min(n - 1, int(np.floor(ratio * n + 0.5))))
        # nested: a smaller ratio's training set lies in a larger one's
        assert np.isin(previous, train).all()
        previous = train
    # deterministic for a seed
    again = ratio_splits(labels, ratios, seed)
    for ratio in ratios:
        np.testing.assert_array_equal(again[ratio][0], splits[ratio][0])
        np.testing.assert_array_equal(again[ratio][1], splits[ratio][1])


def test_paper_ratios_on_a_balanced_set():
    labels = np.repeat(["book", "drawer", "tennis", "throw a", "throw b"], 45)  # 225, Sec. 6.2
    splits = ratio_splits(labels)
    assert tuple(splits) == DEFAULT_RATIOS
    for ratio, (train, test) in splits.items():
        assert len(train) == 5 * round(ratio * 45 + 1e-9)
        assert len(train) + len(test) == 225
    assert len(splits[0.1][0]) == 5 * 5  # 4.5 rounds up


def test_seeds_give_different_splits():
    labels = np.repeat([0, 1, 2], 20)
    a = ratio_splits(labels, [0.3], seed=0)[0.3][0]
    b = ratio_splits(labels, [0.3], seed=1)[0.3][0]
    assert not np.array_equal(a, b)


@pytest.mark.parametrize("ratio", [0.0, 1.0, -0.2, 1.5, float("nan"), "half"])
def test_ratio_outside_unit_interval(ratio):
    with pytest.raises(ConfigError, match=r"fraction in \(0, 1\)"):
        ratio_splits([0, 0, 1, 1], [ratio])


def test_percent_ratio_gets_a_hint():
    with pytest.raises(ConfigError, match="for 20 % give 0.2"):
        ratio_splits([0, 0, 1, 1], [20])


def test_fewer_samples_than_classes_and_missing_classes():
    with pytest.raises(ConfigError, match="3 samples cannot cover 5 classes"):
        ratio_splits(["a", "b", "b"], [0.5], classes=["a", "b", "c", "d", "e"])
    with pytest.raises(ConfigError, match=r"classes without any sample: \['c'\]"):
        ratio_splits(["a", "a", "b", "b"], [0.5], classes=["a", "b", "c"])
    with pytest.raises(ConfigError, match="empty"):
        ratio_splits([], [0.5])
    with pytest.raises(ConfigError, match="ratios is empty"):
        ratio_splits([0, 0, 1, 1], [])


def test_single_member_classes():
    labels = np.array(["a", "a", "a", "b", "b", "b", "lonely"])
    with pytest.raises(ConfigError, match="'lonely'.*on_singleton"):
        ratio_splits(labels, [0.5])
    with pytest.warns(UserWarning, match="used for training only"):
        train, test = ratio_splits(labels, [0.5], on_singleton="train")[0.5]
    assert 6 in train and 6 not in test
    with pytest.warns(UserWarning, match="left out of both sets"):
        train, test = ratio_splits(labels, [0.5], on_singleton="drop")[0.5]
    assert 6 not in train and 6 not in test
    assert len(train) + len(test) == 6
    with pytest.raises(ConfigError, match="on_singleton"):
        ratio_splits(labels, [0.5], on_singleton="ignore")


# --------------------------------------------------------------------------------------------
# subjects
# --------------------------------------------------------------------------------------------


def _msr_like():
    """10 subjects x 3 actions x 2 repetitions, subjects written as in file names."""
    subjects = np.repeat([f"s{s:02d}" for s in range(1, 11)], 6)
    actions = np.tile(np.repeat(["wave", "punch", "kick"], 2), 10)
    return subjects, actions


def test_cross_subject_odd_even():
    groups, labels = _msr_like()
    train, test = cross_subject_split(groups, labels)
    assert set(groups[train]) == {"s01", "s03", "s05", "s07", "s09"}
    assert set(groups[test]) == {"s02", "s04", "s06", "s08", "s10"}
    assert np.intersect1d(train, test).size == 0 and len(train) + len(test) == len(groups)
    even_train, even_test = cross_subject_split(groups, labels, "even")
    np.testing.assert_array_equal(even_train, test)
    np.testing.assert_array_equal(even_test, train)
    int_train, _ = cross_subject_split(np.repeat(np.arange(1, 11), 6), labels)
    np.testing.assert_array_equal(int_train, train)


def test_cross_subject_explicit_lists():
    groups, labels = _msr_like()
    train, test = cross_subject_split(groups, labels, [1, 2], test_subjects=["s10"])
    assert set(groups[train]) == {"s01", "s02"} and set(groups[test]) == {"s10"}
    with pytest.raises(ConfigError, match="both training and test"):
        cross_subject_split(groups, labels, [1, 2], test_subjects=[2])
    with pytest.raises(ConfigError, match=r"subject\(s\) \[42\] are not in the data"):
        cross_subject_split(groups, labels, [42])
    with pytest.raises(ConfigError, match="numbered subjects"):
        cross_subject_split(np.array(["anna", "bob"]), None)


def test_leave_subjects_out():
    groups, labels = _msr_like()
    train, test = leave_subjects_out(groups, labels, ["s03", 7])
    assert set(groups[test]) == {"s03", "s07"}
    assert set(groups[train]).isdisjoint({"s03", "s07"})
    drawn = leave_subjects_out(groups, labels, n_test_subjects=3, seed=4)[1]
    assert len(set(groups[drawn])) == 3
    np.testing.assert_array_equal(
        drawn, leave_subjects_out(groups, labels, n_test_subjects=3, seed=4)[1]
    )
    with pytest.raises(ConfigError, match="n_test_subjects"):
        leave_subjects_out(groups, labels, n_test_subjects=10)
    with pytest.raises(ConfigError, match="training set empty"):
        leave_subjects_out(groups, labels, list(np.unique(groups)))


def test_unseen_test_class_is_reported():
    groups = np.array([1, 1, 2, 2])
    labels = np.array(["a", "b", "a", "c"])
    with pytest.warns(UserWarning, match=r"test classes \['c'\] have no training"):
        leave_subjects_out(groups, labels, [2])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        leave_subjects_out(groups, np.array(["a", "b", "a", "b"]), [2])
