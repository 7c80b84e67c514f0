"""Fit time of the linear classifiers on many feature rows (issue 14: which to pick past 10^4).

Rows are AL-DMP-sized feature vectors (``--dim`` columns, ``--classes`` classes) from
``sklearn.datasets.make_classification``; each classifier of
:func:`aldmp_torch.recognition.make_classifier` is fitted once with fixed parameters (no grid
search, which multiplies every time by the grid size x folds) and scored on held-out rows.

Usage::

    nice -n 10 python scripts/bench_classifier_scaling.py --rows 16000
"""

from __future__ import annotations

import argparse
import time

from sklearn.datasets import make_classification
from sklearn.model_selection import train_test_split

from aldmp_torch.recognition import make_classifier

KINDS = {
    "linear_svm (SVC kernel=linear, one-vs-one)": ("linear_svm", {"C": 1.0}),
    "linear_svc (LinearSVC, liblinear)": ("sklearn.svm.LinearSVC", {"C": 1.0, "max_iter": 5000}),
    "sgd (SGDClassifier, hinge)": ("sklearn.linear_model.SGDClassifier", {"alpha": 1e-4}),
    "logreg_torch (L-BFGS)": ("logreg_torch", {}),
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rows", type=int, default=16_000)
    p.add_argument("--dim", type=int, default=60)
    p.add_argument("--classes", type=int, default=20)
    args = p.parse_args()
    X, y = make_classification(
        n_samples=int(args.rows / 0.8),
        n_features=args.dim,
        n_informative=args.dim // 2,
        n_classes=args.classes,
        n_clusters_per_class=1,
        class_sep=1.0,
        random_state=0,
    )
    X_tr, X_te, y_tr, y_te = train_test_split(X, y, train_size=0.8, random_state=0, stratify=y)
    print(f"{len(X_tr)} training rows x {args.dim} features, {args.classes} classes")
    print(f"{'classifier':46s} {'fit s':>8s} {'accuracy':>9s}")
    for name, (kind, params) in KINDS.items():
        clf = make_classifier(kind, random_state=0, **params)
        t = time.perf_counter()
        clf.fit(X_tr, y_tr)
        seconds = time.perf_counter() - t
        print(f"{name:46s} {seconds:8.2f} {clf.score(X_te, y_te):9.3f}")


if __name__ == "__main__":
    main()
