# SPDX-License-Identifier: BSD-3-Clause
"""Writers: GeoTIFF and CSV grids, LAS/LAZ with road-frame dimensions, and safe output files."""

from roadmetry.export.files import atomic_dir, atomic_file, check_output

__all__ = ["atomic_dir", "atomic_file", "check_output"]
