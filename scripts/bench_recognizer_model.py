"""Cost of the recommended recognizer as a saved model served by ``aldmp-predict`` (issue 12).

MSR Action3D, all 20 joints (60 dimensions), the data set's cross-subject protocol: odd subjects
train, even subjects test. The script fits :func:`aldmp_torch.recognition.recommended_classifier`
on the training subjects (timed), saves it as a pickle-free model folder (what ``aldmp-run``
logs to MLflow), writes the test subjects to a long-format CSV and, in one process:

- batch: ``aldmp-predict test.csv --model <folder>`` (in process; reading the CSV and the model
  included) and ``RecognizerModel.predict_trajectories`` on the loaded model, against the
  in-memory estimator's ``predict`` on the same trajectories;
- single: the median of ``--repeats`` calls on one trajectory, each way.

It checks that the labels (and scores) of the saved model are the in-memory estimator's, bit
for bit, and prints seconds per trajectory. Run with ``nice``; times are of a shared machine,
ratios come from one run::

    nice -n 10 python scripts/bench_recognizer_model.py [--repeats 7] [--dtw] [--data PATH]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd


def _timed(fn, repeats: int = 1) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def main() -> None:
    from aldmp_torch.datasets import load_msr_action3d
    from aldmp_torch.export.model_file import load_model_folder, save_model
    from aldmp_torch.export.predict import main as predict_main
    from aldmp_torch.recognition import recommended_classifier
    from aldmp_torch.recognition.recognizer_model import RecognizerModel

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=None, help="MSR Action3D folder (default: shared)")
    parser.add_argument("--repeats", type=int, default=7, help="single-call repetitions")
    parser.add_argument(
        "--dtw", action="store_true", help="also time the dtw_1nn peer (window 0.2), same run"
    )
    args = parser.parse_args()

    ts = load_msr_action3d(args.data, joints="all", cvpr12_only=True)  # as the experiment
    subjects = np.asarray(ts.groups).astype(int)
    train = ts.subset(np.flatnonzero(subjects % 2 == 1))
    test = ts.subset(np.flatnonzero(subjects % 2 == 0))
    print(f"MSR Action3D all joints: {len(train)} train, {len(test)} test, d={ts.dim}")

    fit_s, model = _timed(lambda: RecognizerModel(recommended_classifier()).fit(train))
    est = model.recognizer_
    print(f"fit: {fit_s:.1f} s ({1e3 * fit_s / len(train):.1f} ms per training trajectory)")
    print(f"selected views: {est.selected_}")

    with tempfile.TemporaryDirectory() as tmp:
        folder = save_model(model, Path(tmp) / "model")
        size = sum(p.stat().st_size for p in folder.iterdir())
        print(f"saved model: {size / 1e6:.1f} MB ({', '.join(p.name for p in folder.iterdir())})")
        frame = pd.DataFrame(test.to_long_columns()).drop(columns=["subject"], errors="ignore")
        csv = Path(tmp) / "test.csv"
        frame.to_csv(csv, index=False)
        one = frame[frame["trajectory_id"] == frame["trajectory_id"].iloc[0]]
        one_csv = Path(tmp) / "one.csv"
        one.to_csv(one_csv, index=False)
        out = Path(tmp) / "pred.csv"

        load_s, loaded = _timed(lambda: load_model_folder(folder))
        positions = list(test.positions)
        mem_s, mem_labels = _timed(lambda: est.predict(positions))
        loaded_s, result = _timed(lambda: loaded.predict_trajectories(positions))
        quiet = contextlib.redirect_stderr(io.StringIO())
        with quiet:
            cli_s, rc = _timed(
                lambda: predict_main([str(csv), "--model", str(folder), "--output", str(out)])
            )
        assert rc == 0
        pred = pd.read_csv(out, float_precision="round_trip")
        same_labels = bool(np.array_equal(np.asarray(result.labels), mem_labels))
        same_cli = bool(np.array_equal(pred["label"].to_numpy(), mem_labels))
        same_scores = bool(np.array_equal(result.scores, est.predict_proba(positions)))
        n = len(positions)
        print(f"load the model folder: {1e3 * load_s:.0f} ms")
        print("batch, ms per trajectory:")
        print(f"  in-memory estimator predict:              {1e3 * mem_s / n:.2f}")
        print(f"  loaded model predict_trajectories:        {1e3 * loaded_s / n:.2f}")
        print(f"  aldmp-predict test.csv (read+load+write): {1e3 * cli_s / n:.2f}")
        accuracy = float((mem_labels == np.asarray(test.labels)).mean())
        print(f"accuracy on the test subjects: {100 * accuracy:.1f} %")
        print(
            f"saved = in-memory: labels {same_labels}, scores {same_scores}, CLI labels {same_cli}"
        )

        first = [positions[0]]
        r = args.repeats
        mem1, _ = _timed(lambda: est.predict(first), r)
        loaded1, _ = _timed(lambda: loaded.predict_trajectories(first), r)
        with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
            cli1, _ = _timed(lambda: predict_main([str(one_csv), "--model", str(folder)]), r)
        print(f"single call (median of {r}), ms:")
        print(f"  in-memory estimator predict:              {1e3 * mem1:.1f}")
        print(f"  loaded model predict_trajectories:        {1e3 * loaded1:.1f}")
        print(f"  aldmp-predict one.csv (read+load+write):  {1e3 * cli1:.1f}")
        if args.dtw:
            from aldmp_torch.recognition.peers import DTW1NNClassifier

            dtw = DTW1NNClassifier(window=0.2, normalize="start").fit(train, train.labels)
            dtw_s, dtw_labels = _timed(lambda: dtw.predict(positions))
            dtw1, _ = _timed(lambda: dtw.predict(first), r)
            dtw_acc = 100 * float((dtw_labels == np.asarray(test.labels)).mean())
            print(f"DTW 1-NN (peer dtw_1nn, in memory): accuracy {dtw_acc:.1f} %")
            print(f"  batch {1e3 * dtw_s / n:.1f} ms per trajectory, single {1e3 * dtw1:.1f} ms")
            print(
                f"  DTW / saved recommended model: batch {dtw_s / loaded_s:.0f}x, "
                f"single {dtw1 / loaded1:.0f}x"
            )


if __name__ == "__main__":
    main()
