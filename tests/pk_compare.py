"""pytorch_kinematics beside optcal's torch backend: the same chain built from the URDF, in optcal's conventions.

A cross-check for ``tests/test_torch_backend.py`` and the "as is" baseline of
``benchmarks/backends.py``; no computation of optcal uses it. Needs torch and
pytorch_kinematics (the ``[torch]`` extra).
"""

from __future__ import annotations

import numpy as np
import pytorch_kinematics as pk
import torch

from optcal.errors import ModelError
from optcal.files.units import transform_from_xyz_rpy
from optcal.kinematics.chain import Chain

__all__ = ["pk_chain", "pk_fk", "pk_fk_jacobian"]


def pk_chain(chain: Chain, dtype=torch.float64, device="cpu", exact_origins: bool = True):
    """The same chain built by pytorch_kinematics from its URDF, in ``dtype`` on ``device``.

    ``pk.build_serial_chain_from_urdf(urdf, end_link_name=tip_link,
    root_link_name=base_link)``, then ``.to(dtype=dtype, device=device)``.
    Its URDF loader rounds every joint origin and axis to float32 before any
    ``.to``: cast afterwards, the chain keeps errors of 1e-9 to 3e-7 (2.7e-7
    on the pybullet iiwa, whose rpy are +-pi/2 in decimals). With
    ``exact_origins`` (default) the origins and axes are set again from the
    URDF's numbers in ``dtype`` before the serial chain is built (only its
    tree, names and joint types are kept from the loader); ``False`` gives the
    loader's chain as is (the benchmark's baseline: the speed is the same).
    Its joints must be the chain's, in order (ModelError otherwise).

    Gradients: with respect to the joint angles its default
    (``analytical_grad=True`` in ``forward_kinematics_tensor``, also behind
    ``jacobian``) back-propagates through an analytical geometric Jacobian
    that does not differentiate through the link offsets; gradients with
    respect to link parameters need ``forward_kinematics_tensor(th,
    analytical_grad=False)`` (plain autograd, slower). :class:`TorchChain`
    gets them from autograd whenever its tensors require grad.
    """
    try:
        with open(chain.urdf_path) as f:
            text = f.read()
        if exact_origins:
            serial = pk.SerialChain(
                _pk_tree_in(text, chain.base_link, dtype),
                chain.tip_link,
                chain.base_link,
                dtype=dtype,
            )
        else:
            serial = pk.build_serial_chain_from_urdf(
                text, end_link_name=chain.tip_link, root_link_name=chain.base_link
            )
    except Exception as err:  # its parser raises bare ValueError / KeyError / AttributeError
        raise ModelError(f"{chain.urdf_path}: pytorch_kinematics cannot build the chain ({err})") from err
    serial = serial.to(dtype=dtype, device=device)
    names = tuple(serial.get_joint_parameter_names())
    if names != tuple(chain.joint_names):
        raise ModelError(
            f"{chain.urdf_path}: pytorch_kinematics finds the joints {names}, optcal {chain.joint_names}"
        )
    return serial


def _pk_tree_in(urdf_text: str, base_link: str, dtype):
    """pytorch_kinematics' tree of the URDF with every origin and axis below ``base_link`` in ``dtype``."""
    from pytorch_kinematics.urdf_parser_py.urdf import URDF

    robot = URDF.from_xml_string(urdf_text)
    joints = {j.name: j for j in robot.joints}

    def offset(origin):
        T = np.eye(4) if origin is None else transform_from_xyz_rpy(origin.xyz, origin.rpy)
        return pk.Transform3d(matrix=torch.as_tensor(T, dtype=dtype), dtype=dtype)

    tree = pk.build_chain_from_urdf(urdf_text)
    stack = [tree.find_frame(base_link)]
    while stack:
        frame = stack.pop()
        if frame.joint.name in joints:
            j = joints[frame.joint.name]
            frame.joint.offset = offset(j.origin)
            axis = torch.as_tensor(j.axis if j.axis is not None else [0.0, 0.0, 1.0], dtype=dtype)
            frame.joint.axis = axis / axis.norm()
        link = robot.link_map.get(frame.link.name)
        if link is not None:
            frame.link.offset = offset(getattr(link, "origin", None))
        stack.extend(frame.children)
    return tree


def pk_fk(serial, t_rad) -> torch.Tensor:
    """pytorch_kinematics' ``T_base_tip`` (N, 4, 4) at ``t_rad`` (N, n_joints) [rad]."""
    t = torch.as_tensor(t_rad, dtype=serial.dtype, device=serial.device)
    return serial.forward_kinematics(t, end_only=True).get_matrix()


def pk_fk_jacobian(serial, t_rad) -> tuple[torch.Tensor, torch.Tensor]:
    """pytorch_kinematics' ``(T_base_tip (N, 4, 4), J_local (N, 6, n))`` in optcal's conventions.

    Its ``jacobian`` gives the tip origin's velocity and the angular velocity
    in base axes; both are turned into the tip's own axes here.
    """
    t = torch.as_tensor(t_rad, dtype=serial.dtype, device=serial.device)
    J_base, T = serial.jacobian(t, ret_eef_pose=True)
    Rt = T[:, :3, :3].transpose(1, 2)
    J = torch.cat([Rt @ J_base[:, :3], Rt @ J_base[:, 3:]], dim=1)
    return T, J
