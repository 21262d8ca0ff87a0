"""The report's rollout clips as animated GIFs: they play in any browser, embedded in the HTML or not.
The frames come from :mod:`irl.pipeline.clips`, imported only when there is something to film, so a
report without clips loads no simulator."""

import time
from pathlib import Path

import numpy as np

from common.files import atomic_path
from irl.config import Config
from irl.pipeline.freshness import Log
from irl.pipeline.rundir import RunPaths
from irl.pipeline.schemas import HistoryRecord

#: panda-gym's control step (s): 20 simulator steps of 2 ms.
ENV_DT = 0.04
#: Frames the last picture of an episode is held, so a viewer sees where it ended.
HOLD_FRAMES = 8


def write_gif(films: list[np.ndarray], path: Path, every: int) -> None:
    """One animated GIF of ``films`` in turn, each held on its last frame, looping, at the speed of the
    simulation (a frame every ``every`` env steps); written atomically."""
    import imageio.v3 as iio

    frames = np.concatenate([np.concatenate([f, np.repeat(f[-1:], HOLD_FRAMES, axis=0)]) for f in films])
    with atomic_path(path) as tmp:
        iio.imwrite(tmp, frames, extension=".gif", duration=round(1000 * ENV_DT * every), loop=0)


def write_clips(
    config: Config, paths: RunPaths, histories: dict[str, HistoryRecord], log: Log
) -> dict[str, str]:
    """The clips of every filmed policy into the report folder: file name -> title (none with videos = 0)."""
    count = config.report.videos
    if count == 0:
        return {}
    from irl.pipeline.clips import film_policies

    start = time.perf_counter()
    films, camera = film_policies(config, paths, histories)
    clips: dict[str, str] = {}
    for name, frames in films.items():
        file = f"clip_{name.replace('/', '_')}.gif"
        write_gif(frames, paths.report_dir / file, camera.every)
        clips[file] = (
            f"{name}: evaluation episodes 1-{count}" if count > 1 else f"{name}: evaluation episode 1"
        )
    log(f"report: {len(clips)} clips of {count} episode(s) in {time.perf_counter() - start:.1f} s")
    return clips
