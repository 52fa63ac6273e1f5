"""The 3D scene's nodes: world, desired path, chunked trail, quadrotor body and fault markers.

Every node is created once and its handle kept; per frame the handles are moved or re-shaped by
assignment (`handle.position = ...`, `handle.points = ...`). Only the view's thread calls into this
module (see view.py), inside one `server.atomic()` per frame.

Node names (the tree is the contract the tests read):
    /world/grid, /world/axes
    /run/reference                   the whole desired path
    /run/trail/<i>                   the flown path, in chunks of TRAIL_CHUNK segments
    /run/events/<i>, .../label       fault marker i (the i-th event of the run) and its label
    /run/lost, /run/lost/label       where a lost vehicle was lost, and why
    /quad                            the body frame (position p, attitude from q)
    /quad/arm_13, /quad/arm_24, /quad/hub
    /quad/rotor_<i>, .../label       rotor i (1..4) at its true position, coloured by its health
    /quad/thrust                     one arrow per rotor, its commanded thrust
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import viser

from quadftc.params import QuadrotorParams
from quadftc.types import FloatArray
from quadftc.viz.events import ActuatorState, label
from quadftc.viz.geometry import polyline_segments, rotor_colour, rotor_positions, rotor_spin_signs

TRAIL_CHUNK = 256  # segments per trail chunk: the live chunk is re-sent each frame, full ones never
TRAIL_COLOUR = (255, 120, 30)
REFERENCE_COLOUR = (70, 110, 200)
THRUST_COLOUR = (0, 150, 140)  # teal: apart from the rotor colours
THRUST_M_PER_N = 0.06  # arrow length per newton of commanded rotor thrust, before magnification
HUB_HEALTHY = (90, 90, 100)
HUB_WRENCH_FAULT = (240, 150, 30)

MARKER_COLOURS = {
    "rotor_loe": (220, 40, 40),
    "rotor_bias": (200, 60, 220),
    "wrench": (240, 150, 30),
    "gust": (30, 190, 220),
    "mass_rate": (120, 80, 200),
    "clear": (46, 184, 92),
}
MARKER_DEFAULT = (128, 128, 128)


class Trail:
    """A growing polyline sent in chunks: appending re-sends only the last, partial chunk."""

    def __init__(
        self, scene: viser.SceneApi, name: str, chunk: int = TRAIL_CHUNK, colour=TRAIL_COLOUR, thickness: float = 0.06
    ):
        self._scene, self._name, self._chunk = scene, name, int(chunk)
        self._colour, self._thickness = colour, thickness
        self._handles: list = []  # full chunks, then the live one
        self._live = np.empty((0, 3))  # points of the live chunk (first = last of the previous)
        self._live_open = False  # whether the last handle is the live chunk (still growing)
        self.n_points = 0

    def extend(self, points: FloatArray) -> None:
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        if len(points) == 0:
            return
        self.n_points += len(points)
        live = np.concatenate([self._live, points])
        while len(live) > self._chunk + 1:  # freeze a full chunk, carry its last point over
            self._send(live[: self._chunk + 1], frozen=True)
            live = live[self._chunk :]
        self._live = live
        if len(live) >= 2:
            self._send(live, frozen=False)

    def _send(self, pts: FloatArray, frozen: bool) -> None:
        segs = polyline_segments(pts)
        if self._live_open:  # re-shape the live chunk in place
            self._handles[-1].points = segs
        else:
            self._handles.append(
                self._scene.add_line_segments(
                    f"{self._name}/{len(self._handles)}", segs, self._colour, thickness=self._thickness
                )
            )
        self._live_open = not frozen

    @property
    def n_chunks(self) -> int:
        return len(self._handles)

    def clear(self) -> None:
        for h in self._handles:
            h.remove()
        self._handles, self._live, self._live_open, self.n_points = [], np.empty((0, 3)), False, 0


class QuadBody:
    """The quadrotor: a '+' of two arms, four rotor discs where M puts them, commanded-thrust arrows.

    The body is drawn `magnify` times its true size (true arm length l = 0.30 m is a few pixels
    in a 20 m scene); positions, attitude and the rotors' layout are exact.
    """

    def __init__(
        self, scene: viser.SceneApi, params: QuadrotorParams | None = None, magnify: float = 3.0, name: str = "/quad"
    ):
        params = params or QuadrotorParams()
        self._scene, self.name, self.params = scene, name, params
        self.rotor_body = rotor_positions(params.allocation)  # (4, 3) true body positions [m]
        self.spin = rotor_spin_signs(params.allocation)
        self.frame = scene.add_frame(name, show_axes=True, axes_length=0.5, axes_radius=0.02)
        self._children: list = []
        self.rotors: list = []
        self.rotor_labels: list = []
        self._health: ActuatorState | None = None
        self._cmd = np.zeros(4)
        self.magnify = float(magnify)
        self._build()

    def _build(self) -> None:
        for h in self._children:
            h.remove()
        s, l = self.magnify, self.params.l
        n = self.name
        arm_w = 0.03 * s
        self._children = [
            self._scene.add_box(f"{n}/arm_13", color=(60, 60, 70), dimensions=(2 * l * s, arm_w, arm_w)),
            self._scene.add_box(f"{n}/arm_24", color=(60, 60, 70), dimensions=(arm_w, 2 * l * s, arm_w)),
        ]
        self.hub = self._scene.add_box(f"{n}/hub", color=HUB_HEALTHY, dimensions=(0.12 * s, 0.12 * s, 0.06 * s))
        self._children.append(self.hub)
        self.rotors, self.rotor_labels = [], []
        for i in range(4):
            pos = self.rotor_body[i] * s + np.array([0.0, 0.0, 0.03 * s])
            disc = self._scene.add_cylinder(
                f"{n}/rotor_{i + 1}", radius=0.12 * s, height=0.02 * s, color=rotor_colour(1.0, 0.0), position=pos
            )
            lab = self._scene.add_label(
                f"{n}/rotor_{i + 1}/label",
                f"R{i + 1}",
                position=(0.0, 0.0, 0.05 * s),
                font_screen_scale=0.8,
                anchor="bottom-center",
            )
            self.rotors.append(disc)
            self.rotor_labels.append(lab)
            self._children += [disc, lab]
        self.thrust = self._scene.add_arrows(
            f"{n}/thrust",
            self._thrust_points(self._cmd),
            THRUST_COLOUR,
            shaft_radius=0.012 * s,
            head_radius=0.03 * s,
            head_length=0.06 * s,
        )
        self._children.append(self.thrust)
        if self._health is not None:
            health, self._health = self._health, None
            self.set_health(health)

    def set_magnify(self, magnify: float) -> None:
        if float(magnify) != self.magnify:
            self.magnify = float(magnify)
            self._build()

    def _thrust_points(self, cmd: FloatArray) -> npt.NDArray[np.float32]:  # viser sends float32 points
        s = self.magnify
        base = self.rotor_body * s + np.array([0.0, 0.0, 0.05 * s])
        tip = base + np.outer(np.maximum(np.nan_to_num(cmd), 1e-3), [0.0, 0.0, THRUST_M_PER_N * s])
        return np.stack([base, tip], axis=1).astype(np.float32)

    def set_pose(self, p: FloatArray, wxyz: FloatArray) -> None:
        self.frame.position = p
        self.frame.wxyz = wxyz

    def set_thrust(self, rotor_cmd: FloatArray) -> None:
        self._cmd = np.asarray(rotor_cmd, dtype=float)
        self.thrust.points = self._thrust_points(self._cmd)

    def set_health(self, health: ActuatorState) -> None:
        if self._health is not None and self._health.key() == health.key():
            return
        self._health = health
        for i in range(4):
            eff, bias = float(health.effectiveness[i]), float(health.bias[i])
            self.rotors[i].color = rotor_colour(eff, bias)
            text = f"R{i + 1}"
            if eff != 1.0:
                text += f" η={eff:.2f}"
            if bias != 0.0:
                text += f" b={bias:+.1f}N"
            self.rotor_labels[i].text = text
        self.hub.color = HUB_WRENCH_FAULT if health.wrench_faulted else HUB_HEALTHY


class Markers:
    """Fault markers: a sphere where the quadrotor was when the event took effect, and its label."""

    def __init__(self, scene: viser.SceneApi, name: str = "/run/events", radius: float = 0.3):
        self._scene, self._name, self._radius = scene, name, radius
        self.handles: dict[int, tuple] = {}  # event index -> (sphere, label)
        self._stack: dict[int, int] = {}  # step k -> markers already at that step

    def place(self, index: int, event: dict, position: FloatArray) -> None:
        if index in self.handles:
            return
        k = int(event.get("k", -1))
        j = self._stack.get(k, 0)
        self._stack[k] = j + 1
        colour = MARKER_COLOURS.get(str(event.get("kind")), MARKER_DEFAULT)
        sphere = self._scene.add_icosphere(
            f"{self._name}/{index}",
            radius=self._radius,
            color=colour,
            position=np.asarray(position, float),
            subdivisions=2,
        )
        lab = self._scene.add_label(
            f"{self._name}/{index}/label",
            label(event),
            position=(0.0, 0.0, self._radius + 0.9 * j),
            anchor="bottom-left",
            font_screen_scale=0.9,
        )
        self.handles[index] = (sphere, lab)

    def set_visible_until(self, events: list[dict], k: int) -> None:
        for i, (sphere, _lab) in self.handles.items():
            sphere.visible = events[i]["k"] <= k

    def clear(self) -> None:
        for sphere, lab in self.handles.values():
            lab.remove()
            sphere.remove()
        self.handles, self._stack = {}, {}


LOST_COLOUR = (220, 20, 20)
LOST_RADIUS_M = 1.5  # large: visible from the overview camera and around the vehicle when following it


class LostMark:
    """Where a lost run's vehicle was lost: a large red sphere and the reason as its label."""

    def __init__(self, scene: viser.SceneApi, name: str = "/run/lost"):
        self._scene, self._name = scene, name
        self._handles: tuple = ()

    @property
    def shown(self) -> bool:
        return bool(self._handles)

    def show(self, position: FloatArray, reason: str) -> None:
        self.hide()
        sphere = self._scene.add_icosphere(
            self._name, radius=LOST_RADIUS_M, color=LOST_COLOUR, opacity=0.45, position=np.asarray(position, float)
        )
        lab = self._scene.add_label(
            f"{self._name}/label", f"VEHICLE LOST: {reason}", position=(0.0, 0.0, LOST_RADIUS_M), font_screen_scale=1.4
        )
        self._handles = (sphere, lab)

    def hide(self) -> None:
        for h in reversed(self._handles):
            h.remove()
        self._handles = ()


def add_world(scene: viser.SceneApi, half_size: float = 20.0) -> None:
    """Ground grid (z = 0, 1 m cells, 5 m sections) and world axes at the origin (+Z up)."""
    scene.set_up_direction("+z")
    scene.add_grid(
        "/world/grid", width=2 * half_size, height=2 * half_size, plane="xy", cell_size=1.0, section_size=5.0
    )
    scene.add_frame("/world/axes", show_axes=True, axes_length=2.0, axes_radius=0.05)


def add_reference(scene: viser.SceneApi, path: FloatArray, name: str = "/run/reference"):
    """The whole desired path as one line (sent once per run)."""
    path = np.asarray(path, dtype=float).reshape(-1, 3)
    if len(path) < 2:
        path = np.concatenate([path, path]) if len(path) else np.zeros((2, 3))
    return scene.add_line_segments(name, polyline_segments(path), REFERENCE_COLOUR, thickness=0.04)
