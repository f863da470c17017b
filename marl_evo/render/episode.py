"""Episode pictures: record states of one environment as plain data, then draw or replay them.

The recorder copies what it needs from the simulation after every step (agents, headings, the robot's
lidar, goal and trail, and a navigator's waypoint and global plan where the caller passes them), so frames can be drawn later, an animation written, or a run replayed without
the simulation. matplotlib is imported only when something is drawn.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from marl_evo.render.maps import draw_map
from marl_evo.world.state import ROBOT


@dataclass(frozen=True)
class FrameData:
    """One recorded moment of one environment."""

    step: int
    pos: np.ndarray  # [N, 2]
    heading: np.ndarray  # [N]
    radius: np.ndarray  # [N]
    present: np.ndarray  # [N]
    goal: np.ndarray  # [2] the robot's goal
    lidar: np.ndarray  # [B] the robot's ranges
    lidar_range: float
    waypoint: np.ndarray | None = None  # [2] the navigator's waypoint for the robot, where it has one
    plan: np.ndarray | None = None  # [P, 2] the robot's global plan, where it has one


class EpisodeRecorder:
    """Records environment ``env`` of a `CrowdSimulation` and draws its frames."""

    def __init__(self, sim, env: int = 0, size: int = 480) -> None:
        self.sim = sim
        self.env = env
        self.size = size
        self.map = sim.scenarios[env].map
        self.frames: list[FrameData] = []
        self._figure = None
        self._window = None
        self.record()

    def record(self, waypoint: np.ndarray | None = None, plan: np.ndarray | None = None) -> None:
        """Copy the environment's state now (with the navigator's ``waypoint`` and global ``plan`` of the
        robot, where it has them, to be drawn too)."""
        s = self.sim.state
        e = self.env
        mask = np.zeros(s.present.shape, bool)
        mask[e, ROBOT] = True
        lidar = self.sim.observe(mask, "full")[0, : self.sim.lidar_beams]
        self.frames.append(
            FrameData(
                step=int(s.step_count[e]),
                pos=s.pos[e].copy(),
                heading=s.heading[e].copy(),
                radius=s.radius[e].copy(),
                present=s.present[e].copy(),
                goal=s.goal[e, ROBOT].copy(),
                lidar=lidar.astype(np.float64),
                lidar_range=self.sim.lidar_range,
                waypoint=None if waypoint is None else np.array(waypoint, dtype=np.float64),
                plan=None if plan is None else np.array(plan, dtype=np.float64),
            )
        )

    def frame(self, index: int = -1) -> np.ndarray:
        """The recorded frame ``index`` as an RGB image, uint8 [H, W, 3]."""
        return draw_frame(self.map, self.frames[: len(self.frames) + index + 1 if index < 0 else index + 1], self.size)

    def show(self, frame: np.ndarray) -> None:
        """Show a frame in a window (render_mode "human"); a no-op where there is no display."""
        import matplotlib

        if matplotlib.get_backend().lower() == "agg":
            return
        import matplotlib.pyplot as plt

        if self._window is None:
            self._window = plt.imshow(frame)
            plt.axis("off")
        else:
            self._window.set_data(frame)
        plt.pause(0.001)

    def save_gif(self, path: str | Path, fps: int = 5, every: int = 1) -> Path:
        """The recorded frames as an animated GIF: every ``every``-th one and the last (long runs)."""
        from PIL import Image

        keep = list(range(0, len(self.frames), max(1, int(every))))
        if keep[-1] != len(self.frames) - 1:
            keep.append(len(self.frames) - 1)
        images = [Image.fromarray(draw_frame(self.map, self.frames[: k + 1], self.size)) for k in keep]
        path = Path(path)
        images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
        return path

    def close(self) -> None:
        self._window = None


def draw_frame(world_map, history: list[FrameData], size: int = 480) -> np.ndarray:
    """Draw the last frame of ``history`` (earlier ones give the robot's trail) as uint8 [H, W, 3]."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    f = history[-1]
    fig = Figure(figsize=(size / 100, size / 100), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    draw_map(ax, world_map)
    robot = f.pos[ROBOT]
    angles = f.heading[ROBOT] + 2 * np.pi * np.arange(len(f.lidar)) / max(len(f.lidar), 1)
    hits = robot + f.lidar[:, None] * np.stack([np.cos(angles), np.sin(angles)], 1)
    ax.scatter(hits[:, 0], hits[:, 1], s=1.5, c="tab:red", alpha=0.6, linewidths=0, zorder=4)
    if f.plan is not None:
        ax.plot(f.plan[:, 0], f.plan[:, 1], "--", color="tab:green", lw=1.0, alpha=0.8, zorder=4)
    draw_waypoints(ax, [h.waypoint for h in history if h.waypoint is not None])
    if f.waypoint is not None:
        ax.plot(*f.waypoint, marker="x", ms=8, mew=2, color="tab:orange", zorder=8)
    trail = np.array([h.pos[ROBOT] for h in history])
    ax.plot(trail[:, 0], trail[:, 1], "-", color="tab:blue", lw=1.2, alpha=0.7, zorder=5)
    ax.plot(*f.goal, marker="*", ms=14, color="gold", mec="black", zorder=5)
    for i in np.flatnonzero(f.present):
        color = "tab:blue" if i == ROBOT else "tab:orange"
        ax.add_patch(Circle(f.pos[i], f.radius[i], fc=color, ec="black", lw=0.6, alpha=0.9, zorder=6))
        tip = f.pos[i] + f.radius[i] * np.array([np.cos(f.heading[i]), np.sin(f.heading[i])])
        ax.plot([f.pos[i, 0], tip[0]], [f.pos[i, 1], tip[1]], "k-", lw=0.8, zorder=7)
    ax.text(0.01, 0.99, f"t = {f.step}", transform=ax.transAxes, va="top", fontsize=8)
    ax.set_axis_off()
    canvas.draw()
    image = np.asarray(canvas.buffer_rgba())[..., :3]
    return np.ascontiguousarray(image)


def draw_waypoints(ax, waypoints) -> None:
    """The navigator's waypoints of a run [K, 2] as small orange dots (nothing when there are none); the
    episode frames and the suites' example-run figure both draw them so."""
    if len(waypoints) == 0:
        return
    wp = np.asarray(waypoints, dtype=np.float64).reshape(-1, 2)
    ax.plot(wp[:, 0], wp[:, 1], ".", color="tab:orange", ms=2, label="waypoints", zorder=4)
