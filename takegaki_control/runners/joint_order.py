"""The servo's joint order against the URDF's (the bridge's and the plant's), checked once."""

import numpy as np
from takegaki_control.errors import ConfigError


def joint_permutation(urdf_joint_names, model):
    """Where each of the model's joints is in the URDF's joint order.

    Args:
        urdf_joint_names: The URDF's movable joints in its order (the plant's, the bridge's).
        model: The servo's ``RobotModel`` (its chain, base to ``tip_link``).

    Returns:
        np.ndarray or None: p with ``urdf_joint_names[p[i]] == model.joint_names[i]``,
        or None when the two orders are the same.

    Raises:
        ConfigError: (``arm.tip_link``) the chain does not hold every movable joint of the URDF.
    """
    urdf_joint_names = tuple(urdf_joint_names)
    model_names = tuple(model.joint_names)
    if urdf_joint_names == model_names:
        return None
    if sorted(urdf_joint_names) != sorted(model_names):
        raise ConfigError('arm.tip_link', model.tip_link,
                          f'the chain {list(model_names)} must hold every movable joint '
                          f'of the URDF {list(urdf_joint_names)}')
    return np.array([urdf_joint_names.index(name) for name in model_names])
