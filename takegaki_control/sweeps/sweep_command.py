"""The ``takegaki sweep SPEC.yaml --out DIR`` sub-command."""

import signal
import sys

EXIT_INTERRUPTED = 130


def _sweep_command(arguments):
    from takegaki_control.sweeps.spec import SweepSpec
    from takegaki_control.sweeps.sweep import make_executor, run_sweep, SweepInterrupted

    # Explicitly: a sweep started with & from a script has SIGINT ignored on entry.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        spec = SweepSpec.from_file(arguments.spec)
        executor = make_executor(
            serial=arguments.serial,
            dask=arguments.dask if arguments.dask is not None else spec.dask,
            workers=arguments.workers if arguments.workers is not None else spec.workers)
        outcome = run_sweep(spec, arguments.out, executor, progress=not arguments.quiet,
                            analyse=not arguments.no_analysis)
    except SweepInterrupted as interrupted:
        print(f'takegaki sweep: {interrupted}', file=sys.stderr)
        return EXIT_INTERRUPTED
    except KeyboardInterrupt:       # before the runs or in the analysis
        print('takegaki sweep: interrupted; the rows written are kept, run the same command '
              'again to finish', file=sys.stderr)
        return EXIT_INTERRUPTED
    summary = outcome.summary
    print(f'sweep {spec.name}: {outcome.total} points, {outcome.ran} run now in '
          f'{outcome.wall_time_s:.1f} s ({outcome.runs_per_s:.2f} runs/s, '
          f"{summary['executor']}, {summary.get('workers')} workers)")
    print(f'  table: {outcome.table_path}')
    if outcome.analysis is not None:
        analysis = outcome.analysis
        print(f"  analysis: {analysis['kind']}, figure {analysis['figure']}")
        if analysis['kind'] == 'region_of_attraction':
            fraction = analysis['certified_fraction_of_converged']
            print(f"  converged {analysis['converged_points']} of {analysis['points']}, "
                  f"certified {analysis['certified_points']} "
                  f"({'n/a' if fraction is None else f'{fraction:.1%}'} of the converged)")
    return 0


def add_sweep_subcommand(subparsers):
    """Add ``sweep SPEC --out DIR [--dask ADDRESS] [--workers N] [--serial]`` to ``takegaki``.

    Exit 0 when every point has its row (whatever the rows' pass/fail), 130 on
    Ctrl-C (the finished rows kept; the same command finishes the rest), 2 for
    an unusable sweep file or an ``--out`` of another sweep.
    """
    parser = subparsers.add_parser(
        'sweep', help='run a scenario over a grid or samples of values, one table row per run',
        description='Run many in-process runs of one base scenario (axes on a grid, '
        'samples, choices), one CSV row per run: the varied values, the metrics, pass/fail '
        'and the scenario file that reproduces it with `takegaki run FILE --transport '
        'inprocess`. Ctrl-C keeps the finished rows; the same command resumes.')
    parser.add_argument('spec', help='sweep YAML, or the name of a shipped one '
                        '(roa_fig6_2.yaml, in config/sweeps/)')
    parser.add_argument('--out', required=True, help='output directory (table, scenarios, '
                        'figures); an existing one of the same sweep is resumed')
    parser.add_argument('--dask', default=None, metavar='ADDRESS',
                        help='run on a Dask distributed scheduler (tcp://host:8786), or '
                        "'local' for a LocalCluster here (default: the sweep file's "
                        'executor.dask, else a local process pool)')
    parser.add_argument('--workers', type=int, default=None,
                        help='processes of the pool or of a local Dask cluster (default: '
                        'every core)')
    parser.add_argument('--serial', action='store_true',
                        help='run the points one after another in this process')
    parser.add_argument('--no-analysis', action='store_true',
                        help='write the table only, no analysis or figures')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    parser.set_defaults(handler=_sweep_command)
