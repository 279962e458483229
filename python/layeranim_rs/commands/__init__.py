"""Sub-commands of the ``layeranim`` command line (one module each)."""

from typing import Any


def add_retarget_options(p: Any) -> None:
    """``--map`` and ``--lock-feet``: how a clip is retargeted onto a model's skeleton
    (the same on every command that retargets)."""
    p.add_argument(
        "--map",
        metavar="JSON",
        help="joint map for retargeting: {canonical bone: clip joint} (VRM humanoid names "
        'such as "leftUpperLeg", see `layeranim motion map`; the rest found automatically) '
        "or {model joint: clip joint}",
    )
    p.add_argument(
        "--lock-feet",
        action="store_true",
        help="pin the ankles with two-bone IK while the clip's feet are planted",
    )
