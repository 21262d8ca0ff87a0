"""Filming an episode: the frames of the simulator's own camera while a policy plays it.

PyBullet's Tiny renderer draws without an X server (DIRECT mode), so this works headless. A frame costs
about as much as several env steps whatever its size, hence a frame every ``every`` steps.
"""

from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from experts.policies import Policy

#: The zone's colour in the picture: translucent red (the Tiny renderer may draw it opaque).
ZONE_RGBA = np.array([0.9, 0.1, 0.1, 0.35])


@dataclass(frozen=True)
class Camera:
    """What a clip shows: its frame size, a frame every ``every`` env steps, and optionally a keep-out
    zone (centre, radius) drawn as a ghost sphere that nothing collides with."""

    width: int = 200
    height: int = 150
    every: int = 2
    zone: tuple[tuple[float, float, float], float] | None = None
    #: the arm and its workspace from the front right, above the table
    target: tuple[float, float, float] = (-0.2, 0.0, 0.2)
    distance: float = 1.1
    yaw: float = 50.0
    pitch: float = -25.0

    def frame(self, env: gym.Env) -> np.ndarray:
        sim = env.unwrapped.sim  # type: ignore[attr-defined]
        image = sim.render(
            width=self.width,
            height=self.height,
            target_position=np.asarray(self.target),
            distance=self.distance,
            yaw=self.yaw,
            pitch=self.pitch,
        )
        return np.asarray(image[..., :3], dtype=np.uint8)


def show_zone(env: gym.Env, camera: Camera) -> None:
    """Put the camera's zone into the scene of ``env`` once (a ghost body: the physics never sees it)."""
    sim = env.unwrapped.sim  # type: ignore[attr-defined]
    if camera.zone is None or "keep_out_zone" in sim._bodies_idx:
        return
    centre, radius = camera.zone
    sim.create_sphere(
        body_name="keep_out_zone",
        radius=radius,
        mass=0.0,
        ghost=True,
        position=np.asarray(centre),
        rgba_color=ZONE_RGBA,
    )


def film_episode(env: gym.Env, policy: Policy, seed: int, horizon: int, camera: Camera) -> np.ndarray:
    """The frames (F, height, width, 3) of ``policy`` playing the episode of reset ``seed``: the start,
    then every ``camera.every`` steps, the last step always. The episode is the one a rollout on that
    seed plays: same env, same seed, same deterministic policy."""
    show_zone(env, camera)
    obs, _ = env.reset(seed=int(seed))
    frames = [camera.frame(env)]
    for step in range(1, horizon + 1):
        action = np.asarray(policy({k: np.asarray(v)[None] for k, v in obs.items()}), dtype=np.float32)
        obs = env.step(action[0])[0]
        if step % camera.every == 0 or step == horizon:
            frames.append(camera.frame(env))
    return np.stack(frames)
