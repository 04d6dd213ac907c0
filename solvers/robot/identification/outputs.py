"""The identified model as files: corrected link inertials, the identified URDF and
``identification.json`` (parameters plus report), and reading the parameters back."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from solvers.errors import InputError
from solvers.robot.description import RobotDescription
from solvers.robot.registry import DEFAULT_ROBOT
from solvers.robot.identification.five_link import (
    LINKS,
    FiveLinkParams,
    five_link_geometry,
    zero_posture_positions,
    zero_posture_rotations,
)
from solvers.robot.identification.run import IdentificationResult
from solvers.robot.spec import Inertial


def identified_inertials(desc: RobotDescription, params: FiveLinkParams) -> dict[str, Inertial]:
    """Corrected CAD inertials whose 5-link lumping equals ``params``.

    Each group's main link(s) (a left/right pair shares equally) take what the identified group has
    beyond the other members' CAD inertials; their rotational inertia scales with the mass, so it
    stays positive definite. If that would leave a main link with less than 20 % of its CAD mass,
    all members' masses scale by the group's mass ratio instead and the main link's COM absorbs
    the first moment. y stays as in CAD (symmetric).
    """
    spec = desc.spec()
    geometry = params.geometry
    pos = zero_posture_positions(spec)
    rot = zero_posture_rotations(spec)
    cad = {l.name: l.inertial("cad") for l in spec.links}
    out = dict(cad)
    for i, name in enumerate(LINKS):
        frame = pos[geometry.main_links[name][0]]
        mains = geometry.main_links[name]
        others = [l for l in geometry.groups[name] if l not in mains]
        m_id, s_id = params.phi[3 * i], params.phi[3 * i + 1:3 * i + 3]
        m_cad_group = sum(cad[l].mass for l in geometry.groups[name])
        scale = 1.0
        m_main = m_id - sum(cad[l].mass for l in others)
        if m_main < 0.2 * sum(cad[l].mass for l in mains):
            scale = m_id / m_cad_group
            m_main = scale * sum(cad[l].mass for l in mains)
        s_main = s_id.copy()
        for l in others:
            inert = cad[l]
            c = pos[l] + rot[l] @ np.asarray(inert.com) - frame
            s_main -= scale * inert.mass * np.array([c[0], c[2]])
            if scale != 1.0:
                out[l] = Inertial(scale * inert.mass, inert.com,
                                  tuple(tuple(scale * v for v in row) for row in inert.inertia))
        for l in mains:
            inert = cad[l]
            m = m_main / len(mains)
            # Main-link frames coincide with the group frame in x-z (pairs differ only in y).
            cx, cz = (s_main / m_main) + (np.array([frame[0], frame[2]]) - np.array([pos[l][0], pos[l][2]]))
            k = m / inert.mass
            # The COM in zero-posture axes, back into the link's own (possibly rotated) frame.
            c_world = np.array([cx, (rot[l] @ np.asarray(inert.com))[1], cz])
            com = rot[l].T @ c_world
            out[l] = Inertial(float(m), (float(com[0]), float(com[1]), float(com[2])),
                              tuple(tuple(float(k * v) for v in row) for row in inert.inertia))
    return out


def write_identified_urdf(desc: RobotDescription, result: IdentificationResult | FiveLinkParams,
                          path: Path | None = None) -> Path:
    """Write the CAD URDF with identified inertials to ``desc.identified_urdf_path`` (or ``path``)."""
    from solvers.robot.writers import urdf_string

    params = result.phi_identified if isinstance(result, IdentificationResult) else result
    spec = desc.spec()
    # Rounded (1e-9 kg, 1e-9 m, 1e-12 kg m^2) so the file is byte-stable across BLAS builds.
    inertials = {k: Inertial(round(v.mass, 9), tuple(round(c, 9) for c in v.com),
                             tuple(tuple(round(x, 12) for x in row) for row in v.inertia))
                 for k, v in identified_inertials(desc, params).items()}
    if not desc.generated:
        from solvers.robot.urdf_spec import urdf_with_inertials

        # A shipped URDF keeps everything but the inertials, so its relative mesh paths still resolve.
        path = desc.identified_urdf_path if path is None else Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        changed = {k: v for k, v in inertials.items() if k not in desc.extra_frames}
        path.write_text(urdf_with_inertials(desc.urdf_path.read_text(), changed))
        return path
    links = [dataclasses.replace(l, cad=inertials[l.name], extras=()) for l in spec.links]
    new_spec = dataclasses.replace(spec, links=links)
    mesh_dir = desc.directory / "meshes"
    mesh_files = {l.name: f"{l.name}.stl" for l in spec.links if (mesh_dir / f"{l.name}.stl").exists()}
    path = desc.identified_urdf_path if path is None else Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = urdf_string(new_spec, "cad", mesh_files)
    if path.parent != desc.directory:
        text = text.replace('filename="meshes/', f'filename="{mesh_dir.as_posix()}/')
    path.write_text(text)
    return path


def _round(x, nd: int = 9):
    if isinstance(x, dict):
        return {k: _round(v, nd) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_round(v, nd) for v in x]
    if isinstance(x, float):
        return round(x, nd)
    return x


def write_identification_json(desc: RobotDescription, result: IdentificationResult,
                              path: Path | None = None) -> Path:
    """Store the identified parameters and the report figures beside the URDF."""
    path = desc.directory / "identification.json" if path is None else Path(path)
    doc = {
        "command": f"sts-studio identify --seed {result.seed}"
                   + (f" --robot {desc.robot_id}" if desc.robot_id != DEFAULT_ROBOT else ""),
        "method": "weighted least squares of eq. (8), ridge prior toward CAD",
        "noise": result.recording.noise.to_json(),
        "report": result.summary(),
        "links": list(LINKS),
        "phi_g_order": "per link: m (kg), m c_x (kg m), m c_z (kg m) in the link's own frame",
        "phi_g_identified": result.phi_identified.phi.tolist(),
        "phi_g_cad": result.phi_cad.phi.tolist(),
        "phi_identified": result.phi_identified.to_json(),
        "phi_cad": result.phi_cad.to_json(),
    }
    path.write_text(json.dumps(_round(doc), indent=2) + "\n")
    return path


def load_identified_params(desc: RobotDescription, path: Path | None = None) -> FiveLinkParams:
    """The identified 5-link parameters stored by ``sts-studio identify`` (for ``five_link_com``)."""
    path = desc.directory / "identification.json" if path is None else Path(path)
    if not path.exists():
        raise InputError(f"no identification at {path}; run 'sts-studio identify'")
    doc = json.loads(path.read_text())
    return FiveLinkParams(np.asarray(doc["phi_g_identified"], dtype=float), five_link_geometry(desc))
