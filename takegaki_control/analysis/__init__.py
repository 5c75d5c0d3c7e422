"""Analysis of a run: time series container, SPEC §3.5 metrics, thesis-style figures."""

from takegaki_control.analysis.figures import (plot_lyapunov, plot_response, plot_xy_trace,
                                               write_figures)
from takegaki_control.analysis.metrics import (COMPONENT_METRICS, component_metrics,
                                               compute_metrics, evaluate_criteria,
                                               lyapunov_max_increase, metric_value,
                                               RUN_METRICS, settling_time)
from takegaki_control.analysis.run_outputs import write_run_outputs
from takegaki_control.analysis.time_series import COLUMNS, TimeSeries, TimeSeriesBuilder

__all__ = [
    'COLUMNS', 'COMPONENT_METRICS', 'component_metrics', 'compute_metrics', 'evaluate_criteria',
    'lyapunov_max_increase', 'metric_value', 'plot_lyapunov', 'plot_response', 'plot_xy_trace',
    'RUN_METRICS', 'settling_time', 'TimeSeries', 'TimeSeriesBuilder', 'write_figures',
    'write_run_outputs',
]
