"""Text form of numbers in the files the platform writes: byte-identical for equal values."""

from __future__ import annotations


def format_number(value: float, decimals: int = 6) -> str:
    """Fixed precision, trailing zeros dropped, -0 written as 0: 0.25 -> "0.25", 1e-9 -> "0"."""
    text = f"{float(value):.{decimals}f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text
