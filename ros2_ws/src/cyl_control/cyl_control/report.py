"""
Figures and the Markdown report of runs, ROS-free: the paper's Figs.

1-10 and a per-run set for ``cyl analyze``.

Figures are drawn on matplotlib ``Figure`` objects (Agg canvas, no pyplot state). Long series are
min/max decimated to ``MAX_PLOT_POINTS`` per line, which keeps every peak and the band of a
chattering torque; torque figures add a full-resolution zoom of ``ZOOM_SPAN`` s at mid-run where
the sign mode's chattering is visible.
"""

from __future__ import annotations

from dataclasses import dataclass
import json
import math
import os
from pathlib import Path

from cyl_sim.scenario import config_value, load_scenario
from matplotlib.figure import Figure
import numpy as np

from .experiments import PAPER_SERIES
from .metrics import SETTLING_THRESHOLD
from .stability import REACHING_THRESHOLD, ULTIMATE_WINDOW


MAX_PLOT_POINTS = 2000  #: points per plotted line of a decimated series
ZOOM_SPAN = 0.05  #: width of the full-resolution torque window [s]
#: least height of a zoom panel's scale, as a fraction of the whole run's torque span (1st to 99th
#: percentile): a smooth torque moving 0.1 N in the window stays a nearly flat line
ZOOM_MIN_FRACTION = 0.1
DPI = 100
LEGEND_COLUMNS = 4  #: entries per row of a figure's legend, under its title
LEGEND_ROW_HEIGHT = 0.25  #: [in]
DESIRED_STYLE = {'color': '0.55', 'linewidth': 0.9, 'zorder': 1}  #: q_d: thin, grey, beneath

JOINT_LABELS = ('$q_1$ [rad]', '$q_2$ [m]', '$q_3$ [m]')
TORQUE_LABELS = (r'$\tau_1$ [N m]', r'$\tau_2$ [N]', r'$\tau_3$ [N]')
ERROR_NORM_LABEL = r'$\|e(t)\|$ [rad, m]'
TIME_LABEL = 't [s]'

RUN_LABELS = {
    'robust_sign': '$u_r$ (sign S)',
    'robust_linear': '$u_{rs}$',
    'robust': 'robust $u_{rs}$ (c = 15)',
    'pid': 'PID',
    'fopid': 'FOPID',
    'adaptive_optimal': 'adaptive optimal',
}
COMPARISON_RUNS = ('robust', 'pid', 'fopid', 'adaptive_optimal')
BASELINE_RUNS = COMPARISON_RUNS[1:]
TRACKING_METRICS = ('rms_error', 'iae', 'ise', 'itae', 'final_error_norm', 'settling_time')
CHATTER_RATIO = 10.0  #: torque total variation ratio, sign vs u_rs, that counts as "far larger"


def _runs_of_figure(number: int) -> list:
    """Return the PAPER_SERIES run names drawn in paper figure ``number``."""
    return [spec.name for spec in PAPER_SERIES if number in spec.figures]


@dataclass(frozen=True)
class PaperFigure:
    """
    One of the paper's figures: its number, file stem, kind and title.

    The kind is 'tracking', 'torque' or 'error_norm'.
    """

    number: int
    stem: str
    kind: str
    title: str

    @property
    def runs(self) -> list:
        """Return the PAPER_SERIES run names drawn in this figure."""
        return _runs_of_figure(self.number)


PAPER_FIGURES = (
    PaperFigure(
        1,
        'fig01_tracking_sign',
        'tracking',
        'Fig. 1: trajectory tracking with $u_r$ (sign S), c = 10, k = 1',
    ),
    PaperFigure(
        2,
        'fig02_torque_sign',
        'torque',
        'Fig. 2: control vector with $u_r$ (sign S), c = 10, k = 1: chattering',
    ),
    PaperFigure(
        3,
        'fig03_tracking_linear',
        'tracking',
        'Fig. 3: trajectory tracking with $u_{rs}$, c = 10, k = 1',
    ),
    PaperFigure(
        4, 'fig04_torque_linear', 'torque', 'Fig. 4: control vector with $u_{rs}$, c = 10, k = 1'
    ),
    PaperFigure(
        5,
        'fig05_tracking_nominal_k',
        'tracking',
        'Fig. 5: trajectory tracking with $u_{rs}$ (c = 10) without uncertainties',
    ),
    PaperFigure(
        6,
        'fig06_error_norm_nominal_k',
        'error_norm',
        'Fig. 6: error norms with $u_{rs}$ (c = 10) without uncertainties',
    ),
    PaperFigure(
        7,
        'fig07_tracking_uncertain_k',
        'tracking',
        'Fig. 7: trajectory tracking with $u_{rs}$ (c = 10) and uncertainties',
    ),
    PaperFigure(
        8,
        'fig08_error_norm_uncertain_k',
        'error_norm',
        'Fig. 8: error norms with $u_{rs}$ (c = 10) and uncertainties',
    ),
    PaperFigure(
        9,
        'fig09_tracking_comparison',
        'tracking',
        'Fig. 9: tracking, robust (c = 15, k = 1) vs PID, FOPID, adaptive optimal',
    ),
    PaperFigure(
        10,
        'fig10_error_norm_comparison',
        'error_norm',
        'Fig. 10: error norms, robust (c = 15, k = 1) vs the baselines',
    ),
)


GAIN_SERIES_RUNS = {
    spec.name: spec.overrides['k'] for spec in PAPER_SERIES if {5, 7} & set(spec.figures)
}
UNCERTAIN_GAIN_RUNS = tuple(
    _runs_of_figure(7)
)  #: u_rs with k = 0.5, 1, 2 under uncertainty, increasing k


def run_label(name: str) -> str:
    """
    Return the legend label of a run.

    It is the paper's name for it, 'k = ...' in a gain series, else the run name.
    """
    if name in RUN_LABELS:
        return RUN_LABELS[name]
    return f'k = {GAIN_SERIES_RUNS[name]:g}' if name in GAIN_SERIES_RUNS else name


# --- figures
# -----------------------------------------------------------------------------------------------------


def decimate(time: np.ndarray, values: np.ndarray, max_points: int = MAX_PLOT_POINTS):
    """
    Return (time, values) of a 1-D series cut to at most ``max_points`` samples.

    Each of up to max_points / 2 buckets keeps its minimum and maximum, in time order, so peaks and
    the band of an oscillation survive.
    """
    if len(values) <= max_points:
        return time, values
    size = math.ceil(len(values) / (max_points // 2))
    buckets = math.ceil(len(values) / size)
    padded = np.concatenate([values, np.full(buckets * size - len(values), values[-1])]).reshape(
        buckets, size
    )
    starts = np.arange(buckets) * size
    picks = np.concatenate([starts + padded.argmin(axis=1), starts + padded.argmax(axis=1)])
    picks = np.unique(np.minimum(picks, len(values) - 1))
    return time[picks], values[picks]


def _figure(
    rows: int, columns: int, title: str, axes_height: float = 2.0, legend_entries: int = 0
):
    """
    Return a figure of rows x columns axes with fixed margins [in].

    The margins are fixed: constrained layout would double the drawing time. The top margin holds
    the suptitle, a legend of ``legend_entries`` under it (``_legend``), and column titles.
    """
    left, right, bottom, row_gap, column_gap = 0.9, 0.2, 0.55, 0.45, 0.75
    top = (0.65 if columns > 1 else 0.45) + LEGEND_ROW_HEIGHT * math.ceil(
        legend_entries / LEGEND_COLUMNS
    )
    axes_width = 5.6 if columns == 1 else 4.3
    width = left + right + columns * axes_width + (columns - 1) * column_gap
    height = top + bottom + rows * axes_height + (rows - 1) * row_gap
    figure = Figure(figsize=(width, height), dpi=DPI)
    figure.subplots_adjust(
        left=left / width,
        right=1 - right / width,
        top=1 - top / height,
        bottom=bottom / height,
        hspace=row_gap / axes_height,
        wspace=column_gap / axes_width,
    )
    figure.suptitle(title)
    return figure, figure.subplots(rows, columns, squeeze=False)


def _legend(figure: Figure, axis) -> None:
    """Draw the legend of ``axis``'s lines under the figure's title, clear of every trace."""
    handles, labels = axis.get_legend_handles_labels()
    figure.legend(
        handles,
        labels,
        loc='upper center',
        bbox_to_anchor=(0.5, 1 - 0.4 / figure.get_figheight()),
        ncols=min(len(labels), LEGEND_COLUMNS),
        fontsize='small',
        frameon=False,
    )


def tracking_figure(records: dict, title: str) -> Figure:
    """
    Return the tracking figure: one subplot per joint.

    Each subplot has the desired (thin and grey beneath the runs, from the first run) and each
    run's actual q against t; the legend is above the plots.
    """
    figure, axes = _figure(3, 1, title, legend_entries=len(records) + 1)
    first = next(iter(records.values()))
    for joint, axis in enumerate(axes[:, 0]):
        axis.plot(
            *decimate(first.time, first.q_d[:, joint]), label='desired $q_d$', **DESIRED_STYLE
        )
        for name, record in records.items():
            axis.plot(
                *decimate(record.time, record.q[:, joint]),
                linewidth=1.2,
                zorder=2,
                label=run_label(name),
            )
        axis.set_ylabel(JOINT_LABELS[joint])
        axis.grid(alpha=0.3)
    _legend(figure, axes[0, 0])
    axes[-1, 0].set_xlabel(TIME_LABEL)
    return figure


def _zoom_window(time: np.ndarray) -> np.ndarray:
    """Mask of the ZOOM_SPAN s of samples centred on the middle of the run."""
    middle = 0.5 * (time[0] + time[-1])
    return np.abs(time - middle) <= 0.5 * ZOOM_SPAN


def _zoom_limits(whole: np.ndarray, window: np.ndarray) -> tuple[float, float]:
    """
    Return y limits of a zoom panel showing ``window`` of the series ``whole``.

    The scale spans at least ``ZOOM_MIN_FRACTION`` of the whole run's (1st to 99th percentile)
    span, centred on the window, so a nearly constant window is drawn nearly flat.
    """
    low, high = np.percentile(whole, [1, 99])
    least = ZOOM_MIN_FRACTION * (high - low) or 1.0
    centre, span = 0.5 * (window.max() + window.min()), window.max() - window.min()
    half = 0.5 * max(1.1 * span, least)
    return centre - half, centre + half


def torque_figure(records: dict, title: str) -> Figure:
    """
    Return the torque figure: one row per joint.

    Each row has the whole run (decimated) and a full-resolution ZOOM_SPAN s window at mid-run,
    on a scale of at least ``ZOOM_MIN_FRACTION`` of the run's span (``_zoom_limits``).
    """
    figure, axes = _figure(3, 2, title, legend_entries=len(records))
    for name, record in records.items():
        window = _zoom_window(record.time)
        for joint in range(3):
            axes[joint, 0].plot(
                *decimate(record.time, record.tau[:, joint]), linewidth=0.8, label=run_label(name)
            )
            axes[joint, 1].plot(
                record.time[window],
                record.tau[window, joint],
                linewidth=0.8,
                marker='.',
                markersize=2,
                label=run_label(name),
            )
    for joint in range(3):
        axes[joint, 0].set_ylabel(TORQUE_LABELS[joint])
        limits = [
            _zoom_limits(record.tau[:, joint], record.tau[_zoom_window(record.time), joint])
            for record in records.values()
        ]
        axes[joint, 1].set_ylim(min(low for low, _ in limits), max(high for _, high in limits))
        for axis in axes[joint]:
            axis.grid(alpha=0.3)
    axes[0, 0].set_title('whole run', fontsize='medium')
    axes[0, 1].set_title(f'{ZOOM_SPAN * 1e3:g} ms at mid-run, every sample', fontsize='medium')
    _legend(figure, axes[0, 0])
    for axis in axes[-1]:
        axis.set_xlabel(TIME_LABEL)
    return figure


def error_norm_figure(records: dict, title: str) -> Figure:
    """||e(t)|| of each run on a log axis, the legend above it."""
    figure, axes = _figure(1, 1, title, axes_height=3.0, legend_entries=len(records))
    axis = axes[0, 0]
    for name, record in records.items():
        axis.plot(
            *decimate(record.time, np.linalg.norm(record.error, axis=1)),
            linewidth=1.0,
            label=run_label(name),
        )
    axis.set_yscale('log')
    axis.set_xlabel(TIME_LABEL)
    axis.set_ylabel(ERROR_NORM_LABEL)
    axis.grid(alpha=0.3, which='both')
    _legend(figure, axis)
    return figure


FIGURE_KINDS = {
    'tracking': tracking_figure,
    'torque': torque_figure,
    'error_norm': error_norm_figure,
}


def _save(figure: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path)
    return path


def paper_figures(records: dict, out_dir) -> list[Path]:
    """
    Write the paper's Figs.

    1-10 as ``out_dir/figNN_*.png`` from ``records`` {run name: RunRecord} named as
    experiments.PAPER_SERIES; a figure draws the runs it has, and is skipped when it has none.
    """
    paths = []
    for spec in PAPER_FIGURES:
        present = {name: records[name] for name in spec.runs if name in records}
        if present:
            paths.append(
                _save(
                    FIGURE_KINDS[spec.kind](present, spec.title),
                    Path(out_dir) / f'{spec.stem}.png',
                )
            )
    return paths


def run_figures(record, out_dir, prefix: str) -> list[Path]:
    """
    Write the figures of one run.

    They are ``out_dir/<prefix>_tracking.png``, ``_torque.png`` and ``_error_norm.png``.
    """
    runs = {prefix: record}
    return [
        _save(
            draw(runs, f'{prefix}: {kind.replace("_", " ")}'),
            Path(out_dir) / f'{prefix}_{kind}.png',
        )
        for kind, draw in FIGURE_KINDS.items()
    ]


# --- report
# ------------------------------------------------------------------------------------------------------

SCENARIO_PARAMETERS = (
    ('name', 'scenario'),
    ('duration', 'run length [s]'),
    ('control_period', 'control period [s]'),
    ('substeps', 'RK4 sub-steps per period'),
    ('true_mass_scale', 'plant masses / nominal (J13, m2, m3)'),
    ('initial.q', 'initial q [rad, m, m]'),
    ('disturbances.viscous', 'viscous friction F_d (Eq. 34)'),
    ('disturbances.static', 'static friction F_s (Eq. 35)'),
    ('disturbances.external', 'external T_d (Eq. 36)'),
    ('trajectory', 'desired trajectory'),
    ('design_uncertainty.mass_scale', 'designed mass uncertainty bound'),
    ('sensor.noise', 'measurement noise on q, dq'),
    ('sensor.quantization', 'measurement quantisation'),
    ('actuator.saturation', 'actuator torque saturation'),
    ('actuator.delay_periods', 'command delay [control periods]'),
)
METRIC_COLUMNS = (
    ('rms_error', 'rms ‖e‖ [u]'),
    ('iae', 'IAE [u s]'),
    ('ise', 'ISE [u² s]'),
    ('itae', 'ITAE [u s²]'),
    ('final_error_norm', 'final ‖e‖ [u]'),
    ('settling_time', 'settling [s]'),
    ('peak_torque', 'peak torque [N m, N, N]'),
    ('torque_total_variation', 'torque TV'),
)


def _number(value) -> str:
    """
    Return compact text of a metric value.

    It has 4 significant digits; a list is joined by ' / ', None is 'never'.
    """
    if value is None:
        return 'never'
    if isinstance(value, (list, tuple)):
        return ' / '.join(_number(item) for item in value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return str(value)
    return f'{value:.4g}'


def _parameter_text(value) -> str:
    """
    Return a scenario value as text.

    A disabled disturbance is 'off', a mapping 'key value, ...'.
    """
    if isinstance(value, dict):
        if value.get('enabled') is False:
            return 'off'
        return ', '.join(
            f'{key} {_parameter_text(item)}' for key, item in value.items() if key != 'enabled'
        )
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_parameter_text(item) for item in value) + ']'
    return _number(value)


def _lookup(config: dict, dotted: str):
    """Return ``config_value``, or None for a key the mapping has not (another trajectory's)."""
    try:
        return config_value(config, dotted)
    except (KeyError, TypeError):
        return None


def _table(header, rows) -> list[str]:
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    return lines + ['| ' + ' | '.join(row) + ' |' for row in rows]


def _scenario_section(config: dict) -> list[str]:
    rows = [
        (label, _parameter_text(value))
        for key, label in SCENARIO_PARAMETERS
        if (value := _lookup(config, key)) is not None
    ]
    return ['## Scenario', ''] + _table(('parameter', 'value'), rows)


def distinct_runs(rows: list) -> list[tuple[str, dict]]:
    """
    Return (names, row) once per distinct run of ``rows``, in order.

    Rows of the same controller, constants and scenario with equal metrics are one run listed
    under several names (the paper's robust_linear is its uncertain_k1): ``names`` joins them.
    """
    groups: dict = {}
    for row in rows:
        key = json.dumps(
            {k: v for k, v in row.items() if k not in ('name', 'bag')}, sort_keys=True
        )
        groups.setdefault(key, []).append(row)
    return [(' = '.join(r['name'] for r in group), group[0]) for group in groups.values()]


def _metrics_section(rows: list) -> list[str]:
    header = ['run'] + [label for _, label in METRIC_COLUMNS]
    body = [
        [names] + [_number(row[key]) for key, _ in METRIC_COLUMNS]
        for names, row in distinct_runs(rows)
    ]
    note = (
        "u: ‖e‖'s unit, which mixes rad (q1) and m (q2, q3) as the paper's error norms do "
        "(torques are per joint, [N m, N, N]); a run that appears in two of the paper's series is "
        'listed once, under both names; settling: the time after '
        f'which ‖e‖ < {SETTLING_THRESHOLD:g} to the end ("never" when it does not); torque TV: '
        'Σ|τ_k+1 − τ_k| over joints and ticks, large under chattering.'
    )
    return ['## Metrics', ''] + _table(header, body) + ['', note]


def _plain(title: str) -> str:
    """Return a figure title without mathtext markup, for Markdown: '$u_{rs}$' -> 'u_rs'."""
    return title.translate(str.maketrans('', '', '${}\\'))


def _figures_section(out_dir: Path, figures) -> list[str]:
    titles = {spec.stem: _plain(spec.title) for spec in PAPER_FIGURES}
    lines = ['## Figures', '']
    for path in figures:
        path = Path(path)
        title = titles.get(path.stem, path.stem.replace('_', ' '))
        lines += [f'![{title}]({Path(os.path.relpath(path, out_dir)).as_posix()})', '']
    return lines


def _score(value) -> float:
    """
    Return a tracking metric as a number to minimise.

    A run that never settles scores infinity.
    """
    return math.inf if value is None else float(value)


def _ratio(value, reference) -> str:
    """Ratio value / reference of two tracking metrics as text; '∞' when value never settles."""
    value, reference = _score(value), _score(reference)
    if reference == 0:
        return 'n/a'
    return '∞' if math.isinf(value) else f'{value / reference:.3g}'


def _best(names, by_name: dict, metric: str):
    """
    Return the run of ``names`` with the smallest ``metric``.

    Return None when none is finite (no run settles).
    """
    best = min(names, key=lambda name: _score(by_name[name][metric]))
    return None if math.isinf(_score(by_name[best][metric])) else best


def _comparison_row(metric: str, present: list, baselines: list, by_name: dict):
    best = _best(present, by_name, metric)
    best_baseline = _best(baselines, by_name, metric) if baselines else None
    ratio = 'n/a'
    if 'robust' in by_name and best_baseline is not None:
        robust_to_best = _ratio(by_name['robust'][metric], by_name[best_baseline][metric])
        ratio = f'{robust_to_best} (vs {best_baseline})'
    if best is None:
        return best, (metric, 'none settles', 'never', ratio)
    return best, (metric, best, _number(by_name[best][metric]), ratio)


def _comparison_section(by_name: dict) -> list[str]:
    """
    Return the best of the comparison runs per tracking metric, and robust / best baseline.

    Return [] without two of those runs.
    """
    present = [name for name in COMPARISON_RUNS if name in by_name]
    if len(present) < 2:
        return []
    baselines = [name for name in BASELINE_RUNS if name in by_name]
    body, wins = [], {}
    for metric in TRACKING_METRICS:
        best, row = _comparison_row(metric, present, baselines, by_name)
        body.append(row)
        if best is not None:
            wins.setdefault(best, []).append(metric)
    won = [metric for metrics in wins.values() for metric in metrics]
    reached = len(won)  # a metric no run reaches (no run settles, say) is not counted
    unreached = [metric for metric in TRACKING_METRICS if metric not in won]
    summary = '; '.join(
        f'{name} tracked best on {len(metrics)} of {reached} metrics ({", ".join(metrics)})'
        for name, metrics in wins.items()
    ) + (f' ({", ".join(unreached)}: reached by none)' if unreached and wins else '')
    return [
        '## Comparison (Figs. 9-10)',
        '',
        f'Among {", ".join(present)}: {summary or "no metric is finite"}.',
        '',
        'Ratios below 1 mean the robust controller did better than the best baseline.',
        '',
    ] + _table(('metric', 'best', 'value', 'robust / best baseline'), body)


def _holds(condition: bool) -> str:
    return 'holds' if condition else 'does not hold'


def _tracks_better(claim: str, better: tuple, worse: tuple) -> str:
    """
    Return '<claim>. Measured rms ‖e‖ a (label a) vs b (label b): holds'.

    ``better`` and ``worse`` are each (row, label).
    """
    (good, good_label), (bad, bad_label) = better, worse
    return (
        f'{claim}. Measured rms ‖e‖ {_number(good["rms_error"])} ({good_label}) vs '
        f'{_number(bad["rms_error"])} ({bad_label}): '
        f'{_holds(good["rms_error"] < bad["rms_error"])}.'
    )


def _sign_tracks_better(by_name):
    return _tracks_better(
        'Figs. 1 and 3: the sign mode u_r tracks better than u_rs',
        (by_name['robust_sign'], 'sign'),
        (by_name['robust_linear'], 'u_rs'),
    )


def _sign_chatters(by_name):
    sign, smooth = by_name['robust_sign'], by_name['robust_linear']
    ratio = _score(sign['torque_total_variation']) / max(
        _score(smooth['torque_total_variation']), 1e-300
    )
    return (
        "Figs. 2 and 4: the sign mode's torque chatters. Measured torque total variation "
        f'{_number(sign["torque_total_variation"])} (sign) vs '
        f'{_number(smooth["torque_total_variation"])} (u_rs), {ratio:.3g} times larger: '
        f'{_holds(ratio >= CHATTER_RATIO)} (far larger taken as ≥ {CHATTER_RATIO:g}x).'
    )


def _over_gains(by_name, value):
    """
    Return ``value(row)`` of the uncertain-k runs in order of k, and the values listed as text.

    The text is 'k = 0.5: ..., k = 1: ...'.
    """
    values = [value(by_name[name]) for name in UNCERTAIN_GAIN_RUNS]
    listed = ', '.join(
        f'{run_label(name)}: {_number(v)}' for name, v in zip(UNCERTAIN_GAIN_RUNS, values)
    )
    return values, listed


def _larger_k_tracks_better(by_name):
    values, listed = _over_gains(by_name, lambda row: row['rms_error'])
    decreasing = all(later < earlier for earlier, later in zip(values, values[1:]))
    return (
        f'Figs. 7-8: with uncertainty, a larger k tracks better. Measured rms ‖e‖ {listed}: '
        f'{_holds(decreasing)}.'
    )


def _larger_k_larger_torque(by_name):
    peaks, listed = _over_gains(by_name, lambda row: max(row['peak_torque']))
    increasing = all(later > earlier for earlier, later in zip(peaks, peaks[1:]))
    return (
        'Fig. 7: a very large k asks for large torques at the start. Measured largest peak '
        f'torque (any joint, whole run) {listed}. It grows with k: {_holds(increasing)}.'
    )


def _larger_c_improves(by_name):
    return _tracks_better(
        'Simulation section: c = 15 improves the error over c = 10 (k = 1, with uncertainty)',
        (by_name['robust'], 'c = 15'),
        (by_name['uncertain_k1'], 'c = 10'),
    )


def _robust_beats_baselines(by_name):
    baselines = [name for name in BASELINE_RUNS if name in by_name]
    robust = by_name['robust']['rms_error']
    listed = ', '.join(f'{name} {_number(by_name[name]["rms_error"])}' for name in baselines)
    return (
        f'Figs. 9-10: the robust controller tracks better than {", ".join(baselines)}. Measured '
        f'rms ‖e‖ {_number(robust)} vs {listed}: '
        f'{_holds(all(robust < by_name[name]["rms_error"] for name in baselines))}.'
    )


def _settling_text(value) -> str:
    return 'never' if value is None else f'{value:.4g} s'


def _robust_answers_faster(by_name):
    baselines = [name for name in BASELINE_RUNS if name in by_name]
    times = {name: by_name[name]['settling_time'] for name in ['robust'] + baselines}
    listed = ', '.join(f'{name} {_settling_text(times[name])}' for name in baselines)
    if all(value is None for value in times.values()):
        verdict = f'cannot be judged: no run settles below {SETTLING_THRESHOLD:g} within the run'
    else:
        verdict = _holds(all(_score(times['robust']) < _score(times[name]) for name in baselines))
    return (
        'Conclusion: the robust controller is faster to answer. Measured settling time (‖e‖ < '
        f'{SETTLING_THRESHOLD:g} to the end) {_settling_text(times["robust"])} vs {listed}: '
        f'{verdict}.'
    )


#: (runs needed, observation) of the paper's claims checked against the rows
OBSERVATIONS = (
    (('robust_sign', 'robust_linear'), _sign_tracks_better),
    (('robust_sign', 'robust_linear'), _sign_chatters),
    (UNCERTAIN_GAIN_RUNS, _larger_k_tracks_better),
    (UNCERTAIN_GAIN_RUNS, _larger_k_larger_torque),
    (('robust', 'uncertain_k1'), _larger_c_improves),
    (('robust', 'pid'), _robust_beats_baselines),
    (('robust', 'pid'), _robust_answers_faster),
)


def _observations_section(by_name: dict) -> list[str]:
    sentences = [
        observe(by_name)
        for needed, observe in OBSERVATIONS
        if all(name in by_name for name in needed)
    ]
    if not sentences:
        return []
    return ["## The paper's observations against our numbers", ''] + [
        f'- {sentence}' for sentence in sentences
    ]


FAIR_COLUMNS = (
    ('rms_error', 'rms ‖e‖ [u]'),
    ('iae', 'IAE [u s]'),
    ('final_error_norm', 'final ‖e‖ [u]'),
    ('peak_torque', 'peak torque [N m, N, N]'),
    ('rms_torque', 'rms torque [N m, N, N]'),
    ('torque_total_variation', 'torque TV'),
)


def fair_section(robust_row: dict, rows: list) -> list[str]:
    """
    Return report.md's fair comparison: the robust run against the computed-torque ``rows``.

    Each of ``rows`` has its metrics and ``kp``, ``kd``, ``gain_factor`` (``fair.gains``).
    """
    header = ['run', 'kp [1/s²]', 'kd [1/s]'] + [label for _, label in FAIR_COLUMNS]
    body = [[robust_row['name'], 'c k ‖u_eq(t)‖', 'k ‖u_eq(t)‖']] + [
        [row['name'], _number(row['kp']), _number(row['kd'])] for row in rows
    ]
    for line, row in zip(body, [robust_row] + rows):
        line += [_number(row[key]) for key, _ in FAIR_COLUMNS]
    lines = [
        '## Fair comparison (not in the paper): robust vs computed torque',
        '',
        "The runs above are the paper's series. Here the robust run meets `computed_torque`: the "
        "robust law's own feed-forward M0 ddq_d + C0 dq_d + G0 with a fixed PD on M0, so the "
        "difference is the robust term alone. `computed_torque`: the robust law's mean "
        'effective PD (kd = k × mean ‖u_eq‖ of Eq. 29 along the desired trajectory, kp = c kd; '
        'c = 15, k = 1). `computed_torque_budget`: both gains scaled by one factor, the largest '
        "found for which its peak torque stays within the robust run's on every joint. "
        "u: ‖e‖'s unit, mixing rad (q1) and m (q2, q3) as the paper's error norms.",
        '',
    ] + _table(header, body) + ['']
    what = {
        'computed_torque': 'at matched gains',
        'computed_torque_budget': 'at matched peak torque',
    }
    for row in rows:
        ratio = row['rms_error'] / robust_row['rms_error']
        lines.append(
            f'- {what.get(row["name"], row["name"])} (gain factor {row["gain_factor"]:.4g}): '
            f"computed torque's rms ‖e‖ is {ratio:.3g} × the robust law's "
            f'({"larger" if ratio > 1 else "smaller"}); its peak torque '
            f'{_number(row["peak_torque"])} against {_number(robust_row["peak_torque"])}.'
        )
    return lines


def required_gain(scenario) -> float:
    """
    Return the k the stability argument of Eq. 26 needs for ``scenario``'s plant.

    With M0 in place of M in Eq. 8 the surface obeys dS/dt = -M^-1 M0 u + (terms Eq. 29 bounds),
    so k ||u_eq|| lambda_min(M^-1 M0) >= ||u_eq|| asks k >= lambda_max(M0^-1 M), the plant's
    ``mass_ratio``, and k >= 1 for a plant no heavier than the model.
    """
    return max(1.0, scenario.mass_ratio)


def design_section(config: dict, rows: list) -> list[str]:
    """
    Return report.md's design-bound and gain-condition section for the scenario ``config``.

    It says whether the true masses are inside ``design_uncertainty.mass_scale`` and which k the
    derivation requires, and names the robust rows (of this scenario) whose k is below it.
    """
    scenario = load_scenario(config)
    bound, scale = config['design_uncertainty']['mass_scale'], config['true_mass_scale']
    inside = (
        'outside the design bound: the derived constants of Eq. 29 do not cover this plant'
        if scenario.outside_design_bound
        else 'inside the design bound'
    )
    needed = required_gain(scenario)
    below = [
        f'{row["name"]} (k = {row["k"]:g})'
        for row in rows
        if row.get('controller') == 'robust'
        and row.get('scenario') == scenario.name
        and row['k'] < needed
    ]
    return [
        '## Design bound and gain condition',
        '',
        f'- True masses {scale:g} × nominal (J13, m2, m3), design bound |true / nominal − 1| ≤ '
        f'{bound:g}: {inside}.',
        '- Eq. 8 uses M0 for the unknown M, so dS/dt = −M⁻¹M0 u + (terms bounded by ‖u_eq‖): '
        "the argument of Eq. 26 needs k ≥ λ_max(M0⁻¹M), not k ≥ 1. For this scenario's plant "
        f'k ≥ {needed:.4g} (1 + s = {1 + bound:g} over the design bound). '
        + (
            f'Runs of this scenario below it: {", ".join(below)}.'
            if below
            else 'Every robust run of this scenario meets it.'
        ),
        '- Axis convention: G = [0, 0, −m3 g] (Eq. 33) makes q3 accelerate at +g under zero '
        'torque, so positive q3 points down (along gravity).',
    ]


#: the runs of the stability figure, each with its line style: the smooth runs' traces nearly
#: coincide, so each is drawn thinner and broken over the one before (all stay visible)
STABILITY_FIGURE_RUNS = {
    'robust_sign': {'linewidth': 0.8},
    'robust_linear': {'linewidth': 3.0},
    'robust': {'linewidth': 1.8, 'linestyle': (0, (5, 3))},
    'computed_torque': {'linewidth': 1.2, 'linestyle': (0, (1, 2))},
}


def stability_figure(signals: dict, out_dir) -> Path:
    """
    Write ``out_dir/stability_lyapunov.png``: V(t), dV/dt and ||S(t)|| of the runs.

    ``signals`` maps run names to ``stability.stability_signals``; those of STABILITY_FIGURE_RUNS
    present are drawn, the legend above the plots.
    """
    drawn = [name for name in STABILITY_FIGURE_RUNS if name in signals]
    figure, axes = _figure(3, 1, 'Lyapunov function V = SᵀM0S/2 along the runs (Eq. 26)',
                           legend_entries=len(drawn))
    for name in drawn:
        values, style = signals[name], STABILITY_FIGURE_RUNS[name] | {'label': run_label(name)}
        axes[0, 0].plot(*decimate(values['time'], values['V']), **style)
        axes[1, 0].plot(*decimate(values['time'][:-1], values['dV']), **style)
        axes[2, 0].plot(*decimate(values['time'], values['surface_norm']), **style)
    threshold = axes[2, 0].axhline(
        REACHING_THRESHOLD,
        color='0.4',
        linestyle=':',
        linewidth=1.0,
        label=f'reaching threshold {REACHING_THRESHOLD:g}',
    )
    for axis, ylabel, scale in (
        (axes[0, 0], 'V [J]', 'log'),
        (axes[1, 0], 'dV/dt [W]', 'symlog'),
        (axes[2, 0], r'$\|S\|$ [rad/s, m/s]', 'log'),
    ):
        axis.set_yscale(scale)
        axis.set_ylabel(ylabel)
        axis.grid(alpha=0.3, which='both')
    _legend(figure, axes[0, 0])
    axes[2, 0].legend(handles=[threshold], fontsize='small', loc='upper right')
    axes[2, 0].set_xlabel(TIME_LABEL)
    return _save(figure, Path(out_dir) / 'stability_lyapunov.png')


STABILITY_COLUMNS = (
    ('c', 'c [1/s]'),
    ('lyapunov_initial', 'V(0)'),
    ('lyapunov_final', 'V(end)'),
    ('lyapunov_rising_fraction', 'periods with dV/dt > 0'),
    ('reaching_time', 'reaching [s]'),
    ('surface_bound', 'ultimate ‖S‖'),
    ('error_bound', 'ultimate ‖e‖'),
)


def stability_section(stability: dict, rows: list) -> list[str]:
    """
    Return report.md's measured stability: ``stability`` maps runs to ``stability_metrics``.

    ``rows`` give each robust run's k, set beside the k the gain condition asks of its scenario.
    """
    k_of = {row['name']: row.get('k') for row in rows}
    header = ['run', 'k'] + [label for _, label in STABILITY_COLUMNS]
    runs: dict = {}  # a run listed under two names (distinct_runs) is one line
    for name, values in stability.items():
        runs.setdefault(json.dumps([k_of.get(name), values], sort_keys=True), []).append(name)
    body = [
        [' = '.join(names), _number(k_of.get(names[0])) if k_of.get(names[0]) is not None else '-']
        + [_number(stability[names[0]][key]) for key, _ in STABILITY_COLUMNS]
        for names in runs.values()
    ]
    return [
        '## Stability (Eq. 26), measured',
        '',
        'V = SᵀM0(q)S/2 with M0 the nominal inertia (the model the controller knows; the '
        "paper's V uses the true M, here 1.2 × M0 in `paper`), S = de + c e (computed torque: "
        "c = kp / kd), dV/dt from the true plant's acceleration under the applied torque (right "
        'derivative at each tick). Reaching: the first time after which ‖S‖ < '
        f'{REACHING_THRESHOLD:g} to the end ("never" when it does not); ultimate bounds: the '
        'largest ‖S‖ [rad/s, m/s mixed] and ‖e‖ [rad, m mixed] over the last '
        f'{ULTIMATE_WINDOW:.0%} of the run. u_rs (linear mode) is bounded, not asymptotic: under '
        'uncertainty S settles to a band, not to zero, and V rises in part of the periods.',
        '',
    ] + _table(header, body)


def fair_figure(records: dict, out_dir) -> Path:
    """Write ``out_dir/fair_error_norm.png``: ||e(t)|| of the robust and computed-torque runs."""
    figure = error_norm_figure(records, 'Fair comparison: robust vs computed torque (same model)')
    return _save(figure, Path(out_dir) / 'fair_error_norm.png')


def write_report(
    out_dir, scenario_config: dict, rows: list, figures, extra_sections=()
) -> Path:
    """
    Write ``out_dir/report.md``, all computed from ``rows``.

    It has the scenario, metrics of every row, the figures (relative links), the comparison of the
    robust controller with the baselines and the paper's observations checked, then each of
    ``extra_sections`` (lists of lines) before the figures.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    by_name = {row['name']: row for row in rows}
    sections = [
        ['# Cylindrical manipulator: robust control runs'],
        _scenario_section(scenario_config),
        design_section(scenario_config, rows) if 'design_uncertainty' in scenario_config else [],
        _metrics_section(rows),
        _comparison_section(by_name),
        _observations_section(by_name),
        *extra_sections,
        _figures_section(out_dir, figures),
    ]
    path = out_dir / 'report.md'
    path.write_text('\n'.join('\n'.join(section) + '\n' for section in sections if section))
    return path
