"""``finken video RECORDING -o OUT.mp4``: render a recording offscreen to a video.

Recordings are written by ``finken run --record FILE`` (:mod:`finken.recording`);
the video is drawn by :mod:`finken.video` with MuJoCo's offscreen renderer.
"""

from __future__ import annotations

import argparse
import math
import sys
import time


def _pixels(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number of pixels") from None
    if not 16 <= value <= 8192:
        raise argparse.ArgumentTypeError(f"{text!r} must be from 16 to 8192 pixels")
    return value


def _fps(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value) or not 0 < value <= 240:
        raise argparse.ArgumentTypeError(f"{text!r} must be above 0 and at most 240 frames per second")
    return value


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "video",
        help="render a recording (finken run --record) to an MP4 video",
        description="Render a recording written by `finken run --record FILE` to an MP4 video with MuJoCo's "
        "offscreen renderer (MUJOCO_GL=egl or osmesa; software rendering needs no GPU or display).",
    )
    parser.add_argument("recording", metavar="RECORDING", help="the recording (.parquet)")
    parser.add_argument("-o", "--output", metavar="OUT.mp4", required=True, help="the video to write")
    parser.add_argument("--width", type=_pixels, default=960, help="width in pixels, even (default 960)")
    parser.add_argument("--height", type=_pixels, default=540, help="height in pixels, even (default 540)")
    parser.add_argument("--fps", type=_fps, default=None,
                        help="frames per second (default: one frame per control step, i.e. real time)")
    parser.add_argument("--force", action="store_true", help="overwrite an existing video")
    parser.add_argument("--quiet", action="store_true", help="no progress bar; print only the video's path")
    parser.set_defaults(func=run_video)


def run_video(args) -> int:
    from .recording import load_recording
    from .video import render_video

    recording = load_recording(args.recording)
    start = time.perf_counter()
    out = render_video(recording, args.output, width=args.width, height=args.height, fps=args.fps,
                       force=args.force, progress=not args.quiet)
    if args.quiet:
        print(out)
        return 0
    wall = time.perf_counter() - start
    print(f"finken: rendered {recording.duration:.2f} s of {args.recording} "
          f"({len(recording)} frames, up to {recording.max_finkens} finkens) in {wall:.1f} s", file=sys.stderr)
    print(f"  wrote {out}")
    return 0


__all__ = ["register", "run_video"]
