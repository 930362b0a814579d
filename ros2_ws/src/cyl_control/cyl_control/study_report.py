"""
A study's table (Parquet and CSV), figures and ``study.md``, all computed from its rows.

Figures: the distribution of rms ‖e‖ and of the peak torque per controller, rms ‖e‖ against the
true mass scale with the robust design's bound (1 ± ``design_uncertainty.mass_scale``) marked, and
the robustness margin: the fraction of samples whose run is ``ok`` with rms ‖e‖ at most a
threshold, against the threshold. Statements in ``study.md`` are measured, as report.md's are.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from matplotlib.figure import Figure
from matplotlib.ticker import FormatStrFormatter, LogLocator
import numpy as np

from .report import _figure, _number, _save, _table, TORQUE_LABELS
from .study import STATUSES

#: the files a finished study writes into its --out folder (an interrupted one writes none)
RESULT_FILES = ('study.parquet', 'study.csv', 'study.md', 'spec.json', 'fig_rms_error.png',
                'fig_peak_torque.png', 'fig_error_vs_mass.png', 'fig_margin.png')
PARTIAL_FILE = 'partial.csv'
MASS_KEY = 'true_mass_scale'
ERROR_LABEL = r'rms $\|e\|$ [rad, m]'
#: per controller, in spec order (cycled): markers and line styles that tell overlapping ones apart
MARKERS = ('o', 'x', '+', 's', '^', 'v', 'D', '*')
LINE_STYLES = ('-', '--', ':', '-.')
LABEL_ROOM = 0.55  #: extra height under the axes for rotated controller labels [in]


def _cell(value):
    return json.dumps(value) if isinstance(value, (list, tuple, dict)) else value


def write_table(rows: list, path: Path) -> Path:
    """Write ``rows`` to ``path`` (.parquet or .csv): one column per key, lists as JSON text."""
    import pyarrow as pa

    table = pa.table({key: [_cell(row[key]) for row in rows] for key in rows[0]})
    if path.suffix == '.parquet':
        import pyarrow.parquet as pq

        pq.write_table(table, path)
    else:
        import pyarrow.csv as pc

        pc.write_csv(table, path)
    return path


def read_table(path: Path) -> list:
    """Return the rows of a study table written by ``write_table`` (Parquet or CSV)."""
    if path.suffix == '.parquet':
        import pyarrow.parquet as pq

        return pq.read_table(path).to_pylist()
    import pyarrow.csv as pc

    return pc.read_csv(path).to_pylist()


# --- numbers of the statements ----------------------------------------------------------------


def _mass_scales(spec, rows: list) -> np.ndarray:
    default = spec.base_config[MASS_KEY]
    return np.array([row.get(MASS_KEY, default) for row in rows], dtype=float)


def design_bound(spec) -> tuple:
    """(low, high) true mass scale the robust design covers: 1 ± design_uncertainty.mass_scale."""
    bound = spec.base_config['design_uncertainty']['mass_scale']
    return 1.0 - bound, 1.0 + bound


def _margin(rows: list, threshold: float) -> float:
    """Fraction of ``rows`` that are ok with rms ‖e‖ <= threshold (NaN without rows)."""
    if not rows:
        return math.nan
    return sum(r['status'] == 'ok' and r['rms_error'] <= threshold for r in rows) / len(rows)


def summary(spec, rows: list) -> dict:
    """Return per controller label: counts by status, rms ‖e‖ quantiles, peak torques, margins."""
    low, high = design_bound(spec)
    result = {}
    for entry in spec.controllers:
        mine = [r for r in rows if r['controller'] == entry.label]
        ok = [r for r in mine if r['status'] == 'ok']
        errors = np.array([r['rms_error'] for r in ok])
        scales = _mass_scales(spec, mine)
        inside = [r for r, s in zip(mine, scales) if low <= s <= high]
        outside = [r for r, s in zip(mine, scales) if not low <= s <= high]
        result[entry.label] = {
            'name': entry.name,
            'counts': {status: sum(r['status'] == status for r in mine) for status in STATUSES},
            'rms_error': {q: float(np.quantile(errors, p)) if ok else None
                          for q, p in (('median', 0.5), ('p90', 0.9), ('max', 1.0))},
            'peak_torque': [float(np.median([r[f'peak_torque_{j}'] for r in ok])) if ok else None
                            for j in (1, 2, 3)],
            'margin': _margin(mine, spec.error_threshold),
            'margin_inside': _margin(inside, spec.error_threshold),
            'margin_outside': _margin(outside, spec.error_threshold),
            'outside': len(outside),
        }
    return result


def _percent(value: float) -> str:
    return 'n/a' if math.isnan(value) else f'{100 * value:.0f} %'


def _ranked(stats: dict, key: str) -> list:
    """Return the labels by ``key`` (a margin), largest first; NaN last."""
    return sorted(stats, key=lambda label: (-np.nan_to_num(stats[label][key], nan=-1), label))


def _leaders(stats: dict, key: str) -> list:
    """Return the labels that share the largest ``key`` (a margin)."""
    ranked = _ranked(stats, key)
    return [label for label in ranked if stats[label][key] == stats[ranked[0]][key]]


def _names(labels: list) -> str:
    return ', '.join(labels[:-1]) + ' and ' + labels[-1] if len(labels) > 1 else labels[0]


def _most_robust(spec, stats: dict) -> str:
    threshold = _number(spec.error_threshold)
    top = _leaders(stats, 'margin')
    best = stats[top[0]]['margin']
    if not best > 0:
        return (f'No controller keeps rms ‖e‖ ≤ {threshold} in any sample: the threshold is '
                "below every ok run's error.")
    text = (f'Most robust: {_names(top)} keep{"s" * (len(top) == 1)} rms ‖e‖ ≤ '
            f'{threshold} in {_percent(best)} of the samples')
    rest = {label: s for label, s in stats.items() if label not in top}
    if not rest:
        return text + '.'
    following = _leaders(rest, 'margin')
    return text + f' (next: {_names(following)}, {_percent(rest[following[0]]["margin"])}).'


def _medians(stats: dict) -> list:
    medians = {label: s['rms_error']['median'] for label, s in stats.items()
               if s['rms_error']['median'] is not None}
    if not medians:
        return []
    lowest = min(medians, key=medians.get)
    worst = max(medians, key=lambda label: stats[label]['rms_error']['max'])
    return [f'Lowest median rms ‖e‖: {lowest} ({_number(medians[lowest])}); largest worst '
            f'case: {worst} ({_number(stats[worst]["rms_error"]["max"])}).']


def _beyond_bound(spec, stats: dict) -> str:
    low, high = design_bound(spec)
    outside = max(s['outside'] for s in stats.values())
    if not outside:
        return f'Every sample lies within the design bound [{low:g}, {high:g}].'
    best = _leaders(stats, 'margin_outside')
    margin = _percent(stats[best[0]]['margin_outside'])
    text = (f'Beyond the design bound (true mass scale outside [{low:g}, {high:g}], {outside} '
            f'samples) {_names(best)} keep{"s" * (len(best) == 1)} the largest margin ({margin})')
    drops = {label: s['margin_inside'] - s['margin_outside'] for label, s in stats.items()}
    drops = {label: drop for label, drop in drops.items() if drop > 0}
    if drops:
        most = max(drops, key=drops.get)
        text += f'; {most} loses the most against inside it ({_percent(drops[most])} points)'
    return text + '.'


def _robust_against_baselines(stats: dict) -> list:
    robust = {label: s for label, s in stats.items() if s['name'] == 'robust'}
    baselines = {label: s for label, s in stats.items() if s['name'] != 'robust'}
    if not robust or not baselines:
        return []
    modes, rivals = _leaders(robust, 'margin'), _leaders(baselines, 'margin')
    holds = stats[modes[0]]['margin'] > stats[rivals[0]]['margin']
    return [f'The robust law is more robust than every baseline: its best ({_names(modes)}) '
            f'{_percent(stats[modes[0]]["margin"])} against the best of the baselines '
            f'({_names(rivals)}) {_percent(stats[rivals[0]]["margin"])}: '
            f'{"holds" if holds else "does not hold"}.']


def _failures(stats: dict, rows: list) -> str:
    failed = [r for r in rows if r['status'] != 'ok']
    if not failed:
        return f'All {len(rows)} runs ended ok (none diverged or was refused).'
    counts = '; '.join(
        f'{label} ' + ', '.join(f'{n} {status}' for status, n in counted.items()
                                if n and status != 'ok')
        for label, counted in ((label, s['counts']) for label, s in stats.items())
        if counted['ok'] < sum(counted.values())
    )
    first = failed[0]
    return (f'{len(failed)} of {len(rows)} runs did not end ok ({counts}); the first: sample '
            f'{first["sample"]} {first["controller"]}: {first["reason"]}.')


def statements(spec, stats: dict, rows: list) -> list:
    """Return the sentences of study.md's findings, each computed from ``stats`` and ``rows``."""
    return [
        _most_robust(spec, stats),
        *_medians(stats),
        _beyond_bound(spec, stats),
        *_robust_against_baselines(stats),
        _failures(stats, rows),
    ]


# --- figures ----------------------------------------------------------------------------------


def _ok_values(spec, rows, column) -> list:
    return [[r[column] for r in rows if r['controller'] == e.label and r['status'] == 'ok']
            for e in spec.controllers]


def _room_for_labels(figure: Figure) -> None:
    """Grow ``figure`` by ``LABEL_ROOM`` below its axes, keeping their size."""
    height, params = figure.get_figheight(), figure.subplotpars
    bottom, top = params.bottom * height + LABEL_ROOM, (1 - params.top) * height
    figure.set_figheight(height + LABEL_ROOM)
    figure.subplots_adjust(bottom=bottom / (height + LABEL_ROOM),
                           top=1 - top / (height + LABEL_ROOM))


def _boxes(axes, spec, values, ylabel: str, log: bool) -> None:
    labels = [e.label for e in spec.controllers]
    shown = [v if v else [math.nan] for v in values]
    axes.boxplot(shown, tick_labels=labels, showfliers=True)
    axes.set_ylabel(ylabel)
    if log and any(values):
        axes.set_yscale('log')
    for text in axes.get_xticklabels():
        text.set(rotation=30, ha='right', rotation_mode='anchor')
    axes.grid(True, axis='y', alpha=0.3)


def error_figure(spec, rows) -> Figure:
    """Return the distribution of rms ‖e‖ per controller (box plots, ok runs)."""
    figure, axes = _figure(1, 1, f'{spec.name}: rms tracking error per controller', 3.0)
    _boxes(axes[0, 0], spec, _ok_values(spec, rows, 'rms_error'), ERROR_LABEL, log=True)
    _room_for_labels(figure)
    return figure


def torque_figure(spec, rows) -> Figure:
    """Return the distribution of the peak torque per controller, one axes per joint."""
    figure, axes = _figure(1, 3, f'{spec.name}: peak torque per controller', 3.0)
    for j, label in enumerate(TORQUE_LABELS):
        _boxes(axes[0, j], spec, _ok_values(spec, rows, f'peak_torque_{j + 1}'),
               f'peak {label}', log=False)
    _room_for_labels(figure)
    return figure


def mass_figure(spec, rows) -> Figure:
    """Return rms ‖e‖ against the true mass scale per controller, the design bound shaded."""
    figure, axes = _figure(1, 1, f'{spec.name}: error against the true mass scale', 3.2)
    ax = axes[0, 0]
    low, high = design_bound(spec)
    ax.axvspan(low, high, color='0.9', label=f'design bound [{low:g}, {high:g}]')
    for i, entry in enumerate(spec.controllers):
        mine = [r for r in rows if r['controller'] == entry.label and r['status'] == 'ok']
        ax.plot(_mass_scales(spec, mine), [r['rms_error'] for r in mine], ls='none',
                marker=MARKERS[i % len(MARKERS)], ms=4, mfc='none', label=entry.label, alpha=0.8)
    ax.axhline(spec.error_threshold, color='k', ls=':', lw=1, label='error threshold')
    ax.set_xlabel('true mass scale (J13, m2, m3 / nominal)')
    ax.set_ylabel(ERROR_LABEL)
    ax.set_yscale('log')
    ax.legend(fontsize=7, ncols=2)
    ax.grid(True, alpha=0.3)
    return figure


def margin_figure(spec, rows) -> Figure:
    """Return the fraction of samples within an rms ‖e‖ threshold, against the threshold."""
    figure, axes = _figure(1, 1, f'{spec.name}: robustness margin', 3.2)
    ax = axes[0, 0]
    ok = [r['rms_error'] for r in rows if r['status'] == 'ok']
    if ok:
        grid = np.geomspace(min(ok) / 1.5, max(ok) * 1.5, 200)
        for i, entry in enumerate(spec.controllers):
            mine = [r for r in rows if r['controller'] == entry.label]
            ax.plot(grid, [_margin(mine, t) for t in grid], label=entry.label,
                    ls=LINE_STYLES[i % len(LINE_STYLES)])
        ax.set_xscale('log')
        ax.xaxis.set_minor_locator(LogLocator(subs=(2.0, 3.0, 5.0)))
        for axis_formatter in (ax.xaxis.set_major_formatter, ax.xaxis.set_minor_formatter):
            axis_formatter(FormatStrFormatter('%g'))
    ax.axvline(spec.error_threshold, color='k', ls=':', lw=1,
               label=f'threshold {_number(spec.error_threshold)}')
    ax.set_xlabel(f'threshold on {ERROR_LABEL}')
    ax.set_ylabel('fraction of samples ok and within')
    ax.set_ylim(-0.02, 1.02)
    ax.legend(fontsize=7)
    ax.grid(True, alpha=0.3)
    return figure


def study_figures(spec, rows: list, out_dir: Path) -> list:
    """Write the study's figures into ``out_dir``; return their paths (mass: when it varies)."""
    figures = {'fig_rms_error': error_figure, 'fig_peak_torque': torque_figure,
               'fig_margin': margin_figure}
    if len(set(_mass_scales(spec, rows).tolist())) > 1:
        figures['fig_error_vs_mass'] = mass_figure
    return [_save(draw(spec, rows), out_dir / f'{name}.png') for name, draw in figures.items()]


# --- study.md ---------------------------------------------------------------------------------


def _spec_section(spec) -> list:
    rows = [('scenario', spec.scenario), ('samples', str(spec.samples)), ('seed', str(spec.seed)),
            ('error threshold', f'rms ‖e‖ ≤ {_number(spec.error_threshold)}')]
    rows += [(f'set {key}', _number(value)) for key, value in spec.fixed]
    rows += [(f'`{d.column}`', f'{d.kind} {list(d.arguments)}') for d in spec.distributions]
    return ['## Study', ''] + _table(('what', 'value'), rows)


def _summary_section(spec, stats: dict) -> list:
    header = ('controller', 'ok', 'diverged', 'invalid', 'error', 'median rms ‖e‖',
              'p90', 'worst', 'median peak τ1 / τ2 / τ3', 'margin', 'inside bound',
              'outside bound')
    body = [[label, *(str(s['counts'][status]) for status in STATUSES),
             *(_number(s['rms_error'][q]) for q in ('median', 'p90', 'max')),
             _number(s['peak_torque']), _percent(s['margin']), _percent(s['margin_inside']),
             _percent(s['margin_outside'])] for label, s in stats.items()]
    low, high = design_bound(spec)
    note = (f'margin: the fraction of samples whose run ended ok with rms ‖e‖ ≤ '
            f'{_number(spec.error_threshold)}; inside / outside bound: of the samples whose true '
            f'mass scale lies inside / outside the design bound [{low:g}, {high:g}].')
    return ['## Per controller', ''] + _table(header, body) + ['', note]


def write_study_md(out_dir: Path, spec, rows: list, figures: list, run_text: str) -> Path:
    """Write ``out_dir/study.md``: the spec, the per-controller table, findings, figures."""
    stats = summary(spec, rows)
    sections = [
        [f'# Robustness study: {spec.name}', '', run_text],
        _spec_section(spec),
        _summary_section(spec, stats),
        ['## Findings', ''] + [f'- {line}' for line in statements(spec, stats, rows)],
        ['## Figures', ''] + [f'![{Path(p).stem}]({Path(p).name})\n' for p in figures],
        ['## Repeating a row', '', 'Every row of `study.csv` holds its `command`, e.g.:', '',
         '```sh', rows[0]['command'], '```'],
    ]
    path = out_dir / 'study.md'
    path.write_text('\n'.join('\n'.join(section) + '\n' for section in sections))
    return path
