"""The one problem table: templates, rendering, and the places that word problems through it."""

from __future__ import annotations

import random

import numpy as np
import pytest
import torch

from aldmp_torch.errors import InvalidTrajectoryError, TrajectoryProblem
from aldmp_torch.export.runtime import check_trajectory, render_problem
from aldmp_torch.primitives import fit_aldmp
from aldmp_torch.primitives._uniform_kernel import STATUS_DEFER, STATUS_OK
from aldmp_torch.problems import Problem, render, status_table, template_table


def test_codes_are_unique_and_ok_is_zero():
    codes = [int(p) for p in Problem]
    assert len(codes) == len(set(codes))
    assert Problem.OK == 0
    assert STATUS_OK == Problem.OK and STATUS_DEFER == Problem.DEFERRED


def test_every_template_renders_with_the_export_constants_alone():
    table = status_table(min_samples=3)
    assert set(table) == {int(p) for p in Problem} - {0}
    for code, text in table.items():
        assert "{" not in text and "<?" not in text, (code, text)
    assert "need at least 3" in table[Problem.TOO_FEW_SAMPLES]


def test_optional_parts():
    t = "a<? b={b}|no b?> c={c}<? d={d}?>"
    assert render(t, c=1) == "ano b c=1"
    assert render(t, b=2, c=1, d=None) == "a b=2 c=1"
    assert render(t, b=2, c=1, d=4) == "a b=2 c=1 d=4"
    with pytest.raises(KeyError):
        render(t)


def test_runtime_renderer_matches_the_library_on_every_template():
    rng = random.Random(0)
    fields_seen = set()
    for entry in template_table().values():
        names = [n for n in _names(entry["template"])]
        fields_seen.update(names)
        for _ in range(8):
            given = {n: rng.choice([None, 1, 2.5, "x", [0, 1]]) for n in names}
            given = {k: v for k, v in given.items() if v is not None or rng.random() < 0.5}
            try:
                want = render(entry["template"], **given)
            except (KeyError, ValueError, TypeError) as exc:
                with pytest.raises(type(exc)):
                    render_problem(entry["template"], **given)
                continue
            assert render_problem(entry["template"], **given) == want
    assert fields_seen  # the table has templates with fields


def _names(template):
    import string

    plain = template.replace("<?", "").replace("?>", "").replace("|", "")
    return {n.split(":")[0] for _, n, _, _ in string.Formatter().parse(plain) if n}


def test_fit_problems_carry_their_code():
    pos = torch.cumsum(torch.rand(4, 30, 2, dtype=torch.float64), 1)
    pos[1] = pos[1, :1]  # never moves
    pos[2, 5, 0] = float("nan")
    t = torch.arange(30, dtype=torch.float64).repeat(4, 1)
    t[3, 7] = t[3, 6]
    params = fit_aldmp(pos, t, on_error="skip")
    codes = {p.index: p.code for p in params.problems}
    assert codes == {1: Problem.NEVER_MOVES, 2: Problem.NON_FINITE, 3: Problem.NOT_INCREASING}
    by_index = {p.index: p for p in params.problems}
    assert by_index[3].reason == Problem.NOT_INCREASING.message(
        sample=7, sample_before=6, t_now=6.0, t_before=6.0
    )
    assert by_index[3].sample == 7
    with pytest.raises(InvalidTrajectoryError, match="never moves"):
        fit_aldmp(pos[:2], t[:2])


def test_at_builds_a_trajectory_problem():
    p = Problem.TOO_FEW_SAMPLES.at(4, n=2, min_samples=3, trajectory_id="a")
    assert isinstance(p, TrajectoryProblem) and p.code is Problem.TOO_FEW_SAMPLES
    assert str(p) == "trajectory 'a', index 4: too few samples (2); need at least 3"
    assert TrajectoryProblem(0, "free text").code is None


def test_runtime_checks_name_table_entries():
    t = np.arange(5.0)
    assert check_trajectory(np.zeros((2, 2)), t[:2], 3)[0] == "TOO_FEW_SAMPLES"
    assert check_trajectory(np.zeros((5, 2)), t[:4], 3)[0] == "LENGTH_MISMATCH"
    bad = np.zeros((5, 2))
    bad[3, 1] = np.inf
    name, fields = check_trajectory(bad, t, 3)
    assert name == "NON_FINITE" and "sample 3" in Problem[name].message(**fields)
    name, fields = check_trajectory(np.ones((5, 2)), np.array([0, 1, 1, 2, 3.0]), 3)
    assert Problem[name].message(**fields) == (
        "timestamps not strictly increasing (t[2] = 1 <= t[1] = 1)"
    )
    for name in ("TOO_FEW_SAMPLES", "LENGTH_MISMATCH", "NON_FINITE", "NOT_INCREASING"):
        assert name in Problem.__members__
