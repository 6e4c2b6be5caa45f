"""Videos and GIFs of episodes: the top-down view (agent path blue, source path red,
shortest path green), one frame per decision, with a caption bar.

:func:`record_episodes` plays episodes of a condition's fixed set with an agent (a model
file or a baseline): the first ones, those of given ids, or the first that succeed (or
fail); and writes an ``.mp4`` (needs imageio-ffmpeg, the ``video`` extra) or a ``.gif``.
rl-zoo's ``record_video`` films a zoo-trained model too when ``sb3_davnav`` is imported
first (see ``zoo_configs/README.md``); this adds captions and the fixed episodes.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_davnav.common.errors import InputError
from sb3_davnav.common.files import atomic_path, check_writable
from sb3_davnav.common.validation import check_choice, check_number
from sb3_davnav.envs.kinds import Condition
from sb3_davnav.evaluation.evaluate import BASELINES, AgentSpec, ModelAgent, fixed_episodes, make_agent

__all__ = [
    "DEFAULT_EPISODES",
    "DEFAULT_FPS",
    "OUTCOMES",
    "SEARCH_EPISODES",
    "default_output",
    "ffmpeg_available",
    "record_episodes",
]

DEFAULT_FPS = 4.0  # frames (decisions) per second
DEFAULT_EPISODES = 3  # episodes per recording on the command line
OUTCOMES = ("any", "success", "failure")  # which episodes a recording keeps
SEARCH_EPISODES = 100  # episodes played at most to find those of an outcome
MAX_FPS = 100.0  # GIF frames last a whole number of 10 ms; more would only make longer frame lists


def _frame(env: Any) -> np.ndarray:
    """The env's rgb_array frame."""
    frame = env.render()
    assert isinstance(frame, np.ndarray)
    return frame


def _caption(frame: np.ndarray, text: str) -> np.ndarray:
    from PIL import Image, ImageDraw

    image = Image.fromarray(frame)
    bar = Image.new("RGB", (image.width, 18), (255, 255, 255))
    ImageDraw.Draw(bar).text((4, 3), text, fill=(0, 0, 0))
    out = Image.new("RGB", (image.width, image.height + 18), (255, 255, 255))
    out.paste(bar, (0, 0))
    out.paste(image, (0, 18))
    return np.asarray(out)


def _pad_frames(frames: list[np.ndarray], multiple: int) -> list[np.ndarray]:
    """Frames of one size (scenes differ in size), padded with white to a multiple of
    ``multiple`` pixels (video codecs want multiples of 16: :func:`~sb3_davnav.world.topdown.video_shape`)."""
    from sb3_davnav.world.topdown import video_shape

    h, w = video_shape((max(f.shape[0] for f in frames), max(f.shape[1] for f in frames)), multiple)
    out = []
    for f in frames:
        canvas = np.full((h, w, 3), 255, dtype=np.uint8)
        canvas[: f.shape[0], : f.shape[1]] = f
        out.append(canvas)
    return out


def ffmpeg_available() -> bool:
    """Whether imageio and imageio-ffmpeg are installed (an .mp4 needs them)."""
    try:
        import imageio  # noqa: F401
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return False
    return True


def default_output(agent: str) -> Path:
    """Where a recording of ``agent`` goes by default: beside the model file (``MODEL.mp4``),
    or ``random.mp4`` / ``oracle.mp4``; ``.gif`` without imageio-ffmpeg."""
    suffix = ".mp4" if ffmpeg_available() else ".gif"
    return Path(agent).with_suffix(suffix) if agent not in BASELINES else Path(agent + suffix)


def record_episodes(
    spec: AgentSpec,
    condition: Condition,
    num_episodes: int,
    output: str | os.PathLike,
    fps: float = DEFAULT_FPS,
    deterministic: bool = True,
    progress: bool = True,
    episode_ids: Sequence[int] | None = None,
    outcome: str = "any",
) -> tuple[Path, list[dict]]:
    """Write a video of the top-down view, one frame per decision (``.mp4``, which needs
    imageio-ffmpeg, or ``.gif``), of ``num_episodes`` episodes of ``condition``'s fixed set:
    the first ones, or those of ``episode_ids`` (ids in the fixed set, in that order); with
    ``outcome`` ``"success"`` or ``"failure"`` only episodes that end so are kept, playing on
    (at most :data:`SEARCH_EPISODES`) until there are ``num_episodes``. Returns the file and
    the recorded episodes' records (``skipped``: how many were played and left out)."""
    from sb3_davnav.common.progress import progress_bar

    output = Path(output)
    if output.suffix not in (".mp4", ".gif"):
        raise InputError(f"output must end in .mp4 or .gif, got {str(output)!r}")
    if output.suffix == ".mp4" and not ffmpeg_available():
        raise InputError("an .mp4 needs imageio and imageio-ffmpeg (pip install 'sb3-davnav[video]'); or write a .gif")
    check_number("fps", fps, 0.0, MAX_FPS, low_open=True)
    check_choice("outcome", outcome, OUTCOMES)
    check_writable(output, "output")  # before the episodes, not after them
    config = spec.env.for_condition(condition)
    if episode_ids is not None:
        fixed = fixed_episodes(config)
        by_id = {int(e.episode_id): e for e in fixed}
        unknown = [i for i in episode_ids if int(i) not in by_id]
        if unknown:
            raise InputError(f"episode ids {unknown} are not in the {len(fixed)}-episode {condition.scene_split} set "
                             f"(ids 0 to {len(fixed) - 1})")
        candidates = [by_id[int(i)] for i in episode_ids]
        num_episodes = len(candidates) if outcome == "any" else num_episodes
    else:
        limit = num_episodes if outcome == "any" else max(num_episodes, SEARCH_EPISODES)
        candidates = fixed_episodes(config, limit)
    agent = make_agent(spec)
    if isinstance(agent, ModelAgent):
        agent.deterministic = deterministic
    env = config.make(render_mode="rgb_array")
    frames: list[np.ndarray] = []
    records: list[dict] = []
    skipped = 0
    try:
        bar = progress_bar(total=num_episodes, desc="record", unit="episode", disable=not progress)
        with bar:
            for episode in candidates:
                if len(records) == num_episodes:
                    break
                clip, record = _play(env, agent, episode, f"{spec.label} | {condition.sounds} {condition.scenario}",
                                     fps)
                if outcome != "any" and (record["success"] == 1.0) != (outcome == "success"):
                    skipped += 1
                    continue
                frames += clip
                records.append({**record, "skipped": skipped})
                bar.update(1)
    finally:
        env.close()
    if not records:
        raise InputError(f"none of the {skipped} episodes played ended in {outcome}: nothing to record")
    _write_video(frames, output, fps)
    return output, records


def _play(env: Any, agent: Any, episode: Any, title: str, fps: float) -> tuple[list[np.ndarray], dict]:
    """The captioned frames and the record of one episode."""
    obs, _ = env.reset(options={"episode": episode})
    agent.reset(int(episode.seed))
    title = f"{title} | episode {episode.episode_id}"
    frames = [_caption(_frame(env), f"{title} | start")]
    step, info = 0, {}
    while True:
        obs, _reward, terminated, truncated, info = env.step(agent.act(obs, env))
        step += 1
        done = terminated or truncated
        status = ("success" if info["success"] else "failed") if done else f"step {step}"
        frames.append(_caption(_frame(env), f"{title} | {status}"))
        if done:
            break
    frames += [frames[-1]] * max(1, int(fps))  # hold the last frame for a second
    return frames, {"episode_id": int(episode.episode_id), "success": float(info["success"]), "decisions": step}


def _write_video(frames: list[np.ndarray], output: Path, fps: float) -> None:
    """Write ``frames`` to ``output`` (.mp4 or .gif) atomically; a failed write (ffmpeg's
    included) raises :class:`~sb3_davnav.common.errors.InputError` and leaves no file."""
    try:
        with atomic_path(output, suffix=output.suffix) as tmp:
            if output.suffix == ".mp4":
                import imageio

                with imageio.get_writer(tmp, fps=fps, codec="libx264", macro_block_size=1) as writer:
                    for frame in _pad_frames(frames, 16):
                        writer.append_data(frame)  # type: ignore[attr-defined]
            else:
                from PIL import Image

                images = [Image.fromarray(f) for f in _pad_frames(frames, 1)]
                images[0].save(tmp, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
            if tmp.stat().st_size == 0:
                raise OSError("the encoder wrote nothing")
    except (OSError, RuntimeError, ValueError) as error:
        problem = f"{type(error).__name__}: {str(error).strip().splitlines()[0] if str(error).strip() else ''}"
        raise InputError(f"writing {output} failed ({problem})") from None
