"""The human-readable summary of an extraction (``optcal extract`` prints it)."""

from __future__ import annotations

import numpy as np

from optcal.recording.extraction_result import Extraction

__all__ = ["extract_summary"]

_FAULT_WORDS = {
    "non_finite": "non-finite",
    "out_of_order": "out of order",
    "duplicates": "duplicated",
    "same_stamp": "with a repeated stamp",
    "frozen": "frozen (removed)",
    "malformed": "unreadable",
    "missing joints": "without every joint",
}


def _stream_line(s) -> str:
    faults = ", ".join(f"{n} {_FAULT_WORDS.get(k, k)}" for k, n in s.faults.items())
    gaps = f", {len(s.gaps_s)} gap{'s' if len(s.gaps_s) != 1 else ''}" if len(s.gaps_s) else ""
    return f"  {s.role}: {s.topic} ({s.msgtype}), {s.messages} messages at {s.rate_hz:.4g} Hz" + (
        f": {faults}" if faults else ""
    ) + gaps


def _clock_line(ex: Extraction) -> str:
    c = ex.clock
    text = f"clock offset (measurer - limb): {c.offset_s:.6f} s"
    if c.std_s is not None:
        text += f" ± {c.std_s * 1e3:.3g} ms"
    text += f", {c.method}"
    if c.coarse is not None and c.refined is not None:
        text += f" (the velocity correlation said {c.coarse.offset_s:.4f} s)"
    return text


def extract_summary(ex: Extraction) -> str:
    """Lines: what was extracted, the clock offset, the streams and their faults, the plan, the
    repeatability, the dropped plateaus and the warnings."""
    kept = ex.kept
    rows = ex.measurements().n_poses
    lines = [
        f"extracted {rows} measurements from {len(ex.recordings)} recording(s) ({ex.stamps} stamps): "
        f"{len(ex.plateaus)} plateaus, {len(kept)} kept, session '{ex.session}'",
        _clock_line(ex),
        "streams:",
        *(_stream_line(s) for s in ex.streams),
    ]
    if ex.plan is not None:
        cover = ex.plan_coverage()
        found = 0 if cover is None else len(cover.found)
        missing = () if cover is None else cover.missing
        text = f"plan ({ex.plan.source}): {found} of {ex.plan.n_poses} planned rows found"
        if missing:
            text += f"; not found: {', '.join(missing[:10])}" + (" …" if len(missing) > 10 else "")
        if cover is not None and cover.repeats:
            text += f"; {len(cover.repeats)} repeated plateaus (not written)"
        if cover is not None and cover.far:
            far = ", ".join(
                f"plateau {f.plateau} ({f.distance_deg:.3g} deg from pose {f.nearest_pose})"
                for f in cover.far[:5]
            )
            text += f"; far from every planned pose: {far}"
        lines.append(text)
    rep = ex.repeatability()
    if rep is not None:
        lines.append(
            f"repeatability (plateau scatter per axis, pooled): {np.mean(rep.position_mm):.3g} mm, "
            f"{np.mean(rep.orientation_deg):.3g} deg (the noise model: {rep.noise_position_mm:.3g} mm, "
            f"{rep.noise_orientation_deg:.3g} deg)"
        )
        lines.append(
            f"  an averaged pose's noise: about {rep.averaged_pose_mm:.2g} mm, {rep.averaged_pose_deg:.2g} deg "
            f"(scatter / sqrt({rep.median_samples:.0f}) if the samples are independent); calibrate "
            "--noise-from-data takes the noise from the fit's residuals instead of [noise]"
        )
    for i, p in enumerate(ex.plateaus):
        if not p.kept:
            lines.append(f"dropped plateau {i + 1} (t = {p.still_s[0]:.2f}-{p.still_s[1]:.2f} s): {p.dropped}")
    lines += [f"warning: {w}" for w in ex.warnings]
    return "\n".join(lines)

