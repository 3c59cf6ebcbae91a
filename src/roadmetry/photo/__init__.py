# SPDX-License-Identifier: BSD-3-Clause
"""From drone photographs to a dense, metric road cloud.

* :mod:`~roadmetry.photo.camera` - pinhole cameras and poses (COLMAP's convention);
* :mod:`~roadmetry.photo.flight` - flight planning (GSD, footprint, overlap, strips) and
  the check of a flown survey;
* :mod:`~roadmetry.photo.mvs` - plane-sweep multi-view stereo over road-parallel surfaces;
* :mod:`~roadmetry.photo.fusion` - depth maps to one cloud, checked across views.
"""
