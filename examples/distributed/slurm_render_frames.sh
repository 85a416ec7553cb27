#!/bin/bash
# A SLURM array job rendering a camera path: task I of N renders frames I, I+N, I+2N, ... with
# `cutrace render --shard auto` (which reads SLURM_ARRAY_TASK_ID, _MIN and _COUNT). Frames already
# on disk are skipped, so a requeued or rerun task only renders what is missing.
#
#   cutrace build scene.obj --accel bvh -o scene.ctstruct      # once, optional: tasks then skip the build
#   SCENE=scene.obj CAMERAS=cameras.json STRUCTURE=scene.ctstruct sbatch slurm_render_frames.sh
#
# Extra arguments go to `cutrace render` (e.g. --width 1920 --height 1080).
#SBATCH --job-name=cutrace-frames
#SBATCH --array=0-15
#SBATCH --cpus-per-task=8
#SBATCH --gres=gpu:1
#SBATCH --time=01:00:00
#SBATCH --requeue
set -euo pipefail
: "${SCENE:?set SCENE to the scene file}" "${CAMERAS:?set CAMERAS to the camera-path JSON}"
OUT=${OUT:-frames}
CUTRACE=${CUTRACE:-cutrace}
mkdir -p "$OUT"
# --device auto: the GPU SLURM gave the task (it is cuda:0 inside the task), else the CPU
exec "$CUTRACE" render "$SCENE" --frames "$CAMERAS" --shard auto --device auto ${STRUCTURE:+--structure "$STRUCTURE"} \
  -q -o "$OUT/frame_%05d.exr" "$@"
