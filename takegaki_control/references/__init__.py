"""Task-space reference trajectories ȳ(t), ẏ̄(t), ÿ̄(t) (SPEC §2.4)."""

from takegaki_control.references.base import (Reference, ReferenceSample, RestToRestReference,
                                              TimedReference)
from takegaki_control.references.circle import CircleReference
from takegaki_control.references.crank_carrot import CrankCarrotReference
from takegaki_control.references.cubic import CubicReference
from takegaki_control.references.factory import (
    make_reference, REFERENCE_KINDS, reference_parameters)
from takegaki_control.references.linear import LinearReference
from takegaki_control.references.ramp import RampReference
from takegaki_control.references.step import StepReference

__all__ = [
    'CircleReference',
    'CrankCarrotReference',
    'CubicReference',
    'LinearReference',
    'make_reference',
    'RampReference',
    'Reference',
    'REFERENCE_KINDS',
    'reference_parameters',
    'ReferenceSample',
    'RestToRestReference',
    'StepReference',
    'TimedReference',
]
