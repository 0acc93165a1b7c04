"""Where an identified load goes: the recording's event and `load_ident.toml` in the run folder.

The file is a `[cell.tool]` table to paste over the experiment file's own: the identified mass
and centre of mass, the rest of the tool (TCP, tip) as configured, and the fit's figures as
comments. The sensor bias is not part of the tool: the approach's tare measures it again.
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path

import tomli_w

from forceplan.adapters.cellfile import ToolConfig
from forceplan.service.core.identify import LoadIdentResult

log = logging.getLogger("forceplan.load_ident")

FILE_NAME = "load_ident.toml"


def event_detail(result: LoadIdentResult) -> str:
    """The recording's `load_identified` event: the summary as JSON (SI units)."""
    return json.dumps({"arm": result.arm, **result.summary()})


def tool_toml(result: LoadIdentResult, configured: ToolConfig) -> str:
    """The `[cell.tool]` snippet for the experiment file."""
    fit = result.fit
    tool = configured.model_copy(
        update={
            "mass": round(fit.mass, 4),
            "com_xyz": tuple(round(float(c), 5) for c in fit.com),
        }
    )
    bias = ", ".join(f"{b:.4f}" for b in fit.bias)
    head = [
        f"# Load identification of {result.arm} at robot time {result.t:.2f} s: "
        f"{fit.samples} orientations tilted {math.degrees(result.tilt):.1f} degrees.",
        f"# residual {fit.residual_force_rms:.4f} N and {fit.residual_torque_rms:.5f} N m rms,"
        f" condition {fit.condition:.2f}; sensor bias [{bias}] (N, N m: the tare measures it).",
        f"# Free-space force at a check orientation: {result.check_before:.3f} N with the "
        f"configured tool, {result.check_after:.4f} N with this one.",
        "# Paste over the experiment file's [cell.tool] (TCP and tip as configured).",
    ]
    body = tomli_w.dumps({"cell": {"tool": tool.model_dump()}})
    return "\n".join(head) + "\n" + body


def write_tool_toml(out_dir: Path, result: LoadIdentResult, configured: ToolConfig) -> Path:
    """Write `load_ident.toml` (the latest identification; an earlier one is replaced)."""
    path = out_dir / FILE_NAME
    path.write_text(tool_toml(result, configured))
    log.info("%s: identified load written to %s", result.arm, path)
    return path
