"""What ``trajgen run`` shows on the terminal: live progress on stderr while it streams,
and the summary (tracking per joint, timing, the files written) at the end."""

from __future__ import annotations

import math

from trajgen.stream import StreamResult


class Progress:
    """Live progress on stderr (rich): time, ticks, lateness, current tracking error."""

    def __init__(self, rate_hz: float, enabled: bool):
        self.rate_hz = rate_hz
        self.progress = None
        self.task = None
        if not enabled:
            return
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, TextColumn
        from rich.progress import Progress as RichProgress

        self.progress = RichProgress(TextColumn("streaming"), BarColumn(),
                                     MofNCompleteColumn(), TextColumn("{task.fields[info]}"),
                                     console=Console(stderr=True), transient=False,
                                     refresh_per_second=8)

    def __enter__(self) -> Progress:
        if self.progress is not None:
            self.progress.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the display (once; the bar stays on the terminal as it was)."""
        if self.progress is not None:
            self.progress.stop()
            self.progress = None

    def __call__(self, k: int, n: int, error: float, lateness: float) -> None:
        if self.progress is None:
            return
        if self.task is None:
            self.task = self.progress.add_task("run", total=n, info="")
        info = (f"t={k / self.rate_hz:6.2f} s  late {lateness * 1e6:7.0f} us  "
                f"error {error:.4f} rad")
        self.progress.update(self.task, completed=k + 1, info=info)

    def finish(self, ticks: int) -> None:
        if self.progress is not None and self.task is not None:
            self.progress.update(self.task, completed=ticks)


def print_summary(result: StreamResult, summary: dict) -> None:
    """The human summary on stdout: a tracking table (when anything was measured during
    the motion), the timing figures, the bus counters and every file written."""
    from rich.console import Console
    from rich.table import Table

    console = Console()
    tracking = result.tracking()
    measured = any(math.isfinite(tr["max"]) for tr in tracking.values())
    title = f"run {summary['stopped']}" + (f" ({summary['fault']})" if summary["fault"]
                                           else "")
    if measured:
        table = Table(title=f"tracking error, {title}")
        table.add_column("joint", no_wrap=True)
        # (Square brackets would be read as rich markup.)
        # margins: tolerance - largest error (rad); negative where it was breached
        for column in ("rms (rad)", "max (rad)", "max (deg)", "max at t (s)",
                       "path margin", "goal margin"):
            table.add_column(column, justify="right")
        margins = result.margins()

        def margin(x):
            return "-" if x is None else f"{x:.4f}"

        for name, tr in tracking.items():
            table.add_row(name, f"{tr['rms']:.4f}", f"{tr['max']:.4f}",
                          f"{math.degrees(tr['max']):.2f}", f"{tr['t_max']:.3f}",
                          margin(margins[name]["path"]), margin(margins[name]["goal"]))
        console.print(table)
    else:
        console.print(f"{title}: nothing was measured during the motion, so there is no "
                      "tracking to report", highlight=False, soft_wrap=True)
    lat = summary["lateness_us"]
    lines = [f"ticks {summary['ticks']}, late {summary['late']}, skipped {summary['skipped']}",
             f"lateness p50 {lat['p50']:.0f} us, p99 {lat['p99']:.0f} us, max "
             f"{lat['max']:.0f} us; drift {summary['drift_ticks']:.3f} ticks"]
    jerk_line = _largest_line(summary)
    if jerk_line:
        lines.append(jerk_line)
    tool_line = _tool_line(summary.get("tool"))
    if tool_line:
        lines.append(tool_line)
    buses = summary.get("buses") or {}
    if len(buses) > 1:
        for name, counters in buses.items():
            lines.append(f"bus {name}  " + ", ".join(f"{k} {v}" for k, v in counters.items()))
    elif summary.get("bus"):
        lines.append("bus  " + ", ".join(f"{k} {v}" for k, v in summary["bus"].items()))
    for what, path in summary["files"].items():
        lines.append(f"{what + ' ':<6}{path}")
    console.print("\n".join(lines), highlight=False, soft_wrap=True)


def _tool_line(tool: dict | None) -> str | None:
    """"tool: measured ... from the commanded tool ..., planned ... from the intended
    path" of a tool-space motion's run, or None."""
    if not tool:
        return None
    track, plan = tool["tracking"], tool["planned"]
    out = (f"tool: planned {plan['position_mm']:.3g} mm, {plan['orientation_deg']:.3g} deg "
           "from the intended path; ")
    worst = tool["worst"]
    if worst is None:
        return out + "nothing measured during the motion"
    m = tool["measured"]
    return out + (f"measured max {m['position_mm']:.3g} mm, {m['orientation_deg']:.3g} deg "
                  f"from the commanded tool (tracking {track['position_mm']:g} mm, "
                  f"{track['orientation_deg']:g} deg; worst tick t={worst['time']:.3f} s: "
                  f"{worst['position_mm']:.3g} mm, {worst['orientation_deg']:.3g} deg)")


def _largest_line(summary: dict) -> str | None:
    """"largest jerk X rad/s^3 (joint), acceleration jump Y rad/s^2 (joint)" of what was
    sent, or None when the summary has no such figures."""
    parts = []
    for key, what, unit in (("jerk", "largest jerk", "rad/s^3"),
                            ("acceleration_jump", "acceleration jump", "rad/s^2")):
        values = summary.get(key)
        if not values:
            return None
        joint = max(values, key=lambda name: values[name])
        parts.append(f"{what} {values[joint]:.4g} {unit} ({joint})")
    return ", ".join(parts) + " of what was sent"
