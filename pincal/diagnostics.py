"""Warnings about a result that may be wrong: what is suspect, the evidence, the likely fix.

A calibration can finish without error and still be wrong: a model that predicts new poses
worse than the nominal one, parameters the data cannot pin down, units or frames mixed up.
Every such finding is a :class:`Diagnostic`; a result carries a tuple of them
(``IdentificationResult.warnings``), ``report.json`` lists them under ``"warnings"`` and the
command line prints them under the table.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Diagnostic:
    """One warning about a calibration result.

    Attributes:
        code: a short stable identifier (``"worse-than-nominal"``), for scripts that filter.
        message: what may be wrong, in one sentence.
        evidence: the numbers behind it (with units).
        fix: the likely fix, as an action the user can take.
    """

    code: str
    message: str
    evidence: str
    fix: str

    def to_dict(self) -> dict[str, str]:
        """JSON-ready dict."""
        return {"code": self.code, "message": self.message, "evidence": self.evidence, "fix": self.fix}

    def __str__(self) -> str:
        """``WARNING (code): message. Evidence: ... . Likely fix: ... .``, each part ending in one full stop."""
        return (
            f"WARNING ({self.code}): {_sentence(self.message)} Evidence: {_sentence(self.evidence)} "
            f"Likely fix: {_sentence(self.fix)}"
        )


def _sentence(text: str) -> str:
    """``text`` ending in exactly one full stop (or its own question or exclamation mark)."""
    text = text.strip()
    return text if text.endswith((".", "?", "!")) else text + "."


def format_warnings(warnings: tuple[Diagnostic, ...] | list[Diagnostic]) -> str:
    """The warnings as lines to print under a table (empty string when there are none)."""
    return "\n".join(str(w) for w in warnings)
