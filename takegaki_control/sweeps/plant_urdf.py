"""A copy of a URDF with some links' masses scaled: the plant of a model-error run.

Scaling a link's mass by f scales its inertia tensor by f too (the same body,
denser), so the link stays a physical rigid body; the centre of mass stays.
"""

import xml.etree.ElementTree as ElementTree

from takegaki_control.errors import ConfigError

INERTIA_KEYS = ('ixx', 'ixy', 'ixz', 'iyy', 'iyz', 'izz')


def scaled_mass_urdf(urdf_path, scales, field='plant.mass_scale'):
    """URDF text of ``urdf_path`` with link masses (and inertias) scaled.

    Args:
        urdf_path: The arm's URDF.
        scales: Mapping link name -> factor (>= 0).
        field: Sweep field reported in errors.

    Returns:
        str: The URDF XML.

    Raises:
        ConfigError: A link that the URDF does not have, or has no inertial.
    """
    tree = ElementTree.parse(urdf_path)
    links = {link.get('name'): link for link in tree.getroot().iter('link')}
    for name, factor in scales.items():
        link = links.get(name)
        if link is None:
            raise ConfigError(f'{field}.{name}', factor,
                              f'no such link in {urdf_path}; links: {sorted(links)}')
        inertial = link.find('inertial')
        mass = None if inertial is None else inertial.find('mass')
        if mass is None:
            raise ConfigError(f'{field}.{name}', factor, 'the link has no inertial mass')
        mass.set('value', repr(float(mass.get('value')) * factor))
        inertia = inertial.find('inertia')
        if inertia is not None:
            for key in INERTIA_KEYS:
                if inertia.get(key) is not None:
                    inertia.set(key, repr(float(inertia.get(key)) * factor))
    return ElementTree.tostring(tree.getroot(), encoding='unicode')
