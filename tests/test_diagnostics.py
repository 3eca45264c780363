"""Warnings as printed: each part of a Diagnostic ends in one full stop."""

from __future__ import annotations

import pytest

from pincal.diagnostics import Diagnostic, format_warnings


@pytest.mark.parametrize("end", ["", "."])
def test_every_part_of_a_warning_ends_in_one_full_stop(end):
    """Message, evidence and fix read as sentences whether or not their text ends in a full stop."""
    warning = Diagnostic(
        "few-configurations", "the prediction is optimistic" + end, "30 rows" + end, "measure more" + end
    )
    text = str(warning)
    assert text == (
        "WARNING (few-configurations): the prediction is optimistic. Evidence: 30 rows. Likely fix: measure more."
    )
    assert ".." not in text and format_warnings([warning, warning]) == f"{text}\n{text}"
