"""The text of a check-gains report (``takegaki check-gains`` without ``--json``)."""

import os

REFERENCE_BIAS_NOTE = ("gravity_bias 'reference': g(x_ref(t)) is the constant g(x_bar) of "
                       '(3-36) once the reference has ended; this holds from then on')


def vector_text(values, digits=3):
    """Entries with ``digits`` decimals, as ``[a, b, ...]``."""
    return '[' + ', '.join(f'{v:.{digits}f}' for v in values) + ']'


def _format_pd(check):
    verdict = {'certified': 'CERTIFIED on the whole box',
               'violated': 'NOT certified: violated',
               'undecided': 'NOT certified: undecided (no violation found)'}[check['verdict']]
    lines = [f'(3-40) W + d2V/dx2 > 0 (joint PD law (3-36)): {verdict}',
             f"  box: {vector_text(check['box']['lower'])} .. "
             f"{vector_text(check['box']['upper'])}",
             f"  smallest eigenvalue of W + d2V/dy2 found: {check['min_eigenvalue']:.4g} "
             f"at q = {vector_text(check['min_eigenvalue_at'])}"]
    if check.get('gravity_bias') == 'reference':
        lines.append(f'  {REFERENCE_BIAS_NOTE}')
    if check['free_joints']:
        lines.append(f"  free (no stiffness, no gravity; left out): {check['free_joints']}")
    if not check['certified_globally']:
        lines.append(f"  proven on {100.0 * check['certified_fraction']:.1f} % of the box "
                     f"({check['boxes_evaluated']} boxes"
                     f"{'' if check['complete'] else ', budget exhausted'})")
        if check['region'] is None:
            lines.append('  the centre '
                         f"{vector_text(check['region_centre'])} is not in a certified box")
        else:
            lines.append(f"  certified box around q = {vector_text(check['region_centre'])}:")
            for name, (low, high) in check['region'].items():
                lines.append(f'    {name:>12} in [{low:+.3f}, {high:+.3f}]')
        if check['certifying_scale'] is not None:
            lines.append(f"  scaling W by {check['certifying_scale']:.3g} certifies it at once "
                         '(entrywise bound of d2V/dy2 on the box; a smaller factor may do)')
    if check['sufficient_stiffness'] is not None:
        names = check.get('components') or []
        coordinates = f" on ({', '.join(names)})" if names else ''
        lines.append('  sufficient: W - diag(s) positive definite on the components W or '
                     f"gravity acts on, s = {vector_text(check['sufficient_stiffness'], 2)}"
                     f"{coordinates} in W's units (diagonal dominance of d2V/dy2 on the box)")
    return lines


def _format_region(check):
    if check['converges']:
        verdict = ('V0 proven convex on A and the damping positive definite on the controlled '
                   'components: those starts converge to the target')
    elif check['convex'] == 'certified':
        damping = check['damping_min_eigenvalue']
        verdict = ('V0 proven convex on A, but the damping is not positive definite on the '
                   'controlled components'
                   + ('' if damping is None else f' (smallest eigenvalue {damping:.4g})')
                   + ': those starts stay in A, convergence not proven')
    elif check['convex'] == 'violated':
        verdict = 'V0 NOT convex on A: those starts stay in A, convergence not proven'
    else:
        verdict = 'convexity of V0 on A undecided: those starts stay in A, convergence not proven'
    box = ('|y - y_ref| = pi' if check.get('torus', True)
           else f"|y - y_ref| = {vector_text(check['half_width'])}")
    lines = [f'(3-34)/3.5 mu = min V0 on the box boundary {box}: '
             f"{check['mu']:.6g} J (guaranteed; found {check['mu_sampled']:.6g} J "
             f"at q = {vector_text(check['mu_at'])})",
             f'  starts at rest with V0 < mu stay in A; {verdict}']
    if check.get('gravity_bias') == 'reference':
        lines.append(f'  {REFERENCE_BIAS_NOTE}')
    if check['outside_joint_limits']:
        lines.append('  part of A is outside the joint limits of '
                     f"{', '.join(check['outside_joint_limits'])} (kept: the bound is "
                     'conservative, the arm reaches less of the boundary)')
    return lines


def _format_subsystem(check):
    if check['G_bar_source'] == 'zero':
        source = ("G_bar = 0 (gravity_bias 'current': g(x) cancels gravity in the "
                  'linearisation)')
    elif check['gravity_bias'] == 'reference':
        source = ("G_bar = d2V/dy2 at q (gravity_bias 'reference': g(x_ref(t)) is constant "
                  'once the reference has ended)')
    else:
        source = "G_bar = d2V/dy2 at q (constant gravity bias 'target')"
    lines = [f'  {source}']
    if check['left_out']:
        lines.append(f"  evaluated on ({', '.join(check['components'])}); left out "
                     f"({', '.join(check['left_out'])}): no W, Q or S and no gravity, free "
                     'as in (3-40) (the subsystem with C restricted to the others)')
    if check['ungained_components']:
        lines.append(f"  kept ({', '.join(check['ungained_components'])}): no W, Q or S, but "
                     'gravity acts on them')
    return lines


def _format_integral(check):
    verdict = 'holds' if check['holds'] else 'does NOT hold'
    return [f"(4-20) q_m (g_m + w_m) > s_M / c_m: {check['lhs']:.4g} > {check['rhs']:.4g} "
            f'{verdict}',
            f"  q_m = {check['q_m']:.4g}, g_m = {check['g_bar_m']:.4g}, w_m = {check['w_m']:.4g},"
            f" s_M = {check['s_M']:.4g}, c_m = {check['c_m']:.4g}",
            '  sharper q_m lambda_min(G + W) > s_M / c_m: '
            f"{'holds' if check['holds_sharper'] else 'does not hold'}; linearised (4-16): "
            f"max Re = {check['max_real_part']:.4g} "
            f"({'stable' if check['linearised_stable'] else 'NOT stable'})"
            ] + _format_subsystem(check)


def _format_optimality(check):
    lines = ['(4-13) LQ-optimality conditions: '
             f"{'hold' if check['thesis_conditions'] else 'do NOT hold'}",
             f"  min eig K1 = Q: {check['K1_min_eigenvalue']:.4g}, K2 + G: "
             f"{check['K2_plus_G_min_eigenvalue']:.4g}"]
    if check['T22_min_eigenvalue'] is not None:
        lines.append(f"  T22 = K1 - (R K1^-1 K2 + K2 K1^-1 R): {check['T22_min_eigenvalue']:.4g};"
                     f" T11: {check['T11_min_eigenvalue']:.4g}; X: {check['X_min_eigenvalue']:.4g}"
                     f" -> LQ-optimal with PSD weights: {check['lq_optimal']}")
    return lines + _format_subsystem(check)


def format_report(result):
    """Human-readable text of a ``check_gains`` result."""
    lines = [f"takegaki check-gains: {os.path.basename(result['model']['urdf'])}, "
             f"servo system ({', '.join(result['servo_system'])})"
             + (' = M x' if result['joint_map'] is not None else '')
             + f", gravity_bias {result['gravity_bias']}"]
    if result['target'] is not None:
        lines.append(f"target y = {vector_text(result['target'])}, "
                     f"joint target q = {vector_text(result['target_joint'])}")
        if result['target_from_delta'] and not result['initial_positions_given']:
            lines.append('  initial positions not given: q0 = 0 assumed (target = y(q0) + '
                         'delta)')
    formatters = {'(3-40)': _format_pd, '(3-34)': _format_region,
                  '(4-20)': _format_integral, '(4-13)': _format_optimality}
    for key, check in result['checks'].items():
        if 'skipped' in check:
            lines.append(f"{key}: skipped ({check['skipped']})")
        elif 'error' in check:
            lines.append(f"{key}: error: {check['error']}")
        else:
            lines.extend(formatters[key](check))
    if result['configuration'] is not None:
        lines.append(f"(4-20)/(4-13) evaluated at q = {vector_text(result['configuration'])}")
    lines.append({'pass': 'all checks that ran pass',
                  'fail': 'some checks do not pass (see above)',
                  'nothing checked': 'nothing was checked: every check was skipped '
                                     '(see the reasons above)'}[result['verdict']])
    return '\n'.join(lines)
