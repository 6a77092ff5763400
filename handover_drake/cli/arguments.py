"""The checks of command-line arguments that every command shares: one clear line for a
number out of range, flags that do not go together, a path or model that is not there."""

from __future__ import annotations

import argparse
import math

from handover_drake.errors import HandoverError


def command_line(args) -> str:
    return " ".join(["handover-drake", *args.argv])


def auto_or_float(text: str):
    """An argparse type: the word ``auto`` or a number."""
    if text == "auto":
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or 'auto', got {text!r}") from None


def check_number(flag: str, value, *, minimum=None, maximum=None, integer=False,
                  strict_minimum=False, unit: str = ""):
    """Range-check a numeric flag like its YAML twin (finite, within bounds)."""
    if value is None:
        return value
    what = "an integer" if integer else "a number"
    bounds = []
    if minimum is not None:
        bounds.append(f"{'>' if strict_minimum else '>='} {minimum:g}")
    if maximum is not None:
        bounds.append(f"<= {maximum:g}")
    rule = f"{flag} must be {what}" + (f" of {unit}" if unit else "")
    if bounds:
        rule += " " + " and ".join(bounds)
    if not math.isfinite(value):
        raise HandoverError(f"{rule}; got {value}")
    if minimum is not None and (value <= minimum if strict_minimum else value < minimum):
        raise HandoverError(f"{rule}; got {value:g}")
    if maximum is not None and value > maximum:
        raise HandoverError(f"{rule}; got {value:g}")
    return value


def given(args, parser_defaults: dict, *names) -> list[str]:
    """The flags among ``names`` (dest names) set to something other than their default."""
    return ["--" + n.replace("_", "-") for n in names
            if getattr(args, n, None) != parser_defaults.get(n)]


def refuse_together(flag: str, others: list[str], why: str) -> None:
    if others:
        raise HandoverError(f"{flag} cannot be combined with {', '.join(others)}: {why}")


def check_path_argument(flag: str, value):
    """An empty path (``--data ""``) would read the current folder: refuse it."""
    if value is not None and not str(value).strip():
        raise HandoverError(f"{flag} is empty; give a file or folder path")
    return value


def check_model_argument(flag: str, value):
    """A ``--model`` path: exists, is a file, and is a model (checked by loading it)."""
    if value is None:
        return None
    check_path_argument(flag, value)
    # lazy import: the command's stack, loaded when it runs (fast --help)
    from handover_drake.ds import load_model

    load_model(value)
    return value


def components(text: str):
    """``K`` as an int, or ``"auto"``."""
    if text == "auto":
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer or 'auto'; got {text!r}") from None
