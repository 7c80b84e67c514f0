"""Where the recommended recognizer's prediction time goes, against DTW 1-NN in the same run (issue 12).

MSR Action3D, all 20 joints (60 dimensions), the data set's cross-subject protocol (odd subjects
train, even subjects test), as ``aldmp-run experiment=real_recognition``. The script fits
:func:`aldmp_torch.recognition.recommended_classifier` (seed 0) and the ``dtw_1nn`` peer (band
0.2, paths translated to start at the origin, ``n_jobs=None``: one thread) on the training
subjects and times, per test trajectory in one batch:

- every view of the ensemble: the arc-length view (``ArcLengthResampler.transform``), the
  classifier's input check (``MiniRocketClassifier._fixed_length_series``: finite values), the
  MiniRocket transform and the ridge head, and the view's whole ``decision_function`` on raw
  trajectories (the rest is glue: validation, copies, the Pipeline);
- the ensemble's ``predict`` (all views, normalised scores summed), and DTW 1-NN's ``predict``.

Each figure is the fastest of ``--repeats`` (DTW: of 2) in process CPU time (``--wall`` for
wall-clock seconds), so that a shared machine's load moves it less; both methods run on one
thread (numba, BLAS and torch are limited to one thread before anything is imported), the same
budget as in the experiment. Ratios come from one run::

    nice -n 10 python scripts/profile_recognizer.py [--repeats 7] [--wall] [--no-dtw]
"""

from __future__ import annotations

import argparse
import os
import time

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=None, help="MSR Action3D folder (default: shared)")
    parser.add_argument("--repeats", type=int, default=7, help="repetitions of each timing")
    parser.add_argument("--wall", action="store_true", help="wall-clock instead of CPU time")
    parser.add_argument("--no-dtw", action="store_true", help="skip the DTW 1-NN peer")
    args = parser.parse_args()

    import torch

    from aldmp_torch.datasets import load_msr_action3d
    from aldmp_torch.recognition import recommended_classifier
    from aldmp_torch.recognition.ensemble import normalized_scores
    from aldmp_torch.recognition.minirocket import minirocket_transform
    from aldmp_torch.recognition.peers import DTW1NNClassifier

    torch.set_num_threads(1)
    clock = time.perf_counter if args.wall else time.process_time

    def best(fn, repeats=args.repeats):
        times, out = [], None
        for _ in range(repeats):
            start = clock()
            out = fn()
            times.append(clock() - start)
        return min(times), out

    ts = load_msr_action3d(args.data, joints="all", cvpr12_only=True)  # as the experiment
    subjects = np.asarray(ts.groups).astype(int)
    train = ts.subset(np.flatnonzero(subjects % 2 == 1))
    test = ts.subset(np.flatnonzero(subjects % 2 == 0))
    n = len(test)
    print(f"MSR Action3D all joints: {len(train)} train, {n} test, d={ts.dim}")
    print(f"clock: {'wall' if args.wall else 'process CPU'} time, fastest of {args.repeats}")

    model = recommended_classifier(random_state=0).fit(train, train.labels)
    model.predict(test)  # compiles (or loads) the numba kernels
    us = 1e6 / n
    print("\nper view, microseconds per trajectory in a batch:")
    print(f"  {'view':27s} {'view':>6s} {'check':>6s} {'rocket':>7s} {'head':>5s} {'total':>6s}")
    sums = dict.fromkeys(("view", "panel", "rocket", "head", "total"), 0.0)
    for name, pipe in model.estimators_.items():
        resampler, clf = pipe.named_steps["resample"], pipe.named_steps["classifier"]
        t_view, paths = best(lambda r=resampler: r.transform(test))
        t_panel, series = best(lambda c=clf, p=paths: c._fixed_length_series(p))
        t_rocket, feats = best(
            lambda c=clf, p=series: minirocket_transform(p, c.kernels_, channels_last=True)
        )
        t_head, _ = best(lambda c=clf, f=feats: (f / c.scale_) @ c.coef_.T + c.intercept_)
        t_total, _ = best(lambda p=pipe: normalized_scores(p, test, model.classes_))
        row = {"view": t_view, "panel": t_panel, "rocket": t_rocket, "head": t_head}
        row["total"] = t_total
        for key, value in row.items():
            sums[key] += value
        print(
            f"  {name:27s} {us * t_view:6.1f} {us * t_panel:6.1f} {us * t_rocket:7.1f} "
            f"{us * t_head:5.1f} {us * t_total:6.1f}"
        )
    print(
        f"  {'sum':27s} {us * sums['view']:6.1f} {us * sums['panel']:6.1f} "
        f"{us * sums['rocket']:7.1f} {us * sums['head']:5.1f} {us * sums['total']:6.1f}"
    )
    parts = sums["view"] + sums["panel"] + sums["rocket"] + sums["head"]
    print(f"  glue (total - parts): {us * (sums['total'] - parts):.1f}")
    t_model, pred = best(lambda: model.predict(test))
    accuracy = 100 * float((pred == np.asarray(test.labels)).mean())
    one = test.subset(np.array([0]))
    t_single, _ = best(lambda: model.predict(one))
    print(
        f"\nrecommended: accuracy {accuracy:.1f} %, batch {1e3 * t_model / n:.3f} ms per "
        f"trajectory, single call {1e3 * t_single:.2f} ms"
    )
    if args.no_dtw:
        return
    dtw = DTW1NNClassifier(window=0.2, normalize="start").fit(train, train.labels)
    dtw.predict(test.subset(np.arange(2)))
    t_dtw, dtw_pred = best(lambda: dtw.predict(test), 2)
    t_dtw1, _ = best(lambda: dtw.predict(one), 3)
    dtw_acc = 100 * float((dtw_pred == np.asarray(test.labels)).mean())
    print(
        f"DTW 1-NN:    accuracy {dtw_acc:.1f} %, batch {1e3 * t_dtw / n:.3f} ms per "
        f"trajectory, single call {1e3 * t_dtw1:.2f} ms"
    )
    print(
        f"DTW / recommended: batch {t_dtw / t_model:.1f}x, single call {t_dtw1 / t_single:.1f}x "
        "(both on one thread)"
    )


if __name__ == "__main__":
    main()
