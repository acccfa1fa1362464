"""Derives the reduced arm models of the PR2 and Baxter from example-robot-data's full
URDFs: ``python -m plugins.robots.reduce_urdf`` writes
``plugins/robots/models/pr2_right_arm.urdf`` and ``baxter_right_arm.urdf``. The output is
deterministic (fixed float formatting, canonical principal axes); a test checks that
regenerating gives the committed files byte for byte.

What the reduction does
    * keeps the links on the path from a chosen root to the tool frame (plus named side
      branches such as fingers), with the package's joint origins, axes and limits and
      the package's link masses and centres of mass;
    * turns the other movable joints on that path into fixed joints at a stated value
      (the PR2's torso lift), so the root is the fixed base frame B;
    * replaces every mesh by a box: the axis-aligned bounding box of the mesh's
      vertices in the geometry frame (STL read here; Drake rejects STL). Primitive
      shapes of the package are kept;
    * keeps each inertia tensor where it is plausible and writes it in its principal
      axes (``rpy`` of the inertial frame: pybullet ignores off-diagonal terms, so all
      engines then read the same tensor). Plausible: the principal moments satisfy the
      triangle inequality and lie in [m (d/100)^2, m d^2], d the diagonal of the link's
      bounding box (or 5 cm for a link without geometry): no body fitting inside its box
      can have a larger moment, and a smaller one marks a placeholder. Otherwise the
      inertia of a uniform box of that size with the package's mass replaces it;
    * links welded to the root keep the package's inertia (it has no effect there);
    * drops joint ``dynamics`` (damping, friction): the simulation's controllers own the
      damping, and engines would otherwise apply it differently;
    * adds the sensor, tool and pad frames described in ``PR2`` and ``BAXTER`` below.

Frames added (all fixed joints)
    PR2: ``r_ft_joint`` (the F/T sensor, palm -> ``r_hook``) at the package's tool
    frame (0.18 m along the palm's x), rotated so z points along the palm's x (the
    approach axis) and x along the palm's -z; ``r_hook`` is an instrumented hook (box
    shank along z, box tip bent along x); ``r_hook_tcp`` (the ``ee``) sits on the shank
    axis at the inner face of the tip, axes of the sensor.
    Baxter: the package's ``right_gripper_base_joint`` (hand -> gripper base) is the
    F/T sensor joint; ``right_grasp_point`` (the ``ee``) lies between the finger pads,
    gripper-base axes; each finger tip's cylinder becomes a box carried by a pad link
    (``r_gripper_l_pad``/``r_gripper_r_pad``) whose frame is the tactile pad frame:
    origin at the centre of the inner face, z the inward normal (towards the other
    finger), y along the finger towards its tip.
"""
from __future__ import annotations

import math
import os
import struct
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np

from framework.geometry import rpy_matrix
from plugins.robots.urdf_writer import MODELS_DIR, fmt, fmt_vec, principal_axes, rpy_of


def package_share() -> str:
    """Folder ``share/example-robot-data`` of the installed example-robot-data wheel."""
    from importlib import metadata

    return str(metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share/example-robot-data"))


def source_urdf(robot: str) -> str:
    """Path of the package's full URDF: ``robot`` is "pr2" or "baxter"."""
    return os.path.join(package_share(), "robots", f"{robot}_description", "urdf", f"{robot}.urdf")


# ---------------------------------------------------------------------------------------
# rigid-body helpers
# ---------------------------------------------------------------------------------------
def _floats(text: str | None, n: int = 3) -> tuple[float, ...]:
    return tuple(float(x) for x in text.split()) if text else (0.0,) * n


def _origin(el) -> tuple[np.ndarray, np.ndarray]:
    """(xyz, R) of an element's <origin> (identity when absent)."""
    o = el.find("origin") if el is not None else None
    if o is None:
        return np.zeros(3), np.eye(3)
    return np.array(_floats(o.get("xyz"))), rpy_matrix(_floats(o.get("rpy")))


# ---------------------------------------------------------------------------------------
# geometry
# ---------------------------------------------------------------------------------------
@dataclass
class Shape:
    """A primitive in its link's frame: ``kind`` box (size: full lengths), cylinder
    (size: radius, length; axis z) or sphere (size: radius)."""

    kind: str
    size: tuple[float, ...]
    xyz: np.ndarray = field(default_factory=lambda: np.zeros(3))
    R: np.ndarray = field(default_factory=lambda: np.eye(3))

    def corners(self) -> np.ndarray:
        if self.kind == "box":
            h = np.asarray(self.size) / 2
        elif self.kind == "cylinder":
            h = np.array([self.size[0], self.size[0], self.size[1] / 2])
        else:
            h = np.full(3, self.size[0])
        c = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
        return c @ self.R.T + self.xyz

    def xml(self, tag: str, indent: str = "    ") -> str:
        if self.kind == "box":
            g = f'<box size="{fmt_vec(self.size)}"/>'
        elif self.kind == "cylinder":
            g = f'<cylinder radius="{fmt(self.size[0])}" length="{fmt(self.size[1])}"/>'
        else:
            g = f'<sphere radius="{fmt(self.size[0])}"/>'
        return (f'{indent}<{tag}>\n{indent}  <origin xyz="{fmt_vec(self.xyz)}" rpy="{fmt_vec(rpy_of(self.R))}"/>\n'
                f"{indent}  <geometry>{g}</geometry>\n{indent}</{tag}>\n")


def stl_vertices(path: str) -> np.ndarray:
    """(n, 3) vertices of a binary or ASCII STL file."""
    with open(path, "rb") as f:
        data = f.read()
    if len(data) >= 84:
        n = struct.unpack_from("<I", data, 80)[0]
        if len(data) == 84 + 50 * n:
            rec = np.frombuffer(data, dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]),
                                count=n, offset=84)
            return rec["v"].reshape(-1, 3).astype(float)
    pts = [line.split()[1:4] for line in data.decode("ascii", "replace").splitlines() if line.strip().startswith("vertex")]
    return np.array(pts, dtype=float)


def _resolve(uri: str) -> str:
    prefix = "package://example-robot-data/"
    if uri.startswith(prefix):
        return os.path.join(package_share(), uri[len(prefix):])
    return uri


def _shapes(link_el, tag: str) -> list[Shape]:
    """The link's <collision> (or <visual>) geometry as primitives; a mesh becomes the
    bounding box of its vertices."""
    out = []
    for el in link_el.findall(tag):
        xyz, R = _origin(el)
        g = el.find("geometry")
        if g is None or len(g) == 0:
            continue
        g = g[0]
        if g.tag == "box":
            out.append(Shape("box", _floats(g.get("size")), xyz, R))
        elif g.tag == "cylinder":
            out.append(Shape("cylinder", (float(g.get("radius")), float(g.get("length"))), xyz, R))
        elif g.tag == "sphere":
            out.append(Shape("sphere", (float(g.get("radius")),), xyz, R))
        elif g.tag == "mesh":
            path = _resolve(g.get("filename"))
            if not path.lower().endswith(".stl"):
                continue  # only the PR2's meshes need reading; Baxter's DAE links are dropped
            v = stl_vertices(path) * np.array(_floats(g.get("scale"), 3) if g.get("scale") else (1.0, 1.0, 1.0))
            lo, hi = v.min(axis=0), v.max(axis=0)
            out.append(Shape("box", tuple(np.round(hi - lo, 6)), xyz + R @ np.round((lo + hi) / 2, 6), R))
    return out


# ---------------------------------------------------------------------------------------
# model records
# ---------------------------------------------------------------------------------------
@dataclass
class Inertial:
    mass: float
    com: np.ndarray
    inertia: np.ndarray  # (3, 3) about the COM, link axes


@dataclass
class Link:
    name: str
    inertial: Inertial | None
    collision: list[Shape]
    visual: list[Shape]
    note: str = ""


@dataclass
class Joint:
    name: str
    kind: str
    parent: str
    child: str
    xyz: np.ndarray
    R: np.ndarray
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    limit: dict | None = None
    note: str = ""


def box_inertia(mass: float, size) -> np.ndarray:
    a, b, c = size
    return mass / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])


def bounding_size(shapes: list[Shape]) -> np.ndarray | None:
    if not shapes:
        return None
    pts = np.vstack([s.corners() for s in shapes])
    return pts.max(axis=0) - pts.min(axis=0)


#: edge of the cube assumed for a link without any geometry, m
DEFAULT_SIZE = 0.05


def plausible_inertia(mass: float, inertia: np.ndarray, size: np.ndarray) -> tuple[np.ndarray, str]:
    """The inertia to write and why it changed ('' when kept). See the module docstring."""
    w = np.linalg.eigvalsh(inertia)
    d2 = float(size @ size)
    ok = (w.min() >= mass * d2 * 1e-4 and w.max() <= mass * d2
          and w[2] <= w[0] + w[1] + 1e-12 * max(w[2], 1e-30))
    if ok:
        return inertia, ""
    return (box_inertia(mass, size),
            f"package inertia (principal moments {fmt_vec(w)} kg m^2) implausible for {fmt(mass)} kg "
            f"in a {fmt_vec(np.round(size, 4))} m box; replaced by that uniform box's")


class Model:
    """A URDF read into Link and Joint records, reduced and written back."""

    def __init__(self, path: str):
        root = ET.parse(path).getroot()
        self.links: dict[str, Link] = {}
        self.joints: dict[str, Joint] = {}  # by child link
        self._elements = {el.get("name"): el for el in root.findall("link")}
        for el in root.findall("link"):
            i = el.find("inertial")
            inertial = None
            if i is not None and i.find("mass") is not None:
                xyz, R = _origin(i)
                t = i.find("inertia")
                I = np.array([[float(t.get("ixx", 0)), float(t.get("ixy", 0)), float(t.get("ixz", 0))],
                              [float(t.get("ixy", 0)), float(t.get("iyy", 0)), float(t.get("iyz", 0))],
                              [float(t.get("ixz", 0)), float(t.get("iyz", 0)), float(t.get("izz", 0))]])
                inertial = Inertial(float(i.find("mass").get("value")), xyz, R @ I @ R.T)
            self.links[el.get("name")] = Link(el.get("name"), inertial, _shapes(el, "collision"), _shapes(el, "visual"))
        for el in root.findall("joint"):
            xyz, R = _origin(el)
            a = el.find("axis")
            lim = el.find("limit")
            j = Joint(el.get("name"), el.get("type"), el.find("parent").get("link"), el.find("child").get("link"),
                      xyz, R, _floats(a.get("xyz")) if a is not None else (1.0, 0.0, 0.0),
                      dict(lim.attrib) if lim is not None else None)
            self.joints[j.child] = j

    def path(self, root: str, tip: str) -> list[str]:
        """Link names from root to tip (inclusive)."""
        out = [tip]
        while out[-1] != root:
            if out[-1] not in self.joints:
                raise KeyError(f"{tip!r} is not below {root!r}")
            out.append(self.joints[out[-1]].parent)
        return out[::-1]

    def reduce(self, root: str, tips: list[str], fixed_at: dict[str, float]) -> "Model":
        """Keep the links from ``root`` to each of ``tips``; the joints in ``fixed_at``
        become fixed at that value (m or rad)."""
        keep: list[str] = []
        for tip in tips:
            for name in self.path(root, tip):
                if name not in keep:
                    keep.append(name)
        out = object.__new__(Model)
        out.links = {n: self.links[n] for n in keep}
        out.joints = {}
        for n in keep[1:]:
            j = self.joints[n]
            if j.name in fixed_at:
                v = fixed_at[j.name]
                ax = np.asarray(j.axis, float)
                if j.kind == "prismatic":
                    j = Joint(j.name, "fixed", j.parent, j.child, j.xyz + j.R @ ax * v, j.R,
                              note=f"prismatic in the package, fixed here at {fmt(v)} m")
                else:
                    c, s = math.cos(v), math.sin(v)
                    K = np.array([[0, -ax[2], ax[1]], [ax[2], 0, -ax[0]], [-ax[1], ax[0], 0]])
                    Rj = np.eye(3) + s * K + (1 - c) * K @ K
                    j = Joint(j.name, "fixed", j.parent, j.child, j.xyz, j.R @ Rj,
                              note=f"{j.kind} in the package, fixed here at {fmt(v)} rad")
            out.joints[n] = j
        out._elements = self._elements
        return out

    def add(self, link: Link, joint: Joint) -> None:
        self.links[link.name] = link
        self.joints[link.name] = joint

    # -- output ---------------------------------------------------------------------------
    def write(self, name: str, header: str) -> str:
        lines = ['<?xml version="1.0"?>', "<!--", header.rstrip(), "-->", f'<robot name="{name}">']
        welded = self.welded_to_root()
        for link in self.links.values():
            lines.append(self._link_xml(link, check=link.name not in welded).rstrip("\n"))
            if link.name in self.joints:
                lines.append(self._joint_xml(self.joints[link.name]).rstrip("\n"))
        lines.append("</robot>")
        return "\n".join(lines) + "\n"

    def welded_to_root(self) -> set[str]:
        """Links joined to the root by fixed joints only: they never move, so their
        inertia has no effect and is written as the package gives it."""
        root = next(iter(self.links))
        out = {root}
        for name in self.links:
            j = self.joints.get(name)
            if j is not None and j.kind == "fixed" and j.parent in out:
                out.add(name)
        return out

    def _link_xml(self, link: Link, check: bool = True) -> str:
        s = f'  <link name="{link.name}">\n'
        if link.note:
            s += f"    <!-- {link.note} -->\n"
        if link.inertial is not None:
            i = link.inertial
            size = bounding_size(link.collision or link.visual)
            I, why = (plausible_inertia(i.mass, i.inertia, size if size is not None else np.full(3, DEFAULT_SIZE))
                      if check else (i.inertia, ""))
            w, R = principal_axes(I)
            if why:
                s += f"    <!-- {why} -->\n"
            s += (f'    <inertial>\n      <origin xyz="{fmt_vec(i.com)}" rpy="{fmt_vec(rpy_of(R))}"/>\n'
                  f'      <mass value="{fmt(i.mass)}"/>\n'
                  f'      <inertia ixx="{fmt(w[0])}" ixy="0" ixz="0" iyy="{fmt(w[1])}" iyz="0" izz="{fmt(w[2])}"/>\n'
                  "    </inertial>\n")
        else:  # a frame; pybullet would give a link without <inertial> 1 kg
            s += ('    <inertial>\n      <origin xyz="0 0 0" rpy="0 0 0"/>\n      <mass value="0"/>\n'
                  '      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>\n    </inertial>\n')
        for sh in link.visual:
            s += sh.xml("visual")
        for sh in link.collision:
            s += sh.xml("collision")
        return s + "  </link>\n"

    @staticmethod
    def _joint_xml(j: Joint) -> str:
        s = f'  <joint name="{j.name}" type="{j.kind}">\n'
        if j.note:
            s += f"    <!-- {j.note} -->\n"
        s += (f'    <parent link="{j.parent}"/>\n    <child link="{j.child}"/>\n'
              f'    <origin xyz="{fmt_vec(j.xyz)}" rpy="{fmt_vec(rpy_of(j.R))}"/>\n')
        if j.kind != "fixed":
            s += f'    <axis xyz="{fmt_vec(j.axis)}"/>\n'
            if j.limit:
                keys = [k for k in ("lower", "upper", "effort", "velocity") if k in j.limit]
                s += "    <limit " + " ".join(f'{k}="{fmt(float(j.limit[k]))}"' for k in keys) + "/>\n"
        return s + "  </joint>\n"


# ---------------------------------------------------------------------------------------
# PR2
# ---------------------------------------------------------------------------------------
PR2 = {
    "root": "base_footprint",
    #: torso lift height, m (package range 0..0.31): high enough to work on a table
    #: 0.7 m above the floor with the hook pointing down
    "torso_height": 0.2,
    "arm_joints": ("r_shoulder_pan_joint", "r_shoulder_lift_joint", "r_upper_arm_roll_joint", "r_elbow_flex_joint",
                   "r_forearm_roll_joint", "r_wrist_flex_joint", "r_wrist_roll_joint"),
    #: the gripper links stay (their mass loads the wrist), fixed closed at 0 rad
    "gripper_links": ("r_gripper_l_finger_tip_link", "r_gripper_r_finger_tip_link", "r_gripper_l_parallel_link",
                      "r_gripper_r_parallel_link", "r_gripper_motor_accelerometer_link"),
    "gripper_joints": ("r_gripper_l_finger_joint", "r_gripper_r_finger_joint", "r_gripper_l_finger_tip_joint",
                       "r_gripper_r_finger_tip_joint", "r_gripper_l_parallel_root_joint",
                       "r_gripper_r_parallel_root_joint"),
    "tool_frame": "r_gripper_tool_frame",
    #: hook (estimate: aluminium bar 15 mm square, shank 0.12 m, tip 0.05 m, with a
    #: ~50 g sensor, 0.16 kg in all), in the sensor frame S: shank along z from the
    #: sensor, tip along +x at the shank's far end
    "hook_section": 0.015,
    "hook_shank": 0.12,
    "hook_tip": 0.05,
    "hook_mass": 0.16,
}
#: sensor frame -> ee (hook TCP) along z_S, m: the inner face of the hook tip
PR2_TCP_OFFSET = PR2["hook_shank"] - PR2["hook_section"]


def pr2_model() -> Model:
    full = Model(source_urdf("pr2"))
    fixed = {"torso_lift_joint": PR2["torso_height"]}
    fixed.update({n: 0.0 for n in PR2["gripper_joints"]})
    m = full.reduce(PR2["root"], [PR2["tool_frame"], *PR2["gripper_links"]], fixed)
    palm = "r_gripper_palm_link"
    a, L, tip = PR2["hook_section"], PR2["hook_shank"], PR2["hook_tip"]
    shank = Shape("box", (a, a, L), np.array([0.0, 0.0, L / 2]))
    hook_tip = Shape("box", (tip, a, a), np.array([tip / 2 - a / 2, 0.0, L - a / 2]))
    size = bounding_size([shank, hook_tip])
    com = np.array([(tip / 2 - a / 2) * tip / (tip + L), 0.0, (L / 2 * L + (L - a / 2) * tip) / (tip + L)])
    hook = Link("r_hook", Inertial(PR2["hook_mass"], com, box_inertia(PR2["hook_mass"], size)), [shank, hook_tip],
                [shank, hook_tip], note="instrumented hook (estimate); its frame is the F/T sensor frame")
    # z_S along the palm's x (approach), x_S along the palm's -z
    m.add(hook, Joint("r_ft_joint", "fixed", palm, "r_hook", np.array([0.18, 0.0, 0.0]), rpy_matrix((0.0, math.pi / 2, 0.0)),
                      note="the wrist F/T sensor: the wrench this joint transmits is what it measures"))
    m.add(Link("r_hook_tcp", None, [], [], note="ee: on the shank axis at the inner face of the hook tip"),
          Joint("r_hook_tcp_joint", "fixed", "r_hook", "r_hook_tcp", np.array([0.0, 0.0, PR2_TCP_OFFSET]), np.eye(3)))
    return m


# ---------------------------------------------------------------------------------------
# Baxter
# ---------------------------------------------------------------------------------------
BAXTER = {
    "root": "base",
    "arm_joints": ("right_s0", "right_s1", "right_e0", "right_e1", "right_w0", "right_w1", "right_w2"),
    "tool_frame": "right_gripper",
    #: fixed side links that carry the package's arm collision cylinders
    "side_links": ("right_upper_elbow_visual", "right_upper_forearm_visual"),
    "finger_tips": ("r_gripper_l_finger_tip", "r_gripper_r_finger_tip"),
    #: tactile pad: 4 x 7 taxels (an estimate) spanning the whole inner face that an object
    #: touches, the package's finger tip cylinder (diameter 16 mm, length 37 mm) made flat:
    #: 4 x 5.29 mm taxels; (across, along the finger), m
    "pad_grid": (4, 7),
    "pad_size": (0.016, 0.037),
    "pad_mass": 0.001,  # kg, elastomer skin (estimate)
}
#: gripper base (sensor frame) -> ee between the pad centres along z, m: finger joint
#: 0.02 + tip joint 0.1127 - tip cylinder centre 0.015 (package)
BAXTER_TCP_OFFSET = 0.02 + 0.1127 - 0.015


def baxter_model() -> Model:
    full = Model(source_urdf("baxter"))
    m = full.reduce(BAXTER["root"], [BAXTER["tool_frame"], *BAXTER["side_links"], *BAXTER["finger_tips"]], {})
    m.links["torso"].collision = []  # DAE mesh; the welded torso never touches the scene
    m.links["torso"].visual = []
    # the right finger's package axis is +y with limits -0.0208..0: flip it so both
    # fingers open with positive joint values, as backends command them
    j = m.joints["r_gripper_r_finger"]
    j.axis = (0.0, -1.0, 0.0)
    j.limit = dict(j.limit, lower=str(-float(j.limit["upper"])), upper=str(-float(j.limit["lower"])))
    j.note = "axis flipped (package: +y, -0.020833..0) so that opening is positive"
    for side, sign, yaw in (("l", -1.0, 0.0), ("r", 1.0, math.pi)):
        tip = m.links[f"r_gripper_{side}_finger_tip"]
        cyl = tip.collision[0]  # radius 0.008, length 0.037, axis z, centre (0, -+0.0045, -0.015)
        r, length = cyl.size
        if not np.allclose((2 * r, length), BAXTER["pad_size"]):
            raise ValueError(f"baxter: the finger tip cylinder (radius {r}, length {length}) no longer matches the "
                             f"pad size {BAXTER['pad_size']} that the taxel grid spans")
        grid_x, length = BAXTER["pad_size"]
        face = cyl.xyz + np.array([0.0, sign * r, 0.0])
        tip.collision = []  # the pad carries the tip's contact surface
        tip.visual = [cyl]  # kept for display and for sizing the tip's inertia
        # pad frame: z along the inward normal (towards the other finger), y along +z of the tip
        R = rpy_matrix((math.pi / 2, 0.0, yaw))
        block = Shape("box", (grid_x, length, 2 * r), np.array([0.0, 0.0, -r]))
        pad = Link(f"r_gripper_{side}_pad", Inertial(BAXTER["pad_mass"], np.array([0.0, 0.0, -r]),
                                                      box_inertia(BAXTER["pad_mass"], (grid_x, length, 2 * r))),
                   [block], [block], note="tactile pad (4 x 7 taxels) replacing the round tip: the frame is the pad frame")
        m.add(pad, Joint(f"r_gripper_{side}_pad_joint", "fixed", tip.name, pad.name, face, R))
    m.add(Link("right_grasp_point", None, [], [], note="ee: between the pad centres, gripper-base axes"),
          Joint("right_grasp_point_joint", "fixed", "right_gripper_base_link", "right_grasp_point",
                np.array([0.0, 0.0, BAXTER_TCP_OFFSET]), np.eye(3)))
    return m


_HEADER = """Generated by plugins/robots/reduce_urdf.py from example-robot-data {version}
({src}); do not edit: run `python -m plugins.robots.reduce_urdf`.
{what}
Masses and centres of mass are the package's; inertias are written in principal axes
(comments name the ones replaced as implausible); meshes became bounding boxes."""


def build() -> dict[str, str]:
    """{file name: URDF text} of both reduced models."""
    from importlib import metadata

    version = metadata.version("example-robot-data")
    pr2 = pr2_model().write("pr2_right_arm", _HEADER.format(
        version=version, src="robots/pr2_description/urdf/pr2.urdf",
        what=(f"PR2 right arm from base_footprint (B) with the torso fixed at {fmt(PR2['torso_height'])} m, the "
              "gripper fixed closed, an instrumented hook on the F/T sensor joint r_ft_joint.")))
    baxter = baxter_model().write("baxter_right_arm", _HEADER.format(
        version=version, src="robots/baxter_description/urdf/baxter.urdf",
        what=("Baxter right arm from base (B, torso welded) with the electric parallel gripper (two prismatic "
              "fingers), the F/T sensor joint right_gripper_base_joint and 4 x 7 tactile pads on the fingers.")))
    return {"pr2_right_arm.urdf": pr2, "baxter_right_arm.urdf": baxter}


def main() -> None:
    os.makedirs(MODELS_DIR, exist_ok=True)
    for name, text in build().items():
        with open(os.path.join(MODELS_DIR, name), "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
        print(os.path.join(MODELS_DIR, name))


if __name__ == "__main__":
    main()
