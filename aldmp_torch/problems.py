"""The one table of trajectory problems: a code and one message template each.

Every fault that a fit, the fused kernel, the exported feature graph or the standalone runtime
reports for a single trajectory is a member of :class:`Problem`. The torch fits build their
:class:`~aldmp_torch.errors.TrajectoryProblem` records with :meth:`Problem.at`, the kernel and
the ONNX graph return the integer codes, and an export ships the templates in its manifest
(:func:`template_table`), so the runtime words a fault exactly as the library does without
importing it. A message therefore exists once.

Templates
---------
A template is a :meth:`str.format` string with optional parts written ``<?with|without?>``: the
text before ``|`` is used when every field it names is given (and not None), the text after it
(may be empty, then ``|`` may be left out) otherwise. The same template thus serves the torch code,
which knows the details of one trajectory (``n``, ``sample``, ...), and the graph's status table,
which knows only the constants of the export (``min_samples``): every template must render with
those constants alone (tested).

Adding a problem
----------------
Add a member at the end of :class:`Problem` with the next free code and its template (state what
is wrong and what to do), then report it with ``Problem.NEW.at(index, field=...)``. Codes are
stored in exports: never renumber or reuse one.
"""

from __future__ import annotations

import re
import string
from enum import IntEnum
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .errors import TrajectoryProblem

__all__ = ["Problem", "render", "template_table", "status_table"]

_OPTIONAL = re.compile(r"<\?(.*?)\?>", re.DOTALL)


def _fields(text: str) -> list[str]:
    return [name for _, name, _, _ in string.Formatter().parse(text) if name]


def render(template: str, **fields: Any) -> str:
    """Fill a template (see the module docstring); fields not named by it are ignored.

    Raises
    ------
    KeyError
        When a field outside the optional parts is missing.
    """
    given = {k: v for k, v in fields.items() if v is not None}
    out = []
    # split() with one group alternates plain text and the inside of the optional parts
    for i, part in enumerate(_OPTIONAL.split(template)):
        if i % 2:
            present, _, absent = part.partition("|")
            part = present if all(n in given for n in _fields(present)) else absent
        out.append(part.format(**given))
    return "".join(out)


class Problem(IntEnum):
    """Codes of the problems of one trajectory; ``Problem.X.template`` is its message.

    ``OK`` (0) means no problem; ``DEFERRED`` is the fused kernel's "left to the torch
    reference" and never reaches a user. The codes are the ``status`` output of an exported
    feature graph.
    """

    template: str

    def __new__(cls, code: int, template: str):
        obj = int.__new__(cls, code)
        obj._value_ = code
        obj.template = template
        return obj

    OK = 0, "no problem"
    TOO_FEW_SAMPLES = 1, "too few samples<? ({n})?>; need at least {min_samples}"
    NON_FINITE = (
        2,
        "NaN or Inf in <?{where}|positions or timestamps?>; interpolate or drop those samples",
    )
    NOT_INCREASING = (
        3,
        "timestamps not strictly increasing<? (t[{sample}] = {t_now:g} <= t[{sample_before}] = "
        "{t_before:g})?>",
    )
    NEVER_MOVES = 4, "zero-length path: the trajectory never moves"
    FEW_MOVING = (
        5,
        "<?only {n_moving} samples move|too few samples move?> (the rest are pauses); need at "
        "least {min_samples}. Lower stationary_threshold or give a longer recording.",
    )
    START_IS_GOAL = (
        6,
        "start and goal coincide in <?dimension(s) {dims}|some dimension?>: the paper's scaling "
        "diag(g - y0) of eq. (4) divides by zero there; use scaling='length'",
    )
    BELOW_ROUNDING = (
        7,
        "zero-length path: it moves<? by {moved:.3g} in all?>, at the rounding level of"
        "<? {dtype}?> coordinates<? of magnitude {scale:.3g}?>; subtract an offset (centre the "
        "data) or use float64",
    )
    NON_FINITE_FEATURES = 8, "the feature extraction gave non-finite values"
    LENGTH_MISMATCH = (
        9,
        "positions and timestamps differ in number<? ({n_positions} positions but {n_timestamps} "
        "timestamps)?>",
    )
    TIME_RESOLUTION = (
        10,
        "timestamps not strictly increasing<? (t[{sample}] = {t_now:.12g} <= t[{sample_before}] "
        "= {t_before:.12g})?> in <?{dtype}|the working dtype?><?, whose values near "
        "{magnitude:.3g} are {ulp:.3g} apart?>: times closer than its resolution (epoch seconds, "
        "long recordings at a high rate) collapse; use float64 (positions and timestamps) or "
        "subtract the start time",
    )
    OUT_OF_RANGE = (
        11,
        "its results<? ({names}, up to {peak:.3g})?> exceed the range of <?{dtype}|the output "
        "dtype?>; use float64 or rescale the data (centre it, change units)",
    )
    BAD_CELL = (
        12,
        "non-numeric value<? '{value}'?> in <?column '{column}'|a numeric column?>; correct the "
        "cell or drop its row",
    )
    REPEATED_ID = (
        13,
        "the id is used by <?{n_blocks}|several?> separate blocks of rows<? ({blocks})?>: two "
        "recordings share one id; give each its own id (or keep the rows of one together)",
    )
    VALUE_CHANGES = (
        14,
        "<?{what}|a per-trajectory value?> changes within the trajectory<? ({before!r} -> "
        "{after!r})?>; one trajectory has one <?{what}|such value?>",
    )
    MISSING_VALUE = (
        15,
        "missing <?{what} |?>value; fill in the cell or drop the row",
    )
    DEFERRED = 100, "left to the torch reference by the fused kernel (internal)"

    def message(self, **fields: Any) -> str:
        """The message with ``fields`` filled in (optional parts dropped where absent)."""
        return render(self.template, **fields)

    def at(
        self,
        index: int | None,
        *,
        sample: int | None = None,
        trajectory_id: str | None = None,
        source: str | None = None,
        row: int | None = None,
        **fields: Any,
    ) -> TrajectoryProblem:
        """A :class:`~aldmp_torch.errors.TrajectoryProblem` with this code and its message.

        ``sample`` is also offered to the template as a field.
        """
        from .errors import TrajectoryProblem

        reason = self.message(sample=sample, **fields)
        return TrajectoryProblem(index, reason, sample, trajectory_id, source, row, code=self)


def template_table() -> dict[str, dict[str, Any]]:
    """Every problem as ``{name: {"code": int, "template": str}}`` (for export manifests)."""
    return {p.name: {"code": int(p), "template": p.template} for p in Problem}


def status_table(**constants: Any) -> dict[int, str]:
    """``{code: message}`` of every problem but ``OK`` with only ``constants`` filled in.

    The status table of an exported feature graph, whose codes carry no per-trajectory details
    (``constants`` are those of the export, e.g. ``min_samples``).
    """
    return {int(p): p.message(**constants) for p in Problem if p is not Problem.OK}
