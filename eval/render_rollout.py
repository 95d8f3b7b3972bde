"""Render one rollout to an MP4: `python eval/render_rollout.py --out out/cttc.mp4` (or
`mjcorridor render`; default out/rollout.mp4).

Rollout and rendering are mjcorridor.evaluation.render_rollout (rollout, render_video;
`--help` lists the options)."""

from mjcorridor import cli
from mjcorridor.evaluation.render_rollout import main

if __name__ == "__main__":
    cli.run(main)
