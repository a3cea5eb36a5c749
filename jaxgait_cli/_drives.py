"""`jaxgait optimize --drive`: linear drives on the command line (docs/drives.md), read
into the `[[drives]]` tables of the optimize document before JAX is loaded.

    --drive JOINT:BASE=X,Z:TIP=X,Z[:KEY=VALUE...]     (repeatable, one per joint)

JOINT a `jg.JOINTS` name with "_" for the space (support_knee), or knee, hip or ankle for
the same drive in both legs (docs/drives.md, "Both legs"); BASE and TIP the two
bodies the joint lies between, by name (support_tibia) or kind (tibia, thigh, foot,
trunk), each with its attachment point (x, z) [m] in the body's frame; KEY one of joule
[W/N^2], coulomb [N], viscous [N s/m], stroke_min, stroke_max [m], force_max [N] (inf:
no limit; joule is required).
"""

from __future__ import annotations

import hashlib
import importlib

from ._common import UsageError

HELP = ("a linear drive for one joint, JOINT:BASE=X,Z:TIP=X,Z[:KEY=VALUE...], e.g. "
        "support_knee:tibia=-0.08,0.19:thigh=-0.08,0.15:joule=2.5e-4:force_max=800 "
        "(points in m in each body's frame; KEY: joule W/N^2, coulomb N, viscous N s/m, "
        "stroke_min, stroke_max m, force_max N; unset limits: none; JOINT knee, hip or "
        "ankle: the same drive in both legs); repeatable, one per joint; docs/drives.md "
        "(default: rotary joints, no drive)")  # fmt: skip


def add_option(op) -> None:
    """The --drive option of `jaxgait optimize`."""
    op.add_argument("--drive", action="append", default=None, metavar="SPEC", help=HELP)


def drive_module(config):
    """jaxgait/study/drive_spec.py, as the loaded config module (`config_module`) has it."""
    return importlib.import_module(f"{config.__package__}.drive_spec")


def tables(args, config) -> list[dict]:
    """The `[[drives]]` tables of the --drive options given ([] without any); a value
    that does not read is a UsageError naming the option."""
    spec = drive_module(config)
    out = []
    for text in args.drive or []:
        try:
            out.append(spec.parse_drive_flag(text))
        except config.ConfigError as e:
            raise UsageError(f"--drive {text!r}: {e}") from None
    return out


def message(message: str, args) -> str | None:
    """A ConfigError about drives[k] of the optimize document in terms of its --drive
    option; None for any other."""
    if not message.startswith("drives[") or not args.drive:
        return None
    k = int(message[len("drives[") : message.index("]")])
    field = message[message.index("]") + 1 :].lstrip(".:").strip()
    return f"--drive {args.drive[min(k, len(args.drive) - 1)]!r}: {field}"


def output_tag(args) -> str:
    """The default output folder's tag of the drives given ("" without any)."""
    if not args.drive:
        return ""
    return "_drive" + hashlib.sha256("\n".join(args.drive).encode()).hexdigest()[:8]
