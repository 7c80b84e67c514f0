"""Train/test splits for the recognition experiments (Sec. 6.2: 10-50 % of each class for training).

:func:`ratio_splits` draws, for every class, one random order of its members per seed and takes
prefixes of it: ``max(1, round(ratio * n_class))`` training trajectories per class, the rest for
testing. A smaller ratio's training set is therefore contained in a larger one's (same seed), so
accuracy-versus-ratio curves (Fig. 10) differ only by the added training data.

:func:`leave_subjects_out` and :func:`cross_subject_split` hold out whole subjects, the usual
protocol on skeleton data sets (MSR Action3D: subjects 1, 3, 5, 7, 9 train, the rest test).

All functions return sorted ``int64`` index arrays into the sequences they were given.
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from aldmp_torch.errors import ConfigError

__all__ = [
    "DEFAULT_RATIOS",
    "n_train_per_class",
    "ratio_splits",
    "leave_subjects_out",
    "cross_subject_split",
]

#: The training-set ratios of Fig. 10.
DEFAULT_RATIOS: tuple[float, ...] = (0.1, 0.2, 0.3, 0.4, 0.5)

_SINGLETON_POLICIES = ("raise", "train", "drop")


def _as_label_array(values: Any, name: str) -> np.ndarray:
    arr = np.asarray(values)
    if arr.ndim != 1:
        raise ConfigError(
            f"{name} must be one-dimensional (one entry a trajectory), got shape {arr.shape}"
        )
    if arr.shape[0] == 0:
        raise ConfigError(f"{name} is empty: there are no trajectories to split")
    return arr


def _check_ratio(ratio: Any) -> float:
    try:
        value = float(ratio)
    except (TypeError, ValueError):
        value = math.nan
    if not 0.0 < value < 1.0:
        hint = f" (for {value:g} % give {value / 100:g})" if 1.0 <= value < 100.0 else ""
        raise ConfigError(f"train ratio must be a fraction in (0, 1), got {ratio!r}{hint}")
    return value


def n_train_per_class(n_class: int, ratio: float) -> int:
    """Training trajectories taken from a class of ``n_class`` members for ``ratio``.

    ``max(1, round(ratio * n_class))`` with halves rounded up (0.25 * 10 -> 3), capped at
    ``n_class - 1`` so that every class with two or more members keeps one test trajectory. The
    count never decreases with ``ratio``, which makes the splits nested.
    """
    ratio = _check_ratio(ratio)
    n = int(math.floor(ratio * n_class + 0.5 + 1e-9))
    n = max(1, n)
    return n if n_class <= 1 else min(n, n_class - 1)


def ratio_splits(
    labels: Sequence[Any] | np.ndarray,
    ratios: Iterable[float] = DEFAULT_RATIOS,
    seed: int = 0,
    *,
    classes: Sequence[Any] | None = None,
    on_singleton: str = "raise",
) -> dict[float, tuple[np.ndarray, np.ndarray]]:
    """Stratified per-class train/test splits for several training ratios, nested across ratios.

    Parameters
    ----------
    labels : array-like, shape (n,)
        Class of each trajectory (any hashable, sortable label type).
    ratios : iterable of float in (0, 1)
        Fractions of each class used for training.
    seed : int
        One permutation of every class's members is drawn per seed (classes in sorted order,
        from ``numpy.random.default_rng(seed)``); each ratio takes a prefix of it.
    classes : sequence, optional
        Classes the data set is expected to have; each must occur in ``labels``.
    on_singleton : {"raise", "train", "drop"}
        What to do with a class of one member, which cannot be in both sets: raise a
        :class:`ConfigError`; put it in every training set (it has no test trajectory); or leave
        it out of both. Both non-raising choices warn and name the classes.

    Returns
    -------
    dict of float -> (train_idx, test_idx)
        Sorted int64 index arrays, disjoint, together covering every trajectory (except dropped
        singletons). Keys are the ratios as floats.

    Raises
    ------
    ConfigError
        A ratio outside (0, 1); no labels; fewer samples than ``classes``; an expected class
        without samples; a single-member class with ``on_singleton="raise"``.
    """
    labels = _as_label_array(labels, "labels")
    ratio_list = [_check_ratio(r) for r in ratios]
    if not ratio_list:
        raise ConfigError("ratios is empty: give at least one train ratio in (0, 1)")
    if on_singleton not in _SINGLETON_POLICIES:
        raise ConfigError(
            f"on_singleton must be one of {', '.join(_SINGLETON_POLICIES)}, got {on_singleton!r}"
        )
    uniq, inverse, counts = np.unique(labels, return_inverse=True, return_counts=True)
    if classes is not None:
        expected = list(classes)
        if len(labels) < len(expected):
            raise ConfigError(
                f"{len(labels)} samples cannot cover {len(expected)} classes: every class needs "
                "at least one training and one test trajectory; use a larger data set"
            )
        missing = [c for c in expected if c not in set(uniq.tolist())]
        if missing:
            raise ConfigError(
                f"classes without any sample: {missing!r}; check the data set or the class list"
            )
    singletons = uniq[counts == 1]
    if singletons.size:
        names = ", ".join(repr(c) for c in singletons.tolist())
        if on_singleton == "raise":
            raise ConfigError(
                f"class(es) {names} have a single trajectory, which cannot be in both the "
                "training and the test set; pass on_singleton='train' (keep it for training "
                "only) or 'drop' (leave it out), or remove those classes"
            )
        warnings.warn(
            f"class(es) {names} have a single trajectory: "
            + ("used for training only" if on_singleton == "train" else "left out of both sets"),
            UserWarning,
            stacklevel=2,
        )

    rng = np.random.default_rng(seed)
    orders = [rng.permutation(np.flatnonzero(inverse == c)) for c in range(uniq.shape[0])]
    splits: dict[float, tuple[np.ndarray, np.ndarray]] = {}
    for ratio in ratio_list:
        train_parts, test_parts = [], []
        for order in orders:
            if order.shape[0] == 1:
                if on_singleton == "train":
                    train_parts.append(order)
                continue
            k = n_train_per_class(order.shape[0], ratio)
            train_parts.append(order[:k])
            test_parts.append(order[k:])
        splits[ratio] = (_sorted_index(train_parts), _sorted_index(test_parts))
    return splits


def _sorted_index(parts: list[np.ndarray]) -> np.ndarray:
    if not parts:
        return np.array([], dtype=np.int64)
    return np.sort(np.concatenate(parts)).astype(np.int64)


def _subject_number(value: Any) -> int | None:
    """The integer a subject id stands for: 3, "3", "s03", "subject_3" -> 3; else None."""
    if isinstance(value, bool):
        return None
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating) and float(value).is_integer():
        return int(value)
    match = re.search(r"(\d+)\s*$", str(value))
    return int(match.group(1)) if match else None


def _select_subjects(groups: np.ndarray, wanted: Sequence[Any], role: str) -> np.ndarray:
    """Mask of trajectories whose subject is in ``wanted`` (exact values, else subject numbers)."""
    present = np.unique(groups).tolist()
    chosen, unknown = set(), []
    for w in wanted:
        if w in present:
            chosen.add(w)
            continue
        number = _subject_number(w)
        same = [g for g in present if number is not None and _subject_number(g) == number]
        if same:
            chosen.update(same)
        else:
            unknown.append(w)
    if unknown:
        raise ConfigError(
            f"{role} subject(s) {unknown!r} are not in the data; subjects present: {present!r}"
        )
    return np.array([g in chosen for g in groups.tolist()], dtype=bool)


def _check_coverage(labels, train_idx, test_idx, protocol: str) -> None:
    if labels is None:
        return
    labels = np.asarray(labels)
    unseen = sorted(set(labels[test_idx].tolist()) - set(labels[train_idx].tolist()))
    if unseen:
        warnings.warn(
            f"{protocol}: test classes {unseen!r} have no training trajectory and cannot be "
            "recognised",
            UserWarning,
            stacklevel=3,
        )


def _finish(
    groups: np.ndarray, labels, train_mask: np.ndarray, test_mask: np.ndarray, protocol: str
) -> tuple[np.ndarray, np.ndarray]:
    if labels is not None and len(labels) != len(groups):
        raise ConfigError(
            f"labels ({len(labels)}) and groups ({len(groups)}) must have one entry a trajectory"
        )
    overlap = np.unique(groups[train_mask & test_mask])
    if overlap.size:
        raise ConfigError(f"subjects {overlap.tolist()!r} are both training and test subjects")
    train_idx = np.flatnonzero(train_mask).astype(np.int64)
    test_idx = np.flatnonzero(test_mask).astype(np.int64)
    if train_idx.size == 0 or test_idx.size == 0:
        raise ConfigError(
            f"{protocol} leaves the {'training' if train_idx.size == 0 else 'test'} set empty; "
            f"subjects present: {np.unique(groups).tolist()!r}"
        )
    _check_coverage(labels, train_idx, test_idx, protocol)
    return train_idx, test_idx


def leave_subjects_out(
    groups: Sequence[Any] | np.ndarray,
    labels: Sequence[Any] | np.ndarray | None = None,
    test_subjects: Sequence[Any] | None = None,
    *,
    n_test_subjects: int = 1,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Hold out whole subjects for testing.

    Parameters
    ----------
    groups : array-like, shape (n,)
        Subject of each trajectory.
    labels : array-like, shape (n,), optional
        Classes; when given, a warning names test classes that no training subject performed.
    test_subjects : sequence, optional
        Subjects to test on. Matched by value, else by subject number (``3`` matches ``"s03"``).
    n_test_subjects : int, default=1
        Without ``test_subjects``: how many subjects to draw at random (``seed``).
    seed : int

    Returns
    -------
    (train_idx, test_idx) : sorted int64 arrays

    Raises
    ------
    ConfigError
        Unknown subjects, or a protocol that leaves one side empty.
    """
    groups = _as_label_array(groups, "groups")
    if test_subjects is None:
        present = np.unique(groups)
        if (
            isinstance(n_test_subjects, bool)
            or not isinstance(n_test_subjects, int | np.integer)
            or not 1 <= n_test_subjects < present.shape[0]
        ):
            raise ConfigError(
                f"n_test_subjects must be an integer in [1, {present.shape[0] - 1}] for "
                f"{present.shape[0]} subjects, got {n_test_subjects!r}"
            )
        rng = np.random.default_rng(seed)
        test_subjects = rng.choice(present, size=int(n_test_subjects), replace=False).tolist()
    test_mask = _select_subjects(groups, list(test_subjects), "test")
    protocol = f"leave-subjects-out (test subjects {list(test_subjects)!r})"
    return _finish(groups, labels, ~test_mask, test_mask, protocol)


def cross_subject_split(
    groups: Sequence[Any] | np.ndarray,
    labels: Sequence[Any] | np.ndarray | None = None,
    train_subjects: str | Sequence[Any] = "odd",
    test_subjects: Sequence[Any] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Fixed cross-subject protocol; by default MSR Action3D's odd/even subjects.

    Parameters
    ----------
    groups : array-like, shape (n,)
        Subject of each trajectory (numbers, or strings ending in the number such as ``"s03"``).
    labels : array-like, shape (n,), optional
        Classes; a warning names test classes without training trajectories.
    train_subjects : "odd", "even" or sequence, default="odd"
        ``"odd"``: subjects 1, 3, 5, ... train (the protocol of the MSR Action3D authors);
        ``"even"``: the reverse; or an explicit list.
    test_subjects : sequence, optional
        Default: every subject not in ``train_subjects``.

    Returns
    -------
    (train_idx, test_idx) : sorted int64 arrays
    """
    groups = _as_label_array(groups, "groups")
    if isinstance(train_subjects, str):
        if train_subjects not in ("odd", "even"):
            raise ConfigError(
                f"train_subjects must be 'odd', 'even' or a list of subjects, got "
                f"{train_subjects!r}"
            )
        numbers = [_subject_number(g) for g in groups]
        if any(n is None for n in numbers):
            bad = sorted({str(g) for g, n in zip(groups, numbers, strict=True) if n is None})
            raise ConfigError(
                f"train_subjects={train_subjects!r} needs numbered subjects, got {bad!r}; "
                "give the training subjects as a list instead"
            )
        parity = 1 if train_subjects == "odd" else 0
        train_mask = np.array([n % 2 == parity for n in numbers])
    else:
        train_mask = _select_subjects(groups, list(train_subjects), "train")
    if test_subjects is None:
        test_mask = ~train_mask
    else:
        test_mask = _select_subjects(groups, list(test_subjects), "test")
    protocol = f"cross-subject split (train subjects {train_subjects!r})"
    return _finish(groups, labels, train_mask, test_mask, protocol)
