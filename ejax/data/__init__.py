"""Demonstration data: readers, writers, window sampling, normalisation.

Import the submodule you need (nothing is imported here, so ``import ejax.data`` stays cheap):
  lowdim.build(cfg)       the trainer's entry point: on-device train/val WindowData + stats + info
  zarr_replay, robomimic_hdf5, convert   file formats (DataError on bad input, see errors.py)
  episodes, obs_spec, sequence, split, normalize, windows   the pieces build() composes
"""
