"""The default layouts a jawgauge .rrd opens with, and the look of its series.

:func:`default_blueprint` for the instrument's runs, :func:`spatial_blueprint`
for the 3-D runs (markers, repeatability, safety zones, tremor filter),
:func:`arm_blueprint` for an arm's run; :data:`SERIES_STYLE` and
:data:`PALETTE` are the legend names and colours :class:`jawgauge.rerun_writer.RunLog` gives series.

Examples
--------
>>> type(default_blueprint()).__name__
'Blueprint'
"""

from __future__ import annotations

import rerun as rr
import rerun.blueprint as rrb

from .rerun_paths import (
    ARM_JOINT,
    ARM_MOTOR,
    CAMERA,
    COMPENSATORS,
    CONTROL_COMPENSATION,
    CONTROL_STAGE,
    DIAGNOSIS,
    DRIVE_COMMAND,
    DRIVE_CURRENT,
    DRIVE_EXPECTED,
    DRIVE_MOTOR_ANGLE,
    EVAL_CYCLE_ERROR,
    FRAME,
    IDENTIFY,
    JAW_ANGLE,
    JAW_SIGMA,
    JAW_TRUTH,
    MARKERS,
    TEXT_LOG,
    TIME,
    TREMOR,
    WORLD,
)

__all__ = ["SERIES_STYLE", "PALETTE", "default_blueprint", "spatial_blueprint", "arm_blueprint"]

# Series styling: (legend name, RGB colour, line interpolation or "points").
# Measured angles are points: a flagged frame is then a visible gap, not bridged by a line.
SERIES_STYLE = {
    JAW_ANGLE: ("measured jaw angle", (230, 85, 13), "points"),
    JAW_SIGMA: ("measured 1-sigma", (253, 141, 60), "points"),
    JAW_TRUTH: ("true jaw angle", (49, 163, 84), "Linear"),
    DRIVE_MOTOR_ANGLE: ("motor angle (jaw-equivalent)", (49, 130, 189), "Linear"),
    DRIVE_COMMAND: ("command", (150, 150, 150), "Linear"),
    DRIVE_EXPECTED: ("expected", (117, 107, 177), "Linear"),
    DRIVE_CURRENT: ("motor current", (222, 45, 38), "Linear"),
    CONTROL_STAGE: ("stage (classifier)", (49, 130, 189), "StepAfter"),
    CONTROL_COMPENSATION: ("compensation", (117, 107, 177), "StepAfter"),
}
PALETTE = [(49, 130, 189), (230, 85, 13), (49, 163, 84), (117, 107, 177), (222, 45, 38), (99, 99, 99)]


def arm_blueprint() -> rrb.Blueprint:
    """The layout of an arm's run: the frame with each link's line, joint and motor angles, identification residuals.

    Examples
    --------
    >>> type(arm_blueprint()).__name__
    'Blueprint'
    """
    camera = rrb.Spatial2DView(name="Camera: arm links", origin=CAMERA, contents=["$origin/**"])

    def view(name, contents):
        return rrb.TimeSeriesView(name=name, origin="/", contents=contents, plot_legend=rrb.PlotLegend(corner="LeftTop"))

    right = rrb.Vertical(
        view("Joint angles [deg]", [f"{ARM_JOINT}/**"]),
        view("Motor angles [deg]", [f"{ARM_MOTOR}/**"]),
        rrb.Horizontal(view("Motor residual, nominal [deg]", [f"{IDENTIFY}/*/before"]),
                       view("Motor residual, identified [deg]", [f"{IDENTIFY}/*/after"]), name="Identification"),
        rrb.TextLogView(name="Log", origin="/", contents=[TEXT_LOG]),
        row_shares=[3, 2, 2, 1],
    )
    return rrb.Blueprint(rrb.Horizontal(camera, right, column_shares=[1, 1]), rrb.BlueprintPanel(state="collapsed"),
                         rrb.SelectionPanel(state="collapsed"), rrb.TimePanel(timeline=FRAME, state="collapsed"))


# ----------------------------------------------------------------- blueprint
# Layout of the default blueprint, as seen in Rerun's web viewer (`jawgauge view RUN.rrd --screenshot`).
# Column and row shares: the camera and the evaluation on the left, the time series over the drive clock on the right.
_BP_COLUMN_SHARES = (1, 1)
_BP_LEFT_ROW_SHARES = (5, 3, 1.5)  # camera, per-cycle errors, text log
_BP_RIGHT_ROW_SHARES = (3, 2, 2, 2)  # angles, current, stage | compensation (tabs), diagnosis residuals
#: The movement stage is −1, 0 or +1: a fixed range leaves a band above +1 for the legend.
_BP_STAGE_RANGE = (-1.25, 2.6)
#: Legend corner of each multi-series view (single-series views hide theirs: the view title names the series).
_BP_LEGEND = {
    "angles": "LeftTop",
    "stage": "RightTop",
    "cycle_error": "RightTop",
    "cycle_error_compensated": "RightTop",
    "diagnosis": "LeftTop",
}
#: Text log columns, in order; the entity path one is hidden.
_BP_LOG_COLUMNS = ("LogLevel", "Body", "EntityPath")
#: Diagnosis residual channels (``diagnosis/<channel>/...``) and their units: one view each, never mixed units.
_BP_DIAGNOSIS_CHANNELS = (("angle", "deg"), ("current", "A"))


def default_blueprint(timeline: str = TIME) -> rrb.Blueprint:
    """The layout every jawgauge .rrd opens with.

    Left: the camera frame with its edge points and fitted line; below it the
    per-cycle error of every compensator, beside the same errors without the
    uncompensated ``none`` (which is ten times larger and would flatten the
    others to a line at zero: Rerun 0.41 has no log axis), and the text log.
    Right, over the drive clock: angles (measured, true, motor, command,
    expected), motor current, movement stage / compensation (tabs), and the
    diagnosis residuals, one view per channel so degrees and amperes never share
    an axis. Legends sit in corners where they cover least, single-series views
    have none; Rerun's blueprint, selection and time panels start collapsed so
    the views get the window. The time panel starts on ``timeline``: ``time``
    (the drive clock) by default; a run that knows no drive clock (``measure
    --rrd``) passes ``frame``, where its rows are, so its series and frames show.

    Examples
    --------
    >>> bp = default_blueprint()
    >>> type(bp).__name__
    'Blueprint'
    """

    def series_view(name, contents, legend=None, **kw):
        plot_legend = rrb.PlotLegend(corner=legend) if legend else rrb.PlotLegend(visible=False)
        return rrb.TimeSeriesView(name=name, origin="/", contents=contents, plot_legend=plot_legend, **kw)

    camera = rrb.Spatial2DView(name="Camera: jaw edge", origin=CAMERA, contents=["$origin/**"])
    angles = series_view(
        "Angles [deg]", [JAW_ANGLE, JAW_TRUTH, DRIVE_MOTOR_ANGLE, DRIVE_COMMAND, DRIVE_EXPECTED], _BP_LEGEND["angles"]
    )
    current = series_view("Motor current [A]", [DRIVE_CURRENT])
    stage = series_view(
        "Movement stage",
        [f"{CONTROL_STAGE}/**"],
        _BP_LEGEND["stage"],
        axis_y=rrb.ScalarAxis(range=_BP_STAGE_RANGE, zoom_lock=False),
    )
    compensation = series_view("Compensation [deg]", [CONTROL_COMPENSATION])
    # recorded runs log one series per recording beneath the contract path (see log_recorded_cycle_error)
    cycle_error = series_view("Per-cycle error [deg]", [EVAL_CYCLE_ERROR, f"{EVAL_CYCLE_ERROR}/**"], _BP_LEGEND["cycle_error"])
    compensated = series_view(
        "Per-cycle error, compensated [deg]",
        [EVAL_CYCLE_ERROR, f"{EVAL_CYCLE_ERROR}/**"],
        _BP_LEGEND["cycle_error_compensated"],
        overrides={
            EVAL_CYCLE_ERROR: rr.SeriesLines.from_fields(visible_series=[n != "none" for n in COMPENSATORS])  # the compensated view hides `none`
        },
    )
    diagnosis = [
        series_view(f"Diagnosis: {ch} residual [{unit}]", [f"{DIAGNOSIS}/{ch}/**"], _BP_LEGEND["diagnosis"])
        for ch, unit in _BP_DIAGNOSIS_CHANNELS
    ]
    text = rrb.TextLogView(
        name="Log",
        origin="/",
        contents=[TEXT_LOG],
        columns=rrb.TextLogColumns(  # every message is at `log`: its entity path column says nothing
            text_log_columns=[rrb.encodings.TextLogColumn(kind, visible=kind != "EntityPath") for kind in _BP_LOG_COLUMNS]
        ),
    )
    left = rrb.Vertical(camera, rrb.Horizontal(cycle_error, compensated), text, row_shares=list(_BP_LEFT_ROW_SHARES))
    right = rrb.Vertical(
        angles,
        current,
        rrb.Tabs(stage, compensation, name="Control"),
        rrb.Horizontal(*diagnosis, name="Diagnosis"),
        row_shares=list(_BP_RIGHT_ROW_SHARES),
    )
    return rrb.Blueprint(
        rrb.Horizontal(left, right, column_shares=list(_BP_COLUMN_SHARES)),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=timeline, state="collapsed"),
    )


def spatial_blueprint(timeline: str = TIME) -> rrb.Blueprint:
    """The layout of the 3-D runs (track-markers, repeatability, safety zones, filter-tremor).

    Left, the 3-D scene (``world``: marker poses and paths, targets with their
    repeatability spheres, safety zones and the hand); right, the camera frame
    with the marker outlines, the markers' x, y, z over time, the tremor
    filter's input and output, and the text log. Views a run did not fill stay empty.
    The time panel starts on ``timeline``: ``time`` (the drive clock) by default, ``frame``
    for a run that knows no drive clock (track-markers of a video, repeatability).

    Examples
    --------
    >>> type(spatial_blueprint()).__name__
    'Blueprint'
    """
    scene = rrb.Spatial3DView(name="3-D: markers, targets, zones", origin=WORLD, contents=["$origin/**"])
    camera = rrb.Spatial2DView(name="Camera: markers", origin=CAMERA, contents=["$origin/**"])
    position = rrb.TimeSeriesView(name="Marker position [m]", origin="/", contents=[f"{MARKERS}/**"], plot_legend=rrb.PlotLegend(corner="LeftTop"))
    tremor = rrb.TimeSeriesView(name="Tremor filter", origin="/", contents=[f"{TREMOR}/**"], plot_legend=rrb.PlotLegend(corner="LeftTop"))
    text = rrb.TextLogView(name="Log", origin="/", contents=[TEXT_LOG])
    return rrb.Blueprint(
        rrb.Horizontal(scene, rrb.Vertical(camera, rrb.Tabs(position, tremor, name="Series"), text, row_shares=[4, 3, 1]), column_shares=[3, 2]),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=timeline, state="collapsed"),
    )
