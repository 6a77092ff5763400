"""The commands and flags of the runs' MCAP logs: ``view-mcap`` (the Foxglove layout's
panels drawn from a run's log) and the topic flags with which ``train`` and ``evaluate`` read
a recording (``--format mcap``)."""

from __future__ import annotations

from pathlib import Path

from handover_drake.errors import HandoverError


def add_topic_options(p):
    """The ``--format mcap`` loader's topic flags of ``train`` and ``evaluate``."""
    p.add_argument("--topic", default=None,
                   help="--format mcap: the demonstrating hand's pose topic (default "
                   "/giver/hand_pose)")
    p.add_argument("--receiver-topic", default=None,
                   help="--format mcap: the receiver's hand pose topic, turned into the "
                   "target (default /receiver/hand_pose)")
    p.add_argument("--target-topic", default=None,
                   help="--format mcap: the target pose topic, instead of --receiver-topic")


def topic_options(args, fmt) -> dict:
    """The ``mcap`` loader's topic options of ``--topic``, ``--receiver-topic`` and
    ``--target-topic`` (refused with another format)."""
    given = {k: getattr(args, k) for k in ("topic", "receiver_topic", "target_topic")
             if getattr(args, k) is not None}
    if fmt != "mcap" and given:
        flags = ", ".join(f"--{k.replace('_', '-')}" for k in given)
        raise HandoverError(f"--format {fmt} cannot be combined with {flags}: topics name "
                            "what an MCAP recording (--format mcap) holds")
    elif "receiver_topic" in given and "target_topic" in given:
        raise HandoverError("give --receiver-topic or --target-topic, not both")
    return given


def _add_view_mcap(sub):
    p = sub.add_parser("view-mcap", help="draw the Foxglove layout's panels (3-D paths, "
                       "speeds, wrist loads, events) from a run's MCAP log as a PNG")
    p.add_argument("mcap", help="a run.mcap written by simulate, hardware or mock-robot")
    p.add_argument("--out", default=None, help="PNG to write (default: beside it, panels.png)")
    p.set_defaults(run=_run_view_mcap)


def _run_view_mcap(args):
    # lazy import: matplotlib takes ~1.5 s to import and only figures need it
    from handover_drake.evaluation.mcap_panels import render_run_panels

    src = Path(args.mcap)
    out = Path(args.out) if args.out else src.with_name("panels.png")
    if out.suffix.lower() != ".png":
        raise HandoverError(f"--out must name a .png file; got {out}")
    print(f"wrote {render_run_panels(src, out)}")
    return 0


LOG_COMMANDS = [_add_view_mcap]
