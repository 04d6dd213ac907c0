"""Run inside a venv that has holosoma-retargeting 0.1.0: read our qpos npz with holosoma's own code.

    python convert_with_holosoma.py MOTION.npz OUT.npz

- ``viser_player.load_npz``, holosoma's player's reader, on the file as it is.
- ``convert_data_format_mj``, the converter from holosoma's qpos to the npz its trackers train on
  (MuJoCo forward kinematics of holosoma's own G1 MJCF, headless), writing OUT.npz.
  - Its ``MotionLoader`` takes a file's ``fps`` as a period (``round(1 / fps)``), so any rate above
    2 fps, holosoma's own 30 included, divides by zero. Reported as ``converter_as_is_error``.
  - It is then run as a holosoma user must: on a copy without ``fps``, the rate passed as
    ``input_fps`` (and ``output_fps``, so the frames stay ours).

Prints one JSON object.
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np


def main() -> int:
    motion, out = Path(sys.argv[1]).resolve(), Path(sys.argv[2]).resolve()
    import holosoma_retargeting
    from holosoma_retargeting.config_types.data_conversion import DataConversionConfig
    from holosoma_retargeting.data_conversion import convert_data_format_mj as converter
    from holosoma_retargeting.viser_player import load_npz

    qpos, fps = load_npz(str(motion))
    report: dict = {"player_qpos_shape": list(qpos.shape), "player_fps": fps}

    try:
        converter.MotionLoader(str(motion), input_fps=fps, output_fps=fps, device="cpu", line_range=None,
                               has_dynamic_object=False, use_omniretarget_data=False)
        report["converter_as_is_error"] = None
    except Exception as exc:  # holosoma's failure is the finding, whatever it is
        report["converter_as_is_error"] = f"{type(exc).__name__}: {exc}"

    without_fps = out.with_name(out.stem + "_input.npz")
    np.savez(without_fps, **{k: v for k, v in np.load(motion).items() if k != "fps"})
    config = DataConversionConfig(input_file=str(without_fps), robot="g1", object_name="ground",
                                  input_fps=fps, output_fps=fps, output_name=str(out), once=True,
                                  headless=True)
    # holosoma resolves its robot models relative to its package directory.
    os.chdir(Path(holosoma_retargeting.__file__).parent)
    converter.run_simulator(config)
    report["converter_joint_names"] = list(config.JOINT_NAMES)
    report["output"] = str(out)
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
