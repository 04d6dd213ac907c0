"""Drawing: the human, the robot, its virtual markers, COM, chair, floor, ZMP and the MuJoCo ghost.

Everything here takes arrays (a :class:`studio.frame_view.FrameView`) and sets viser handles. Nodes are
created once and updated in place: a frame change only moves points, it never re-sends meshes.

Scene tree::

    /floor, /chair                 static
    /human                         moved by the layout (side by side or overlaid)
        /markers/<group> /skeleton /com /cop
    /robot/base                    the floating base; UrdfView hangs under it
    /ik/virtual /ik/targets /ik/residuals /ik/com_planned
    /stability/support /stability/zmp /stability/zmp_path
    /sim                           the MuJoCo replay, a solid robot on its own chair, beside the
        /base /chair /label        plan (or on top of it, or hidden: the Sim tab's toggle)
    /compare/<arm>                 the compare view: identified, CAD and markers-only side by side
        /base /chair /label
    /labels                        what each figure is
"""
from __future__ import annotations

import logging
from pathlib import Path

from functools import lru_cache

import numpy as np
import viser

from studio.frame_view import FrameView
from studio.urdf_view import UrdfModel, UrdfView, read_urdf

log = logging.getLogger(__name__)

# Segment colours of the markers, by weight group (RGB 0-255).
GROUP_COLOURS: dict[str, tuple[int, int, int]] = {
    "head": (236, 72, 153), "trunk": (249, 115, 22), "pelvis": (234, 179, 8),
    "arms": (34, 197, 94), "legs": (59, 130, 246), "feet": (139, 92, 246), "": (148, 163, 184),
}
HUMAN_COM = (220, 38, 38)
PLANNED_COM = (22, 163, 74)
COP_COLOUR = (15, 23, 42)
FORCE_COLOUR = (239, 68, 68)
VIRTUAL_COLOUR = (249, 115, 22)
TARGET_COLOUR = (14, 165, 233)
RESIDUAL_COLOUR = (220, 38, 38)
ZMP_INSIDE = (22, 163, 74)
ZMP_OUTSIDE = (220, 38, 38)
SUPPORT_COLOUR = (30, 64, 175)
# Force arrows: 1 m of arrow per 1000 N keeps body-weight arrows about knee high.
FORCE_SCALE_M_PER_N = 1e-3
MARKER_RADIUS_M = 0.014
# The simulated robot is solid and clearly not the planned one (the plan is the URDF's own grey).
SIM_ROBOT_RGB = (0.96, 0.55, 0.10)
# The compare view's robots, coloured as in the plots (identified blue, CAD orange, markers purple).
ARM_RGB = {"identified": (0.15, 0.39, 0.92), "cad": (0.98, 0.45, 0.09), "markers": (0.55, 0.36, 0.96)}
LABEL_HEIGHT_M = 1.85
LABEL_STAGGER_M = 0.15  # neighbours' labels alternate in height so long ones do not overlap
SIM_PLACES = ("beside", "overlaid", "hidden")


class HumanFigure:
    """The demonstration as drawn under /human: markers by weight group, the skeleton, the COM and
    each plate's COP with its force arrow."""

    def __init__(self, s: viser.SceneApi) -> None:
        # One single-coloured point cloud per segment group: a mesh per marker is forty more scene
        # nodes for the page to build, an instanced batch two more shader programs to compile, and
        # per-point colours one more (every other cloud here has one colour).
        s.add_frame("/human/markers", show_axes=False)
        self.markers = {g: s.add_point_cloud(f"/human/markers/{g or 'other'}", np.zeros((1, 3)), rgb,
                                             point_size=2 * MARKER_RADIUS_M, point_shape="circle",
                                             visible=False)
                        for g, rgb in GROUP_COLOURS.items()}
        self._marker_points: dict[str, np.ndarray] = {}
        self.skeleton = s.add_line_segments("/human/skeleton", np.zeros((1, 2, 3)), (71, 85, 105),
                                            thickness=4.0, thickness_units="screen", visible=False)
        # Spheres flat-shaded like the robot's links and the chairs, so they share their shader.
        self.human_com = s.add_icosphere("/human/com", radius=0.035, color=HUMAN_COM, visible=False,
                                         flat_shading=True)
        self.cop = s.add_point_cloud("/human/cop", np.zeros((1, 3)), COP_COLOUR, point_size=0.04,
                                     point_shape="circle", visible=False)
        self.forces = s.add_line_segments("/human/forces", np.zeros((1, 2, 3)), FORCE_COLOUR,
                                          thickness=5.0, thickness_units="screen", visible=False)

    def draw(self, v: FrameView) -> None:
        """The markers, skeleton, COM and plate forces at ``v``'s frame (nothing without markers)."""
        if v.markers is None:
            return
        # A missing marker is left out rather than drawn at the origin.
        ok = np.all(np.isfinite(v.markers), axis=1)
        groups = (np.array([g if g in GROUP_COLOURS else "" for g in v.marker_groups])
                  if len(v.marker_groups) == len(v.markers) else np.full(len(v.markers), ""))
        for g, cloud in self.markers.items():
            here = ok & (groups == g)
            pts = np.asarray(v.markers[here], np.float32)
            # A redraw of the same frame (a weight change) sends nothing for the human.
            if len(pts) and not np.array_equal(pts, self._marker_points.get(g)):
                cloud.points = pts
                self._marker_points[g] = pts
            cloud.visible = bool(len(pts))
        if v.skeleton is not None and len(v.skeleton):
            seg = v.skeleton[np.all(np.isfinite(v.skeleton), axis=(1, 2))]
            if len(seg):
                self.skeleton.points = seg.astype(np.float32)
                self.skeleton.visible = True
        if v.human_com is not None and np.all(np.isfinite(v.human_com)):
            self.human_com.position = tuple(v.human_com)
            self.human_com.visible = True
        if v.cops:
            cops = np.array([c for c, _ in v.cops])
            cops[:, 2] = 0.003
            arrows = np.array([[c, c + f * FORCE_SCALE_M_PER_N] for c, f in v.cops])
            self.cop.points = cops.astype(np.float32)
            self.forces.points = arrows.astype(np.float32)
            self.cop.visible = self.forces.visible = True
        else:
            self.cop.visible = self.forces.visible = False


class SceneView:
    """The 3D scene, built once and updated per frame."""

    def __init__(self, server: viser.ViserServer, urdf_path: Path, posture, desc) -> None:
        self.server = server
        self.scene = server.scene
        self.desc = desc
        self.layout = "side"
        # At 0.8 m the robot's arms reached into the human figure during the rise.
        self.gap_m = 1.0
        self._build_static(posture)
        self.robot_base = self.scene.add_frame("/robot/base", show_axes=False)
        self.robot = UrdfView(server, _model(urdf_path), root_node_name="/robot/base")
        self._joint_names = list(self.robot.get_actuated_joint_names())
        self._posture = posture
        self.sim_place = "beside"
        self.sim_root = self.scene.add_frame("/sim", show_axes=False, visible=False)
        self.ghost_base = self.scene.add_frame("/sim/base", show_axes=False)
        self.ghost: UrdfView | None = None
        self.sim_chair = self._add_chair("/sim/chair", posture)
        self.sim_label = self.scene.add_label("/sim/label", "MuJoCo",
                                              position=(0.0, 0.0, LABEL_HEIGHT_M))
        self.compare_roots: dict[str, viser.FrameHandle] = {}
        self.compare_bases: dict[str, viser.FrameHandle] = {}
        self.compare_robots: dict[str, UrdfView] = {}
        self.compare_labels: dict[str, viser.LabelHandle] = {}
        self.show_compare = True
        self._urdf_path = urdf_path
        self.human_root = self.scene.add_frame("/human", show_axes=False)
        self.human_label = self.scene.add_label("/human/label", "human",
                                                position=(0.0, 0.0, LABEL_HEIGHT_M))
        self.robot_label = self.scene.add_label("/labels/robot", "planned (IK)",
                                                position=(0.0, 0.0, LABEL_HEIGHT_M + LABEL_STAGGER_M))
        self._build_dynamic()
        self.set_layout("side", self.gap_m)

    # ------------------------------------------------------------------------------------------
    # Construction

    def _build_static(self, posture) -> None:
        s = self.scene
        s.set_up_direction("+z")
        s.add_grid("/floor", width=6.0, height=6.0, cell_size=0.1, section_size=0.5,
                   plane="xy", position=(0.0, 0.0, 0.0))
        # The chair as the IK and MuJoCo see it: a seat of the measured height, depth and width.
        self.chair = self._add_chair("/chair", posture)
        # Where the two layouts put the human, seen from the scene: a label on the floor.
        self.cam_target = (0.0, 0.0, 0.6)

    def _add_chair(self, prefix: str, posture) -> list:
        """A seat of the posture's height, depth and width, and four legs, under ``prefix``."""
        s = self.scene
        h, d, w = posture.seat_height_m, posture.seat_depth_m, posture.seat_width_m
        front = posture.seat_front_x_m
        # Opaque and flat-shaded, like the robot's links: one shader program for all of them (a
        # translucent seat was one more to compile before the first frame).
        parts = [s.add_box(f"{prefix}/seat", color=(161, 98, 7), dimensions=(d, w, 0.04),
                           position=(front - d / 2, 0.0, h - 0.02))]
        for i, (dx, dy) in enumerate(((0.02, 1), (0.02, -1), (d - 0.02, 1), (d - 0.02, -1))):
            parts.append(s.add_box(f"{prefix}/leg{i}", color=(120, 72, 6), dimensions=(0.03, 0.03, h - 0.04),
                                   position=(front - dx, dy * (w / 2 - 0.02), (h - 0.04) / 2)))
        return parts

    def _build_dynamic(self) -> None:
        s = self.scene
        self.human = HumanFigure(s)
        self.virtual = s.add_point_cloud("/ik/virtual", np.zeros((1, 3)), VIRTUAL_COLOUR,
                                         point_size=0.025, point_shape="circle", visible=False)
        self.targets = s.add_point_cloud("/ik/targets", np.zeros((1, 3)), TARGET_COLOUR,
                                         point_size=0.025, point_shape="diamond", visible=False)
        self.residuals = s.add_line_segments("/ik/residuals", np.zeros((1, 2, 3)), RESIDUAL_COLOUR,
                                             thickness=2.0, thickness_units="screen", visible=False)
        self.com_planned = s.add_icosphere("/ik/com_planned", radius=0.035, color=PLANNED_COM,
                                           visible=False, flat_shading=True)
        self.com_planned_floor = s.add_point_cloud("/ik/com_planned_floor", np.zeros((1, 3)),
                                                   PLANNED_COM, point_size=0.03, point_shape="circle",
                                                   visible=False)
        self.support = s.add_line_segments("/stability/support", np.zeros((1, 2, 3)), SUPPORT_COLOUR,
                                           thickness=3.0, thickness_units="screen", visible=False)
        self.zmp = s.add_icosphere("/stability/zmp", radius=0.02, color=ZMP_INSIDE, visible=False,
                                   flat_shading=True)
        self.zmp_path = s.add_line_segments("/stability/zmp_path", np.zeros((1, 2, 3)), (100, 116, 139),
                                            thickness=2.0, thickness_units="screen", visible=False)

    # ------------------------------------------------------------------------------------------
    # Layout and the robot model

    def set_layout(self, layout: str, gap_m: float) -> None:
        """'side': the human stands ``gap_m`` to the robot's left; 'overlay': on top of it."""
        self.layout, self.gap_m = layout, float(gap_m)
        self.human_root.position = (0.0, self.gap_m, 0.0) if layout == "side" else (0.0, 0.0, 0.0)
        # Overlaid, the human label would sit on the robot's: lift it above.
        self.human_label.position = (0.0, 0.0, LABEL_HEIGHT_M + (0.0 if layout == "side" else 0.12))
        self._place_sim()

    def set_sim_place(self, place: str) -> None:
        """Where the simulated robot stands: beside the plan (on its own chair), on it, or hidden."""
        if place not in SIM_PLACES:
            raise ValueError(place)
        self.sim_place = place
        self._place_sim()

    def _place_sim(self) -> None:
        beside = self.sim_place == "beside"
        self.sim_root.position = (0.0, -self.gap_m, 0.0) if beside else (0.0, 0.0, 0.0)
        for part in self.sim_chair:
            part.visible = beside
        self.sim_label.position = (0.0, 0.0, LABEL_HEIGHT_M + (0.0 if beside else -0.12))
        for k, (name, root) in enumerate(self.compare_roots.items()):
            root.position = (0.0, -(k + 1) * self.gap_m, 0.0)
            self.compare_labels[name].position = (0.0, 0.0, LABEL_HEIGHT_M + (k % 2) * LABEL_STAGGER_M)

    def set_robot_urdf(self, urdf_path: Path) -> None:
        """Swap the drawn model (e.g. the identified URDF after an identification run)."""
        if urdf_path == self._urdf_path:
            return
        self.robot.remove()
        self.robot = UrdfView(self.server, _model(urdf_path), root_node_name="/robot/base")
        self._joint_names = list(self.robot.get_actuated_joint_names())
        self._urdf_path = urdf_path

    def set_robot(self, urdf_path: Path, posture, desc) -> None:
        """Draw another robot: its model on the plan, the simulation and the compare view, and the
        chairs at its seat height. Safe to call with the robot already drawn."""
        with self.server.atomic():
            self.set_robot_urdf(urdf_path)
            if self.ghost is not None:
                self.ghost.remove()
                self.ghost = None  # rebuilt from the new URDF when a simulation is shown
            self.set_compare({})
            self.set_chair(posture)
        self.desc = desc

    def set_chair(self, posture) -> None:
        """Redraw both chairs for ``posture`` (the robot's seat height, depth and width)."""
        for part in self.chair + self.sim_chair:
            part.remove()
        self.chair = self._add_chair("/chair", posture)
        self.sim_chair = self._add_chair("/sim/chair", posture)
        self._posture = posture
        self._place_sim()

    def _cfg(self, joints: dict[str, float]) -> np.ndarray:
        # UrdfView wants its own joint order; everything else names joints, so map by name.
        return np.array([float(joints.get(n, 0.0)) for n in self._joint_names])

    # ------------------------------------------------------------------------------------------
    # Per-frame drawing

    def draw(self, view: FrameView) -> None:
        with self.server.atomic():
            self.human.draw(view)
            self._draw_robot(view)
            self._draw_ik(view)
            self._draw_ghost(view)
            self._draw_compare(view)

    def _draw_robot(self, v: FrameView) -> None:
        if v.base_pos is None:
            return
        self.robot_base.position = tuple(np.asarray(v.base_pos, float))
        self.robot_base.wxyz = tuple(np.asarray(v.base_quat_wxyz, float))
        self.robot.update_cfg(self._cfg(v.joints_rad))

    def _draw_ik(self, v: FrameView) -> None:
        if v.virtual_markers is not None and v.marker_targets is not None and len(v.virtual_markers):
            ok = np.all(np.isfinite(v.virtual_markers), axis=1) & np.all(np.isfinite(v.marker_targets), axis=1)
            virtual, targets = v.virtual_markers[ok], v.marker_targets[ok]
            if len(virtual):
                self.virtual.points = virtual.astype(np.float32)
                self.targets.points = targets.astype(np.float32)
                self.residuals.points = np.stack([virtual, targets], axis=1).astype(np.float32)
                self.virtual.visible = self.targets.visible = self.residuals.visible = True
        if v.com_planned is not None and np.all(np.isfinite(v.com_planned)):
            self.com_planned.position = tuple(v.com_planned)
            self.com_planned_floor.points = np.array([[v.com_planned[0], v.com_planned[1], 0.003]],
                                                     np.float32)
            self.com_planned.visible = self.com_planned_floor.visible = True
        if v.zmp is not None and np.all(np.isfinite(v.zmp)):
            self.zmp.position = (float(v.zmp[0]), float(v.zmp[1]), 0.004)
            self.zmp.visible = True
        else:
            self.zmp.visible = False

    def draw_stability(self, support_polygon: np.ndarray | None, zmp_path: np.ndarray | None,
                       inside: bool | None = None) -> None:
        """The support polygon (K,2) and the planned ZMP path (T,3) on the floor."""
        if support_polygon is not None and len(support_polygon) >= 3:
            poly = np.column_stack([support_polygon, np.full(len(support_polygon), 0.002)])
            self.support.points = np.stack([poly, np.roll(poly, -1, axis=0)], axis=1).astype(np.float32)
            self.support.visible = True
        else:
            self.support.visible = False
        if zmp_path is not None and len(zmp_path) > 1:
            p = np.asarray(zmp_path, float)
            p = p[np.all(np.isfinite(p), axis=1)]
            if len(p) > 1:
                p[:, 2] = 0.003
                self.zmp_path.points = np.stack([p[:-1], p[1:]], axis=1).astype(np.float32)
                self.zmp_path.visible = True
        else:
            self.zmp_path.visible = False
        if inside is not None:
            self.zmp.color = ZMP_INSIDE if inside else ZMP_OUTSIDE

    def set_zmp_inside(self, inside: bool) -> None:
        self.zmp.color = ZMP_INSIDE if inside else ZMP_OUTSIDE

    def _draw_ghost(self, v: FrameView) -> None:
        comparing = self.show_compare and bool(v.compare)
        if v.ghost is None or self.sim_place == "hidden" or comparing:
            self.sim_root.visible = False
            return
        if self.ghost is None:
            # Built on first use: most sessions never simulate, and it doubles the mesh traffic.
            self.ghost = UrdfView(self.server, _model(self._urdf_path), root_node_name="/sim/base",
                                   mesh_color_override=SIM_ROBOT_RGB)
        pos, quat, joints = v.ghost
        self.ghost_base.position = tuple(np.asarray(pos, float))
        self.ghost_base.wxyz = tuple(np.asarray(quat, float))
        self.ghost.update_cfg(self._cfg(joints))
        self.sim_root.visible = True

    def set_sim_label(self, text: str) -> None:
        self.sim_label.text = text

    def set_compare(self, labels: dict[str, str]) -> None:
        """The compare view's robots (one per arm, labelled with its outcome); {} removes them."""
        for name in list(self.compare_roots):
            if name not in labels:
                self.compare_roots.pop(name).remove()
                self.compare_bases.pop(name, None)
                self.compare_robots.pop(name, None)
                self.compare_labels.pop(name, None)
        for name, text in labels.items():
            if name not in self.compare_roots:
                root = self.scene.add_frame(f"/compare/{name}", show_axes=False, visible=False)
                self.compare_roots[name] = root
                self._add_chair(f"/compare/{name}/chair", self._posture)
                self.compare_bases[name] = self.scene.add_frame(f"/compare/{name}/base", show_axes=False)
                self.compare_robots[name] = UrdfView(self.server, _model(self._urdf_path),
                                                      root_node_name=f"/compare/{name}/base",
                                                      mesh_color_override=ARM_RGB.get(name, SIM_ROBOT_RGB))
                self.compare_labels[name] = self.scene.add_label(f"/compare/{name}/label", text,
                                                                 position=(0.0, 0.0, LABEL_HEIGHT_M))
            self.compare_labels[name].text = text
        self._place_sim()

    def set_show_compare(self, show: bool) -> None:
        self.show_compare = bool(show)

    def _draw_compare(self, v: FrameView) -> None:
        for name, root in self.compare_roots.items():
            pose = v.compare.get(name)
            if pose is None or not self.show_compare:
                root.visible = False
                continue
            pos, quat, joints = pose
            base = self.compare_bases[name]
            base.position = tuple(np.asarray(pos, float))
            base.wxyz = tuple(np.asarray(quat, float))
            self.compare_robots[name].update_cfg(self._cfg(joints))
            root.visible = True

    def hide_ik(self) -> None:
        for h in (self.virtual, self.targets, self.residuals, self.com_planned, self.com_planned_floor,
                  self.zmp, self.zmp_path, self.support):
            h.visible = False


@lru_cache(maxsize=8)
def _model(urdf_path: Path) -> UrdfModel:
    # The plan, the simulation and the compare robots draw one file: read its meshes once.
    return read_urdf(urdf_path)
