#!/usr/bin/env bash
# Run HERE (not on the GPU machine) before device calls: fills the git-ignored folders a call carries.
#   .whl/     MuJoCo + MJX 3.17 and the small packages the GPU image lacks, as Python 3.12 wheels (~44 MiB)
#   .devdata/ DP's PushT demonstrations as one Robomimic HDF5 (frames uint8+gzip, keypoints, state; ~16 MiB)
#   .peerwhl/ gym-pusht and its stack (pymunk, pygame, shapely, gymnasium; ~18 MiB) for the peer benchmark
#   .whlmin/  .whl without the OpenGL wheels (PyOpenGL, glfw: only the arm tasks' video renderer needs them)
#   .devlow/  the PushT demonstrations without frames (keypoint, state; ~4 MiB)
#   .whlsim/  .whlmin without lz4 and zstandard (~33 MiB): only writing an MCAP file needs them (mcap imports
#             them optionally), and the calls beside gym-pusht record no episodes
# A call may carry 64 MiB with the tree (~5 MiB): carry [".whlmin", ".devdata"] (~57 MiB) for training,
# [".whlmin", ".devlow"] for low-dim training, [".whlsim", ".peerwhl", ".devlow"] (~53 MiB) to train low-dim
# PushT and drive gym-pusht in one call, [".whlsim", ".peerwhl"] for benchmarks that need no demonstrations
# (latency, evaluation throughput, the gym-pusht peer). [".whl", ".devdata"] no longer fits (2026-12-23), nor
# do [".whlmin", ".peerwhl", ".devlow"] and [".whl", ".peerwhl"] (2026-12-24: 66 and 68 MiB with the tree).
# Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-.venv/bin/python}"
ZARR="${EJAX_PUSHT_ZARR:-../shared/data/pusht/pusht_cchi_v7_replay.zarr}"
for d in /.whl/ /.devdata/ /.peerwhl/ /.whlmin/ /.devlow/ /.whlsim/; do grep -qxF "$d" .git/info/exclude || echo "$d" >> .git/info/exclude; done
mkdir -p .whl .devdata .peerwhl .whlmin .devlow .whlsim
for pkg in mujoco==3.17.0 mujoco-mjx==3.17.0 ml_collections==1.1.0 tensorboardX==2.6.5 mcap==1.6.0 \
           trimesh==5.2.5 glfw==2.11.1 PyOpenGL==3.1.10 websockets==17.4 lz4==4.4.5 zstandard==0.26.0; do
  python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
    --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64 \
    --platform manylinux2014_x86_64 --platform manylinux1_x86_64 -d .whl "$pkg"
done
for pkg in gym-pusht==0.1.8 pymunk==6.11.1 pygame==2.6.1 shapely==2.2.0 gymnasium==1.4.0 cffi==2.1.1 \
           pycparser==3.12 farama-notifications==0.0.6; do
  python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
    --platform manylinux_2_28_x86_64 --platform manylinux_2_24_x86_64 --platform manylinux_2_17_x86_64 \
    --platform manylinux2014_x86_64 -d .peerwhl "$pkg"
done
[ -f .devdata/pusht.hdf5 ] || "$PY" -m ejax.data.convert "$ZARR" .devdata/pusht.hdf5 \
  --obs-keys img keypoint state --no-progress
for w in .whl/*.whl; do
  case "$(basename "$w")" in pyopengl-*|glfw-*) ;; *) ln -f "$w" .whlmin/ ;; esac
  case "$(basename "$w")" in pyopengl-*|glfw-*|lz4-*|zstandard-*) ;; *) ln -f "$w" .whlsim/ ;; esac
done
[ -f .devlow/pusht_lowdim.hdf5 ] || "$PY" -m ejax.data.convert "$ZARR" .devlow/pusht_lowdim.hdf5 \
  --obs-keys keypoint state --no-progress
du -sh .whl .devdata .peerwhl .whlmin .devlow .whlsim
